"""The controller facade (docs/architecture.md): sensor ticks in, stride commands out.

It runs the body-state estimator on every tick, finds the touchdown and liftoff ticks from the
contact column (the contact rule the motor driver applies to the same samples), logs each
stance, measures each touchdown ground point (eqs 18-19), and at every liftoff tick asks the
stride policy (x-MP or the Raibert baseline) for the next stride's command. All per-tick work
is vectorised over a batch and every decision depends only on the logged arrays, so feeding
ticks one at a time or in batches gives bit-identical results.
"""
from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Protocol

import numpy as np

from monopod_control.decision import StrideContext, StridePolicy, Targets
from monopod_control.feasibility import GaitLimits, gait_limits
from monopod_control.estimator import BodyEstimator, EstimatorConfig
from monopod_control.raibert import RaibertConfig, RaibertPolicy
from monopod_control.stance_log import StanceLog, stance_rows
from monopod_control.touchdown import GroundPoint, ground_point
from monopod_control.xmp import XmpConfig, XmpPolicy
from monopod_msgs_py.contact_rule import ContactThresholds
from monopod_msgs_py.ranges import bounded, check, one_of
from monopod_msgs_py.robot import RobotParams
from monopod_msgs_py.samples import COL, StateEstimate, StrideCommand

# The stride policies by ``ControllerConfig.algorithm``. A new kind of controller is added in
# this file: its config class as a field of ControllerConfig (the scenario's
# ``controller.<kind>`` section, read by monopod_bringup.setups) and its entry here.
POLICIES: dict[str, Callable[[ControllerConfig, RobotParams, float], StridePolicy]] = {
    "xmp": lambda config, robot, g: XmpPolicy(config.xmp, robot, g),
    "raibert": lambda config, robot, g: RaibertPolicy(config.raibert, robot, g),
}
ALGORITHMS = tuple(POLICIES)
_LOG = logging.getLogger("monopod_control")
# Columns of the estimator output (see :class:`StateEstimator`).
EST_BODY, EST_FOOT, EST_FOOT_VEL, EST_CONTACT = slice(0, 4), slice(4, 8), slice(6, 8), 8
GROUND_POINTS_KEPT = 2   # eq 20 needs the last two touchdown points


class StateEstimator(Protocol):
    """What the facade needs from a body-state estimator (monopod_control.estimator)."""

    def update(self, ticks: np.ndarray) -> np.ndarray:
        """``(n, N_SENSOR_FIELDS)`` ticks -> ``(n, 9)``: body x, y, vx, vy, foot x, y, vx, vy
        (world frame) and in_contact (0/1) per tick."""


@dataclass(frozen=True)
class ControllerConfig:
    """Controller configuration.

    Attributes
    ----------
    algorithm : str
        ``"xmp"`` or ``"raibert"`` (baseline).
    xmp : XmpConfig
        x-MP parameters; also the targets in force for either policy. (The flight servo
        gains belong to the robot's motor driver: the scenario's ``driver`` section.)
    raibert : RaibertConfig
        Baseline parameters.
    estimator : EstimatorConfig or None
        Estimator settings (None: its defaults).
    initial_ground_height_m : float
        Height of the ground under the release point in the estimate's world frame, the
        touchdown reference of stride 1 (no touchdown has been measured yet).
    max_speed_step_mps, max_clearance_step_m : float
        A new target is approached by at most this much per stride: the equivalent model is
        identified around the current gait, and one stride's energy change is limited by the
        torque limit, so a step from 0.3 to 0.9 m/s in one stride would make the robot fall.
    min_foot_clearance_m : float
        The clearance must be at least leg length + this: a body apex lower than the leg is
        long leaves no room for the swinging foot, so no flight phase reaches it. With the
        speed bound of :mod:`monopod_control.feasibility` it makes the gait limits: initial
        targets beyond them are refused, later changes are clamped (both values logged).
    min_stance_s : float
        A contact shorter than this is a graze, not a stance (e.g. the foot clipping the rim
        of its own footprint while it swings forward after liftoff): its liftoff re-issues
        the pending command and neither its ground point nor its log is used.
    """

    algorithm: str = one_of("xmp", ALGORITHMS)
    xmp: XmpConfig = field(default_factory=XmpConfig)
    raibert: RaibertConfig = field(default_factory=RaibertConfig)
    estimator: EstimatorConfig | None = None
    initial_ground_height_m: float = bounded(0.0, -1e4, 1e4, unit="m")
    min_stance_s: float = bounded(0.015, 0.0, 1.0, unit="s")
    max_speed_step_mps: float = bounded(0.1, 0.0, 10.0, lo_open=True, unit="m/s")
    max_clearance_step_m: float = bounded(0.02, 0.0, 10.0, lo_open=True, unit="m")
    min_foot_clearance_m: float = bounded(0.01, 0.0, 10.0, unit="m")

    def __post_init__(self) -> None:
        check(self)


def make_policy(config: ControllerConfig, robot: RobotParams,
                gravity_mps2: float) -> StridePolicy:
    """The stride policy selected by ``config.algorithm`` (:data:`POLICIES`)."""
    return POLICIES[config.algorithm](config, robot, gravity_mps2)


class Controller:
    """Per-run controller state; build with :func:`make_controller`.

    Parameters
    ----------
    config : ControllerConfig
        Configuration.
    robot : RobotParams
        The controller's estimate of the robot.
    gravity_mps2 : float
        g.
    thresholds : ContactThresholds
        The contact rule shared with the motor driver.
    initial : StateEstimate
        Release state: body at apex (vy = 0) with the leg vertical at rest length, moving
        rigidly with the body.
    estimator : StateEstimator, optional
        Replaces the :class:`~monopod_control.estimator.BodyEstimator` (true-state debugging,
        tests).
    """

    def __init__(self, config: ControllerConfig, robot: RobotParams, gravity_mps2: float,
                 thresholds: ContactThresholds, initial: StateEstimate,
                 estimator: StateEstimator | None = None) -> None:
        self.config = config
        self.robot = robot
        self._gravity = gravity_mps2
        self._estimator = estimator if estimator is not None else BodyEstimator(
            robot, gravity_mps2, thresholds, initial, config.estimator)
        self._policy = make_policy(config, robot, gravity_mps2)
        self._targets = Targets(config.xmp.speed_target_mps, config.xmp.clearance_target_m)
        self.limits = self._limits_at(self._targets.clearance_m)
        problem = self.limits.check(self._targets.speed_mps, self._targets.clearance_m)
        if problem is not None:
            raise ValueError(problem)
        self._effective = self._targets         # the commanded targets within the gait limits
        self._active_targets = self._targets  # what the policy aims at, ramped toward them
        self.infeasible: list[dict[str, Any]] = []   # clamped target changes
        self._initial = initial
        self._initial_command: StrideCommand | None = None
        self._estimate = initial
        self._in_contact = bool(initial.in_contact)
        self._stride = 1                      # the stride whose flight is under way at t0
        self._ground_points: deque[GroundPoint] = deque(maxlen=GROUND_POINTS_KEPT)
        self._touchdown_point: GroundPoint | None = None   # of the stance under way
        self._last_command: StrideCommand | None = None
        self._grazes = 0
        self._stance_chunks: list[np.ndarray] = []
        self._foot_velocity_td = np.zeros(2)
        self._last_foot_velocity = np.array([initial.vx, initial.vy])
        self.stride_log: list[dict[str, Any]] = []

    @property
    def estimate(self) -> StateEstimate:
        """Latest body-state estimate."""
        return self._estimate

    @property
    def targets(self) -> Targets:
        """Objectives in force."""
        return self._targets

    @property
    def effective_targets(self) -> Targets:
        """The objectives within the gait limits (equal to :attr:`targets` when feasible)."""
        return self._effective

    def set_targets(self, speed_mps: float | None = None,
                    clearance_m: float | None = None) -> str | None:
        """Change the objectives; they apply from the next decision on.

        A change beyond the gait limits is clamped to the nearest reachable target, recorded
        in :attr:`infeasible` and logged once; the reason is returned (None: feasible).
        """
        changes = {k: v for k, v in (("speed_mps", speed_mps), ("clearance_m", clearance_m))
                   if v is not None}
        self._targets = replace(self._targets, **changes)
        if self._targets.clearance_m != self.limits.clearance_m:
            self.limits = self._limits_at(self._targets.clearance_m)
        problem = self.limits.check(self._targets.speed_mps, self._targets.clearance_m)
        self._effective = Targets(*self.limits.clamp(self._targets.speed_mps,
                                                     self._targets.clearance_m))
        if problem is not None:
            self.infeasible.append({
                "t": self._estimate.t, "reason": problem,
                "commanded": {"speed_mps": self._targets.speed_mps,
                              "clearance_m": self._targets.clearance_m},
                "effective": {"speed_mps": self._effective.speed_mps,
                              "clearance_m": self._effective.clearance_m}})
            _LOG.warning("infeasible target change at t = %.3f s: %s; using %.3f m/s, %.3f m",
                         self._estimate.t, problem, self._effective.speed_mps,
                         self._effective.clearance_m)
        return problem

    def _limits_at(self, clearance_m: float) -> GaitLimits:
        cfg = self.config
        return gait_limits(self.robot, self._gravity, clearance_m, cfg.xmp,
                           cfg.min_foot_clearance_m)

    def initial_command(self) -> StrideCommand:
        """Command of stride 1 at t0 from the release state (computed once)."""
        if self._initial_command is None:
            ini = self._initial
            body = np.array([ini.x, ini.y, ini.vx, ini.vy])
            foot = body - np.array([0.0, self.robot.leg_rest_length_m, 0.0, 0.0])
            self._initial_command = self._decide(1, ini.t, body, foot, None)
        return self._initial_command

    def process(self, ticks: np.ndarray) -> list[StrideCommand]:
        """Consume sensor ticks; return one command per liftoff tick among them."""
        ticks = np.atleast_2d(np.asarray(ticks, dtype=np.float64))
        if ticks.shape[0] == 0:
            return []
        est = np.asarray(self._estimator.update(ticks), dtype=np.float64)
        contact = est[:, EST_CONTACT] > 0.5
        previous = np.concatenate(([self._in_contact], contact[:-1]))
        switches = np.flatnonzero(contact != previous)
        commands = []
        start = 0
        for i in switches:
            if self._in_contact:                       # stance [start, i) ends at liftoff i
                self._stance_chunks.append(stance_rows(ticks[start:i], est[start:i]))
                commands.append(self._on_liftoff(ticks[i], est[i]))
            else:                                      # touchdown tick i
                self._on_touchdown(ticks[i], est[i],
                                   est[i - 1, EST_FOOT_VEL] if i > 0 else self._last_foot_velocity)
            self._in_contact = not self._in_contact
            start = i
        if self._in_contact:
            self._stance_chunks.append(stance_rows(ticks[start:], est[start:]))
        self._last_foot_velocity = est[-1, EST_FOOT_VEL].copy()
        last = est[-1]
        self._estimate = StateEstimate(float(ticks[-1, COL["t"]]), float(last[0]),
                                       float(last[1]), float(last[2]), float(last[3]),
                                       bool(contact[-1]))
        return commands

    def _on_touchdown(self, tick: np.ndarray, est: np.ndarray,
                      foot_velocity_before: np.ndarray) -> None:
        self._touchdown_point = ground_point(float(est[0]), float(est[1]),
                                             float(tick[COL["leg_length"]]),
                                             float(tick[COL["leg_angle"]]))   # eqs 18-19
        self._foot_velocity_td = np.array(foot_velocity_before, dtype=np.float64)
        self._stance_chunks = []

    def _on_liftoff(self, tick: np.ndarray, est: np.ndarray) -> StrideCommand:
        t = float(tick[COL["t"]])
        rows = np.vstack(self._stance_chunks)
        self._stance_chunks = []
        if self._touchdown_point is None:
            log = None                  # released in contact: no touchdown was measured
        else:
            log = StanceLog(rows, self._foot_velocity_td, t)
            if log.duration < self.config.min_stance_s and self._last_command is not None:
                self._grazes += 1
                self._touchdown_point = None
                return replace(self._last_command, t=t)
            self._ground_points.append(self._touchdown_point)
            self._touchdown_point = None
        self._stride += 1
        return self._decide(self._stride, t, est[EST_BODY].copy(), est[EST_FOOT].copy(), log)

    def _ramped_targets(self) -> Targets:
        """The active targets moved one bounded step toward the commanded ones."""
        def toward(now: float, goal: float, step: float) -> float:
            return now + min(step, max(-step, goal - now))
        cfg, now, goal = self.config, self._active_targets, self._effective
        return Targets(toward(now.speed_mps, goal.speed_mps, cfg.max_speed_step_mps),
                       toward(now.clearance_m, goal.clearance_m, cfg.max_clearance_step_m))

    def _decide(self, stride: int, t: float, body: np.ndarray, foot: np.ndarray,
                stance: StanceLog | None) -> StrideCommand:
        self._active_targets = self._ramped_targets()
        ctx = StrideContext(stride, t, body, foot, self._active_targets,
                            tuple(self._ground_points),
                            GroundPoint(self._initial.x, self.config.initial_ground_height_m),
                            stance, self._grazes)
        decision = self._policy.decide(ctx)
        measured = self._ground_points[-1] if stance is not None else None
        self.stride_log.append({
            "stride": stride, "t_decision": t, "algorithm": self.config.algorithm,
            "gamma_td": decision.touchdown_angle, "tau_s": decision.stance_torque,
            "speed_target": self._active_targets.speed_mps,
            "clearance_target": self._active_targets.clearance_m,
            "speed_command": self._targets.speed_mps,
            "clearance_command": self._targets.clearance_m,
            "speed_effective": self._effective.speed_mps,
            "clearance_effective": self._effective.clearance_m,
            "measured_td_x": measured.x if measured else float("nan"),
            "measured_td_y": measured.y if measured else float("nan"),
            "stance_duration": stance.duration if stance is not None else float("nan"),
            "grazes": self._grazes,
            **decision.log,
        })
        self._grazes = 0
        self._last_command = StrideCommand(t, stride, decision.touchdown_angle,
                                           decision.stance_torque)
        return self._last_command


def make_controller(config: ControllerConfig, robot: RobotParams, gravity_mps2: float,
                    thresholds: ContactThresholds, initial: StateEstimate,
                    estimator: StateEstimator | None = None) -> Controller:
    """Build the controller facade (docs/architecture.md)."""
    return Controller(config, robot, gravity_mps2, thresholds, initial, estimator)
