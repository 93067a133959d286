"""The soil under each footprint, from the robot's own sensors (proprioceptive soil map).

At every stance the foot presses a fresh patch of ground and the robot measures the ground
force (foot force sensor), the leg (encoders) and, through the state estimate at touchdown, the
velocity it arrived with. That is enough to identify the contact law of the patch, eqs 1-6:

    loading (eq 1, compression, first impact: lambda_c = 1, eq 3):
        F_n = k_g (1 + b ydot) d^n,                       b = 1.5 c_a   (eq 2, b_g = b k_g)
    unloading (eq 1, restitution):
        F_n = k_g (lambda_r + b ydot) (d - d_e)^n,
        d_e = d_max (1 - (1 / lambda_r)^(1/n))            (eqs 5-6, y_e before = 0)

with ``d`` the penetration along the surface normal. The penetration is not measured; its
change since the touchdown tick is: the centre of mass (CoM) of body + foot accelerates with
exactly ``F / (M + m) + g_vec`` (the leg's forces are internal), so integrating the measured
force twice from the CoM velocity at touchdown gives the CoM path, and the encoders give the
foot relative to the CoM (``foot = c + M / (M + m) r``). The CoM velocity at touchdown is the
estimator's, with an unknown error ``e`` that leaves a ramp ``e t`` in the path. Writing
``alpha = k_g^(-1/n)``, ``q = lambda_r^(-1/n)`` and ``u = (F_n / (lambda + b ydot))^(1/n)``,
the measured sink ``D(t) = d(t) - d(t_0)`` is linear in three unknowns (the estimator's sink
model, :mod:`monopod_control.estimator`, has the same shape):

    D = A (u - u_0) + B (u_max - u) [after the peak] + e (t - t_0),
    A = alpha,   B = alpha (1 - q),   d_e = B u_max.

One stance identifies:

* ``k_g = A^(-n)`` (eq 2 fixes the damping from it: b_g = 1.5 c_a k_g);
* the permanent sinkage ``d_e`` (eqs 3-6) and, for a first impact, ``lambda_r^1 = q^(-n)``,
  i.e. the combination ``a (1 - exp(-beta))`` of eq 4; ``a`` and ``beta`` separately need the
  same patch hit again (i = 2, 3, ...), which a hopping robot does not do;
* the friction it used: the largest ``|F_t| / F_n`` of the stance, a lower bound on mu_s while
  the foot sticks; while it slides the ratio is mu_c (eq 7), reported as such.

The local slope needs two footprints (the chord from the previous one; eq 20's estimate of
the controller uses the same points). Every value has a standard deviation: the least-squares
covariance scaled by the fit residual for A, B and e; the force noise and the slope's
uncertainty for friction.

The stance's sums run in one numba kernel (~300 ticks a stance): in numpy the same work cost
about 40 % of a closed-loop run.

Known to the controller and assumed: the contact exponent ``n`` and damping factor ``b``
(:class:`~monopod_control.estimator.EstimatorConfig`: ``sink_exponent``,
``contact_damping_s_per_m``), the robot's masses and g. One small least-squares problem per
stance, nothing per tick but an append.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np
from numba import njit

from monopod_control.estimator import EstimatorConfig
from monopod_msgs_py.robot import RobotParams
from monopod_msgs_py.samples import COL
from monopod_msgs_py.topics import SOIL_MAP_FIELDS

# Soil classes by k_g [N/m^1.5] (paper section 5: soft 8e4, moderate 2e5, stiff 4e5): the
# class boundaries are the geometric means of neighbouring presets.
SOIL_CLASSES: tuple[str, ...] = ("soft", "moderate", "stiff")
CLASS_BOUNDS_K: tuple[float, ...] = (math.sqrt(8e4 * 2e5), math.sqrt(2e5 * 4e5))
# Ticks whose normal force is below this share of the stance's peak carry little information
# about the soil (their u is dominated by force noise) and none about friction.
LOADED_FRACTION = 0.2
# The foot counts as sliding where its tangential speed exceeds this [m/s] (the encoders'
# rate noise gives ~3 mm/s).
SLIDE_SPEED_MPS = 0.02
MIN_STANCE_TICKS = 12
# Model-error floors added (in quadrature) to the least-squares uncertainties: the fit's
# residual sees the sensor noise, not the errors of the assumed contact law and slope, which
# dominate. Measured on the development runs (flat soils, the three crater presets): the
# k_g error is ~1-2 % and the sinkage error ~0.2 mm where the least squares claim 0.2-0.4 %
# and 0.03-0.05 mm.
K_G_MODEL_REL = 0.02
SINKAGE_MODEL_M = 2e-4


def soil_class(k_g: float | np.ndarray) -> np.ndarray:
    """Index into :data:`SOIL_CLASSES` (0 soft, 1 moderate, 2 stiff) of a stiffness k_g."""
    return np.searchsorted(np.asarray(CLASS_BOUNDS_K), np.asarray(k_g, dtype=float))


@dataclass(frozen=True)
class SoilModel:
    """What the soil map assumes about the contact law and the robot.

    Attributes
    ----------
    robot : RobotParams
        Body and foot masses.
    gravity_mps2 : float
        g.
    exponent : float
        n of eq 1 (Hertz: 1.5).
    damping_s_per_m : float
        b = 1.5 c_a of eq 2 (c_a = 0.2: 0.3 s/m).
    force_std_N : float
        Force sensor noise per axis and sample.
    """

    robot: RobotParams
    gravity_mps2: float
    exponent: float = 1.5
    damping_s_per_m: float = 0.3
    force_std_N: float = 0.2

    @classmethod
    def of_estimator(cls, robot: RobotParams, gravity_mps2: float,
                     config: EstimatorConfig | None) -> "SoilModel":
        """The contact law and sensor noise the controller's estimator assumes."""
        cfg = config if config is not None else EstimatorConfig()
        return cls(robot, gravity_mps2, cfg.sink_exponent, cfg.contact_damping_s_per_m,
                   cfg.force_std_N)


# Fields of one footprint, in the order of soil_map.csv and of the PointCloud2 fields.
FOOTPRINT_FIELDS: tuple[str, ...] = (
    "t", "x", "y", "k_g", "k_g_std", "soil_class", "sinkage_m", "sinkage_std_m",
    "lambda_r", "lambda_r_std", "friction_used", "friction_std", "slipped", "mu_lower_bound",
    "mu_c", "slope_rad", "slope_std_rad", "peak_force_N", "stance_s", "velocity_error_mps")


@dataclass(frozen=True)
class Footprint:
    """The soil estimated under one footprint (all SI; NaN where not identifiable).

    Attributes
    ----------
    t : float
        Touchdown time [s].
    x, y : float
        Estimated touchdown point of the foot (world frame) [m].
    k_g, k_g_std : float
        Equivalent stiffness of eq 2 and its standard deviation [N/m^n].
    soil_class : int
        Index into :data:`SOIL_CLASSES`.
    sinkage_m, sinkage_std_m : float
        Permanent sinkage left by this stance, y_e of eq 6, along the normal [m].
    lambda_r, lambda_r_std : float
        Restitution stiffening of eq 4 for this impact (1: elastic ground).
    friction_used, friction_std : float
        Largest |F_t| / F_n of the loaded stance.
    slipped : bool
        Whether the foot slid over the surface while loaded.
    mu_lower_bound : float
        A lower bound on mu_s: the friction used less its uncertainty (the foot either stuck,
        so mu_s was at least this, or slid, and mu_c <= mu_s was this).
    mu_c : float
        Coulomb coefficient while sliding (median ratio over the sliding ticks); NaN if the
        foot did not slide.
    slope_rad, slope_std_rad : float
        Local inclination, the chord from the previous footprint (NaN for the first).
    peak_force_N : float
        Largest normal force of the stance [N].
    stance_s : float
        Stance duration [s].
    velocity_error_mps : float
        The fitted error e of the vertical CoM velocity at touchdown (what the estimator
        would correct) [m/s].
    """

    t: float
    x: float
    y: float
    k_g: float
    k_g_std: float
    soil_class: int
    sinkage_m: float
    sinkage_std_m: float
    lambda_r: float
    lambda_r_std: float
    friction_used: float
    friction_std: float
    slipped: bool
    mu_lower_bound: float
    mu_c: float
    slope_rad: float
    slope_std_rad: float
    peak_force_N: float
    stance_s: float
    velocity_error_mps: float

    def as_row(self) -> dict[str, float]:
        """The footprint as a flat row (bools and ints as numbers)."""
        return {k: float(v) for k, v in asdict(self).items()}


assert tuple(f.name for f in fields(Footprint)) == FOOTPRINT_FIELDS


# Sensor-tick columns as plain ints for the kernel.
_T, _FA, _FL, _GAM, _LEN, _GDOT, _LDOT = (
    COL[k] for k in ("t", "force_axial", "force_lateral", "leg_angle", "leg_length",
                     "leg_angle_rate", "leg_length_rate"))
# Slots of the kernel's output vector.
(R_A, R_B, R_E, R_VAR_A, R_VAR_B, R_COV_AB, R_UMAX, R_PEAK, R_USED, R_USED_FN, R_SLIDE,
 R_MU_C, R_STANCE) = range(13)
N_R = 13
FIT_PASSES = 3


@njit(cache=True)
def _solve3(M: np.ndarray, v: np.ndarray, out: np.ndarray, inv: np.ndarray) -> bool:
    """Symmetric 3x3 system M out = v by the adjugate; inv = M^-1. False if singular."""
    c00 = M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1]
    c01 = M[1, 2] * M[2, 0] - M[1, 0] * M[2, 2]
    c02 = M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0]
    det = M[0, 0] * c00 + M[0, 1] * c01 + M[0, 2] * c02
    if not abs(det) > 0.0:
        return False
    inv[0, 0], inv[0, 1], inv[0, 2] = c00, M[0, 2] * M[2, 1] - M[0, 1] * M[2, 2], \
        M[0, 1] * M[1, 2] - M[0, 2] * M[1, 1]
    inv[1, 0], inv[1, 1], inv[1, 2] = c01, M[0, 0] * M[2, 2] - M[0, 2] * M[2, 0], \
        M[0, 2] * M[1, 0] - M[0, 0] * M[1, 2]
    inv[2, 0], inv[2, 1], inv[2, 2] = c02, M[0, 1] * M[2, 0] - M[0, 0] * M[2, 1], \
        M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    for i in range(3):
        for j in range(3):
            inv[i, j] /= det
    for i in range(3):
        out[i] = inv[i, 0] * v[0] + inv[i, 1] * v[1] + inv[i, 2] * v[2]
    return True


@njit(cache=True)
def _stance_kernel(ticks: np.ndarray, w0x: float, w0y: float, mt: float, rf: float,
                   rb: float, g: float, n_exp: float, b: float, slope: float,
                   out: np.ndarray) -> None:
    """One stance: CoM path from the measured force, sink D(t), the least squares of the
    module docstring (FIT_PASSES passes) and the friction figures; results in ``out``."""
    n = ticks.shape[0]
    nx, ny = -math.sin(slope), math.cos(slope)
    tx, ty = ny, -nx
    t = np.empty(n)
    fn = np.empty(n)
    ft = np.empty(n)
    sink = np.empty(n)
    rate = np.empty(n)
    vt = np.empty(n)
    wx, wy, cx, cy = 0.0, 0.0, 0.0, 0.0
    r0x = r0y = 0.0
    ax_prev = ay_prev = 0.0
    peak, i_peak = -1.0, 0
    for i in range(n):
        row = ticks[i]
        gam, l = row[_GAM], row[_LEN]
        sg, cg = math.sin(gam), math.cos(gam)
        fa, fl = row[_FA], row[_FL]
        fx, fy = -fa * sg + fl * cg, fa * cg + fl * sg
        rx, ry = l * sg, -l * cg
        rdx = row[_LDOT] * sg + l * row[_GDOT] * cg
        rdy = -row[_LDOT] * cg + l * row[_GDOT] * sg
        ax, ay = fx / mt, fy / mt - g
        t[i] = row[_T] - ticks[0, _T]
        if i == 0:
            wx, wy = w0x + rb * rdx, w0y + rb * rdy
            r0x, r0y = rx, ry
        else:
            dt = t[i] - t[i - 1]
            wx_new = wx + 0.5 * (ax_prev + ax) * dt
            wy_new = wy + 0.5 * (ay_prev + ay) * dt
            cx += 0.5 * (wx + wx_new) * dt
            cy += 0.5 * (wy + wy_new) * dt
            wx, wy = wx_new, wy_new
        ax_prev, ay_prev = ax, ay
        footx, footy = cx + rf * (rx - r0x), cy + rf * (ry - r0y)
        vfx, vfy = wx + rf * rdx, wy + rf * rdy
        sink[i] = -(footx * nx + footy * ny)
        rate[i] = -(vfx * nx + vfy * ny)
        vt[i] = vfx * tx + vfy * ty
        fn[i] = fx * nx + fy * ny
        ft[i] = fx * tx + fy * ty
        if fn[i] > peak:
            peak, i_peak = fn[i], i
    # least squares D = A (u - u0) + B (u_max - u)[unloading] + e t over the loaded ticks
    inv_n = 1.0 / n_exp
    e, lam = 0.0, 1.0
    A = B = math.nan
    u = np.empty(n)
    M = np.empty((3, 3))
    v = np.empty(3)
    sol = np.zeros(3)
    inv = np.full((3, 3), np.nan)
    sigma2 = math.nan
    u_max = 0.0
    thresh = LOADED_FRACTION * peak
    for _ in range(FIT_PASSES):
        for i in range(n):
            after = i > i_peak
            base = lam if after else 1.0
            den = base + b * (rate[i] - e)
            if den < 0.1 * base:
                den = 0.1 * base
            f = fn[i] if fn[i] > 0.0 else 0.0
            u[i] = (f / den) ** inv_n * (lam ** inv_n if after else 1.0)
        i_max, u_max = 0, -1.0
        for i in range(i_peak + 1):
            if u[i] > u_max:
                i_max, u_max = i, u[i]
        M[:, :] = 0.0
        v[:] = 0.0
        m = 0
        for i in range(n):
            if not (i == 0 or fn[i] >= thresh):
                continue
            x0, x1, x2 = u[i] - u[0], (u_max - u[i]) if i > i_max else 0.0, t[i]
            M[0, 0] += x0 * x0
            M[0, 1] += x0 * x1
            M[0, 2] += x0 * x2
            M[1, 1] += x1 * x1
            M[1, 2] += x1 * x2
            M[2, 2] += x2 * x2
            v[0] += x0 * sink[i]
            v[1] += x1 * sink[i]
            v[2] += x2 * sink[i]
            m += 1
        M[1, 0], M[2, 0], M[2, 1] = M[0, 1], M[0, 2], M[1, 2]
        if not _solve3(M, v, sol, inv):
            break
        A, B, e = sol[0], sol[1], sol[2]
        ss, lag, prev = 0.0, 0.0, math.nan
        for i in range(n):
            if not (i == 0 or fn[i] >= thresh):
                prev = math.nan
                continue
            x1 = (u_max - u[i]) if i > i_max else 0.0
            res = sink[i] - (A * (u[i] - u[0]) + B * x1 + e * t[i])
            ss += res * res
            if prev == prev:
                lag += res * prev
            prev = res
        # the residuals are far from white (force noise integrated twice, model error
        # smooth over the stance): the variance is inflated by (1 + rho1) / (1 - rho1) of
        # their lag-1 correlation rho1, i.e. counted per independent stretch
        rho1 = lag / ss if ss > 0.0 else 0.0
        rho1 = min(0.995, max(0.0, rho1))
        sigma2 = ss / max(1, m - 3) * (1.0 + rho1) / (1.0 - rho1)
        q = 1.0 - B / A if A > 0.0 else 1.0
        q = min(1.0, max(0.2, q))
        lam = q ** (-n_exp)
    out[R_A], out[R_B], out[R_E] = A, B, e
    out[R_VAR_A], out[R_VAR_B] = sigma2 * inv[0, 0], sigma2 * inv[1, 1]
    out[R_COV_AB] = sigma2 * inv[0, 1]
    out[R_UMAX], out[R_PEAK] = u_max, peak
    # friction: the largest |F_t| / F_n over the loaded ticks; sliding ticks and their ratio
    used, used_fn, slides = 0.0, 1.0, 0
    ratios = np.empty(n)
    for i in range(n):
        if fn[i] >= thresh and fn[i] > 0.0:
            ratio = abs(ft[i]) / fn[i]
            if ratio > used:
                used, used_fn = ratio, fn[i]
            if abs(vt[i]) > SLIDE_SPEED_MPS:
                ratios[slides] = ratio
                slides += 1
    out[R_USED], out[R_USED_FN], out[R_SLIDE] = used, used_fn, slides
    out[R_MU_C] = np.median(ratios[:slides]) if slides > 0 else math.nan
    out[R_STANCE] = t[n - 1]


def estimate_stance(model: SoilModel, ticks: np.ndarray, body_velocity_td: np.ndarray,
                    slope_rad: float = 0.0, slope_std_rad: float = 0.0) -> dict[str, float]:
    """The soil of one stance (module docstring).

    Parameters
    ----------
    model : SoilModel
        Contact-law assumptions and robot.
    ticks : (n, N_SENSOR_FIELDS) array
        The stance's sensor ticks, touchdown tick first, the tick before liftoff last.
    body_velocity_td : (2,) array
        Estimated body velocity (x, y) at the touchdown tick [m/s].
    slope_rad, slope_std_rad : float
        Surface inclination under the foot and its uncertainty, for the normal/tangential
        split of the force.

    Returns
    -------
    dict
        The soil fields of :class:`Footprint` from ``k_g`` to ``mu_c``, plus
        ``peak_force_N``, ``stance_s`` and ``velocity_error_mps``.
    """
    n_exp = model.exponent
    mb, mf = model.robot.body_mass_kg, model.robot.foot_mass_kg
    mt = mb + mf
    r = np.empty(N_R)
    _stance_kernel(np.ascontiguousarray(ticks, dtype=np.float64),
                   float(body_velocity_td[0]), float(body_velocity_td[1]), mt, mb / mt,
                   mf / mt, model.gravity_mps2, n_exp, model.damping_s_per_m,
                   float(slope_rad), r)
    A, B = r[R_A], r[R_B]
    var_a, var_b, cov_ab = (max(v, 0.0) if i < 2 else v
                            for i, v in enumerate((r[R_VAR_A], r[R_VAR_B], r[R_COV_AB])))
    identified = A > 0.0 and math.isfinite(A)
    k_g = A ** (-n_exp) if identified else math.inf
    q = min(1.0, max(0.2, 1.0 - B / A)) if identified else 1.0
    # q = 1 - B / A: dq = (B dA - A dB) / A^2; lambda_r = q^-n
    dq = math.sqrt(max(B * B * var_a + A * A * var_b - 2 * A * B * cov_ab, 0.0)) / (A * A) \
        if identified else math.inf
    used, slides = r[R_USED], int(r[R_SLIDE])
    noise = model.force_std_N * math.hypot(1.0, used) / r[R_USED_FN]
    std = math.hypot(noise, slope_std_rad * (1.0 + used * used))
    return {
        "k_g": k_g, "k_g_std": k_g * math.hypot(n_exp * math.sqrt(var_a) / A, K_G_MODEL_REL)
        if identified else math.inf,
        "soil_class": int(soil_class(k_g)),
        "sinkage_m": max(0.0, B * r[R_UMAX]),
        "sinkage_std_m": math.hypot(r[R_UMAX] * math.sqrt(var_b), SINKAGE_MODEL_M),
        "lambda_r": q ** (-n_exp), "lambda_r_std": n_exp * q ** (-n_exp - 1) * dq,
        "friction_used": used, "friction_std": std, "slipped": slides >= 3,
        "mu_lower_bound": max(0.0, used - 3.0 * std),
        "mu_c": r[R_MU_C] if slides >= 3 else math.nan,
        "peak_force_N": r[R_PEAK], "stance_s": r[R_STANCE], "velocity_error_mps": r[R_E]}


class SoilMapper:
    """Footprints from a stream of sensor ticks and the controller's state estimate.

    Feed it what the controller saw (:meth:`update`); at each liftoff it estimates the stance
    just finished (:func:`estimate_stance`) and appends a :class:`Footprint` to
    :attr:`footprints` (also returned). The stance boundaries are the estimator's contact flag,
    i.e. the contact rule of the motor driver.

    Parameters
    ----------
    model : SoilModel
        Contact-law assumptions and robot.
    min_stance_s : float
        Shorter contacts are grazes (the controller's ``min_stance_s``), not footprints.
    """

    def __init__(self, model: SoilModel, min_stance_s: float = 0.015) -> None:
        self.model = model
        self.min_stance_s = min_stance_s
        self.footprints: list[Footprint] = []
        self._in_contact = False
        self._ticks: list[np.ndarray] = []
        self._body_td = np.zeros(4)

    def push(self, tick: np.ndarray, body_x: float, body_y: float, body_vx: float,
             body_vy: float, in_contact: bool) -> Footprint | None:
        """One tick (a node's path): :meth:`update` of one row without the batch overhead;
        the footprint it finished, if any."""
        if in_contact == self._in_contact:
            if in_contact:
                self._ticks.append(np.array(tick, dtype=np.float64))
            return None
        self._in_contact = bool(in_contact)
        if in_contact:                                   # touchdown
            self._ticks = [np.array(tick, dtype=np.float64)]
            self._body_td = np.array([body_x, body_y, body_vx, body_vy])
            return None
        footprint = self._finish()                       # liftoff
        if footprint is not None:
            self.footprints.append(footprint)
        return footprint

    def update(self, ticks: np.ndarray, body: np.ndarray,
               in_contact: np.ndarray) -> list[Footprint]:
        """Consume ticks ``(n, N_SENSOR_FIELDS)`` with the estimated body state ``(n, 4)``
        (x, y, vx, vy) and contact flag ``(n,)`` of each; the footprints finished among them.
        """
        ticks = np.atleast_2d(ticks)
        body = np.atleast_2d(body)
        contact = np.asarray(in_contact, dtype=float).reshape(-1) > 0.5
        new = []
        previous = np.concatenate(([self._in_contact], contact[:-1]))
        switches = np.flatnonzero(contact != previous)
        start = 0
        for i in switches:
            if self._in_contact:                         # liftoff at i
                self._ticks.append(ticks[start:i])
                footprint = self._finish()
                if footprint is not None:
                    new.append(footprint)
                    self.footprints.append(footprint)
            else:                                        # touchdown at i
                self._ticks = []
                self._body_td = body[i].copy()
            self._in_contact = not self._in_contact
            start = i
        if self._in_contact:
            self._ticks.append(ticks[start:].copy())
        return new

    def _finish(self) -> Footprint | None:
        chunks, self._ticks = self._ticks, []
        if not chunks:
            return None
        ticks = np.vstack(chunks)
        if ticks.shape[0] < MIN_STANCE_TICKS or \
                ticks[-1, COL["t"]] - ticks[0, COL["t"]] < self.min_stance_s:
            return None
        gam, l = ticks[0, COL["leg_angle"]], ticks[0, COL["leg_length"]]
        x = self._body_td[0] + l * math.sin(gam)
        y = self._body_td[1] - l * math.cos(gam)
        slope, slope_std = math.nan, math.nan
        prev = self.footprints[-1] if self.footprints else None
        if prev is not None and x - prev.x > 0.02:
            dx, dy = x - prev.x, y - prev.y
            slope = math.atan2(dy, dx)
            # the heights of two footprints differ by the sinkages and the estimator's
            # vertical drift over a stride (~1-2 mm)
            sy = math.hypot(2e-3, prev.sinkage_m)
            slope_std = sy / dx
        fit = estimate_stance(self.model, ticks, self._body_td[2:4],
                              0.0 if math.isnan(slope) else slope,
                              0.05 if math.isnan(slope_std) else slope_std)
        return Footprint(t=float(ticks[0, COL["t"]]), x=float(x), y=float(y),
                         slope_rad=slope, slope_std_rad=slope_std, **fit)

    def cloud_columns(self, footprint: Footprint) -> np.ndarray:
        """One footprint as the row of ``/monopod/soil_map``'s fields
        (:data:`monopod_msgs_py.topics.SOIL_MAP_FIELDS`: odom x, 0, z, then the soil)."""
        row = footprint.as_row()
        return np.array([row["x"], 0.0, row["y"], *(row[k] for k in SOIL_MAP_FIELDS[3:])])

    def rows(self) -> list[dict[str, float]]:
        """Every footprint as a row of :data:`FOOTPRINT_FIELDS`."""
        return [f.as_row() for f in self.footprints]
