"""The controller facade (docs/architecture.md): sensor ticks in, stride commands out.

It runs the body-state estimator on every tick, finds the touchdown and liftoff ticks from the
contact column (the contact rule the motor driver applies to the same samples), logs each
stance, measures each touchdown ground point (eqs 18-19), and at every liftoff tick asks the
stride policy (x-MP or the Raibert baseline) for the next stride's command. All of that runs
as one compiled loop per batch (:mod:`monopod_control.tick_loop`, x-MP's decision included);
this facade turns its output into commands and records. Every decision depends only on the
logged arrays, so feeding ticks one at a time or in batches gives bit-identical results.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Protocol

import numpy as np

from monopod_control import tick_loop as loop
from monopod_control.decision import StrideContext, StridePolicy, Targets
from monopod_control.feasibility import GaitLimits, gait_limits
from monopod_control.estimator import N_OUTPUT, BodyEstimator, EstimatorConfig
from monopod_control.raibert import RaibertConfig, RaibertPolicy
from monopod_control.stance_log import N_COLUMNS, StanceLog
from monopod_control.touchdown import GroundPoint
from monopod_control.xmp import XmpConfig, XmpPolicy, log_dict
from monopod_msgs_py.contact_rule import ContactThresholds
from monopod_msgs_py.ranges import bounded, check, one_of
from monopod_msgs_py.robot import RobotParams
from monopod_msgs_py.samples import COL, N_SENSOR_FIELDS, StateEstimate, StrideCommand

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
EST_BODY, EST_FOOT = slice(0, 4), slice(4, 8)
STANCE_ROWS = 1024   # stance-log rows allocated at first (grown when a stance is longer)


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

    The per-tick work is one compiled call per batch (:mod:`monopod_control.tick_loop`); this
    class holds its flat state, turns its output into commands and log records, and serves a
    policy without a kernel (the Raibert baseline) at the loop's edge.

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
        self.infeasible: list[dict[str, Any]] = []   # clamped target changes
        self._initial = initial
        self._initial_command: StrideCommand | None = None
        self._initial_ground = GroundPoint(initial.x, config.initial_ground_height_m)
        cs = np.zeros(loop.N_STATE)
        cs[loop.C_IN_CONTACT] = bool(initial.in_contact)
        cs[loop.C_STRIDE] = 1                      # the stride whose flight is under way at t0
        cs[loop.C_LAST_FV_X], cs[loop.C_LAST_FV_Y] = initial.vx, initial.vy
        # what the policy aims at, ramped toward the effective targets
        cs[loop.C_ACTIVE_SPEED] = self._targets.speed_mps
        cs[loop.C_ACTIVE_CLEARANCE] = self._targets.clearance_m
        self._state = cs
        self._write_targets()
        kernel_policy = isinstance(self._policy, XmpPolicy)
        self._constants = np.array([config.min_stance_s, config.max_speed_step_mps,
                                    config.max_clearance_step_m, initial.x,
                                    config.initial_ground_height_m, kernel_policy],
                                   dtype=np.float64)
        if kernel_policy:
            self._policy_state, self._policy_params = self._policy.state, self._policy.params
        else:
            self._policy_state = self._policy_params = np.zeros(0)
        self._log_row = np.zeros(loop.N_LOG_ROW)
        self._stance = np.empty((STANCE_ROWS, N_COLUMNS))
        self._est = np.empty((0, N_OUTPUT))
        self._estimator_kernel = (self._estimator.kernel_arguments()
                                  if isinstance(self._estimator, BodyEstimator) else None)
        self._stride_log: list[dict[str, Any]] = []
        self._kernel_rows: list[np.ndarray] = []   # x-MP log rows not yet made dicts

    @property
    def estimate(self) -> StateEstimate:
        """Latest body-state estimate."""
        cs = self._state
        if not cs[loop.C_HAS_ESTIMATE]:
            return self._initial
        t, x, y, vx, vy, contact = cs[loop.C_EST_T:loop.C_EST_CONTACT + 1].tolist()
        return StateEstimate(t, x, y, vx, vy, contact > 0.5)

    @property
    def targets(self) -> Targets:
        """Objectives in force."""
        return self._targets

    @property
    def effective_targets(self) -> Targets:
        """The objectives within the gait limits (equal to :attr:`targets` when feasible)."""
        return self._effective

    @property
    def stride_log(self) -> list[dict[str, Any]]:
        """One record per decided stride (the facade's fields, then the policy's log)."""
        if self._kernel_rows:
            for row in self._kernel_rows:
                self._stride_log.append(self._record(row, log_dict(row[loop.N_RECORD:])))
            self._kernel_rows = []
        return self._stride_log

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
        self._write_targets()
        if problem is not None:
            t = self.estimate.t
            self.infeasible.append({
                "t": t, "reason": problem,
                "commanded": {"speed_mps": self._targets.speed_mps,
                              "clearance_m": self._targets.clearance_m},
                "effective": {"speed_mps": self._effective.speed_mps,
                              "clearance_m": self._effective.clearance_m}})
            _LOG.warning("infeasible target change at t = %.3f s: %s; using %.3f m/s, %.3f m",
                         t, problem, self._effective.speed_mps, self._effective.clearance_m)
        return problem

    def _write_targets(self) -> None:
        cs = self._state
        cs[loop.C_COMMANDED_SPEED] = self._targets.speed_mps
        cs[loop.C_COMMANDED_CLEARANCE] = self._targets.clearance_m
        cs[loop.C_EFFECTIVE_SPEED] = self._effective.speed_mps
        cs[loop.C_EFFECTIVE_CLEARANCE] = self._effective.clearance_m

    def _limits_at(self, clearance_m: float) -> GaitLimits:
        cfg = self.config
        return gait_limits(self.robot, self._gravity, clearance_m, cfg.xmp,
                           cfg.min_foot_clearance_m)

    def initial_command(self) -> StrideCommand:
        """Command of stride 1 at t0 from the release state (computed once)."""
        if self._initial_command is None:
            ini = self._initial
            body = np.array([ini.x, ini.y, ini.vx, ini.vy], dtype=np.float64)
            foot = body - np.array([0.0, self.robot.leg_rest_length_m, 0.0, 0.0])
            event = loop.decide(self._state, self._constants, self._policy_state,
                                self._policy_params, 1.0, float(ini.t), body, foot,
                                self._stance[:0], False, self._log_row)
            self._initial_command = self._command(event, float(ini.t), body, foot)
        return self._initial_command

    def process(self, ticks: np.ndarray) -> list[StrideCommand]:
        """Consume sensor ticks; return one command per liftoff tick among them."""
        ticks = np.ascontiguousarray(np.atleast_2d(ticks), dtype=np.float64)
        n = ticks.shape[0]
        if n == 0:
            return []
        cs = self._state
        needed = int(cs[loop.C_STANCE_N]) + n
        if needed > self._stance.shape[0]:
            grown = np.empty((max(needed, 2 * self._stance.shape[0]), N_COLUMNS))
            grown[:self._stance.shape[0]] = self._stance
            self._stance = grown
        args = (cs, self._constants, self._stance, self._policy_state, self._policy_params,
                self._log_row)
        kernel = self._estimator_kernel
        if kernel is not None:
            if ticks.shape[1] != N_SENSOR_FIELDS:
                raise ValueError(f"ticks must have {N_SENSOR_FIELDS} columns, got "
                                 f"{ticks.shape}")
            if self._est.shape[0] < n:
                self._est = np.empty((max(n, 2 * self._est.shape[0]), N_OUTPUT))
            est = self._est[:n]
        else:
            est = np.ascontiguousarray(self._estimator.update(ticks), dtype=np.float64)
        commands = []
        start = 0
        while start < n:
            if kernel is not None:
                start, event = loop.process(ticks, *kernel, est, start, *args)
            else:
                start, event = loop.walk(ticks, est, start, *args)
            if event == loop.END:
                break
            i = int(cs[loop.C_DECISION_TICK])
            commands.append(self._command(event, float(ticks[i, COL["t"]]), est[i, EST_BODY],
                                          est[i, EST_FOOT]))
        return commands

    def _command(self, event: int, t: float, body: np.ndarray,
                 foot: np.ndarray) -> StrideCommand:
        """The command the loop's ``event`` at ``t`` calls for (deciding here for a Python
        policy, from the decision tick's body and foot estimates)."""
        cs = self._state
        if event == loop.DECIDE_IN_PYTHON:
            self._decide_here(t, body, foot)
        elif event == loop.DECIDED:
            self._kernel_rows.append(self._log_row.copy())
        t, stride, gamma, tau = cs[loop.C_CMD_T:loop.C_CMD_TAU + 1].tolist()
        return StrideCommand(t, int(stride), gamma, tau)

    def _decide_here(self, t: float, body: np.ndarray, foot: np.ndarray) -> None:
        """The decision the loop left to the (Python) policy, recorded like the kernel's."""
        cs = self._state
        has_stance = bool(cs[loop.C_HAS_STANCE])
        stride = int(cs[loop.C_STRIDE])
        stance = None
        if has_stance:
            rows = self._stance[:int(cs[loop.C_STANCE_N])].copy()
            stance = StanceLog(rows, cs[loop.C_FV_TD_X:loop.C_FV_TD_Y + 1].copy(), t)
        n_points = int(cs[loop.C_N_POINTS])
        points = tuple(GroundPoint(*cs[loop.C_P0_X + 2 * j:loop.C_P0_X + 2 * j + 2].tolist())
                       for j in range(n_points))
        targets = Targets(cs[loop.C_ACTIVE_SPEED].item(), cs[loop.C_ACTIVE_CLEARANCE].item())
        ctx = StrideContext(stride, t, body.copy(), foot.copy(), targets, points,
                            self._initial_ground, stance, int(cs[loop.C_GRAZES]))
        decision = self._policy.decide(ctx)
        loop.record_decision(cs, float(stride), t, float(decision.touchdown_angle),
                             float(decision.stance_torque), has_stance, self._log_row)
        self.stride_log.append(self._record(self._log_row, decision.log))

    def _record(self, row: np.ndarray, decision_log: dict[str, Any]) -> dict[str, Any]:
        """A stride's log record from its row (:data:`tick_loop.RECORD_FIELDS`) and the
        policy's log."""
        (stride, t, gamma, tau, speed_target, clearance_target, speed_command,
         clearance_command, speed_effective, clearance_effective, measured_x, measured_y,
         stance_duration, grazes) = row[:loop.N_RECORD].tolist()
        return {
            "stride": int(stride), "t_decision": t, "algorithm": self.config.algorithm,
            "gamma_td": gamma, "tau_s": tau,
            "speed_target": speed_target, "clearance_target": clearance_target,
            "speed_command": speed_command, "clearance_command": clearance_command,
            "speed_effective": speed_effective, "clearance_effective": clearance_effective,
            "measured_td_x": measured_x, "measured_td_y": measured_y,
            "stance_duration": stance_duration, "grazes": int(grazes),
            **decision_log,
        }


def make_controller(config: ControllerConfig, robot: RobotParams, gravity_mps2: float,
                    thresholds: ContactThresholds, initial: StateEstimate,
                    estimator: StateEstimator | None = None) -> Controller:
    """Build the controller facade (docs/architecture.md)."""
    return Controller(config, robot, gravity_mps2, thresholds, initial, estimator)
