"""Classic Raibert foot-placement baseline with a fixed stance torque.

Raibert's speed controller places the foot at the neutral point ``xdot Ts / 2`` ahead of the
hip plus a correction ``k_x (xdot - xdot_des)``; the touchdown angle follows from the leg rest
length. A hip-only monopod has no thrust actuator, so the stance torque replaces the leg thrust of
Raibert's hopper: a nominal constant plus Raibert-style proportional height feedback on the
apex the current flight will reach (with zero gain it is the fixed-thrust variant, which on
its own lets the hop decay or grow until the robot falls). Same interface as
:class:`monopod_control.xmp.XmpPolicy`, for comparison runs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from monopod_control.decision import StrideContext, StrideDecision
from monopod_control.touchdown import apex_from_liftoff, center_of_mass
from monopod_msgs_py.ranges import bounded, check
from monopod_msgs_py.robot import RobotParams


@dataclass(frozen=True)
class RaibertConfig:
    """Raibert baseline parameters.

    Attributes
    ----------
    speed_gain_s : float
        k_x [m per m/s]: foot placed further ahead when faster than desired.
    stance_torque_Nm : float
        Nominal stance torque (negative does positive work).
    height_gain_Nm_per_m : float
        Added stance torque per metre of apex height above the desired one (positive: a
        hop that is too high gets less positive work).
    touchdown_angle_min_rad, touchdown_angle_max_rad : float
        Bounds of the commanded touchdown angle.
    """

    speed_gain_s: float = bounded(0.05, 0.0, 10.0, unit="s")
    stance_torque_Nm: float = bounded(-1.5, -1e5, 1e5, unit="N m")
    height_gain_Nm_per_m: float = bounded(30.0, 0.0, 1e5, unit="N m/m")
    touchdown_angle_min_rad: float = bounded(math.radians(-10.0), -0.5 * math.pi, 0.5 * math.pi,
                                             lo_open=True, hi_open=True, unit="rad")
    touchdown_angle_max_rad: float = bounded(math.radians(30.0), -0.5 * math.pi, 0.5 * math.pi,
                                             lo_open=True, hi_open=True, unit="rad")

    def __post_init__(self) -> None:
        check(self)
        if not self.touchdown_angle_min_rad < self.touchdown_angle_max_rad:
            raise ValueError("need touchdown_angle_min_rad < touchdown_angle_max_rad, got "
                             f"{self.touchdown_angle_min_rad!r}, {self.touchdown_angle_max_rad!r}")


class RaibertPolicy:
    """Neutral-point foot placement, fixed stance torque.

    Parameters
    ----------
    config : RaibertConfig
        Parameters.
    robot : RobotParams
        Robot estimate (L, masses, k for the nominal stance time).
    gravity_mps2 : float
        g.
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
        com = center_of_mass(ctx.body, ctx.foot, robot)
        speed = float(com[2])
        offset = 0.5 * speed * stance_time + cfg.speed_gain_s * (speed - ctx.targets.speed_mps)
        ratio = min(max(offset / robot.leg_rest_length_m, -1.0), 1.0)
        gamma = min(max(math.asin(ratio), cfg.touchdown_angle_min_rad),
                    cfg.touchdown_angle_max_rad)
        # height: the apex of this flight above the ground last touched (no prediction)
        ground = ctx.ground_points[-1] if ctx.ground_points else ctx.initial_ground
        apex_h, _ = apex_from_liftoff(com, robot, self.gravity)
        error = apex_h - ground.y - ctx.targets.clearance_m
        limit = robot.torque_limit_Nm
        tau = min(max(cfg.stance_torque_Nm + cfg.height_gain_Nm_per_m * error, -limit), limit)
        return StrideDecision(gamma, tau, {"stance_time_used": stance_time,
                                           "foot_offset": offset, "apex_error": error})
