"""Body-state estimator of the planar monopod (design note section 5, paper section 4.4).

Model-based fusion of the foot force sensor, the leg encoders and the IMU. Two facts of the
model (eqs 8-11) carry it:

* Momentum balance of the whole robot: the centre of mass (CoM) of body + foot accelerates
  with ``g_vec + F_ground / (M + m)`` whatever the leg does, because the spring, damper and
  hip torque are internal forces. In flight ``F_ground = 0`` and the CoM is exactly ballistic;
  the body alone is not (leg swing and the ~26 Hz ringing of the leg spring move it by
  ``m / (M + m)`` of the leg motion).
* Kinematics: the leg vector ``r = l (sin g, -cos g)`` from the encoders ties body, foot and
  CoM together: ``body = c - m/(M+m) r``, ``foot = c + M/(M+m) r``.

Per axis (x forward, y up; the body does not pitch, paper assumption iv, so IMU axes are world
axes and the axes decouple) a 5-state linear Kalman filter runs on

    [c, w, v_b, b, p_c] = CoM position, CoM velocity, body velocity, IMU bias, contact point.

Prediction: ``w`` with the ground force from the force sensor (in flight exactly ballistic);
``v_b`` with the IMU specific force minus its bias. Two accelerometers on two different points
are fused through the measured leg rate, ``w - v_b = m/(M+m) dr/dt``. The force sensor is
unbiased and sees the CoM directly, but samples the foot's impact spike at only 1 kHz; the IMU
sees the body behind the leg spring (smooth) but is biased; the filter weights them per tick.

Stance (contact rule on the axial force, the same rule as the motor driver): the contact point
``p_c`` is the foot position at the touchdown tick (initialised from ``c + M/(M+m) r``, fully
correlated with the flight estimate) and the encoders measure ``foot - c = M/(M+m) r``.
Horizontally the foot is at ``p_c`` and at rest while it sticks; where the ground force is
outside a friction cone it is treated as slipping and ``p_c`` may move freely.

The simulator's contact, like the paper's (eqs 12-17), works in the local frame of the terrain
under the foot: the normal force and the sink are along the normal ``n = (-sin phi, cos phi)``,
friction along the tangent. The stance model therefore runs in that frame, with the slope
``phi`` of a stance taken at its touchdown as the chord from the previous touchdown point to
this one (both the estimated foot at its touchdown tick; their relative error is one stride's,
~0.3 mm over 0.13-0.26 m; the chord is clipped to ``slope_max_deg`` and zero over a chord
shorter than ``slope_chord_min_m``). On the development terrains the chord did as well as the
true slope under the foot. In that frame the foot is

    foot = p_c + s t - d n,   t = (cos phi, sin phi),

``s`` the slide along the tangent and ``d`` the sink along the normal: vertically the foot
rises by ``tan(phi)`` times the horizontal slide (the horizontal channel's contact point
moves freely while slipping, so its travel since the reference tick is the slide), and
horizontally it moves by ``tan(phi)`` times the vertical sink, also while it sticks (the
foot-at-rest update then says ``v_foot,x = sin(phi) ydot``).

Vertically the foot is *not* pinned: it sinks into the soil by up to ~1.5 cm and ends deeper
by the permanent deformation, and pinning it (or a sink law with an assumed soil stiffness)
biases the vertical CoM velocity at every stance, i.e. the height drifts by a bias per stride.
The CoM is carried through stance by the measured ground force (its acceleration is exactly
``F/(M+m) - g``) and the foot is ``p_c - d`` with the sink

    d = alpha (u - u_td) + beta (u_max - u),  u = (F_n / (lambda + b ydot))^(1/n),

the shape of the contact law ``F_n = k (lambda + b ydot) d^n`` (Hunt-Crossley, eq 1; ``F_n``
the measured ground force along the normal, the ``cos phi`` of the vertical part of ``d``
folded into the estimated coefficients) with the
scale *estimated*: ``alpha = k^(-1/n)`` (soil compliance) and ``beta`` (permanent set on
unloading, ``lambda^(-1/n) = 1 - beta/alpha``) are two filter states, carried from stance to
stance with a random walk (the soil changes along the path). ``u_max`` is ``u`` at the first
compression peak (loading: ``lambda = 1``). ``ydot = -n . (w + M/(M+m) dr/dt)`` is the
penetration rate from the current estimate (a foot sliding at 0.5 m/s along a 5 deg slope
moves vertically by 44 mm/s without sinking). ``u_td`` is ``u`` at the reference tick
``sink_reference_delay_ticks`` after touchdown, where ``p_c`` is also taken vertically: the
touchdown tick is the first whose axial force crossed the threshold, i.e. selected for an
upward noise, and its one sample fixed the reference sink ``alpha u_td`` of the stance (on
soft near-flat lunar ground the worst height error over 20 m went from 24 to 10 mm). The
sink shape is linear in (alpha, beta), distinct from the ramp an error of the CoM velocity
would leave, so each stance measures the vertical velocity without knowing the soil.
Known: the exponent ``n`` and the damping factor ``b = 1.5 c_a`` of the contact model
(``contact_damping_s_per_m``). Touchdown thus corrects the flight: the stance constraint
reveals the CoM velocity, and the filter's position-velocity correlation built up over the
flight carries that correction back to the position.

Limits: absolute height is unobservable (design note 5); what the stance fixes is the vertical
velocity, so the height makes a random walk of ~0.1-0.2 mm per stride with a small bias
(< 0.05 mm/stride on the flat presets). The bias is sensitive to ``b``: a 30 % error of it
gives ~0.2 mm/stride on stiff, ~3 mm/stride on soft ground, and to anything that distorts
the sink's shape by tens of micrometres (the force noise in ``u`` at low force, the IMU at
the impact: ``accel_sampling_std_mps2``). The gyro is not used (the body does not pitch).

All per-tick work runs in one numba kernel over the batch; the estimator state is one flat
float64 array, so that feeding ticks one by one or in batches gives bit-identical results and
a copy/restore of the estimator is a plain array copy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from monopod_msgs_py.contact_rule import ContactThresholds, next_in_contact
from monopod_msgs_py.robot import RobotParams
from monopod_msgs_py.samples import COL, N_SENSOR_FIELDS, StateEstimate
from monopod_msgs_py.ranges import bounded, bounded_by, check, range_of
from monopod_msgs_py.sensors import NOMINAL as SENSORS, SensorNoise

_next_in_contact = njit(cache=True)(next_in_contact)

# Sensor-tick columns as plain ints (numba reads module-level ints as constants).
_T, _FA, _FL = COL["t"], COL["force_axial"], COL["force_lateral"]
_GAM, _LEN, _GDOT, _LDOT = (COL["leg_angle"], COL["leg_length"], COL["leg_angle_rate"],
                            COL["leg_length_rate"])
_AX, _AZ = COL["accel_x"], COL["accel_z"]

# Output columns of BodyEstimator.update.
OUTPUT_FIELDS: tuple[str, ...] = ("x", "y", "vx", "vy", "x_ft", "y_ft", "vx_ft", "vy_ft",
                                  "in_contact")
N_OUTPUT = len(OUTPUT_FIELDS)

# Filter state per axis. The two sink states only move on the vertical axis (the horizontal
# axis runs the first N_X_H of them).
S_C, S_W, S_V, S_B, S_P, S_AL, S_BE = range(7)
N_X = 7
N_X_H = 5
N_AXES = 2

# Auxiliary scalars of the estimator state (slots of the aux part of the state buffer).
(A_INIT, A_T, A_CONTACT, A_FX, A_FY, A_U0, A_UMAX, A_REST, A_TAN, A_PX0, A_TDX, A_TDY,
 A_HAS_TD, A_NST) = range(14)
A_OUT = 14                    # last output row, N_OUTPUT slots
N_AUX = A_OUT + N_OUTPUT

# Layout of the flat state buffer: x (2, 5) | P (2, 5, 5) | aux.
_X_END = N_AXES * N_X
_P_END = _X_END + N_AXES * N_X * N_X
N_STATE = _P_END + N_AUX

# Slots of the parameter vector of the kernel.
(K_M, K_MF, K_G, K_TD, K_LO, K_VF, K_VACC, K_QBIAS, K_VQ_A, K_VQ_L, K_VRATE_A, K_VRATE_L,
 K_IMPACT, K_SLIP_RATIO, K_SLIP_STD, K_CREEP_STD, K_SINK_EXP, K_SINK_VAR, K_SINK_FRAC,
 K_ZUPT_STD, K_P0, K_V0, K_B0, K_AL0, K_AL_VAR, K_BE0, K_BE_VAR, K_AL_WALK, K_BE_WALK,
 K_AL_WALK_FRAC, K_DAMP, K_SLIP_MARGIN, K_TAN_MAX, K_CHORD_MIN, K_REF) = range(35)
N_K = 35


@dataclass(frozen=True)
class EstimatorConfig:
    """Sensor noise model and filter tuning (all SI). Sensor defaults = the simulator's.

    Attributes
    ----------
    force_std_N : float
        Foot force sensor noise per axis and sample.
    leg_angle_resolution_rad, leg_length_resolution_m : float
        Encoder quantisation steps (treated as uniform noise, variance step^2 / 12).
    leg_angle_rate_std_radps, leg_length_rate_std_mps : float
        Noise of the encoder rate channels.
    accel_std_mps2 : float
        IMU accelerometer noise per axis and sample.
    accel_sampling_std_mps2 : float
        Extra per-sample error of the IMU as an integrator input: a sample is a point value of
        a body acceleration that steps with the held hip torque at every flight tick and rings
        with the leg spring, so one sample per tick misrepresents the interval. Measured on the
        simulator: weighting the IMU by its sensor noise alone lets it pull the CoM velocity
        by ~1 mm/s. Its effect on the height drift changes sign between the soils (the IMU
        at the impacts): 0.5 m/s^2 left 4 mm more worst height error over 20 m of soft
        +-5 deg ground than 0.75, 3.0 a drift of 50 um/stride on flat stiff ground (0.75:
        14).
    accel_bias_std_mps2 : float
        Prior standard deviation of the constant accelerometer bias.
    accel_bias_walk_mps2_per_sqrt_s : float
        Random walk allowed to the bias, so that the filter keeps tracking it.
    impact_force_factor : float
        Extra CoM-acceleration noise per tick as a fraction of the change of the ground force
        since the previous tick: the trapezoidal integral of a 1 kHz force sample misses part
        of the foot's impact spike, and this makes the filter lean on the (smooth) IMU there.
    slip_force_ratio : float
        The foot is treated as slipping while ``|F_x| > ratio * F_y`` (world frame). Below the
        smallest Coulomb coefficient expected (0.4, soft soil), above the stick ratio of a
        leg within ~10 deg of vertical on slopes up to 5 deg.
    slip_test_sigmas : float
        The foot counts as sticking only while ``|F_x|`` lies this many standard deviations
        of its force noise inside the cone, so a noisy sample at a light touchdown cannot
        stop a sliding foot.
    slip_speed_std_mps : float
        Random-walk speed of the contact point while slipping (the foot is arrested from
        about the hopping speed).
    creep_speed_std_mps : float
        Random-walk speed of the contact point while sticking (horizontal).
    sink_exponent : float
        Exponent n of the contact law ``F_n ~ depth^n`` (Hertz: 1.5). Only the *shape* of
        the sink is assumed; its scale is estimated (see the module docstring).
    compliance_prior, compliance_prior_std : float
        Prior mean and standard deviation of the sink compliance ``alpha`` in
        ``depth = alpha * F_n^(1/n)`` [m / N^(1/n)]. ``alpha = k_g^(-1/n)``: 1.8e-4 for
        k_g = 4e5 N/m^1.5, 5.4e-4 for 8e4; rigid ground is 0. The prior spans all soils.
    deformation_prior, deformation_prior_std : float
        Same for the permanent-deformation coefficient ``beta`` (depth kept per unit of
        ``F_max^(1/n) - F_n^(1/n)`` during unloading; 0 for elastic ground, up to ~0.4 alpha).
    compliance_walk, deformation_walk : float
        Random-walk standard deviation added to ``alpha`` / ``beta`` at each touchdown (the
        soil changes along the path: crater rims to centre).
    compliance_walk_fraction : float
        Extra random walk of both at each touchdown, as a fraction of the current ``alpha``.
    contact_damping_s_per_m : float
        Hunt-Crossley damping factor of the contact law, ``F_n = k (lambda + b ydot) d^n``
        with ``b = 1.5 c_a`` (Marhefka-Orin form, paper's c_a = 0.2: 0.3 s/m). A property of
        the contact model, not of the soil's stiffness; it shapes the sink during fast loading.
        0 disables the correction.
    sink_model_std_m : float
        Standard deviation of the sink model per tick (Hunt-Crossley damping, the unloading
        law's shape) as a floor [m].
    sink_std_fraction : float
        Standard deviation of the sink model as a fraction of the modelled depth.
    foot_speed_std_mps : float
        Standard deviation of the zero-foot-velocity pseudo-measurement while sticking
        (horizontal only).
    initial_position_std_m, initial_velocity_std_mps : float
        Uncertainty of the release state passed to the constructor.
    slope_max_deg : float
        Clip of the slope of a stance's contact frame, estimated as the chord between
        successive touchdown points (0: the flat model, vertical force and sink).
    slope_chord_min_m : float
        Shortest chord between touchdown points that gives a slope (a hop in place: 0).
    sink_reference_delay_ticks : int
        Ticks after touchdown at which the vertical sink is referred (``p_c``, ``u_td``): the
        touchdown tick's force sample is biased upward by the contact rule's selection.
    """

    # The measurement noise is the robot's sensor model (SENSOR_MODEL below): defaults and
    # accepted ranges are the contract's, and a scenario's setup fills in its own sensors.
    force_std_N: float = bounded_by(SENSORS.force_std_N, range_of(SensorNoise, "force_std_N"))
    leg_angle_resolution_rad: float = bounded_by(SENSORS.leg_angle_resolution_rad,
                                                 range_of(SensorNoise, "leg_angle_resolution_rad"))
    leg_length_resolution_m: float = bounded_by(SENSORS.leg_length_resolution_m,
                                                range_of(SensorNoise, "leg_length_resolution_m"))
    leg_angle_rate_std_radps: float = bounded_by(SENSORS.leg_angle_rate_std,
                                                 range_of(SensorNoise, "leg_angle_rate_std"))
    leg_length_rate_std_mps: float = bounded_by(SENSORS.leg_length_rate_std,
                                                range_of(SensorNoise, "leg_length_rate_std"))
    accel_std_mps2: float = bounded_by(SENSORS.accel_std_mps2,
                                       range_of(SensorNoise, "accel_std_mps2"))
    accel_sampling_std_mps2: float = bounded(0.75, 0.0, 100.0, unit="m/s^2")
    accel_bias_std_mps2: float = bounded(0.02, 0.0, 100.0, unit="m/s^2")
    accel_bias_walk_mps2_per_sqrt_s: float = bounded(1e-4, 0.0, 100.0, unit="m/s^2/sqrt(s)")
    impact_force_factor: float = bounded(0.05, 0.0, 100.0)
    slip_force_ratio: float = bounded(0.3, 0.0, 100.0)
    slip_test_sigmas: float = bounded(3.0, 0.0, 100.0)
    slip_speed_std_mps: float = bounded(1.0, 0.0, 100.0, unit="m/s")
    creep_speed_std_mps: float = bounded(1e-4, 0.0, 100.0, unit="m/s")
    sink_exponent: float = bounded(1.5, 0.0, 10.0, lo_open=True)
    compliance_prior: float = bounded(3e-4, 0.0, 1.0, unit="m/N^(1/n)")
    compliance_prior_std: float = bounded(3e-4, 0.0, 1.0, unit="m/N^(1/n)")
    deformation_prior: float = bounded(0.0, 0.0, 1.0, unit="m/N^(1/n)")
    deformation_prior_std: float = bounded(1.5e-4, 0.0, 1.0, unit="m/N^(1/n)")
    compliance_walk: float = bounded(1e-5, 0.0, 1.0, unit="m/N^(1/n)")
    deformation_walk: float = bounded(1e-5, 0.0, 1.0, unit="m/N^(1/n)")
    compliance_walk_fraction: float = bounded(0.05, 0.0, 100.0)
    contact_damping_s_per_m: float = bounded(0.3, 0.0, 100.0, unit="s/m")
    sink_model_std_m: float = bounded(1e-4, 0.0, 1.0, lo_open=True, unit="m")
    sink_std_fraction: float = bounded(0.0, 0.0, 100.0)
    foot_speed_std_mps: float = bounded(1e-3, 0.0, 100.0, lo_open=True, unit="m/s")
    initial_position_std_m: float = bounded(1e-3, 0.0, 100.0, lo_open=True, unit="m")
    initial_velocity_std_mps: float = bounded(1e-2, 0.0, 100.0, lo_open=True, unit="m/s")
    slope_max_deg: float = bounded(8.5, 0.0, 45.0, hi_open=True, unit="deg")
    slope_chord_min_m: float = bounded(0.02, 0.0, 100.0, lo_open=True, unit="m")
    sink_reference_delay_ticks: int = bounded(1, 0, 1000)

    def __post_init__(self) -> None:
        check(self)


SENSOR_MODEL: dict[str, str] = {
    "force_std_N": "force_std_N", "leg_angle_resolution_rad": "leg_angle_resolution_rad",
    "leg_length_resolution_m": "leg_length_resolution_m",
    "leg_angle_rate_std_radps": "leg_angle_rate_std",
    "leg_length_rate_std_mps": "leg_length_rate_std", "accel_std_mps2": "accel_std_mps2"}
"""EstimatorConfig field -> SensorNoise field: the estimator's measurement noise is the
robot's sensor model (a scenario's ``sensors`` section, a node's ``sensors.*``)."""


def _kernel_params(robot: RobotParams, gravity_mps2: float, thresholds: ContactThresholds,
                   cfg: EstimatorConfig) -> np.ndarray:
    """The flat parameter vector of :func:`_run` (variances where the kernel needs them)."""
    k = np.zeros(N_K)
    k[K_M], k[K_MF], k[K_G] = robot.body_mass_kg, robot.foot_mass_kg, gravity_mps2
    k[K_TD], k[K_LO] = thresholds.touchdown_N, thresholds.liftoff_N
    k[K_VF] = cfg.force_std_N ** 2
    k[K_VACC] = cfg.accel_std_mps2 ** 2 + cfg.accel_sampling_std_mps2 ** 2
    k[K_QBIAS] = cfg.accel_bias_walk_mps2_per_sqrt_s ** 2
    k[K_VQ_A] = cfg.leg_angle_resolution_rad ** 2 / 12.0
    k[K_VQ_L] = cfg.leg_length_resolution_m ** 2 / 12.0
    k[K_VRATE_A] = cfg.leg_angle_rate_std_radps ** 2
    k[K_VRATE_L] = cfg.leg_length_rate_std_mps ** 2
    k[K_IMPACT] = cfg.impact_force_factor
    k[K_SLIP_RATIO] = cfg.slip_force_ratio
    k[K_SLIP_STD] = cfg.slip_speed_std_mps
    k[K_CREEP_STD] = cfg.creep_speed_std_mps
    k[K_SINK_EXP] = 1.0 / cfg.sink_exponent
    k[K_SINK_VAR] = cfg.sink_model_std_m ** 2
    k[K_SINK_FRAC] = cfg.sink_std_fraction
    k[K_ZUPT_STD] = cfg.foot_speed_std_mps ** 2
    k[K_P0] = cfg.initial_position_std_m ** 2
    k[K_V0] = cfg.initial_velocity_std_mps ** 2
    k[K_B0] = cfg.accel_bias_std_mps2 ** 2
    k[K_AL0], k[K_AL_VAR] = cfg.compliance_prior, cfg.compliance_prior_std ** 2
    k[K_BE0], k[K_BE_VAR] = cfg.deformation_prior, cfg.deformation_prior_std ** 2
    k[K_AL_WALK], k[K_BE_WALK] = cfg.compliance_walk ** 2, cfg.deformation_walk ** 2
    k[K_AL_WALK_FRAC] = cfg.compliance_walk_fraction
    k[K_DAMP] = cfg.contact_damping_s_per_m
    # noise of |F_x| - ratio F_n, both components independent
    k[K_SLIP_MARGIN] = (cfg.slip_test_sigmas * cfg.force_std_N
                        * math.sqrt(1.0 + cfg.slip_force_ratio ** 2))
    k[K_TAN_MAX] = math.tan(math.radians(cfg.slope_max_deg))
    k[K_CHORD_MIN] = cfg.slope_chord_min_m
    k[K_REF] = float(cfg.sink_reference_delay_ticks)
    return k


def _make_update(nx: int):
    """The scalar Kalman update on the first ``nx`` states (a compile-time constant)."""

    def update(x: np.ndarray, P: np.ndarray, ia: int, ca: float, ib: int, cb: float,
               ic: int, cc: float, id_: int, cd: float, z: float, r: float,
               ph: np.ndarray) -> None:
        """``z = h x + noise(r)`` with ``h = ca e_ia + cb e_ib + cc e_ic + cd e_id`` (unused
        terms: coefficient 0); in place on x, P."""
        for i in range(nx):
            ph[i] = ca * P[i, ia] + cb * P[i, ib] + cc * P[i, ic] + cd * P[i, id_]
        inv_s = 1.0 / (ca * ph[ia] + cb * ph[ib] + cc * ph[ic] + cd * ph[id_] + r)
        gain = (z - (ca * x[ia] + cb * x[ib] + cc * x[ic] + cd * x[id_])) * inv_s
        for i in range(nx):
            x[i] += ph[i] * gain
        # (ph_i * ph_j) * inv_s keeps P bitwise symmetric
        for i in range(nx):
            for j in range(nx):
                P[i, j] -= ph[i] * ph[j] * inv_s

    return njit(update)


def _make_predict(nx: int):
    """Propagation of one axis over dt on the first ``nx`` states (a compile-time constant)."""

    def predict(x: np.ndarray, P: np.ndarray, dt: float, a_com: float, a_body: float,
                q_com: float, q_body: float, q_bias: float, q_contact: float) -> None:
        """c, w with the CoM acceleration, v_b with the IMU (in place on x, P)."""
        x[S_C] += x[S_W] * dt + 0.5 * a_com * dt * dt
        x[S_W] += a_com * dt
        x[S_V] += (a_body - x[S_B]) * dt
        # P <- Phi P Phi' for Phi = I + dt (e_c e_w' - e_v e_b'); rows then columns, in place
        for j in range(nx):
            P[S_C, j] += dt * P[S_W, j]
            P[S_V, j] -= dt * P[S_B, j]
        for i in range(nx):
            P[i, S_C] += dt * P[i, S_W]
            P[i, S_V] -= dt * P[i, S_B]
        # white acceleration held over the step: G = (dt^2/2, dt) on (c, w)
        P[S_C, S_C] += q_com * dt ** 4 / 4.0
        P[S_C, S_W] += q_com * dt ** 3 / 2.0
        P[S_W, S_C] += q_com * dt ** 3 / 2.0
        P[S_W, S_W] += q_com * dt * dt
        P[S_V, S_V] += q_body * dt * dt
        P[S_B, S_B] += q_bias * dt
        P[S_P, S_P] += q_contact

    return njit(predict)


_update_h, _update_v = _make_update(N_X_H), _make_update(N_X)
_predict_h, _predict_v = _make_predict(N_X_H), _make_predict(N_X)


@njit(cache=True)
def _run(ticks: np.ndarray, X: np.ndarray, P: np.ndarray, aux: np.ndarray, k: np.ndarray,
         initial: np.ndarray, out: np.ndarray) -> None:
    """Process the sensor ticks in order; state (X, P, aux) in place, one output row each.

    ``initial`` = (t, x, y, vx, vy) of the release state, used on the very first tick.
    """
    mb, mf, g = k[K_M], k[K_MF], k[K_G]
    mt = mb + mf
    rb, rf = mf / mt, mb / mt            # body = c - rb r, foot = c + rf r
    ph = np.empty(N_X)
    for n in range(ticks.shape[0]):
        row = ticks[n]
        t = row[_T]
        fa, fl = row[_FA], row[_FL]
        gam, l = row[_GAM], row[_LEN]
        gdot, ldot = row[_GDOT], row[_LDOT]
        sg, cg = math.sin(gam), math.cos(gam)
        # leg vector r = l (sin g, -cos g), its rate, and their noise variances per axis
        r_ax = (l * sg, -l * cg)
        rdot_ax = (ldot * sg + l * gdot * cg, -ldot * cg + l * gdot * sg)
        vq_ax = (sg * sg * k[K_VQ_L] + l * l * cg * cg * k[K_VQ_A],
                 cg * cg * k[K_VQ_L] + l * l * sg * sg * k[K_VQ_A])
        vr_ax = (sg * sg * k[K_VRATE_L] + l * l * cg * cg * k[K_VRATE_A],
                 cg * cg * k[K_VRATE_L] + l * l * sg * sg * k[K_VRATE_A])
        # ground force on the foot in the world frame (monopod_msgs_py.samples frames)
        fx = -fa * sg + fl * cg
        fy = fa * cg + fl * sg
        ax, ay = row[_AX], row[_AZ] - g     # body acceleration a = f + g_vec

        if aux[A_INIT] == 0.0:
            # release state at initial[0]; CoM and contact point from this tick's leg
            vel0 = (initial[3], initial[4])
            pos0 = (initial[1], initial[2])
            for a in range(N_AXES):
                X[a, :] = 0.0
                X[a, S_C] = pos0[a] + rb * r_ax[a]
                X[a, S_W] = vel0[a] + rb * rdot_ax[a]
                X[a, S_V] = vel0[a]
                X[a, S_P] = X[a, S_C] + rf * r_ax[a]
                P[a, :, :] = 0.0
                for i in (S_C, S_P):
                    for j in (S_C, S_P):
                        P[a, i, j] = k[K_P0]
                for i in (S_W, S_V):
                    for j in (S_W, S_V):
                        P[a, i, j] = k[K_V0]
                P[a, S_B, S_B] = k[K_B0]
            X[1, S_AL], P[1, S_AL, S_AL] = k[K_AL0], k[K_AL_VAR]
            X[1, S_BE], P[1, S_BE, S_BE] = k[K_BE0], k[K_BE_VAR]
            aux[A_T] = initial[0]
            aux[A_FX], aux[A_FY] = fx, fy
            aux[A_U0], aux[A_UMAX] = 0.0, 0.0
            aux[A_INIT] = 1.0

        was_contact = aux[A_CONTACT] != 0.0
        contact = _next_in_contact(was_contact, fa, k[K_TD], k[K_LO])
        touchdown = contact and not was_contact
        # stance tick index (0 at touchdown); the vertical sink is referred to the tick
        # sink_reference_delay_ticks after touchdown, not to the touchdown tick itself: that
        # tick is the first whose axial force crossed the threshold, so its force noise is
        # biased upward (selected), and one sample of it fixed the sink reference alpha u_0
        # of the whole stance (offline on soft near-flat lunar ground, 20 m: worst height
        # error 24 mm referred to the touchdown tick, 10 mm to the next one).
        aux[A_NST] = 0.0 if touchdown else aux[A_NST] + 1.0
        vref = contact and aux[A_NST] == k[K_REF]
        vsink = contact and aux[A_NST] > k[K_REF]
        dt = t - aux[A_T]
        # trapezoidal inputs between the previous tick and this one; no ground force on an
        # interval between two flight ticks: the CoM is exactly ballistic there
        loaded = contact or was_contact
        fbar = (0.5 * (aux[A_FX] + fx), 0.5 * (aux[A_FY] + fy))
        dforce = (fx - aux[A_FX], fy - aux[A_FY])
        # the IMU: this tick's sample. The hip torque is held from one tick to the next and
        # set right after sampling, so a sample reflects the torque of the interval it ends;
        # a step of the torque at every flight tick would bias a trapezoid rule
        abody = (ax, ay)
        grav = (0.0, -g)
        # sink regressor: with the contact law F_n = k (lambda + b ydot) d^n the depth is
        # d = alpha u, u = (F_n / (lambda + b ydot))^(1/n) (alpha = k^(-1/n)); loading has
        # lambda = 1; unloading (after the stance's peak of u) keeps a permanent set:
        # d = alpha u + beta (u_max - u), lambda^(-1/n) = 1 - beta / alpha from the
        # estimates. All of it in the contact frame of the stance (slope phi, eqs 12-17):
        # F_n is the ground force along the normal, ydot the foot's velocity into it.
        if touchdown:
            # phi = the chord between this touchdown point and the previous one (both the
            # foot at its touchdown tick, from the current estimate; their relative error is
            # that of one stride). Within the clip only: a chord over a hop in place, or one
            # spanning a step, says nothing about the slope under the foot.
            ftx = X[0, S_C] + rf * r_ax[0]
            fty = X[1, S_C] + rf * r_ax[1]
            tan_s = 0.0
            chord = ftx - aux[A_TDX]
            if aux[A_HAS_TD] != 0.0 and abs(chord) > k[K_CHORD_MIN]:
                tan_s = (fty - aux[A_TDY]) / chord
                tan_s = min(k[K_TAN_MAX], max(-k[K_TAN_MAX], tan_s))
            aux[A_TAN] = tan_s
            aux[A_TDX], aux[A_TDY], aux[A_HAS_TD] = ftx, fty, 1.0
        tan_s = aux[A_TAN] if contact else 0.0
        cphi = 1.0 / math.sqrt(1.0 + tan_s * tan_s)
        # normal force F_n = n . F, n = (-sin phi, cos phi)
        fnorm = (fy - tan_s * fx) * cphi
        fn = fnorm if fnorm > 0.0 else 0.0
        u = 0.0
        ydot = 0.0
        if contact:
            # penetration rate -n . v_foot: a foot sliding along a 5 deg slope at 0.5 m/s
            # moves vertically by 44 mm/s without sinking
            ydot = ((X[0, S_W] + rf * rdot_ax[0]) * tan_s
                    - (X[1, S_W] + rf * rdot_ax[1])) * cphi
            den = 1.0 + k[K_DAMP] * ydot
            u_load = (fn / (den if den > 0.1 else 0.1)) ** k[K_SINK_EXP]
            if vref:
                aux[A_U0], aux[A_UMAX] = u_load, u_load
            # elastoplastic re-loading rule: below the stance's peak the soil follows the
            # (elastic) unloading law, beyond it virgin loading again. A one-way switch at
            # the first dip of u made a noise dip on a slow low-g loading ramp (14 of 38 N)
            # an "unloading" for the rest of the stance, and the sink model then pulled the
            # height estimate up by 3 cm in one stance.
            aux[A_REST] = 1.0 if u_load < aux[A_UMAX] else 0.0
            if aux[A_REST] == 0.0:
                u = u_load
                aux[A_UMAX] = u_load
            else:
                al = X[1, S_AL]
                q = X[1, S_BE] / al if al > 0.0 else 0.0
                q = 0.0 if q < 0.0 else (0.8 if q > 0.8 else q)
                lam = (1.0 - q) ** (-1.0 / k[K_SINK_EXP])
                den = lam + k[K_DAMP] * ydot
                u = (fn / (den if den > 0.1 * lam else 0.1 * lam)) ** k[K_SINK_EXP] \
                    * lam ** k[K_SINK_EXP]
        # sticking only where the measured forces say so beyond their noise: at a soft
        # low-g touchdown (2 N of normal force against 0.2 N of noise) a noisy ratio
        # below the cone let one zero-velocity update stop a foot still sliding at 0.5 m/s
        slipping = abs(fx) > k[K_SLIP_RATIO] * fn - k[K_SLIP_MARGIN]

        for a in range(N_AXES):
            x = X[a]
            Pa = P[a]
            if loaded:
                a_com = grav[a] + fbar[a] / mt
                # two independent samples averaged: half the variance; plus the impact term
                q_com = (0.5 * k[K_VF] + (k[K_IMPACT] * dforce[a]) ** 2) / (mt * mt)
            else:
                a_com = grav[a]
                q_com = 0.0
            q_contact = 0.0
            if contact and not touchdown and a == 0:
                v = k[K_SLIP_STD] if slipping else k[K_CREEP_STD]
                q_contact = v * v * dt * dt
            if dt > 0.0:
                if a == 0:
                    _predict_h(x, Pa, dt, a_com, abody[a], q_com, k[K_VACC], k[K_QBIAS],
                               q_contact)
                else:
                    _predict_v(x, Pa, dt, a_com, abody[a], q_com, k[K_VACC], k[K_QBIAS],
                               q_contact)
            if (touchdown and a == 0) or (vref and a == 1):
                # contact point = the foot at this tick: p_c = c + rf r, correlated like c,
                # plus the encoder noise of this tick
                x[S_P] = x[S_C] + rf * r_ax[a]
                for i in range(N_X):
                    Pa[S_P, i] = Pa[S_C, i]
                    Pa[i, S_P] = Pa[i, S_C]
                Pa[S_P, S_P] = Pa[S_C, S_C] + rf * rf * vq_ax[a]
                if a == 1:
                    # the soil under the new footprint may differ from the last one
                    wf = k[K_AL_WALK_FRAC] * x[S_AL]
                    Pa[S_AL, S_AL] += k[K_AL_WALK] + wf * wf
                    Pa[S_BE, S_BE] += k[K_BE_WALK] + wf * wf
            # w - v_b = rb dr/dt: the two accelerometers meet through the leg rate
            if a == 0:
                _update_h(x, Pa, S_W, 1.0, S_V, -1.0, S_W, 0.0, S_W, 0.0, rb * rdot_ax[a],
                          rb * rb * vr_ax[a], ph)
            else:
                _update_v(x, Pa, S_W, 1.0, S_V, -1.0, S_W, 0.0, S_W, 0.0, rb * rdot_ax[a],
                          rb * rb * vr_ax[a], ph)
            if vref and a == 0:
                aux[A_PX0] = x[S_P]
            if (a == 0 and contact and not touchdown) or (a == 1 and vsink):
                # foot = p_c + slide along the slope - sink along the normal. Vertically
                # sink = alpha (u - u0) + beta (u_max - u) (coefficients estimated, the
                # normal sink's cos phi folded into them) and the slide rises by tan(phi)
                # times the horizontal contact point's travel since the reference tick (the
                # horizontal channel estimates it: p_c moves freely while slipping).
                # Horizontally p_c carries the slide and the sink adds tan(phi) x its
                # vertical part (without it the foot-at-rest update held a sinking foot in
                # place: 36 mm worst x error over 20 m of soft +-5 deg ground, 6 mm with).
                r_pos = rf * rf * vq_ax[a]
                if a == 1:
                    du = u - aux[A_U0]
                    dv = aux[A_UMAX] - u
                    depth = abs(x[S_AL] * du) + abs(x[S_BE] * dv)
                    r_pos += k[K_SINK_VAR] + (k[K_SINK_FRAC] * depth) ** 2
                    slide = X[0, S_P] - aux[A_PX0]
                    _update_v(x, Pa, S_P, 1.0, S_C, -1.0, S_AL, -du, S_BE, -dv,
                              rf * r_ax[a] - tan_s * slide, r_pos, ph)
                else:
                    sink_x = 0.0
                    if vsink:
                        sink_x = tan_s * (X[1, S_AL] * (u - aux[A_U0])
                                          + X[1, S_BE] * (aux[A_UMAX] - u))
                    _update_h(x, Pa, S_P, 1.0, S_C, -1.0, S_P, 0.0, S_P, 0.0,
                              rf * r_ax[a] - sink_x, r_pos, ph)
                if a == 0 and not slipping:
                    # foot velocity ((M+m) w - M v_b) / m = sin(phi) ydot while it sticks:
                    # a sticking foot still sinks along the normal
                    _update_h(x, Pa, S_W, mt / mf, S_V, -mb / mf, S_W, 0.0, S_W, 0.0,
                              tan_s * cphi * ydot, k[K_ZUPT_STD], ph)

        for a in range(N_AXES):
            x = X[a]
            out[n, a] = x[S_C] - rb * r_ax[a]
            out[n, 2 + a] = x[S_V]
            out[n, 4 + a] = x[S_C] + rf * r_ax[a]
            out[n, 6 + a] = (mt * x[S_W] - mb * x[S_V]) / mf
        out[n, 8] = 1.0 if contact else 0.0
        aux[A_T] = t
        aux[A_CONTACT] = out[n, 8]
        aux[A_FX], aux[A_FY] = fx, fy
        for j in range(N_OUTPUT):
            aux[A_OUT + j] = out[n, j]

class BodyEstimator:
    """Body and foot state from the sensor ticks (see the module docstring).

    Parameters
    ----------
    robot : RobotParams
        Robot description (masses; the leg spring is not needed).
    gravity_mps2 : float
        g [m/s^2].
    thresholds : ContactThresholds
        The contact rule shared with the motor driver.
    initial : StateEstimate
        Release state: body position and velocity at ``initial.t``; the leg is taken from the
        first tick, moving with the body as the tick's rates say.
    config : EstimatorConfig, optional
        Noise model and tuning (defaults: the simulator's default sensors).
    """

    def __init__(self, robot: RobotParams, gravity_mps2: float, thresholds: ContactThresholds,
                 initial: StateEstimate, config: EstimatorConfig | None = None) -> None:
        if not gravity_mps2 > 0.0:
            raise ValueError(f"gravity_mps2 must be > 0, got {gravity_mps2!r}")
        self.config = config if config is not None else EstimatorConfig()
        self.robot = robot
        self._k = _kernel_params(robot, gravity_mps2, thresholds, self.config)
        self._initial = np.array([initial.t, initial.x, initial.y, initial.vx, initial.vy])
        self._buf = np.zeros(N_STATE)
        aux = self._aux
        aux[A_CONTACT] = 1.0 if initial.in_contact else 0.0
        aux[A_T] = initial.t
        aux[A_OUT:A_OUT + 4] = (initial.x, initial.y, initial.vx, initial.vy)
        aux[A_OUT + 8] = aux[A_CONTACT]

    @property
    def _X(self) -> np.ndarray:
        return self._buf[:_X_END].reshape(N_AXES, N_X)

    @property
    def _P(self) -> np.ndarray:
        return self._buf[_X_END:_P_END].reshape(N_AXES, N_X, N_X)

    @property
    def _aux(self) -> np.ndarray:
        return self._buf[_P_END:]

    def update(self, ticks: np.ndarray) -> np.ndarray:
        """Process ``(n, N_SENSOR_FIELDS)`` sensor ticks (time order).

        Returns
        -------
        numpy.ndarray
            ``(n, 9)`` float64 per tick: body x, y, vx, vy; foot x, y, vx, vy (world frame);
            in_contact (0/1) by the contact rule on the axial force.
        """
        ticks = np.ascontiguousarray(np.atleast_2d(ticks), dtype=np.float64)
        if ticks.shape[1] != N_SENSOR_FIELDS:
            raise ValueError(f"ticks must have {N_SENSOR_FIELDS} columns, got {ticks.shape}")
        out = np.empty((ticks.shape[0], N_OUTPUT))
        _run(ticks, *self.kernel_arguments(), out)
        return out

    def kernel_arguments(self) -> tuple[np.ndarray, ...]:
        """``(X, P, aux, k, initial)``: the arguments of the estimator kernel after the ticks
        and before the output, views of this estimator's state (for a compiled caller such
        as :func:`monopod_control.tick_loop.process`; :meth:`update` is the same call)."""
        return self._X, self._P, self._aux, self._k, self._initial

    @property
    def state(self) -> StateEstimate:
        """Latest body-state estimate."""
        aux = self._aux
        o = aux[A_OUT:A_OUT + N_OUTPUT]
        return StateEstimate(float(aux[A_T]), float(o[0]), float(o[1]), float(o[2]),
                             float(o[3]), bool(o[8] > 0.5))

    @property
    def covariance(self) -> np.ndarray:
        """Copy of the per-axis covariance ``(2, 5, 5)`` of [c, w, v_b, b, p_c]."""
        return self._P.copy()

    @property
    def accel_bias(self) -> np.ndarray:
        """Estimated IMU accelerometer bias (x, z) [m/s^2]."""
        return self._X[:, S_B].copy()

    def get_state(self) -> np.ndarray:
        """Copy of the whole estimator state (one flat float64 array)."""
        return self._buf.copy()

    def set_state(self, state: np.ndarray) -> None:
        """Restore a state from :meth:`get_state` (of an estimator with the same setup)."""
        state = np.asarray(state, dtype=np.float64)
        if state.shape != self._buf.shape:
            raise ValueError(f"state must have shape {self._buf.shape}, got {state.shape}")
        self._buf[:] = state
