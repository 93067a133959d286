"""Physical constants and model parameters (paper section 2, 3, 5; Table 2).

Everything numeric that the physics uses is defined here, as dataclass defaults that a scenario
file (:mod:`monopod_sim.scenario`) overrides; the robot, its motor driver and its sensors are the
contract's (:mod:`monopod_msgs_py`). The numba kernels take the parameters as one flat
float64 vector; the ``P_*`` indices name its slots.
"""
from __future__ import annotations

from dataclasses import MISSING, dataclass, field

import numpy as np

from monopod_msgs_py.contact_rule import TOUCHDOWN_WEIGHT_FRACTION, ContactThresholds
from monopod_msgs_py.ranges import GRAVITY_MPS2, bounded, check, check_value
from monopod_msgs_py.driver import DriverParams
from monopod_msgs_py.robot import RobotParams
from monopod_msgs_py.sensors import SensorNoise

GRAVITY_PRESETS_MPS2: dict[str, float] = {
    # Surface gravities [m/s^2]; Earth, Mars and Moon as in the paper (section 5).
    "earth": 9.81,
    "mars": 3.711,
    "moon": 1.622,
    "venus": 8.87,
    "mercury": 3.70,
    "titan": 1.352,
    "europa": 1.315,
    "ganymede": 1.428,
    "callisto": 1.235,
    "io": 1.796,
    "enceladus": 0.113,
    "ceres": 0.28,
    "pluto": 0.62,
    "phobos": 0.0057,
}


def resolve_gravity(value: float | str) -> float:
    """Gravity [m/s^2] from a preset name or a positive number."""
    if isinstance(value, str):
        key = value.strip().lower()
        if key not in GRAVITY_PRESETS_MPS2:
            raise ValueError(f"gravity: unknown body {value!r}; known: "
                             + ", ".join(sorted(GRAVITY_PRESETS_MPS2)))
        return GRAVITY_PRESETS_MPS2[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"gravity: expected a body name or a number [m/s^2], got {value!r}")
    g = float(value)
    check_value("gravity", g, GRAVITY_MPS2)
    return g


@dataclass(frozen=True)
class Soil:
    """Foot-terrain contact properties at one point (eqs 1-7).

    Attributes
    ----------
    k_g : float
        Equivalent contact stiffness [N/m^n] (eq 1).
    mu_s, mu_c : float
        Static and Coulomb friction coefficients (eq 7); ``mu_c <= mu_s``.
    a : float
        Maximum stiffening of a compacted point, lambda_r -> 1 + a (eq 4); 0 = non-deformable.
    beta : float
        Rate at which repeated impacts reach that stiffening (eq 4).
    """

    k_g: float = bounded(MISSING, 0.0, 1e10, lo_open=True, unit="N/m^n")
    mu_s: float = bounded(MISSING, 0.0, 10.0)
    mu_c: float = bounded(MISSING, 0.0, 10.0)
    a: float = bounded(0.0, 0.0, 100.0)
    beta: float = bounded(1.0, 0.0, 100.0)

    def __post_init__(self) -> None:
        check(self)
        if not 0 <= self.mu_c <= self.mu_s:
            raise ValueError(f"soil needs 0 <= mu_c <= mu_s, got mu_s={self.mu_s!r}, "
                             f"mu_c={self.mu_c!r}")


SOIL_PRESETS: dict[str, Soil] = {
    # Section 5: k_g, mu_s, mu_c from the paper. a, beta are not given there (design note 2):
    # soft ground compacts, stiff ground barely does.
    "soft": Soil(k_g=8e4, mu_s=0.5, mu_c=0.4, a=1.0, beta=1.0),
    "moderate": Soil(k_g=2e5, mu_s=0.6, mu_c=0.5, a=0.3, beta=1.0),
    "stiff": Soil(k_g=4e5, mu_s=0.7, mu_c=0.6, a=0.0, beta=1.0),
}


@dataclass(frozen=True)
class ContactModel:
    """Global contact-model constants (section 2, section 5).

    Attributes
    ----------
    n : float
        Hertz exponent (1.5, non-adhesive contact).
    c_a : float
        Damping factor of eq 2, b_g = 1.5 c_a k_g.
    impact_end_force_N : float or None
        The impact ends when F_n drops below this. None (default): the paper's 5 N
        (section 5) for its 4.5 kg robot on Earth scaled to the robot's weight
        (:func:`impact_end_force`), so that an impact does not end while the foot still
        carries the whole weight at low g (5 N is 4x the robot's weight on Ceres).
    stick_speed_mps : float
        Slip turns to stick below this tangential foot speed (section 5: 1e-4 m/s).
    cell_size_m : float
        Size of a terrain-memory cell (about the foot's size).
    """

    n: float = bounded(1.5, 1.0, 3.0)
    c_a: float = bounded(0.2, 0.0, 10.0)
    impact_end_force_N: float | None = bounded(None, 0.0, 1e5, unit="N")
    stick_speed_mps: float = bounded(1e-4, 0.0, 1.0, unit="m/s")
    # Down to 1 mm (a terrain of 10 km is then 1e7 cells of memory), up to 1 m.
    cell_size_m: float = bounded(0.01, 1e-3, 1.0, unit="m")

    def __post_init__(self) -> None:
        check(self)


@dataclass(frozen=True)
class IntegratorParams:
    """Adaptive Dormand-Prince 5(4) settings and the failure criteria of a run."""

    rtol: float = bounded(1e-7, 0.0, 0.1, lo_open=True)
    atol: float = bounded(1e-9, 0.0, 0.1, lo_open=True)
    fall_height_m: float = bounded(0.12, 0.0, 100.0, unit="m")
    max_stance_s: float = bounded(1.0, 0.0, lo_open=True, unit="s")

    def __post_init__(self) -> None:
        check(self)


# Slots of the flat parameter vector passed to the numba kernels.
P_M, P_MF, P_L, P_K, P_B, P_G, P_TAUMAX = 0, 1, 2, 3, 4, 5, 6
P_N, P_CA, P_FEND, P_VSTICK, P_CELL = 7, 8, 9, 10, 11
P_KP, P_KD, P_TD_THR, P_LO_THR, P_RATE = 12, 13, 14, 15, 16
P_RTOL, P_ATOL, P_FALL_H, P_MAX_STANCE = 17, 18, 19, 20
P_SF, P_QA, P_QL, P_SAR, P_SLR, P_SACC, P_SGYR = 21, 22, 23, 24, 25, 26, 27
N_P = 28


@dataclass(frozen=True)
class PlantParams:
    """Everything the plant needs besides the terrain."""

    robot: RobotParams = field(default_factory=RobotParams)
    gravity_mps2: float = 9.81
    contact: ContactModel = field(default_factory=ContactModel)
    driver: DriverParams = field(default_factory=DriverParams)
    thresholds: ContactThresholds = field(default_factory=ContactThresholds)
    sensors: SensorNoise = field(default_factory=SensorNoise)
    integrator: IntegratorParams = field(default_factory=IntegratorParams)

    def vector(self) -> np.ndarray:
        """The flat parameter vector of the numba kernels."""
        r, c, d, s, th, it = (self.robot, self.contact, self.driver, self.sensors,
                              self.thresholds, self.integrator)
        p = np.zeros(N_P)
        p[[P_M, P_MF, P_L, P_K, P_B, P_G, P_TAUMAX]] = (
            r.body_mass_kg, r.foot_mass_kg, r.leg_rest_length_m, r.leg_stiffness_N_per_m,
            r.leg_damping_Ns_per_m, self.gravity_mps2, r.torque_limit_Nm)
        p[[P_N, P_CA, P_FEND, P_VSTICK, P_CELL]] = (
            c.n, c.c_a, impact_end_force(c, r, self.gravity_mps2), c.stick_speed_mps,
            c.cell_size_m)
        p[[P_KP, P_KD, P_TD_THR, P_LO_THR, P_RATE]] = (
            d.kp_Nm_per_rad, d.kd_Nms_per_rad, th.touchdown_N, th.liftoff_N, s.rate_hz)
        p[[P_RTOL, P_ATOL, P_FALL_H, P_MAX_STANCE]] = (
            it.rtol, it.atol, it.fall_height_m, it.max_stance_s)
        p[[P_SF, P_QA, P_QL, P_SAR, P_SLR, P_SACC, P_SGYR]] = (
            s.force_std_N, s.leg_angle_resolution_rad, s.leg_length_resolution_m,
            s.leg_angle_rate_std, s.leg_length_rate_std, s.accel_std_mps2, s.gyro_std_radps)
        return p


def impact_end_force(contact: ContactModel, robot: RobotParams, gravity_mps2: float) -> float:
    """The force below which an impact ends [N]: the configured one, or the paper's 5 N
    scaled to the robot's weight (the contact rule's touchdown share of it)."""
    if contact.impact_end_force_N is not None:
        return contact.impact_end_force_N
    return TOUCHDOWN_WEIGHT_FRACTION * robot.total_mass_kg * gravity_mps2
