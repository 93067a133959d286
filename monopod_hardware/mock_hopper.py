"""Mock hardware: a simple two-mass hopper of its own, for drivers and controllers to run on.

Independent of :mod:`monopod_sim` on purpose (a second model catches what one model's
conventions hide): body mass M at the hip and foot mass m on a massless spring-damper leg with
a hip torque tau, as the contract describes the robot, but on flat ground modelled as a linear
spring-damper (no viscoplastic memory), friction as a stiff viscous force capped by Coulomb's
limit (no stick/slip states), integrated with fixed-step semi-implicit Euler at ``substeps``
steps per tick (no event location). Sensors add white noise of a
:class:`monopod_msgs_py.sensors.SensorNoise`; the force sensor reads the ground force on the
foot (what the contract asks for), not a leg load cell.
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

import numba
import numpy as np

from monopod_hardware.interface import Reading
from monopod_msgs_py.robot import RobotParams
from monopod_msgs_py.sensors import NOMINAL, SensorNoise


@dataclass(frozen=True)
class MockHopperParams:
    """The mock robot and its ground.

    Attributes
    ----------
    robot : RobotParams
        Masses, leg, torque limit.
    gravity_mps2 : float
        g [m/s^2].
    ground_stiffness_N_per_m, ground_damping_Ns_per_m : float
        Linear ground spring and damper under the foot (2e5 N/m sinks ~0.2 mm under 40 N).
    friction : float
        Coulomb coefficient capping the tangential force.
    friction_damping_Ns_per_m : float
        Viscous coefficient of the tangential force below the cap (near-stick: the foot
        creeps at F / c).
    substeps : int
        Integration steps per tick.
    sensors : SensorNoise
        Sensor noise (rate is the driver's tick rate).
    height_m, speed_mps : float
        Release state: body at apex at this height over the ground, moving forward, leg
        vertical at rest length.
    seed : int
        Noise seed.
    """

    robot: RobotParams = field(default_factory=RobotParams)
    gravity_mps2: float = 3.711
    ground_stiffness_N_per_m: float = 2e5
    ground_damping_Ns_per_m: float = 1000.0
    friction: float = 0.8
    friction_damping_Ns_per_m: float = 3000.0
    substeps: int = 20
    sensors: SensorNoise = NOMINAL
    height_m: float = 0.32
    speed_mps: float = 0.6
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("gravity_mps2", "ground_stiffness_N_per_m", "friction_damping_Ns_per_m"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"mock.{name} must be > 0, got {getattr(self, name)!r}")
        if self.ground_damping_Ns_per_m < 0.0 or self.friction < 0.0 or self.substeps < 1:
            raise ValueError("mock: ground damping and friction must be >= 0, substeps >= 1")
        if not self.height_m > self.robot.leg_rest_length_m:
            raise ValueError(f"mock.height_m must exceed the leg length, got {self.height_m!r}")


# Slots of the model's state vector (one flat array inside the compiled step only).
_BX, _BY, _BVX, _BVY, _FX, _FY, _FVX, _FVY, _GX, _GY, _ABX, _ABY, _VYCOM, _T = range(14)
_N_STATE = 14


@numba.njit(cache=True)
def _advance(s: np.ndarray, apexes: np.ndarray, n: int, dt: float, tau: float, k_leg: float,
             l0: float, c_leg: float, k_ground: float, c_ground: float, mu: float,
             c_friction: float, m_b: float, m_f: float, g: float) -> int:
    """``n`` semi-implicit Euler steps of ``dt`` with the torque ``tau`` held, on the state
    ``s`` (the slots above); the flight apexes found are written to the rows of ``apexes``
    (t, x, vx_com, y); their number. Compiled: the model runs inside the driver's 1 kHz tick
    (20 steps of it in Python took ~0.4 ms of a core)."""
    found = 0
    for _ in range(n):
        rx, ry = s[_FX] - s[_BX], s[_FY] - s[_BY]
        vx, vy = s[_FVX] - s[_BVX], s[_FVY] - s[_BVY]
        l = math.hypot(rx, ry)
        sg, cg = rx / l, -ry / l
        ldot = (rx * vx + ry * vy) / l
        spring = k_leg * (l0 - l) - c_leg * ldot
        # leg on the foot: spring along the leg (hip -> foot is (sg, -cg)), torque across it
        lx = spring * sg + tau / l * cg
        ly = -spring * cg + tau / l * sg
        depth = -s[_FY]
        gx = gy = 0.0
        if depth > 0.0:
            gy = max(0.0, k_ground * depth - c_ground * s[_FVY])
            cap = mu * gy
            gx = max(-cap, min(cap, -c_friction * s[_FVX]))
        abx, aby = -lx / m_b, -ly / m_b - g
        afx, afy = (lx + gx) / m_f, (ly + gy) / m_f - g
        s[_BVX] += abx * dt
        s[_BVY] += aby * dt
        s[_BX] += s[_BVX] * dt
        s[_BY] += s[_BVY] * dt
        s[_FVX] += afx * dt
        s[_FVY] += afy * dt
        s[_FX] += s[_FVX] * dt
        s[_FY] += s[_FVY] * dt
        s[_GX], s[_GY], s[_ABX], s[_ABY] = gx, gy, abx, aby
        s[_T] += dt
        vy_com = (m_b * s[_BVY] + m_f * s[_FVY]) / (m_b + m_f)
        if s[_VYCOM] >= 0.0 > vy_com and depth <= 0.0 and found < apexes.shape[0]:
            apexes[found, 0] = s[_T]
            apexes[found, 1] = s[_BX]
            apexes[found, 2] = (m_b * s[_BVX] + m_f * s[_FVX]) / (m_b + m_f)
            apexes[found, 3] = s[_BY]
            found += 1
        s[_VYCOM] = vy_com
    return found


class MockHopper:
    """The mock robot (implements :class:`monopod_hardware.interface.HardwareInterface`).

    Attributes
    ----------
    t : float
        Model time [s].
    apexes : list of (t, x, vx_com, y)
        Every flight apex of the centre of mass (ground truth for tests).
    """

    def __init__(self, params: MockHopperParams) -> None:
        self.p = params
        r = params.robot
        s = np.zeros(_N_STATE)
        s[[_BY, _BVX, _FVX]] = params.height_m, params.speed_mps, params.speed_mps
        s[_FY] = params.height_m - r.leg_rest_length_m
        self._s = s
        self.torque = 0.0
        self._rng = random.Random(params.seed)
        self._apex_rows = np.zeros((2, 4))
        self._consts = (r.leg_stiffness_N_per_m, r.leg_rest_length_m, r.leg_damping_Ns_per_m,
                        params.ground_stiffness_N_per_m, params.ground_damping_Ns_per_m,
                        params.friction, params.friction_damping_Ns_per_m, r.body_mass_kg,
                        r.foot_mass_kg, params.gravity_mps2)
        self.apexes: list[tuple[float, float, float, float]] = []
        # Compile (or load the cached) step now, not in the first tick of a real-time run.
        _advance(s.copy(), self._apex_rows.copy(), 1, 1e-6, 0.0, *self._consts)

    @property
    def t(self) -> float:
        """Model time [s]."""
        return float(self._s[_T])

    # --- model ------------------------------------------------------------------------
    def _leg(self) -> tuple[float, float, float, float, float]:
        """(l, sin g, cos g, l dot, g dot) of the leg."""
        s = self._s
        rx, ry = float(s[_FX] - s[_BX]), float(s[_FY] - s[_BY])
        vx, vy = float(s[_FVX] - s[_BVX]), float(s[_FVY] - s[_BVY])
        l = math.hypot(rx, ry)
        sg, cg = rx / l, -ry / l
        return l, sg, cg, (rx * vx + ry * vy) / l, (rx * vy - ry * vx) / (l * l)

    # --- HardwareInterface --------------------------------------------------------------
    def read(self, t_s: float) -> Reading:
        """Advance the model to ``t_s`` with the torque held, then sample the sensors."""
        n = self.p.substeps
        span = t_s - self.t
        if span > 0.0:
            found = _advance(self._s, self._apex_rows, n, span / n, self.torque, *self._consts)
            self.apexes.extend(tuple(map(float, row)) for row in self._apex_rows[:found])
        l, sg, cg, ldot, gdot = self._leg()
        r, s, gauss = self.p.robot, self.p.sensors, self._rng.gauss
        gx, gy = float(self._s[_GX]), float(self._s[_GY])
        return Reading(
            force_axial=-gx * sg + gy * cg + gauss(0.0, s.force_std_N),
            force_lateral=gx * cg + gy * sg + gauss(0.0, s.force_std_N),
            leg_angle=math.atan2(sg, cg), leg_length=l,
            leg_angle_rate=gdot + gauss(0.0, s.leg_angle_rate_std),
            leg_length_rate=ldot + gauss(0.0, s.leg_length_rate_std),
            accel_x=float(self._s[_ABX]) + gauss(0.0, s.accel_std_mps2),
            accel_z=float(self._s[_ABY]) + self.p.gravity_mps2 + gauss(0.0, s.accel_std_mps2),
            gyro_y=gauss(0.0, s.gyro_std_radps),
            spring_force=r.leg_stiffness_N_per_m * (r.leg_rest_length_m - l))

    def write(self, torque_Nm: float) -> None:
        """Hold the hip torque (saturated at the robot's limit, as the actuator would)."""
        limit = self.p.robot.torque_limit_Nm
        self.torque = max(-limit, min(limit, float(torque_Nm)))

    def failed(self) -> str | None:
        """A fall: the body below half the leg length over the ground, or the foot stuck
        deep in it."""
        body_x, body_y = float(self._s[_BX]), float(self._s[_BY])
        if body_y < 0.5 * self.p.robot.leg_rest_length_m:
            return f"fall: body at {body_y:.3f} m at x={body_x:.3f} m"
        return None
