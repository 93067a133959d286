"""Accepted ranges of configuration values, declared next to the dataclass fields they check.

One mechanism for every configuration dataclass (robot, sensors, driver, contact rule, the
simulator's physics, scenario and terrain, the controller and its estimator, the time base)
and every node parameter: a field declared with :func:`bounded` (numbers) or :func:`one_of`
(strings) carries its :class:`Range` / :class:`Choice` in the field's metadata, and the class's
``__post_init__`` calls :func:`check`, which raises :class:`RangeError` naming the first field
out of range and the accepted range::

    body_mass_kg: must be in (0, 1000] kg, got -4.0

A caller that knows the section prefixes the key (``robot.body_mass_kg: ...``; see
``monopod_sim.scenario.build_dataclass`` and ``monopod_control.params``). NaN is never
accepted, and infinity only where a range has no upper bound on that side (none does here).

The bounds are wide: they catch values no real robot or body has (gravity 1e6 m/s^2, a
negative stance limit, NaN noise) before a run starts, not plausible-but-unusual ones.
"""
from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass
from typing import Any, Mapping

RANGE_KEY = "monopod_range"
"""Key of a field's :class:`Range` in ``dataclasses.Field.metadata``."""
INT64_MAX = 2**63 - 1
"""Largest integer a ROS parameter (int64) carries; the upper bound of seeds."""


@dataclass(frozen=True)
class Range:
    """An interval of accepted values: ``lo <= v <= hi`` (or ``<`` where open).

    Attributes
    ----------
    lo, hi : float or None
        Bounds (None: unbounded on that side, but never infinite values).
    lo_open, hi_open : bool
        Whether the bound itself is excluded.
    unit : str
        Unit for the message (``"m/s^2"``).
    """

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""

    def contains(self, value: float) -> bool:
        """Whether ``value`` is accepted (finite, and within the bounds)."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        if isinstance(value, float) and not math.isfinite(value):
            return False
        if self.lo is not None and not (value > self.lo if self.lo_open else value >= self.lo):
            return False
        return self.hi is None or (value < self.hi if self.hi_open else value <= self.hi)

    def describe(self) -> str:
        """``in (0, 1000] kg``, ``>= 0 N``, ..."""
        unit = f" {self.unit}" if self.unit else ""
        lo, hi = _number(self.lo), _number(self.hi)
        if self.lo is not None and self.hi is not None:
            return (f"in {'(' if self.lo_open else '['}{lo}, {hi}"
                    f"{')' if self.hi_open else ']'}{unit}")
        if self.lo is not None:
            return f"{'>' if self.lo_open else '>='} {lo}{unit}"
        if self.hi is not None:
            return f"{'<' if self.hi_open else '<='} {hi}{unit}"
        return "a finite number"


@dataclass(frozen=True)
class Choice:
    """A set of accepted strings (``algorithm``, ``bias_mode``), checked like a :class:`Range`."""

    options: tuple[str, ...]

    def contains(self, value: Any) -> bool:
        """Whether ``value`` is one of the options."""
        return isinstance(value, str) and value in self.options

    def describe(self) -> str:
        """``one of xmp, raibert``."""
        return "one of " + ", ".join(self.options)


def _number(value: float | None) -> str:
    # Integers in full (a seed's bound), floats short.
    if value is None:
        return ""
    return str(value) if isinstance(value, int) else f"{value:g}"


class RangeError(ValueError):
    """A field out of its :class:`Range`; ``key`` names the field, ``reason`` says why."""

    def __init__(self, key: str, reason: str) -> None:
        super().__init__(f"{key}: {reason}")
        self.key = key
        self.reason = reason

    def within(self, prefix: str) -> "RangeError":
        """The same error with its key inside section ``prefix`` (``robot`` -> ``robot.x``)."""
        return RangeError(f"{prefix}.{self.key}" if prefix else self.key, self.reason)


def bounded(default: Any, lo: float | None = None, hi: float | None = None, *,
            lo_open: bool = False, hi_open: bool = False, unit: str = "") -> Any:
    """A dataclass field with a default and an accepted :class:`Range`."""
    return dataclasses.field(default=default, metadata={
        RANGE_KEY: Range(lo, hi, lo_open, hi_open, unit)})


def bounded_by(default: Any, accepted: Range) -> Any:
    """A dataclass field with a default and an existing :class:`Range` (shared bounds)."""
    return dataclasses.field(default=default, metadata={RANGE_KEY: accepted})


def one_of(default: str, options: tuple[str, ...]) -> Any:
    """A string dataclass field with a default and its accepted :class:`Choice`."""
    return dataclasses.field(default=default, metadata={RANGE_KEY: Choice(tuple(options))})


def range_of(cls: type, name: str) -> Range | None:
    """The :class:`Range` declared for field ``name`` of dataclass ``cls`` (None if none)."""
    return next((f.metadata.get(RANGE_KEY) for f in dataclasses.fields(cls) if f.name == name),
                None)


KIND_NAMES = {bool: "a boolean (true/false)", int: "an integer", float: "a number",
              str: "a string"}
"""How a value of each type is named in messages (``expected a number, got 'banana'``)."""


def coerce(key: str, value: Any, kind: type) -> Any:
    """``value`` as a ``kind`` (``bool``, ``int``, ``float``: integers accepted, ``str``).

    The type half of the one validation mechanism (the range half is :func:`check`), for
    values that come untyped (ROS parameters, YAML): ``'banana'`` or ``'four'`` where a number
    belongs, ``'false'`` where a boolean belongs, are refused, never converted.

    Raises
    ------
    RangeError
        ``gravity_mps2: expected a number, got 'banana'``.
    """
    if kind is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    elif kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    else:
        ok = isinstance(value, kind)
    if not ok:
        raise RangeError(key, f"expected {KIND_NAMES.get(kind, kind.__name__)}, got {value!r}")
    return float(value) if kind is float else value


def check_value(key: str, value: Any, accepted: Range | Choice) -> None:
    """Raise :class:`RangeError` if ``value`` is outside ``accepted``."""
    if not accepted.contains(value):
        raise RangeError(key, f"must be {accepted.describe()}, got {value!r}")


def check(obj: Any) -> None:
    """Check every :func:`bounded` field of dataclass instance ``obj`` (None = unset, allowed).

    Raises
    ------
    RangeError
        For the first field out of its range, in declaration order.
    """
    for f in dataclasses.fields(obj):
        accepted = f.metadata.get(RANGE_KEY)
        value = getattr(obj, f.name)
        if accepted is not None and value is not None:
            check_value(f.name, value, accepted)


def _field_kinds(cls: type) -> dict[str, tuple[type, bool]]:
    """Field name -> (base type, optional) from the resolved annotations of ``cls``."""
    kinds = {}
    for name, hint in typing.get_type_hints(cls).items():
        args = typing.get_args(hint)
        optional = type(None) in args
        base = next(a for a in args if a is not type(None)) if optional else hint
        kinds[name] = (base, optional)
    return kinds


def flatten(cls: type, prefix: str, values: Any = None) -> dict[str, Any]:
    """Flat ``{prefix + field: value}`` of a config dataclass (nested ones dotted), from the
    instance ``values`` (None: no values, every one None)."""
    out: dict[str, Any] = {}
    kinds = _field_kinds(cls)
    for f in dataclasses.fields(cls):
        base, _ = kinds[f.name]
        value = None if values is None else getattr(values, f.name)
        if dataclasses.is_dataclass(base):
            out.update(flatten(base, f"{prefix}{f.name}.", value))
        else:
            out[f"{prefix}{f.name}"] = value
    return out


def _unset(value: Any) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def build(cls: type, prefix: str, values: Mapping[str, Any]) -> Any:
    """An instance of config dataclass ``cls`` from flat parameter ``values`` (keys
    ``prefix + field``; a missing or None value keeps the field's default; NaN is None for
    an optional float, and an optional nested section none of whose keys is set is None),
    each value checked for its type here (:func:`coerce`) and its range by the class.

    Raises
    ------
    RangeError
        ``robot.body_mass_kg: expected a number, got 'four'``, ``gravity_mps2: must be in
        (0, 30] m/s^2, got 1000000.0``; a cross-field rule of the class as
        ``<section>: <its message>``.
    """
    kinds = _field_kinds(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        base, optional = kinds[f.name]
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(base):
            leaves = [values.get(k) for k in flatten(base, f"{key}.")]
            if optional and all(_unset(v) for v in leaves):
                kwargs[f.name] = None          # an optional section given by none of its keys
            else:
                kwargs[f.name] = build(base, f"{key}.", values)
            continue
        value = values.get(key)
        if value is None:
            continue
        if optional and isinstance(value, float) and math.isnan(value):
            kwargs[f.name] = None
        else:
            kwargs[f.name] = coerce(key, value, base)
    try:
        return cls(**kwargs)
    except RangeError as exc:
        raise exc.within(prefix.rstrip(".")) from None
    except (TypeError, ValueError) as exc:
        raise RangeError(prefix.rstrip(".") or cls.__name__, str(exc)) from None


GRAVITY_MPS2 = Range(0.0, 30.0, lo_open=True, unit="m/s^2")
"""Gravity of a body the robot may hop on: above zero, up to beyond Jupiter's 24.8 m/s^2.
Shared by the simulator (scenario ``gravity``) and the controller (``gravity_mps2``)."""
