"""The controller's whole configuration as flat, typed ROS parameters.

The controller node is configured only through ROS parameters (it never reads a scenario: that
is the simulator's business). ``monopod launch`` builds a :class:`ControllerSetup` from the
scenario exactly as the headless runner does (:func:`monopod_bringup.setups.controller_setup`)
and writes :func:`to_parameters` into a params file; the node rebuilds the identical setup
with :func:`from_parameters`. Names are the dataclass fields joined by dots
(``robot.body_mass_kg``, ``controller.xmp.solver.max_iterations``); ``gravity_mps2``,
``robot.*``, ``sensors.*`` and ``thresholds.*`` are the robot-and-contact section every node
reads (:mod:`monopod_msgs_py.robot_section`). An optional float that is unset (``None``) is
stored as NaN, since ROS parameters have no null; derived thresholds are left out. Values are
checked by the one mechanism of :mod:`monopod_msgs_py.ranges` (``build``: types, then ranges).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from monopod_control.controller import Controller, ControllerConfig, make_controller
from monopod_control.estimator import SENSOR_MODEL, EstimatorConfig
from monopod_msgs_py.contact_rule import ContactThresholds
from monopod_msgs_py.ranges import GRAVITY_MPS2, RangeError, bounded_by, build, check, flatten
from monopod_msgs_py.robot import RobotParams
from monopod_msgs_py.robot_section import RobotSection
from monopod_msgs_py.samples import StateEstimate, TargetChange
from monopod_msgs_py.sensors import SensorNoise

Scalar = bool | int | float | str
CHANGE_KEYS = ("t_s", "speed_mps", "clearance_m")


@dataclass(frozen=True)
class ControllerSetup:
    """Everything :func:`~monopod_control.controller.make_controller` takes, plus the run's
    target changes.

    ``robot``, ``gravity_mps2``, ``sensors`` and ``thresholds`` are the robot-and-contact
    section every node reads (:class:`monopod_msgs_py.robot_section.RobotSection`, the same
    parameter keys); the estimator's measurement noise is ``sensors``
    (:data:`monopod_control.estimator.SENSOR_MODEL`), and ``sensors.rate_hz`` dates the
    target changes.
    """

    controller: ControllerConfig = field(
        default_factory=lambda: ControllerConfig(estimator=EstimatorConfig()))
    robot: RobotParams = field(default_factory=RobotParams)
    gravity_mps2: float = bounded_by(9.81, GRAVITY_MPS2)
    sensors: SensorNoise = field(default_factory=SensorNoise)
    thresholds: ContactThresholds | None = None
    initial: StateEstimate = field(
        default_factory=lambda: StateEstimate(0.0, 0.0, 0.32, 0.6, 0.0, False))
    target_changes: tuple[TargetChange, ...] = ()

    def __post_init__(self) -> None:
        check(self)
        estimator = self.controller.estimator
        for mine, theirs in SENSOR_MODEL.items():
            if estimator is not None and getattr(estimator, mine) != getattr(self.sensors, theirs):
                raise ValueError(f"controller.estimator.{mine}: the estimator's noise is the "
                                 f"sensor model, sensors.{theirs} = {getattr(self.sensors, theirs)!r}"
                                 f", got {getattr(estimator, mine)!r}")

    @property
    def section(self) -> RobotSection:
        """The robot-and-contact section of this setup."""
        return RobotSection(self.robot, self.gravity_mps2, self.sensors, self.thresholds)

    @property
    def contact_thresholds(self) -> ContactThresholds:
        """The contact rule in force (explicit, or derived as on every node)."""
        return self.section.contact_thresholds

    @property
    def sensor_rate_hz(self) -> float:
        """The sensor tick rate [Hz]."""
        return self.sensors.rate_hz

    def build(self) -> Controller:
        """A fresh controller of this setup."""
        return make_controller(self.controller, self.robot, self.gravity_mps2,
                               self.contact_thresholds, self.initial)


class TargetSchedule:
    """A setup's target changes by sensor tick: a change dated ``t_s`` applies before tick
    ``round(t_s * sensor_rate_hz)`` (the controller node's and the replay's rule).

    Parameters
    ----------
    setup : ControllerSetup
        Supplies the changes and the tick rate.
    """

    def __init__(self, setup: ControllerSetup) -> None:
        self._changes = sorted(setup.target_changes, key=lambda c: c.t_s)
        self.ticks: tuple[int, ...] = tuple(round(c.t_s * setup.sensor_rate_hz)
                                            for c in self._changes)
        self._next = 0

    def due(self, tick: int) -> list[TargetChange]:
        """The changes not yet returned that apply before tick ``tick``, in order."""
        start = self._next
        while self._next < len(self.ticks) and self.ticks[self._next] <= tick:
            self._next += 1
        return self._changes[start:self._next]


# The estimator's measurement noise: not parameters of their own (the sensors.* are).
_ESTIMATOR_SENSOR_KEYS = {f"controller.estimator.{mine}": f"sensors.{theirs}"
                          for mine, theirs in SENSOR_MODEL.items()}


def to_parameters(setup: ControllerSetup) -> dict[str, Scalar | list[float]]:
    """Flat parameter mapping of ``setup`` (target changes as three parallel float arrays;
    an unset optional float as NaN; the thresholds only when explicit)."""
    out: dict[str, Any] = {}
    for key, value in flatten(ControllerSetup, "", setup).items():
        if key == "target_changes" or key in _ESTIMATOR_SENSOR_KEYS:
            continue
        if value is None:
            if key.startswith("thresholds."):
                continue
            value = math.nan
        out[key] = float(value) if isinstance(value, float) else value
    if setup.target_changes:
        for key in CHANGE_KEYS:
            out[f"target_changes.{key}"] = [
                math.nan if getattr(c, key) is None else float(getattr(c, key))
                for c in setup.target_changes]
    return out


def from_parameters(values: Mapping[str, Any]) -> ControllerSetup:
    """Inverse of :func:`to_parameters`; RangeError naming the key if a value is invalid.

    ``target_changes.*`` and ``thresholds.*`` may be absent or None (no changes; the
    derived contact rule).
    """
    values = {**values, **{mine: values.get(theirs, getattr(SensorNoise(), theirs[8:]))
                           for mine, theirs in _ESTIMATOR_SENSOR_KEYS.items()}}
    values.pop("target_changes", None)
    setup = build(ControllerSetup, "", values)
    arrays = [list(values.get(f"target_changes.{k}") or []) for k in CHANGE_KEYS]
    if len({len(a) for a in arrays}) != 1:
        raise RangeError("target_changes", "t_s, speed_mps and clearance_m need equal lengths")
    try:
        changes = tuple(TargetChange(_number(t), *(None if math.isnan(v := _number(x)) else v
                                                   for x in rest))
                        for t, *rest in zip(*arrays))
    except RangeError as exc:
        raise exc.within("target_changes") from None
    return dataclasses.replace(setup, target_changes=changes)


def _number(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RangeError("target_changes", f"expected numbers, got {value!r}")
    return float(value)


def default_parameters() -> dict[str, Scalar]:
    """Parameter names and defaults of :class:`ControllerSetup`'s defaults."""
    return to_parameters(ControllerSetup())
