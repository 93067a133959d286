"""The controller's whole configuration as flat, typed ROS parameters.

The controller node is configured only through ROS parameters (it never reads a scenario: that
is the simulator's business). ``monopod launch`` builds a :class:`ControllerSetup` from the
scenario exactly as the headless runner does (:func:`monopod_bringup.setups.controller_setup`)
and writes :func:`to_parameters` into a params file; the node rebuilds the identical setup
with :func:`from_parameters`. Names are the dataclass fields joined by dots
(``robot.body_mass_kg``, ``controller.xmp.solver.max_iterations``). An optional float that is
unset (``None``) is stored as NaN, since ROS parameters have no null.
"""
from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any, Mapping

from monopod_control.controller import Controller, ControllerConfig, make_controller
from monopod_control.estimator import EstimatorConfig
from monopod_msgs_py.contact_rule import ContactThresholds
from monopod_msgs_py.robot import RobotParams
from monopod_msgs_py.samples import StateEstimate, TargetChange
from monopod_msgs_py.topics import SENSOR_RATE_HZ

Scalar = bool | int | float | str
CHANGE_KEYS = ("t_s", "speed_mps", "clearance_m")


@dataclass(frozen=True)
class ControllerSetup:
    """Everything :func:`~monopod_control.controller.make_controller` takes, plus the run's
    target changes and the sensor tick rate that dates them."""

    controller: ControllerConfig = field(
        default_factory=lambda: ControllerConfig(estimator=EstimatorConfig()))
    robot: RobotParams = field(default_factory=RobotParams)
    gravity_mps2: float = 9.81
    thresholds: ContactThresholds = field(default_factory=ContactThresholds)
    initial: StateEstimate = field(
        default_factory=lambda: StateEstimate(0.0, 0.0, 0.32, 0.6, 0.0, False))
    sensor_rate_hz: float = SENSOR_RATE_HZ
    target_changes: tuple[TargetChange, ...] = ()

    def build(self) -> Controller:
        """A fresh controller of this setup."""
        return make_controller(self.controller, self.robot, self.gravity_mps2, self.thresholds,
                               self.initial)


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


def _field_kinds(cls: type) -> dict[str, tuple[type, bool]]:
    """Field name -> (base type, optional) from the resolved annotations of ``cls``."""
    kinds = {}
    for name, hint in typing.get_type_hints(cls).items():
        args = typing.get_args(hint)
        optional = isinstance(hint, types.UnionType) and type(None) in args
        base = next(a for a in args if a is not type(None)) if optional else hint
        kinds[name] = (base, optional)
    return kinds


def _flatten(obj: Any, prefix: str, out: dict[str, Scalar]) -> None:
    kinds = _field_kinds(type(obj))
    for f in dataclasses.fields(obj):
        base, optional = kinds[f.name]
        value = getattr(obj, f.name)
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(base):
            _flatten(value if value is not None else base(), f"{key}.", out)
        elif base is float:
            out[key] = math.nan if value is None else float(value)
        elif base in (bool, int, str):
            out[key] = base(value)


def _build(cls: type, prefix: str, values: Mapping[str, Any]) -> Any:
    kinds = _field_kinds(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        base, optional = kinds[f.name]
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(base):
            kwargs[f.name] = _build(base, f"{key}.", values)
        elif base in (bool, int, float, str):
            value = values[key]
            kwargs[f.name] = None if optional and isinstance(value, float) and math.isnan(value) \
                else base(value)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{prefix.rstrip('.')}: {exc}") from None


def to_parameters(setup: ControllerSetup) -> dict[str, Scalar | list[float]]:
    """Flat parameter mapping of ``setup`` (target changes as three parallel float arrays)."""
    out: dict[str, Any] = {}
    _flatten(dataclasses.replace(setup, target_changes=()), "", out)
    if setup.target_changes:
        for key in CHANGE_KEYS:
            out[f"target_changes.{key}"] = [
                math.nan if getattr(c, key) is None else float(getattr(c, key))
                for c in setup.target_changes]
    return out


def from_parameters(values: Mapping[str, Any]) -> ControllerSetup:
    """Inverse of :func:`to_parameters`; ValueError naming the section if a value is invalid.

    ``target_changes.*`` may be absent or None (no changes).
    """
    setup = _build(ControllerSetup, "", values)
    arrays = [list(values.get(f"target_changes.{k}") or []) for k in CHANGE_KEYS]
    if len({len(a) for a in arrays}) != 1:
        raise ValueError("target_changes: t_s, speed_mps and clearance_m need equal lengths")
    changes = tuple(TargetChange(float(t), *(None if math.isnan(v) else float(v) for v in sc))
                    for t, *sc in zip(*arrays))
    return dataclasses.replace(setup, target_changes=changes)


def default_parameters() -> dict[str, Scalar]:
    """Parameter names and defaults of :class:`ControllerSetup`'s defaults."""
    return to_parameters(ControllerSetup())
