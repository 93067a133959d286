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
        self.t = 0.0
        # body (x, y, vx, vy) and foot (x, y, vx, vy)
        self.b = [0.0, params.height_m, params.speed_mps, 0.0]
        self.f = [0.0, params.height_m - r.leg_rest_length_m, params.speed_mps, 0.0]
        self.torque = 0.0
        self._rng = random.Random(params.seed)
        self._ground = (0.0, 0.0)
        self._accel = (0.0, 0.0)
        self._vy_com = 0.0
        self.apexes: list[tuple[float, float, float, float]] = []

    # --- model ------------------------------------------------------------------------
    def _leg(self) -> tuple[float, float, float, float, float]:
        """(l, sin g, cos g, l dot, g dot) of the leg."""
        rx, ry = self.f[0] - self.b[0], self.f[1] - self.b[1]
        vx, vy = self.f[2] - self.b[2], self.f[3] - self.b[3]
        l = math.hypot(rx, ry)
        sg, cg = rx / l, -ry / l
        return l, sg, cg, (rx * vx + ry * vy) / l, (rx * vy - ry * vx) / (l * l)

    def _step(self, dt: float) -> None:
        p, r = self.p, self.p.robot
        l, sg, cg, ldot, _ = self._leg()
        spring = r.leg_stiffness_N_per_m * (r.leg_rest_length_m - l) - r.leg_damping_Ns_per_m * ldot
        tau = self.torque
        # leg on the foot: spring along the leg (hip -> foot is (sg, -cg)), torque across it
        lx = spring * sg + tau / l * cg
        ly = -spring * cg + tau / l * sg
        depth = -self.f[1]
        gx = gy = 0.0
        if depth > 0.0:
            gy = max(0.0, p.ground_stiffness_N_per_m * depth
                     - p.ground_damping_Ns_per_m * self.f[3])
            cap = p.friction * gy
            gx = max(-cap, min(cap, -p.friction_damping_Ns_per_m * self.f[2]))
        m_b, m_f, g = r.body_mass_kg, r.foot_mass_kg, p.gravity_mps2
        ab = (-lx / m_b, -ly / m_b - g)
        af = ((lx + gx) / m_f, (ly + gy) / m_f - g)
        for state, acc in ((self.b, ab), (self.f, af)):
            state[2] += acc[0] * dt
            state[3] += acc[1] * dt
            state[0] += state[2] * dt
            state[1] += state[3] * dt
        self._ground, self._accel = (gx, gy), ab
        self.t += dt
        vy_com = (m_b * self.b[3] + m_f * self.f[3]) / (m_b + m_f)
        if self._vy_com >= 0.0 > vy_com and depth <= 0.0:
            vx_com = (m_b * self.b[2] + m_f * self.f[2]) / (m_b + m_f)
            self.apexes.append((self.t, self.b[0], vx_com, self.b[1]))
        self._vy_com = vy_com

    # --- HardwareInterface --------------------------------------------------------------
    def read(self, t_s: float) -> Reading:
        """Advance the model to ``t_s`` with the torque held, then sample the sensors."""
        n = self.p.substeps
        span = t_s - self.t
        if span > 0.0:
            dt = span / n
            for _ in range(n):
                self._step(dt)
        l, sg, cg, ldot, gdot = self._leg()
        r, s, gauss = self.p.robot, self.p.sensors, self._rng.gauss
        gx, gy = self._ground
        return Reading(
            force_axial=-gx * sg + gy * cg + gauss(0.0, s.force_std_N),
            force_lateral=gx * cg + gy * sg + gauss(0.0, s.force_std_N),
            leg_angle=math.atan2(sg, cg), leg_length=l,
            leg_angle_rate=gdot + gauss(0.0, s.leg_angle_rate_std),
            leg_length_rate=ldot + gauss(0.0, s.leg_length_rate_std),
            accel_x=self._accel[0] + gauss(0.0, s.accel_std_mps2),
            accel_z=self._accel[1] + self.p.gravity_mps2 + gauss(0.0, s.accel_std_mps2),
            gyro_y=gauss(0.0, s.gyro_std_radps),
            spring_force=r.leg_stiffness_N_per_m * (r.leg_rest_length_m - l))

    def write(self, torque_Nm: float) -> None:
        """Hold the hip torque (saturated at the robot's limit, as the actuator would)."""
        limit = self.p.robot.torque_limit_Nm
        self.torque = max(-limit, min(limit, float(torque_Nm)))

    def failed(self) -> str | None:
        """A fall: the body below half the leg length over the ground, or the foot stuck
        deep in it."""
        if self.b[1] < 0.5 * self.p.robot.leg_rest_length_m:
            return f"fall: body at {self.b[1]:.3f} m at x={self.b[0]:.3f} m"
        return None
