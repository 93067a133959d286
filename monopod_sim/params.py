"""Physical constants and model parameters (paper section 2, 3, 5; Table 2).

Everything numeric that the physics uses is defined here, as dataclass defaults that a scenario
file (:mod:`monopod_sim.scenario`) overrides; the robot, its motor driver and its sensors are the
contract's (:mod:`monopod_msgs_py`). The numba kernels take the parameters as one flat
float64 vector; the ``P_*`` indices name its slots.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from monopod_msgs_py.contact_rule import TOUCHDOWN_WEIGHT_FRACTION, ContactThresholds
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
    g = float(value)
    if not g > 0.0:
        raise ValueError(f"gravity must be > 0 m/s^2, got {value!r}")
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

    k_g: float
    mu_s: float
    mu_c: float
    a: float = 0.0
    beta: float = 1.0

    def __post_init__(self) -> None:
        if not self.k_g > 0:
            raise ValueError(f"soil k_g must be > 0, got {self.k_g!r}")
        if not 0 <= self.mu_c <= self.mu_s:
            raise ValueError(f"soil needs 0 <= mu_c <= mu_s, got mu_s={self.mu_s!r}, "
                             f"mu_c={self.mu_c!r}")
        if self.a < 0 or self.beta < 0:
            raise ValueError(f"soil a and beta must be >= 0, got a={self.a!r}, "
                             f"beta={self.beta!r}")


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

    n: float = 1.5
    c_a: float = 0.2
    impact_end_force_N: float | None = None
    stick_speed_mps: float = 1e-4
    cell_size_m: float = 0.01

    def __post_init__(self) -> None:
        if not self.n >= 1.0:
            raise ValueError(f"contact.n must be >= 1, got {self.n!r}")
        if self.c_a < 0:
            raise ValueError(f"contact.c_a must be >= 0, got {self.c_a!r}")
        if (self.impact_end_force_N is not None and not self.impact_end_force_N >= 0) \
                or not self.stick_speed_mps >= 0:
            raise ValueError("contact.impact_end_force_N and stick_speed_mps must be >= 0")
        if not self.cell_size_m > 0:
            raise ValueError(f"contact.cell_size_m must be > 0, got {self.cell_size_m!r}")


@dataclass(frozen=True)
class IntegratorParams:
    """Adaptive Dormand-Prince 5(4) settings and the failure criteria of a run."""

    rtol: float = 1e-7
    atol: float = 1e-9
    fall_height_m: float = 0.12
    max_stance_s: float = 1.0

    def __post_init__(self) -> None:
        if not (self.rtol > 0 and self.atol > 0):
            raise ValueError("integrator rtol and atol must be > 0")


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
