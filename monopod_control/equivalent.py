"""The equivalent spring-mass model of x-MP (paper section 4.2, Fig. 3; spec 4.1-4.2).

The robot on deformable ground is mapped to a point mass M on a massless leg of stiffness k'
and damping b' pivoting about a fixed contact point on locally flat ground. k' and b' are
identified from the previous stance's log (:func:`identify`); :func:`predict` integrates one
stride of that model (ballistic flight, stance, foot pick-up, apex) for a candidate touchdown
angle and stance torque. The stride integrator is numba-compiled because the x-MP decision
calls it inside a 2-D shooting solve every stride.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from monopod_control.stance_log import (BODY_VX, BODY_VY, BODY_X, BODY_Y, FOOT_VX, FOOT_VY,
                                        FORCE_X, FORCE_Y, LEG_LENGTH, LEG_LENGTH_RATE, T,
                                        StanceLog)
from monopod_control.touchdown import GroundPoint
from monopod_msgs_py.ranges import bounded, check
from monopod_msgs_py.robot import RobotParams

# Status codes returned by the stride integrator.
OK = 0
NO_TOUCHDOWN = 1   # the CoM cannot fall to the touchdown height (apex used)
NO_LIFTOFF = 2     # stance time limit reached before the leg force vanished
COLLAPSED = 3      # leg compressed below its minimum length or fell past horizontal


@dataclass(frozen=True)
class EquivalentModel:
    """Equivalent leg of one stance (spec 4.1).

    Attributes
    ----------
    stiffness_N_per_m : float
        k', least-squares slope of the encoder leg force against the equivalent-leg
        compression.
    damping_Ns_per_m : float
        b', chosen so that the model's viscous loss equals the measured losses.
    leg_damping_loss_J : float
        E_b = int b ldot^2 dt.
    ground_loss_J : float
        E_g = -int F . v_ft dt (Hunt-Crossley damping, plastic work and slip).
    foot_arrest_loss_J : float
        m |v_ft,td|^2 / 2, left out of b' because the model transfers it as momentum.
    identified : bool
        False for the nominal model (k' = k, b' = b) used before any stance was logged.
    """

    stiffness_N_per_m: float
    damping_Ns_per_m: float
    leg_damping_loss_J: float
    ground_loss_J: float
    foot_arrest_loss_J: float
    identified: bool


@dataclass(frozen=True)
class IdentificationOptions:
    """Guards of :func:`identify`.

    Attributes
    ----------
    min_samples : int
        Fewer stance ticks than this (a grazing contact) keep the nominal model.
    """

    min_samples: int = bounded(10, 3, 100_000)

    def __post_init__(self) -> None:
        check(self)


def nominal_model(robot: RobotParams) -> EquivalentModel:
    """k' = k, b' = b: the model for stride 1, before any stance was measured."""
    return EquivalentModel(robot.leg_stiffness_N_per_m, robot.leg_damping_Ns_per_m,
                           0.0, 0.0, 0.0, identified=False)


def identify(log: StanceLog, contact: GroundPoint, robot: RobotParams,
             options: IdentificationOptions) -> EquivalentModel:
    """Identify k', b' and the stance losses from one stance log (spec 4.1).

    The equivalent leg runs from the touchdown ground point (eqs 18-19) to the estimated
    body: ``r_eq = |p_b - p_c|``, ``delta = L - r_eq``. The encoder leg force
    ``F_leg = k (L - l) - b ldot`` is fitted as ``k' delta + b'' delta_dot``; k' is kept.
    ``b' = max(0, (E_b + E_g - m |v_ft,td|^2 / 2) / int delta_dot^2 dt)``.

    Parameters
    ----------
    log : StanceLog
        The stance just ended.
    contact : GroundPoint
        Its touchdown ground point.
    robot : RobotParams
        Nominal parameters (k, b, L, m).
    options : IdentificationOptions
        Guards.
    """
    *values, identified = identify_kernel(
        np.ascontiguousarray(log.rows, dtype=np.float64), float(contact.x), float(contact.y),
        robot.leg_stiffness_N_per_m, robot.leg_damping_Ns_per_m, robot.leg_rest_length_m,
        robot.foot_mass_kg, np.ascontiguousarray(log.foot_velocity_td, dtype=np.float64),
        options.min_samples)
    return EquivalentModel(*values, identified=identified)


@njit(cache=True, error_model="numpy")
def identify_kernel(rows, cx, cy, k, b, rest, foot_mass, foot_velocity_td, min_samples):
    """:func:`identify` on the stance rows and the touchdown point ``(cx, cy)``.

    Returns ``(k', b', E_b, E_g, E_arrest, identified)``; too few rows give the nominal model.
    """
    if rows.shape[0] < min_samples:
        return k, b, 0.0, 0.0, 0.0, False
    k_fit, e_leg, e_ground, rate_sq = _stance_integrals(rows, cx, cy, k, b, rest)
    k_eq = k_fit if math.isfinite(k_fit) and k_fit > 0.0 else k
    # np.dot as numpy's (both BLAS ddot: one fused multiply-add, not the plain sum)
    e_arrest = 0.5 * foot_mass * np.dot(foot_velocity_td, foot_velocity_td)
    b_eq = max(0.0, (e_leg + e_ground - e_arrest) / rate_sq) if rate_sq > 0.0 else b
    return k_eq, b_eq, e_leg, e_ground, e_arrest, True


@njit(cache=True, error_model="numpy")
def _stance_integrals(rows, cx, cy, k, b, rest):
    """Least-squares k' and the trapezoid integrals of :func:`identify` in one pass.

    Returns ``(k_fit, E_b, E_g, int delta_dot^2 dt)``; ``k_fit`` is NaN when the fit is
    singular.
    """
    s_dd = s_dr = s_rr = s_df = s_rf = 0.0
    e_leg = e_ground = rate_sq = 0.0
    prev_t = prev_leg = prev_ground = prev_rate = 0.0
    for i in range(rows.shape[0]):
        t = rows[i, T]
        rx, ry = rows[i, BODY_X] - cx, rows[i, BODY_Y] - cy
        r_eq = math.sqrt(rx * rx + ry * ry)
        delta = rest - r_eq
        delta_rate = -(rx * rows[i, BODY_VX] + ry * rows[i, BODY_VY]) / r_eq
        ldot = rows[i, LEG_LENGTH_RATE]
        f_leg = k * (rest - rows[i, LEG_LENGTH]) - b * ldot
        s_dd += delta * delta
        s_dr += delta * delta_rate
        s_rr += delta_rate * delta_rate
        s_df += delta * f_leg
        s_rf += delta_rate * f_leg
        leg = b * ldot * ldot
        ground = -(rows[i, FORCE_X] * rows[i, FOOT_VX] + rows[i, FORCE_Y] * rows[i, FOOT_VY])
        rate = delta_rate * delta_rate
        if i > 0:
            h = 0.5 * (t - prev_t)
            e_leg += h * (leg + prev_leg)
            e_ground += h * (ground + prev_ground)
            rate_sq += h * (rate + prev_rate)
        prev_t, prev_leg, prev_ground, prev_rate = t, leg, ground, rate
    det = s_dd * s_rr - s_dr * s_dr
    k_fit = (s_df * s_rr - s_dr * s_rf) / det if det > 0.0 else math.nan
    return k_fit, e_leg, e_ground, rate_sq


@dataclass(frozen=True)
class StrideOptions:
    """Integration settings of the equivalent stride.

    Attributes
    ----------
    step_s : float
        Fixed RK4 step of the stance [s]. The stance is a ~7 Hz spring-mass oscillation, so
        1 ms keeps the RK4 error far below the sensor noise; liftoff is located inside the
        last step to machine precision, which keeps predict() smooth in (gamma, tau) for
        the shooting solver's finite differences.
    max_stance_s : float
        Stance longer than this is reported as NO_LIFTOFF.
    min_leg_fraction : float
        Equivalent leg shorter than this fraction of L is reported as COLLAPSED.
    liftoff_iterations : int
        Secant iterations that locate the liftoff inside the last step.
    """

    step_s: float = bounded(1e-3, 0.0, 1.0, lo_open=True, unit="s")
    max_stance_s: float = bounded(0.5, 0.0, 100.0, lo_open=True, unit="s")
    min_leg_fraction: float = bounded(0.3, 0.0, 1.0, lo_open=True, hi_open=True)
    liftoff_iterations: int = bounded(12, 1, 1000)

    def __post_init__(self) -> None:
        check(self)
        if not self.step_s < self.max_stance_s:
            raise ValueError("need step_s < max_stance_s, got "
                             f"{self.step_s!r}, {self.max_stance_s!r}")


@dataclass(frozen=True)
class StridePrediction:
    """Outcome of one equivalent-model stride (:func:`predict`).

    Attributes
    ----------
    apex_height : float
        Body apex height after the stance [m] (leg at rest length, vertical).
    apex_speed : float
        Forward speed at that apex (CoM) [m/s].
    liftoff_angle : float
        gamma_lo [rad].
    stance_time : float
        [s].
    body_liftoff : (4,) array
        Body ``[x_rel, y, vx, vy]`` at liftoff, x relative to the contact point.
    status : int
        OK, NO_TOUCHDOWN, NO_LIFTOFF or COLLAPSED.
    """

    apex_height: float
    apex_speed: float
    liftoff_angle: float
    stance_time: float
    body_liftoff: np.ndarray
    status: int


@njit(cache=True, error_model="numpy", inline="always")
def _stance_rates(r, rd, gam, gd, k, b, tau, mass, rest, g):
    """Polar stance dynamics about the contact point (spec 4.2 step 2)."""
    spring = k * (rest - r) - b * rd
    rdd = r * gd * gd + spring / mass - g * math.cos(gam)
    gdd = (tau / (mass * r) + g * math.sin(gam)) / r - 2.0 * rd * gd / r
    return rd, rdd, gd, gdd


@njit(cache=True, error_model="numpy", inline="always")
def _rk4(r, rd, gam, gd, h, k, b, tau, mass, rest, g):
    a1, b1, c1, d1 = _stance_rates(r, rd, gam, gd, k, b, tau, mass, rest, g)
    a2, b2, c2, d2 = _stance_rates(r + 0.5 * h * a1, rd + 0.5 * h * b1, gam + 0.5 * h * c1,
                                   gd + 0.5 * h * d1, k, b, tau, mass, rest, g)
    a3, b3, c3, d3 = _stance_rates(r + 0.5 * h * a2, rd + 0.5 * h * b2, gam + 0.5 * h * c2,
                                   gd + 0.5 * h * d2, k, b, tau, mass, rest, g)
    a4, b4, c4, d4 = _stance_rates(r + h * a3, rd + h * b3, gam + h * c3, gd + h * d3,
                                   k, b, tau, mass, rest, g)
    s = h / 6.0
    return (r + s * (a1 + 2.0 * a2 + 2.0 * a3 + a4), rd + s * (b1 + 2.0 * b2 + 2.0 * b3 + b4),
            gam + s * (c1 + 2.0 * c2 + 2.0 * c3 + c4), gd + s * (d1 + 2.0 * d2 + 2.0 * d3 + d4))


@njit(cache=True, error_model="numpy")
def stride(gamma, tau, com_y, com_vx, com_vy, ground_y, k, b, body_mass, foot_mass, rest, g,
           step, max_stance, min_leg_fraction, liftoff_iterations):
    """One equivalent-model stride, numba kernel of :func:`predict`.

    Returns ``(apex_height, apex_speed, gamma_lo, stance_time, xb_rel, yb, vbx, vby, status)``.
    """
    total = body_mass + foot_mass
    status = OK
    # 1. flight: the CoM is ballistic; touchdown when the foot (CoM + L_c (sin, -cos)) reaches
    # the locally flat ground at ground_y. The body then moves with the CoM (leg at rest).
    y_td = ground_y + body_mass * rest / total * math.cos(gamma)
    disc = com_vy * com_vy + 2.0 * g * (com_y - y_td)
    if disc < 0.0:
        status = NO_TOUCHDOWN
        t_fl = max(com_vy, 0.0) / g
    else:
        t_fl = (com_vy + math.sqrt(disc)) / g
    vx, vy = com_vx, com_vy - g * t_fl
    # 2. stance in polar coordinates (r, gamma) about the contact point
    sg, cg = math.sin(gamma), math.cos(gamma)
    r, rd, gam, gd = rest, -vx * sg + vy * cg, gamma, -(vx * cg + vy * sg) / rest
    t = 0.0
    while True:
        rn, rdn, gamn, gdn = _rk4(r, rd, gam, gd, step, k, b, tau, body_mass, rest, g)
        f_new = k * (rest - rn) - b * rdn
        if f_new <= 0.0:
            f_a = k * (rest - r) - b * rd
            if f_a > 0.0:
                # liftoff inside this step: Illinois secant on the sub-step length, each
                # evaluation one RK4 step from the step start, so the located liftoff state
                # is a smooth function of the inputs
                h_a, h_b, f_b = 0.0, step, f_new
                h_c, rc, rdc, gamc, gdc = step, rn, rdn, gamn, gdn
                side = 0
                for _ in range(liftoff_iterations):
                    h_c = (h_a * f_b - h_b * f_a) / (f_b - f_a)
                    rc, rdc, gamc, gdc = _rk4(r, rd, gam, gd, h_c, k, b, tau, body_mass,
                                              rest, g)
                    f_c = k * (rest - rc) - b * rdc
                    if f_c <= 0.0:
                        h_b, f_b = h_c, f_c
                        if side == -1:
                            f_a *= 0.5
                        side = -1
                    else:
                        h_a, f_a = h_c, f_c
                        if side == 1:
                            f_b *= 0.5
                        side = 1
                    if f_c == 0.0 or h_b - h_a <= 1e-15:
                        break
                r, rd, gam, gd = rc, rdc, gamc, gdc
                t += h_c
            # else the leg was never loaded (it touched down moving away from the contact)
            break
        r, rd, gam, gd = rn, rdn, gamn, gdn
        t += step
        if t >= max_stance:
            status = NO_LIFTOFF
            break
        if r < min_leg_fraction * rest or abs(gam) > 0.5 * math.pi:
            status = COLLAPSED
            break
    sg, cg = math.sin(gam), math.cos(gam)
    xb, yb = -r * sg, ground_y + r * cg
    vbx, vby = -rd * sg - r * gd * cg, rd * cg - r * gd * sg
    # 3. the foot (at rest on the ground) is picked up: momentum is shared with it
    vcx, vcy = body_mass * vbx / total, body_mass * vby / total
    ycm = (body_mass * yb + foot_mass * ground_y) / total
    # 4. apex of the body with the leg hanging at rest length
    vup = max(vcy, 0.0)
    apex = ycm + vup * vup / (2.0 * g) + foot_mass * rest / total
    return apex, vcx, gam, t, xb, yb, vbx, vby, status


def predict(gamma: float, tau: float, com: np.ndarray, ground_y: float,
            model: EquivalentModel, robot: RobotParams, gravity_mps2: float,
            options: StrideOptions) -> StridePrediction:
    """One stride of the equivalent model (spec 4.2): flight, stance, pick-up, apex.

    Parameters
    ----------
    gamma, tau : float
        Candidate touchdown angle [rad] and constant stance torque [N*m].
    com : (4,) array
        CoM state ``[x, y, vx, vy]`` at the start of the flight (liftoff of stride j-1).
    ground_y : float
        Height of the predicted touchdown point (eqs 21-23) [m]; the ground is taken flat there.
    model : EquivalentModel
        k', b'.
    robot : RobotParams
        M, m, L.
    gravity_mps2 : float
        g.
    options : StrideOptions
        Integration settings.
    """
    out = stride(gamma, tau, float(com[1]), float(com[2]), float(com[3]), ground_y,
                 model.stiffness_N_per_m, model.damping_Ns_per_m, robot.body_mass_kg,
                 robot.foot_mass_kg, robot.leg_rest_length_m, gravity_mps2, options.step_s,
                 options.max_stance_s, options.min_leg_fraction, options.liftoff_iterations)
    return StridePrediction(out[0], out[1], out[2], out[3], np.array(out[4:8]), int(out[8]))
