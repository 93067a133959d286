"""The x-MP stride decision (paper section 4; spec 4.3 A, 4.4).

At the liftoff of stride j-1: identify the equivalent model from the stance just ended
(:func:`monopod_control.equivalent.identify`), predict the touchdown ground point
(:mod:`monopod_control.touchdown`, eqs 18-23), set h_des by eq 24, update the bias
correction (the apex the coming flight is already bound to reach against what the model
says the completed stride should have produced), and solve
``predict(gamma_td, tau_s) = (h*, xdot*)`` by bounded 2-D shooting warm-started from the
previous stride. The shooting solver is a numba-compiled projected Levenberg-Marquardt
iteration around :func:`monopod_control.equivalent.stride`, so a decision costs a few tens of
microseconds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

from monopod_control.decision import StrideContext, StrideDecision
from monopod_control.equivalent import (IdentificationOptions, StrideOptions, identify_kernel,
                                        stride)
from monopod_control.stance_log import N_COLUMNS
from monopod_control.touchdown import (apex_kernel, center_of_mass_kernel, chord_slope_kernel,
                                       com_leg_length, desired_apex_height, touchdown_kernel)
from monopod_msgs_py.ranges import bounded, check, one_of
from monopod_msgs_py.robot import RobotParams

# Exit codes of the shooting solver.
CONVERGED = 0
MAX_ITERATIONS = 1
STALLED = 2        # no descent possible: a bound is active or the target is unreachable
SOLVER_STATUS = {CONVERGED: "converged", MAX_ITERATIONS: "max_iterations", STALLED: "stalled"}
BIAS_MODES = ("hindcast", "apex_error")
# Weight of the newest chord in the running chord statistics (about ten strides' memory).
CHORD_LEARNING_RATE = 0.1


@dataclass(frozen=True)
class ShootingOptions:
    """Settings of the 2-D shooting solve (spec 4.3 A).

    Attributes
    ----------
    max_iterations : int
        Levenberg-Marquardt iterations (each costs three equivalent strides).
    tolerance : float
        Converged when the scaled residual norm is below this.
    height_scale_m, speed_scale_mps : float
        Residual scales: a height error of ``height_scale_m`` weighs as much as a speed
        error of ``speed_scale_mps`` when the target is out of reach.
    fd_step_angle_rad, fd_step_torque_Nm : float
        Forward-difference steps of the Jacobian. The stride is smooth to ~1e-13 (liftoff
        located to machine precision), so small steps are accurate.
    initial_damping : float
        Starting Marquardt parameter (small: start as Gauss-Newton).
    max_damping_increases : int
        Rejected trial steps per iteration before the solver reports STALLED.
    """

    max_iterations: int = bounded(30, 1, 10_000)
    tolerance: float = bounded(1e-9, 0.0, lo_open=True)
    height_scale_m: float = bounded(0.01, 0.0, lo_open=True, unit="m")
    speed_scale_mps: float = bounded(0.01, 0.0, lo_open=True, unit="m/s")
    fd_step_angle_rad: float = bounded(1e-7, 0.0, 0.1, lo_open=True, unit="rad")
    fd_step_torque_Nm: float = bounded(1e-6, 0.0, 1.0, lo_open=True, unit="N m")
    initial_damping: float = bounded(1e-6, 0.0, lo_open=True)
    max_damping_increases: int = bounded(12, 1, 1000)

    def __post_init__(self) -> None:
        check(self)


@dataclass(frozen=True)
class XmpConfig:
    """x-MP parameters. The defaults are meant for every soil and gravity (no per-scenario tuning).

    Attributes
    ----------
    speed_target_mps : float
        xdot_des [m/s] (paper section 5: 0.6).
    clearance_target_m : float
        dh_cl,des [m] (eq 24; paper: 0.32).
    touchdown_angle_min_rad, touchdown_angle_max_rad : float
        Bounds of gamma_td (spec 4.3: -10 deg, 30 deg).
    stance_torque_limit_Nm : float or None
        Bound on |tau_s|; None uses the robot's actuator limit.
    bias_mode : str
        How the apex bias correction (spec 4.4) measures the model error:
        ``"hindcast"`` (default): re-predict the stride just completed with the model
        identified from its own stance, its measured touchdown height and its actual
        commands, and take the realised apex minus that prediction; ``"apex_error"``: the
        spec's integrator on (h_des, xdot_des) minus the realised apex. The spec's form counts
        a change of the ground losses twice (once through k', b', once through the
        integrator) and feeds touchdown-prediction errors into the bias; on the soft crater
        centre that doubling drives a period-2 oscillation.
    bias_gain : float
        Gain of the bias update (1 = deadbeat on a constant model bias; 0 disables it). In
        hindcast mode the correction is a first-order filter of the measured bias with this
        gain; in apex_error mode it is the integrator gain. 0.5: the hindcast bias is a
        structural model error that changes slowly (soil transitions), and halving the
        per-stride reaction keeps one disturbed stride (a graze, a footprint rim) from
        throwing the next command; 1.0 let the Earth and Moon crater runs oscillate.
    bias_limit_height_m, bias_limit_speed_mps : float
        Clamp of the accumulated corrections (anti-windup while a torque bound is active).
    com_refinement : bool
        Predict the touchdown point from the CoM with L_c (spec 3) rather than from the
        body with L (the paper's literal eqs 21-22).
    slope_min_dx_m : float
        Touchdown points closer than this give no slope estimate (eq 20 ill-conditioned).
    slope_limit_rad : float
        Clip of the slope estimate.
    slope_filter : bool
        Estimate the slope with a scalar Kalman filter over the touchdown points instead of
        eq 20's two-point ratio. The two-point ratio divides the height noise of two ground
        points (footprint depth and estimator drift: ~3 mm per point on soft ground on
        Earth, ~1 cm on the Moon) by one stride length, so on soft ground single strides
        showed +5..+10 deg on a -4 deg downhill; the planned touchdown then lay ~5 cm above
        the ground. The filter weighs each two-point measurement by its variance
        ``2 sigma_y^2 / dx^2`` against the previous estimate, whose variance grows with the
        distance travelled (``slope_rate_var_per_m``), and limits an innovation to
        ``slope_gate_sigma`` standard deviations (outlier rejection). ``sigma_y`` is learnt
        online from the ground-height innovations (no per-soil value), starting at
        ``ground_height_sigma_m``.
    slope_rate_var_per_m : float
        Random-walk variance of the terrain slope per metre travelled [rad^2/m] (used when
        ``slope_correlation_m`` is None).
    slope_persistence : bool
        Predict the coming chord's slope from the current one with a first-order
        autoregression learnt online from the measured chords: ``s_next = mu + rho (s -
        mu)``, with the terrain's mean slope ``mu``, the chords' variance about it and the
        correlation ``rho`` of successive chords (each a running mean over about ten
        strides, starting at ``rho = 1``: the plain filter). A constant incline keeps
        ``rho`` at 1 around its ``mu``; rough ground whose ridges are shorter than a stride
        (the metre-long strides of low gravity: 1.3 m on Enceladus) drives ``rho`` toward 0,
        where extrapolating the last chord's slope put the planned touchdown 4.5 cm under
        the ground. False: the plain random-walk filter.
    ground_height_sigma_m : float
        Initial and minimum standard deviation of a touchdown point's height.
    slope_gate_sigma : float
        Innovation gate of the slope filter [standard deviations].
    model_max_ratio_step : float or None
        Largest relative change of the equivalent stiffness k' between strides, and k' is
        held at or below the leg's own k (a leg in series with the ground cannot be stiffer
        than the leg). k' is fitted against the equivalent-leg compression measured from
        the touchdown ground point, so a ground point off by a centimetre (estimator height
        error at the touchdown tick on soft ground) gave k' = 675 N/m in one stride of a
        run whose neighbours read 4300-5000 N/m; with it the hindcast bias jumped by 5 cm
        and 0.13 m/s and the robot tripped. The soil changes over metres, not within one
        stride, so the model is allowed to move by this ratio per stride (1 + this, or
        1 / (1 + this)); b' is limited likewise, with the leg's b as the absolute floor of
        its step. None disables the limit.
    max_apex_drop_m : float
        Largest drop of the body apex asked of one stride: the apex target is held at or
        above (apex of the flight under way) - this. On long low-g strides down a 5 deg
        slope this lets the clearance grow (by up to 6 cm on the Moon); following the
        estimated downhill instead (tried) lowered the apex ahead of uphill turns and cost
        1.5 % of the soft and moderate Moon runs of the robustness campaign. Losing height and keeping the speed in a
        single stance takes a vaulting command (gamma_td < 0 with a forward-pushing tau_s)
        far from the gait the equivalent model was identified around; on a downhill with a
        lagging slope estimate that command lost ~0.1 m/s per stride and the robot fell. A
        higher apex than needed only widens the foot clearance, so rises are not limited.
        None disables the limit.
    clearance_over_apex_ground : bool
        Aim the clearance at the ground under the coming apex rather than at the touchdown
        point (eq 24 literally). The apex after stance j lies about as far beyond touchdown j
        as the apex of the flight under way lies before it (a symmetric gait), so its ground
        is ``y_td + tan(phi) (x_td - x_apex)`` on the estimated slope. On a 5 deg slope with
        the Moon's 0.24 m strides eq 24's point is 1.3 cm off the ground under the apex,
        which is what the clearance is measured against.
    solver, stride, identification : options dataclasses
        See :class:`ShootingOptions`, :class:`~monopod_control.equivalent.StrideOptions`,
        :class:`~monopod_control.equivalent.IdentificationOptions`.
    """

    # Only finite: what the robot can reach on a body is the gait-feasibility check's
    # business (monopod_control.feasibility), which names the limit.
    speed_target_mps: float = bounded(0.6, unit="m/s")
    clearance_target_m: float = bounded(0.32, 0.0, lo_open=True, unit="m")
    touchdown_angle_min_rad: float = bounded(math.radians(-10.0), -0.5 * math.pi, 0.5 * math.pi,
                                             lo_open=True, hi_open=True, unit="rad")
    touchdown_angle_max_rad: float = bounded(math.radians(30.0), -0.5 * math.pi, 0.5 * math.pi,
                                             lo_open=True, hi_open=True, unit="rad")
    stance_torque_limit_Nm: float | None = bounded(None, 0.0, 1e5, lo_open=True, unit="N m")
    bias_mode: str = one_of("hindcast", BIAS_MODES)
    bias_gain: float = bounded(0.5, 0.0, 1.0)
    bias_limit_height_m: float = bounded(0.1, 0.0, 10.0, unit="m")
    bias_limit_speed_mps: float = bounded(0.3, 0.0, 10.0, unit="m/s")
    com_refinement: bool = True
    slope_min_dx_m: float = bounded(0.02, 0.0, 10.0, unit="m")
    slope_limit_rad: float = bounded(math.radians(10.0), 0.0, 0.5 * math.pi, hi_open=True,
                                     unit="rad")
    max_apex_drop_m: float | None = bounded(0.01, 0.0, 10.0, unit="m")
    model_max_ratio_step: float | None = bounded(0.15, 0.0, 100.0)
    slope_filter: bool = True
    slope_rate_var_per_m: float = bounded(0.02, 0.0, 100.0, unit="rad^2/m")
    slope_persistence: bool = True
    ground_height_sigma_m: float = bounded(0.002, 0.0, 1.0, lo_open=True, unit="m")
    slope_gate_sigma: float = bounded(2.5, 0.0, lo_open=True)
    clearance_over_apex_ground: bool = True
    solver: ShootingOptions = field(default_factory=ShootingOptions)
    stride: StrideOptions = field(default_factory=StrideOptions)
    identification: IdentificationOptions = field(default_factory=IdentificationOptions)

    def __post_init__(self) -> None:
        check(self)
        if not self.touchdown_angle_min_rad < self.touchdown_angle_max_rad:
            raise ValueError("need touchdown_angle_min_rad < touchdown_angle_max_rad, got "
                             f"{self.touchdown_angle_min_rad!r}, {self.touchdown_angle_max_rad!r}")

    def torque_limit(self, robot: RobotParams) -> float:
        """Bound on |tau_s| [N*m]: the configured one, never above the actuator's."""
        if self.stance_torque_limit_Nm is None:
            return robot.torque_limit_Nm
        return min(self.stance_torque_limit_Nm, robot.torque_limit_Nm)


@njit(cache=True, error_model="numpy")
def _residual(gamma, tau, h_target, v_target, h_scale, v_scale, par, liftoff_iterations):
    apex, speed, _, _, _, _, _, _, status = stride(
        gamma, tau, par[0], par[1], par[2], par[3], par[4], par[5], par[6], par[7], par[8],
        par[9], par[10], par[11], par[12], liftoff_iterations)
    return (apex - h_target) / h_scale, (speed - v_target) / v_scale


@njit(cache=True, error_model="numpy")
def solve_shooting(gamma0, tau0, gamma_min, gamma_max, tau_max, h_target, v_target, h_scale,
                   v_scale, par, liftoff_iterations, max_iterations, tolerance, fd_gamma,
                   fd_tau, initial_damping, max_damping_increases):
    """Projected Levenberg-Marquardt on the scaled apex residual (spec 4.3 A).

    ``par`` packs the stride kernel's arguments after ``(gamma, tau)``:
    ``[com_y, com_vx, com_vy, ground_y, k', b', M, m, L, g, step, max_stance, min_leg]``.
    Returns ``(gamma, tau, residual_norm, iterations, exit_code)``.
    """
    g = min(max(gamma0, gamma_min), gamma_max)
    t = min(max(tau0, -tau_max), tau_max)
    r1, r2 = _residual(g, t, h_target, v_target, h_scale, v_scale, par, liftoff_iterations)
    cost = r1 * r1 + r2 * r2
    lam = initial_damping
    it = 0
    code = MAX_ITERATIONS
    while it < max_iterations:
        if math.sqrt(cost) < tolerance:
            code = CONVERGED
            break
        it += 1
        a1, a2 = _residual(g + fd_gamma, t, h_target, v_target, h_scale, v_scale, par,
                           liftoff_iterations)
        b1, b2 = _residual(g, t + fd_tau, h_target, v_target, h_scale, v_scale, par,
                           liftoff_iterations)
        j11, j21 = (a1 - r1) / fd_gamma, (a2 - r2) / fd_gamma
        j12, j22 = (b1 - r1) / fd_tau, (b2 - r2) / fd_tau
        # normal equations (J^T J + lam diag(J^T J)) d = -J^T r, Marquardt scaling
        n11 = j11 * j11 + j21 * j21
        n22 = j12 * j12 + j22 * j22
        n12 = j11 * j12 + j21 * j22
        q1 = -(j11 * r1 + j21 * r2)
        q2 = -(j12 * r1 + j22 * r2)
        accepted = False
        for _ in range(max_damping_increases):
            m11, m22 = n11 * (1.0 + lam), n22 * (1.0 + lam)
            det = m11 * m22 - n12 * n12
            if det > 0.0:
                gn = min(max(g + (m22 * q1 - n12 * q2) / det, gamma_min), gamma_max)
                tn = min(max(t + (m11 * q2 - n12 * q1) / det, -tau_max), tau_max)
                s1, s2 = _residual(gn, tn, h_target, v_target, h_scale, v_scale, par,
                                   liftoff_iterations)
                cost_new = s1 * s1 + s2 * s2
                if cost_new < cost:
                    g, t, r1, r2, cost = gn, tn, s1, s2, cost_new
                    lam = max(0.1 * lam, initial_damping)
                    accepted = True
                    break
            lam *= 10.0
        if not accepted:
            code = STALLED
            break
    if code == MAX_ITERATIONS and math.sqrt(cost) < tolerance:
        code = CONVERGED
    return g, t, math.sqrt(cost), it, code


# The policy's state between decisions: one flat float64 array (slots below), so the compiled
# controller loop (monopod_control.tick_loop) decides in place and a copy is an array copy.
(S_BIAS_H, S_BIAS_V, S_HAS_PREV, S_PREV_GAMMA, S_PREV_TAU, S_PREV_COM_X, S_PREV_COM_Y,
 S_PREV_COM_VX, S_PREV_COM_VY, S_PREV_H_DES, S_PREV_V_DES, S_HAS_MODEL, S_MODEL_K, S_MODEL_B,
 S_SLOPE, S_SLOPE_VAR, S_HEIGHT_VAR, S_CHORD_MEAN, S_CHORD_VAR, S_CHORD_COV, S_HAS_CHORD_LAST,
 S_CHORD_LAST) = range(22)
N_STATE = 22

# Slots of the parameter vector (robot, gravity and XmpConfig; flags as 0/1; ``*_ON`` = 0 for
# an option set to None).
(P_M, P_MF, P_L, P_K, P_B, P_G, P_LC, P_TORQUE, P_GAMMA_MIN, P_GAMMA_MAX, P_BIAS_APEX_ERROR,
 P_BIAS_GAIN, P_BIAS_LIM_H, P_BIAS_LIM_V, P_COM_REFINEMENT, P_SLOPE_MIN_DX, P_SLOPE_LIMIT,
 P_DROP_ON, P_DROP, P_RATIO_ON, P_RATIO, P_SLOPE_FILTER, P_SLOPE_RATE_VAR, P_PERSISTENCE,
 P_HEIGHT_VAR_MIN, P_GATE, P_OVER_APEX, P_H_SCALE, P_V_SCALE, P_MAX_ITER, P_TOL, P_FD_GAMMA,
 P_FD_TAU, P_DAMPING, P_DAMPING_INC, P_STEP, P_MAX_STANCE, P_MIN_LEG, P_LIFTOFF_ITER,
 P_MIN_SAMPLES, P_TWO) = range(41)
N_PARAMS = 41

# What a decision logs (StrideDecision.log), in this order; the kernel writes them as floats.
LOG_FIELDS: tuple[str, ...] = (
    "predicted_td_x", "predicted_td_y", "predicted_flight_time", "flagged", "slope_est",
    "h_des", "h_aim", "h_target", "v_target", "bias_h", "bias_v", "apex_h_est", "apex_vx_est",
    "k_eq", "b_eq", "E_leg_damping", "E_ground", "E_foot_arrest", "model_identified",
    "solver_residual", "solver_iterations", "solver_status")
N_LOG = len(LOG_FIELDS)
(L_TD_X, L_TD_Y, L_FLIGHT, L_FLAGGED, L_SLOPE, L_H_DES, L_H_AIM, L_H_TARGET, L_V_TARGET,
 L_BIAS_H, L_BIAS_V, L_APEX_H, L_APEX_V, L_K, L_B, L_E_LEG, L_E_GROUND, L_E_ARREST,
 L_IDENTIFIED, L_RESIDUAL, L_ITERATIONS, L_STATUS) = range(N_LOG)
_LOG_TYPES = {"flagged": bool, "model_identified": bool, "solver_iterations": int}


def log_dict(row: np.ndarray) -> dict[str, Any]:
    """A decision's log row as StrideDecision.log (booleans, counts and the status named)."""
    out: dict[str, Any] = {}
    for name, value in zip(LOG_FIELDS, row.tolist()):
        out[name] = _LOG_TYPES.get(name, float)(value)
    out["solver_status"] = SOLVER_STATUS[int(row[L_STATUS])]
    return out


def policy_params(config: XmpConfig, robot: RobotParams, gravity_mps2: float) -> np.ndarray:
    """The parameter vector of :func:`decide_kernel`."""
    cfg, so, st = config, config.solver, config.stride
    p = np.zeros(N_PARAMS)
    p[P_M], p[P_MF], p[P_L] = robot.body_mass_kg, robot.foot_mass_kg, robot.leg_rest_length_m
    p[P_K], p[P_B] = robot.leg_stiffness_N_per_m, robot.leg_damping_Ns_per_m
    p[P_G], p[P_LC] = gravity_mps2, com_leg_length(robot)
    p[P_TORQUE] = cfg.torque_limit(robot)
    p[P_GAMMA_MIN], p[P_GAMMA_MAX] = cfg.touchdown_angle_min_rad, cfg.touchdown_angle_max_rad
    p[P_BIAS_APEX_ERROR] = cfg.bias_mode == "apex_error"
    p[P_BIAS_GAIN] = cfg.bias_gain
    p[P_BIAS_LIM_H], p[P_BIAS_LIM_V] = cfg.bias_limit_height_m, cfg.bias_limit_speed_mps
    p[P_COM_REFINEMENT] = cfg.com_refinement
    p[P_SLOPE_MIN_DX], p[P_SLOPE_LIMIT] = cfg.slope_min_dx_m, cfg.slope_limit_rad
    p[P_DROP_ON] = cfg.max_apex_drop_m is not None
    p[P_DROP] = cfg.max_apex_drop_m or 0.0
    p[P_RATIO_ON] = cfg.model_max_ratio_step is not None
    p[P_RATIO] = cfg.model_max_ratio_step or 0.0
    p[P_SLOPE_FILTER], p[P_SLOPE_RATE_VAR] = cfg.slope_filter, cfg.slope_rate_var_per_m
    p[P_PERSISTENCE] = cfg.slope_persistence
    p[P_HEIGHT_VAR_MIN] = cfg.ground_height_sigma_m ** 2
    p[P_GATE], p[P_OVER_APEX] = cfg.slope_gate_sigma, cfg.clearance_over_apex_ground
    p[P_H_SCALE], p[P_V_SCALE] = so.height_scale_m, so.speed_scale_mps
    p[P_MAX_ITER], p[P_TOL] = so.max_iterations, so.tolerance
    p[P_FD_GAMMA], p[P_FD_TAU] = so.fd_step_angle_rad, so.fd_step_torque_Nm
    p[P_DAMPING], p[P_DAMPING_INC] = so.initial_damping, so.max_damping_increases
    p[P_STEP], p[P_MAX_STANCE], p[P_MIN_LEG] = st.step_s, st.max_stance_s, st.min_leg_fraction
    p[P_LIFTOFF_ITER] = st.liftoff_iterations
    p[P_MIN_SAMPLES] = cfg.identification.min_samples
    # Python's x ** 2 is libm's pow, which is not always x * x: the kernel squares by pow
    # with a run-time exponent (a literal 2 compiles to x * x)
    p[P_TWO] = 2.0
    return p


def initial_state(config: XmpConfig) -> np.ndarray:
    """The policy state before the first decision."""
    s = np.zeros(N_STATE)
    s[S_SLOPE_VAR] = config.slope_limit_rad ** 2
    s[S_HEIGHT_VAR] = config.ground_height_sigma_m ** 2
    s[S_CHORD_VAR] = (0.5 * config.slope_limit_rad) ** 2
    s[S_CHORD_COV] = s[S_CHORD_VAR]
    return s


@njit(cache=True, error_model="numpy")
def _clip(value, limit):
    return min(max(value, -limit), limit)


@njit(cache=True, error_model="numpy")
def _chord_rho(s):
    """Learnt correlation of successive chord slopes, in [0, 1]."""
    return min(max(s[S_CHORD_COV] / s[S_CHORD_VAR], 0.0), 1.0)


@njit(cache=True, error_model="numpy")
def predicted_chord_slope(s, p):
    """Slope of the coming chord from the current estimate [rad]."""
    if p[P_PERSISTENCE] == 0.0:
        return s[S_SLOPE]
    return s[S_CHORD_MEAN] + _chord_rho(s) * (s[S_SLOPE] - s[S_CHORD_MEAN])


@njit(cache=True, error_model="numpy")
def _learn_chords(s, p, chord, noise_var):
    """Running statistics of the measured chord slopes (see ``slope_persistence``)."""
    rate = CHORD_LEARNING_RATE
    s[S_CHORD_MEAN] += rate * (chord - s[S_CHORD_MEAN])
    dev = chord - s[S_CHORD_MEAN]
    s[S_CHORD_VAR] = max((1.0 - rate) * s[S_CHORD_VAR] + rate * (dev * dev - noise_var),
                         p[P_HEIGHT_VAR_MIN])
    if s[S_HAS_CHORD_LAST] != 0.0:
        s[S_CHORD_COV] = ((1.0 - rate) * s[S_CHORD_COV]
                          + rate * dev * (s[S_CHORD_LAST] - s[S_CHORD_MEAN]))
    s[S_CHORD_LAST] = chord
    s[S_HAS_CHORD_LAST] = 1.0


@njit(cache=True, error_model="numpy")
def _filtered_slope(s, p, points, n_points, fresh):
    """Slope filter (see :class:`XmpConfig`), updated with the newest touchdown point
    (``fresh``: a stance was logged and was not disturbed by a graze)."""
    if not fresh or n_points < 2:
        return s[S_SLOPE]
    dx = points[1, 0] - points[0, 0]
    if abs(dx) < p[P_SLOPE_MIN_DX]:
        return s[S_SLOPE]
    meas = math.atan((points[1, 1] - points[0, 1]) / dx)
    meas_var = 2.0 * s[S_HEIGHT_VAR] / (dx * dx)
    prior_var = s[S_SLOPE_VAR] + p[P_SLOPE_RATE_VAR] * abs(dx)
    prior = s[S_SLOPE]
    if p[P_PERSISTENCE] != 0.0:
        rho = _chord_rho(s)
        prior = predicted_chord_slope(s, p)
        prior_var = rho * rho * s[S_SLOPE_VAR] + (1.0 - rho * rho) * s[S_CHORD_VAR] \
            + p[P_SLOPE_RATE_VAR] * abs(dx)
        _learn_chords(s, p, _clip(meas, p[P_SLOPE_LIMIT]), meas_var)
    innov_var = prior_var + meas_var
    innov = meas - prior
    gate = p[P_GATE] * math.sqrt(innov_var)
    # adapt the point-height variance to the height innovations (robustly clipped)
    height_innov = min(abs(innov), gate) * abs(dx)
    s[S_HEIGHT_VAR] = max(0.9 * s[S_HEIGHT_VAR] + 0.1 * 0.5 * height_innov ** p[P_TWO],
                          p[P_HEIGHT_VAR_MIN])
    gain = prior_var / innov_var
    s[S_SLOPE] = _clip(prior + gain * _clip(innov, gate), p[P_SLOPE_LIMIT])
    s[S_SLOPE_VAR] = (1.0 - gain) * prior_var
    return s[S_SLOPE]


@njit(cache=True, error_model="numpy")
def _neutral_angle(p, stiffness, speed_mps):
    """Touchdown angle of a symmetric spring-mass stance at this speed [rad]: the leg
    sweeps ``v T_s`` in the half period ``T_s = pi sqrt(M / k')``, half of it ahead."""
    half_period = math.pi * math.sqrt(p[P_M] / stiffness)
    reach = 0.5 * speed_mps * half_period / p[P_L]
    return math.asin(min(max(reach, -0.5), 0.5))


@njit(cache=True, error_model="numpy")
def _limited_model(s, p, k_id, b_id, grazes):
    """The identified k', b' rate-limited (see ``model_max_ratio_step``)."""
    if p[P_RATIO_ON] == 0.0:
        return k_id, b_id
    step = p[P_RATIO]
    k_new = min(k_id, p[P_K])
    b_new = b_id
    if s[S_HAS_MODEL] != 0.0:
        k0, b0 = s[S_MODEL_K], s[S_MODEL_B]
        k_new = min(max(k_new, k0 / (1.0 + step)), k0 * (1.0 + step))
        db = step * b0 + p[P_B]
        b_new = min(max(b_new, b0 - db), b0 + db)
        if grazes:
            k_new, b_new = k0, b0
    s[S_MODEL_K], s[S_MODEL_B], s[S_HAS_MODEL] = k_new, max(b_new, 0.0), 1.0
    return s[S_MODEL_K], s[S_MODEL_B]


@njit(cache=True, error_model="numpy")
def _stride_params(p, com_y, com_vx, com_vy, ground_y, k_eq, b_eq):
    """Argument pack of the stride kernel after (gamma, tau), see :func:`solve_shooting`."""
    par = np.empty(13)
    par[0], par[1], par[2], par[3] = com_y, com_vx, com_vy, ground_y
    par[4], par[5], par[6], par[7] = k_eq, b_eq, p[P_M], p[P_MF]
    par[8], par[9], par[10], par[11], par[12] = (p[P_L], p[P_G], p[P_STEP], p[P_MAX_STANCE],
                                                 p[P_MIN_LEG])
    return par


@njit(cache=True, error_model="numpy")
def _update_bias(s, p, fresh, ground_y, k_eq, b_eq, apex_h, apex_v):
    """Bias correction (spec 4.4): the coming apex is the outcome of the previous command."""
    if s[S_HAS_PREV] == 0.0:
        return
    if p[P_BIAS_APEX_ERROR] == 0.0:        # hindcast
        if not fresh:
            return
        par = _stride_params(p, s[S_PREV_COM_Y], s[S_PREV_COM_VX], s[S_PREV_COM_VY], ground_y,
                             k_eq, b_eq)
        out = stride(s[S_PREV_GAMMA], s[S_PREV_TAU], par[0], par[1], par[2], par[3], par[4],
                     par[5], par[6], par[7], par[8], par[9], par[10], par[11], par[12],
                     int(p[P_LIFTOFF_ITER]))
        step_h = (out[0] - apex_h) - s[S_BIAS_H]
        step_v = (out[1] - apex_v) - s[S_BIAS_V]
    else:
        step_h, step_v = s[S_PREV_H_DES] - apex_h, s[S_PREV_V_DES] - apex_v
    s[S_BIAS_H] = _clip(s[S_BIAS_H] + p[P_BIAS_GAIN] * step_h, p[P_BIAS_LIM_H])
    s[S_BIAS_V] = _clip(s[S_BIAS_V] + p[P_BIAS_GAIN] * step_v, p[P_BIAS_LIM_V])


@njit(cache=True, error_model="numpy")
def decide_kernel(s, p, body, foot, speed_target, clearance_target, points, n_points,
                  initial_ground_x, initial_ground_y, has_stance, rows, foot_velocity_td,
                  grazes, log):
    """gamma_td^j and tau_s^j (spec 4.6) on the policy state ``s`` (in place).

    Inputs are :class:`~monopod_control.decision.StrideContext`'s: ``points`` the last
    ``n_points`` (<= 2) touchdown points ``(x, y)`` oldest first, ``rows`` and
    ``foot_velocity_td`` the stance log (used when ``has_stance``). Writes ``log``
    (:data:`LOG_FIELDS`); returns ``(gamma_td, tau_s)``.
    """
    fresh = has_stance and grazes == 0
    # equivalent model of the stance just ended (spec 4.1)
    if not has_stance:
        k_eq, b_eq, e_leg, e_ground, e_arrest, identified = p[P_K], p[P_B], 0.0, 0.0, 0.0, False
    else:
        k_id, b_id, e_leg, e_ground, e_arrest, identified = identify_kernel(
            rows, points[n_points - 1, 0], points[n_points - 1, 1], p[P_K], p[P_B], p[P_L],
            p[P_MF], foot_velocity_td, int(p[P_MIN_SAMPLES]))
        k_eq, b_eq = _limited_model(s, p, k_id, b_id, grazes)
    # next touchdown point (eqs 20-23)
    if n_points > 0:
        last_x, last_y = points[n_points - 1, 0], points[n_points - 1, 1]
    else:
        last_x, last_y = initial_ground_x, initial_ground_y
    if p[P_SLOPE_FILTER] != 0.0:
        slope = _filtered_slope(s, p, points, n_points, fresh)
    elif n_points > 1:
        slope = chord_slope_kernel(points[0, 0], points[0, 1], points[1, 0], points[1, 1],
                                   p[P_SLOPE_MIN_DX], p[P_SLOPE_LIMIT])
    else:
        slope = 0.0
    com = center_of_mass_kernel(body, foot, p[P_M], p[P_MF])
    gamma_prev = s[S_PREV_GAMMA] if s[S_HAS_PREV] != 0.0 else 0.0
    point, leg = (com, p[P_LC]) if p[P_COM_REFINEMENT] != 0.0 else (body, p[P_L])
    if p[P_SLOPE_FILTER] != 0.0:
        slope = predicted_chord_slope(s, p)
    td_x, td_y, td_time, flagged = touchdown_kernel(point[0], point[1], point[2], point[3],
                                                    gamma_prev, last_x, last_y, slope, leg,
                                                    p[P_G])
    apex_h, apex_v = apex_kernel(com[1], com[2], com[3], p[P_MF], p[P_L], p[P_M] + p[P_MF],
                                 p[P_G])
    ground_y = td_y
    if p[P_OVER_APEX] != 0.0:
        x_apex = com[0] + com[2] * max(com[3], 0.0) / p[P_G]
        ground_y += math.tan(slope) * (td_x - x_apex)
    h_des = desired_apex_height(clearance_target, ground_y)      # eq 24
    _update_bias(s, p, fresh, points[n_points - 1, 1] if n_points > 0 else 0.0, k_eq, b_eq,
                 apex_h, apex_v)
    h_aim = h_des
    if p[P_DROP_ON] != 0.0:
        h_aim = max(h_des, apex_h - p[P_DROP])
    h_target = h_aim + s[S_BIAS_H]
    v_target = speed_target + s[S_BIAS_V]
    # 2-D shooting (spec 4.3 A), warm-started from the previous stride; a warm start pinned
    # at a bound after a disturbed stride can trap the solver in a vault (gamma at its lower
    # bound) for many strides: a start at the spring-mass gait's neutral angle, no torque,
    # is tried whenever the warm start does not converge
    par = _stride_params(p, com[1], com[2], com[3], td_y, k_eq, b_eq)
    neutral = _neutral_angle(p, k_eq, com[2])
    has_prev = s[S_HAS_PREV] != 0.0
    best_g, best_t, best_res, best_it, best_code = 0.0, 0.0, math.inf, 0, MAX_ITERATIONS
    have_best = False
    for attempt in range(2):
        if attempt == 0 and not has_prev:
            continue
        gamma0, tau0 = (s[S_PREV_GAMMA], s[S_PREV_TAU]) if attempt == 0 else (neutral, 0.0)
        g, t, res, it, code = solve_shooting(
            gamma0, tau0, p[P_GAMMA_MIN], p[P_GAMMA_MAX], p[P_TORQUE], h_target, v_target,
            p[P_H_SCALE], p[P_V_SCALE], par, int(p[P_LIFTOFF_ITER]), int(p[P_MAX_ITER]),
            p[P_TOL], p[P_FD_GAMMA], p[P_FD_TAU], p[P_DAMPING], int(p[P_DAMPING_INC]))
        if not have_best or res < best_res:
            best_g, best_t, best_res, best_it, best_code = g, t, res, it, code
            have_best = True
        if code == CONVERGED:
            break
    s[S_PREV_GAMMA], s[S_PREV_TAU], s[S_HAS_PREV] = best_g, best_t, 1.0
    s[S_PREV_COM_X], s[S_PREV_COM_Y], s[S_PREV_COM_VX], s[S_PREV_COM_VY] = (com[0], com[1],
                                                                            com[2], com[3])
    s[S_PREV_H_DES], s[S_PREV_V_DES] = h_des, speed_target
    log[L_TD_X], log[L_TD_Y], log[L_FLIGHT] = td_x, td_y, td_time
    log[L_FLAGGED], log[L_SLOPE], log[L_H_DES], log[L_H_AIM] = flagged, slope, h_des, h_aim
    log[L_H_TARGET], log[L_V_TARGET] = h_target, v_target
    log[L_BIAS_H], log[L_BIAS_V] = s[S_BIAS_H], s[S_BIAS_V]
    log[L_APEX_H], log[L_APEX_V], log[L_K], log[L_B] = apex_h, apex_v, k_eq, b_eq
    log[L_E_LEG], log[L_E_GROUND], log[L_E_ARREST] = e_leg, e_ground, e_arrest
    log[L_IDENTIFIED], log[L_RESIDUAL] = identified, best_res
    log[L_ITERATIONS], log[L_STATUS] = best_it, best_code
    return best_g, best_t


class XmpPolicy:
    """x-MP stride decisions for one run (keeps the warm start and the bias correction).

    The decision is :func:`decide_kernel` on the flat :attr:`state`; the controller's compiled
    loop calls that kernel on the same state.

    Parameters
    ----------
    config : XmpConfig
        Parameters.
    robot : RobotParams
        The controller's estimate of the robot.
    gravity_mps2 : float
        g.
    """

    def __init__(self, config: XmpConfig, robot: RobotParams, gravity_mps2: float) -> None:
        self.config = config
        self.robot = robot
        self.gravity = gravity_mps2
        self.params = policy_params(config, robot, gravity_mps2)
        self.state = initial_state(config)

    def decide(self, ctx: StrideContext) -> StrideDecision:
        """gamma_td^j and tau_s^j for stride ``ctx.stride`` (spec 4.6)."""
        if ctx.stance is not None and not ctx.ground_points:
            raise ValueError("a stance log needs its touchdown point in ground_points")
        points = np.zeros((2, 2))
        kept = ctx.ground_points[-2:]
        for i, point in enumerate(kept):
            points[i] = point.x, point.y
        stance = ctx.stance
        rows = (np.ascontiguousarray(stance.rows, dtype=np.float64) if stance is not None
                else np.empty((0, N_COLUMNS)))
        foot_velocity = (np.ascontiguousarray(stance.foot_velocity_td, dtype=np.float64)
                         if stance is not None else np.zeros(2))
        log = np.empty(N_LOG)
        gamma, tau = decide_kernel(
            self.state, self.params, np.asarray(ctx.body, dtype=np.float64),
            np.asarray(ctx.foot, dtype=np.float64), float(ctx.targets.speed_mps),
            float(ctx.targets.clearance_m), points, len(kept), float(ctx.initial_ground.x),
            float(ctx.initial_ground.y), stance is not None, rows, foot_velocity,
            int(ctx.grazes), log)
        return StrideDecision(gamma, tau, log_dict(log))

    def predicted_chord_slope(self) -> float:
        """Slope of the coming chord from the current estimate [rad]."""
        return predicted_chord_slope(self.state, self.params)
