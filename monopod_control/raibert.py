"""Classic Raibert foot-placement baseline with a fixed stance torque.

Raibert's speed controller places the foot at the neutral point ``xdot Ts / 2`` ahead of the
hip plus a correction ``k_x (xdot - xdot_des)``; the touchdown angle follows from the leg rest
length. Hopping height is not regulated: a hip-only monopod has no thrust actuator, so the
stance torque is a constant that replaces the leg thrust of Raibert's hopper. Same interface as
:class:`monopod_control.xmp.XmpPolicy`, for comparison runs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from monopod_control.decision import StrideContext, StrideDecision
from monopod_control.touchdown import center_of_mass
from monopod_msgs_py.robot import RobotParams


@dataclass(frozen=True)
class RaibertConfig:
    """Raibert baseline parameters.

    Attributes
    ----------
    speed_gain_s : float
        k_x [m per m/s]: foot placed further ahead when faster than desired.
    stance_torque_Nm : float
        Constant stance torque (negative does positive work).
    touchdown_angle_min_rad, touchdown_angle_max_rad : float
        Bounds of the commanded touchdown angle.
    """

    speed_gain_s: float = 0.05
    stance_torque_Nm: float = -1.5
    touchdown_angle_min_rad: float = math.radians(-10.0)
    touchdown_angle_max_rad: float = math.radians(30.0)

    def __post_init__(self) -> None:
        if self.speed_gain_s < 0.0:
            raise ValueError(f"speed_gain_s must be >= 0, got {self.speed_gain_s!r}")
        if not (-0.5 * math.pi < self.touchdown_angle_min_rad < self.touchdown_angle_max_rad
                < 0.5 * math.pi):
            raise ValueError("need -pi/2 < touchdown_angle_min_rad < touchdown_angle_max_rad "
                             "< pi/2")


class RaibertPolicy:
    """Neutral-point foot placement, fixed stance torque.

    Parameters
    ----------
    config : RaibertConfig
        Parameters.
    robot : RobotParams
        Robot estimate (L, masses, k for the nominal stance time).
    gravity_mps2 : float
        g (unused by the law itself; kept for the common policy constructor).
    """

    def __init__(self, config: RaibertConfig, robot: RobotParams, gravity_mps2: float) -> None:
        self.config = config
        self.robot = robot
        self.gravity = gravity_mps2
        if abs(config.stance_torque_Nm) > robot.torque_limit_Nm:
            raise ValueError("raibert.stance_torque_Nm exceeds the robot's torque limit")

    def decide(self, ctx: StrideContext) -> StrideDecision:
        """gamma_td from the neutral point with the stance time of the last stance."""
        cfg, robot = self.config, self.robot
        if ctx.stance is None:
            # half a period of the body on the leg spring: the spring-mass stance time
            stance_time = math.pi * math.sqrt(robot.body_mass_kg / robot.leg_stiffness_N_per_m)
        else:
            stance_time = ctx.stance.duration
        speed = float(center_of_mass(ctx.body, ctx.foot, robot)[2])
        offset = 0.5 * speed * stance_time + cfg.speed_gain_s * (speed - ctx.targets.speed_mps)
        ratio = min(max(offset / robot.leg_rest_length_m, -1.0), 1.0)
        gamma = min(max(math.asin(ratio), cfg.touchdown_angle_min_rad),
                    cfg.touchdown_angle_max_rad)
        return StrideDecision(gamma, cfg.stance_torque_Nm,
                              {"stance_time_used": stance_time, "foot_offset": offset})
