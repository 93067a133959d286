"""Scenario files: one YAML document fixes a whole run.

A scenario names the robot, contact model, terrain and soil, gravity, initial conditions, the
motor driver, sensors, integrator, the controller and its commands, the duration and the seed.
Every key is checked: an unknown key or a bad value raises :class:`ScenarioError` naming it
(``terrain.soil.k_g: must be > 0``). The paper's scenarios ship as presets
(:func:`preset_names`); anywhere a scenario file is accepted, a preset name is too.

The ``controller`` section is kept as a mapping here (the simulator must not import the
controller package) and validated where the controller is set up
(:func:`monopod_bringup.setups.controller_config`). Terrain kinds come from the registry
:data:`monopod_sim.terrain.KINDS`.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from monopod_msgs_py import yaml12
from monopod_msgs_py.contact_rule import ContactThresholds
from monopod_msgs_py.driver import DriverParams
from monopod_msgs_py.ranges import INT64_MAX, RangeError, bounded, check
from monopod_msgs_py.robot import RobotParams
from monopod_msgs_py.robot_section import RobotSection
from monopod_msgs_py.samples import TargetChange
from monopod_msgs_py.sensors import SensorNoise
from monopod_sim import terrain as terrain_mod
from monopod_sim.params import (SOIL_PRESETS, ContactModel, IntegratorParams, PlantParams, Soil,
                                resolve_gravity)
from monopod_sim.plant import InitialState, Plant
from monopod_sim.terrain import TerrainSpec

PRESET_PACKAGE = "monopod_sim.scenarios"
MAX_DURATION_S = 3600.0
"""Longest run a scenario may ask for [s]. The headless runner keeps every tick's ground truth
and sensor row in memory (~0.3 MB per simulated second at 1 kHz), so an hour is ~1 GB
(decimated, ``truth_every`` / ``record_sensors``, far less); a longer bound needs a runner
that streams to disk."""


class ScenarioError(ValueError):
    """A scenario that cannot be run; the message names the offending key."""


def key_name(key: Any, limit: int = 60) -> str:
    """A key of a file as a message shows it: as written if short and printable, else
    :func:`_show` (a key with a line break in it must not break the one-line message)."""
    return key if isinstance(key, str) and key.isprintable() and len(key) <= limit \
        else _show(key, limit)


def _show(value: Any, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters: a message stays one short line whatever
    a file holds (a 50 MB string, a list of a million items)."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


@dataclass(frozen=True)
class Scenario:
    """A complete, validated run description."""

    name: str = "custom"
    description: str = ""
    gravity: float | str = "earth"
    robot: RobotParams = field(default_factory=RobotParams)
    contact: ContactModel = field(default_factory=ContactModel)
    terrain: TerrainSpec = field(default_factory=TerrainSpec)
    initial: InitialState = field(default_factory=InitialState)
    driver: DriverParams = field(default_factory=DriverParams)
    thresholds: ContactThresholds | None = None
    sensors: SensorNoise = field(default_factory=SensorNoise)
    integrator: IntegratorParams = field(default_factory=IntegratorParams)
    controller: dict = field(default_factory=lambda: {"kind": "xmp"})
    commands: tuple[TargetChange, ...] = ()
    duration_s: float = bounded(30.0, 0.0, MAX_DURATION_S, lo_open=True, unit="s")
    seed: int = bounded(0, 0, INT64_MAX)

    def __post_init__(self) -> None:
        # Also on replace(): `--duration` and sweep overrides are checked like the file.
        try:
            check(self)
            resolve_gravity(self.gravity)
        except OverflowError:              # resolve_gravity's float() of a 400-digit integer
            raise ScenarioError("gravity: expected a body name or a number [m/s^2], got an "
                                "integer too large for a float") from None
        except ValueError as exc:          # RangeError, or an unknown body
            text = str(exc)
            raise ScenarioError(text if len(text) <= 300 else text[:297] + "...") from None

    @property
    def gravity_mps2(self) -> float:
        """Gravity [m/s^2]."""
        return resolve_gravity(self.gravity)

    @property
    def contact_thresholds(self) -> ContactThresholds:
        """The contact rule of the motor driver and the controller: the scenario's
        ``thresholds`` section, or (none given) the rule scaled to the robot's weight and
        force-sensor noise (:meth:`ContactThresholds.for_robot`)."""
        return self.robot_section.contact_thresholds

    @property
    def robot_section(self) -> RobotSection:
        """The robot-and-contact section every node of this run reads."""
        return RobotSection(self.robot, self.gravity_mps2, self.sensors, self.thresholds)

    def plant_params(self) -> PlantParams:
        """The plant's parameters."""
        return PlantParams(self.robot, self.gravity_mps2, self.contact, self.driver,
                           self.contact_thresholds, self.sensors, self.integrator)

    def build_terrain(self) -> terrain_mod.Terrain:
        """A fresh terrain (no impacts yet)."""
        spec = self.terrain
        try:
            return terrain_mod.KINDS[spec.kind].build(spec, _soil, self.contact.cell_size_m)
        except ValueError as exc:
            if isinstance(exc, ScenarioError):
                raise
            raise ScenarioError(f"terrain: {exc}") from None

    def to_dict(self) -> dict:
        """Plain mapping that :func:`from_dict` turns back into an equal scenario."""
        out = dataclasses.asdict(self)
        out["commands"] = [dataclasses.asdict(c) for c in self.commands]
        return out

    def to_yaml(self) -> str:
        """YAML text of :meth:`to_dict`."""
        return yaml.safe_dump(self.to_dict(), sort_keys=False)

    def replace(self, **changes: Any) -> "Scenario":
        """A copy with top-level fields replaced."""
        return dataclasses.replace(self, **changes)


def _soil(value: Any, where: str) -> Soil:
    if isinstance(value, str):
        if value not in SOIL_PRESETS:
            raise ScenarioError(f"{where}: unknown soil {_show(value)}; known: "
                                + ", ".join(SOIL_PRESETS))
        return SOIL_PRESETS[value]
    if isinstance(value, Soil):
        return value
    return build_dataclass(Soil, value, where)


def _coerce(value: Any, annotation: str, where: str) -> Any:
    """Check one scalar against the dataclass field's annotation."""
    if annotation in ("float", "float | None"):
        if value is None and annotation.endswith("None"):
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{where}: expected a number, got {_show(value)}")
        try:
            return float(value)
        except OverflowError:               # an integer of 400 digits
            raise ScenarioError(f"{where}: expected a number, got an integer too large for "
                                f"a float ({_show(value)})") from None
    if annotation == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{where}: expected an integer, got {_show(value)}")
        return value
    if annotation == "str":
        if not isinstance(value, str):
            raise ScenarioError(f"{where}: expected a string, got {_show(value)}")
        return value
    return value


def build_dataclass(cls: type, data: Any, where: str) -> Any:
    """Instantiate dataclass ``cls`` from a mapping, naming any bad key."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}: expected a mapping, got {_show(data)}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields), key=str)
    if unknown:
        raise ScenarioError(f"{where}.{key_name(unknown[0])}: unknown key; allowed: "
                            + ", ".join(fields))
    kwargs = {k: _coerce(v, str(fields[k].type), f"{where}.{k}") for k, v in data.items()}
    try:
        return cls(**kwargs)
    except RangeError as exc:
        raise ScenarioError(str(exc.within(where))) from None
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def from_dict(data: Any) -> Scenario:
    """Validate a mapping (parsed YAML) into a :class:`Scenario`."""
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario: expected a mapping at the top level, got {type(data).__name__}")
    top = {f.name for f in dataclasses.fields(Scenario)}
    unknown = sorted(set(data) - top, key=str)
    if unknown:
        raise ScenarioError(f"{key_name(unknown[0])}: unknown key; allowed: "
                            f"{', '.join(sorted(top))}")
    sections = {"robot": RobotParams, "contact": ContactModel, "initial": InitialState,
                "driver": DriverParams, "thresholds": ContactThresholds,
                "sensors": SensorNoise, "integrator": IntegratorParams,
                "terrain": TerrainSpec}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key == "thresholds" and value is None:
            kwargs[key] = None            # derived from the robot (Scenario.contact_thresholds)
        elif key in sections:
            kwargs[key] = build_dataclass(sections[key], value, key)
        elif key == "commands":
            if not isinstance(value, list):
                raise ScenarioError(f"commands: expected a list, got {_show(value)}")
            kwargs[key] = tuple(build_dataclass(TargetChange, c, f"commands[{i}]")
                                for i, c in enumerate(value))
        elif key == "controller":
            if not isinstance(value, dict):
                raise ScenarioError(f"controller: expected a mapping, got {_show(value)}")
            kwargs[key] = dict(value)
        elif key == "gravity":
            kwargs[key] = value           # checked by Scenario.__post_init__
        else:
            kwargs[key] = _coerce(value, str(next(f.type for f in dataclasses.fields(Scenario)
                                                  if f.name == key)), key)
    scenario = Scenario(**kwargs)
    _check(scenario)
    return scenario


def _check(sc: Scenario) -> None:
    spec = sc.terrain
    if spec.kind not in terrain_mod.KINDS:
        raise ScenarioError(f"terrain.kind: unknown terrain {_show(spec.kind)}; known: "
                            + ", ".join(terrain_mod.KINDS))
    for key in terrain_mod.KINDS[spec.kind].required:
        if not getattr(spec, key):
            raise ScenarioError(f"terrain.{key}: a {spec.kind} terrain needs a {key}")
    for i, c in enumerate(sc.commands):
        if not 0 <= c.t_s <= sc.duration_s:
            raise ScenarioError(f"commands[{i}].t_s: must lie within the run [0, "
                                f"{sc.duration_s:g}] s, got {c.t_s!r}")
        # Refused, not sorted: a list whose order disagrees with its times is most likely a
        # typo in one of them (10.0 for 1.0), which sorting would hide.
        if i and c.t_s < sc.commands[i - 1].t_s:
            raise ScenarioError(f"commands[{i}].t_s: {c.t_s:g} s comes before commands[{i - 1}]"
                                f".t_s {sc.commands[i - 1].t_s:g} s; list the commands in time "
                                "order")
    terrain = sc.build_terrain()
    # The plant checks the release state against the ground (foot above it): build one here
    # so that a bad one is refused at load, not when a run (or a node) starts.
    try:
        Plant(sc.plant_params(), terrain, sc.initial, seed=sc.seed)
    except ValueError as exc:
        raise ScenarioError(f"initial.height_m: {exc}") from None


def preset_names() -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.name[:-5] for p in resources.files(PRESET_PACKAGE).iterdir()
                  if p.name.endswith(".yaml"))


def preset_text(name: str) -> str:
    """YAML text of a shipped scenario."""
    if name not in preset_names():
        raise ScenarioError(f"unknown scenario preset {_show(name)}; known: "
                            + ", ".join(preset_names()))
    return resources.files(PRESET_PACKAGE).joinpath(f"{name}.yaml").read_text()


def load(source: str | Path) -> Scenario:
    """A scenario from a preset name or a YAML file path (:func:`monopod_msgs_py.yaml12.load_file`:
    size, nesting, aliases and duplicate keys bounded)."""
    text_source = str(source)
    try:
        if text_source in preset_names():
            data = yaml12.load(preset_text(text_source))
        else:
            path = Path(source)
            if not path.is_file():
                raise ScenarioError(f"scenario {_show(text_source)}: no such file or preset; "
                                    "presets: " + ", ".join(preset_names()))
            data = yaml12.load_file(path)   # YAML 1.2 floats: `k_g: 4e5` is a number
    except yaml.YAMLError as exc:
        raise ScenarioError(f"scenario {text_source}: invalid YAML ({exc})") from None
    except OSError as exc:
        raise ScenarioError(f"scenario {text_source}: cannot read ({exc.strerror})") from None
    return from_dict(data)
