"""Scenario -> plant and controller setup: the one place a scenario becomes what runs.

The headless runner, ``monopod launch`` (which writes the controller node's params file) and
the bag replay all build their plant and their :class:`~monopod_control.params.ControllerSetup`
here, so the three agree by construction. The scenario's ``controller`` section is validated
here, because the simulator package that loads scenarios must not import the controller.
"""
from __future__ import annotations

import dataclasses
import typing

from monopod_control.controller import ALGORITHMS, ControllerConfig
from monopod_control.estimator import SENSOR_MODEL
from monopod_control.feasibility import infeasible_targets
from monopod_control.params import ControllerSetup
from monopod_msgs_py.samples import StateEstimate
from monopod_sim.plant import Plant
from monopod_sim.scenario import Scenario, ScenarioError, build_dataclass, key_name

OPEN_LOOP = "open_loop"
CONTROLLER_KINDS = (*ALGORITHMS, OPEN_LOOP)
"""``controller.kind`` values: the controller's policies, or fixed commands every stride."""
_OPEN_LOOP_KEYS = ("touchdown_angle_rad", "stance_torque_Nm")
# Scenario shorthands for the targets, which live in the x-MP section for every policy.
_TARGET_KEYS = (("speed_mps", "speed_target_mps"), ("clearance_m", "clearance_target_m"))


def build_plant(scenario: Scenario) -> Plant:
    """A fresh plant of the scenario, at its release state."""
    return Plant(scenario.plant_params(), scenario.build_terrain(), scenario.initial,
                 seed=scenario.seed)


def _config_sections() -> dict[str, type]:
    """The sections of :class:`ControllerConfig` that are config dataclasses, in field order
    (one per policy, and the estimator's)."""
    hints = typing.get_type_hints(ControllerConfig)
    sections = {}
    for f in dataclasses.fields(ControllerConfig):
        cls = next((t for t in (hints[f.name], *typing.get_args(hints[f.name]))
                    if dataclasses.is_dataclass(t)), None)
        if cls is not None:
            sections[f.name] = cls
    return sections


def controller_config(scenario: Scenario) -> ControllerConfig:
    """The controller configuration of a scenario's ``controller`` section.

    Keys: ``kind`` (:data:`CONTROLLER_KINDS`), ``speed_mps``, ``clearance_m``, and one section
    per config dataclass of :class:`ControllerConfig` (``xmp``, ``raibert``, ``estimator``)
    with the fields of its class.
    """
    data = dict(scenario.controller)
    kind = data.pop("kind", "xmp")
    if not isinstance(kind, str) or kind not in CONTROLLER_KINDS:
        raise ScenarioError(f"controller.kind: unknown controller {key_name(kind)}; known: "
                            + ", ".join(CONTROLLER_KINDS))
    for key in _OPEN_LOOP_KEYS:
        data.pop(key, None)
    sections = {name: data.pop(name, None) for name in _config_sections()}
    for key in SENSOR_MODEL:
        if isinstance(sections["estimator"], dict) and key in sections["estimator"]:
            raise ScenarioError(f"controller.estimator.{key}: the estimator's noise is the "
                                f"robot's sensor model; set sensors.{SENSOR_MODEL[key]}")
    targets = {target: data.pop(key) for key, target in _TARGET_KEYS if key in data}
    if targets and isinstance(sections["xmp"] or {}, dict):  # else refused just below
        sections["xmp"] = {**(sections["xmp"] or {}), **targets}
    built = {name: build_dataclass(cls, sections[name], f"controller.{name}")
             for name, cls in _config_sections().items()}
    # The estimator weighs the measurements with the scenario's sensor model.
    built["estimator"] = dataclasses.replace(built["estimator"], **{
        mine: getattr(scenario.sensors, theirs) for mine, theirs in SENSOR_MODEL.items()})
    if data:
        raise ScenarioError(f"controller.{key_name(sorted(data, key=str)[0])}: unknown key")
    try:
        return ControllerConfig(algorithm=kind if kind != OPEN_LOOP else "xmp", **built)
    except ValueError as exc:
        raise ScenarioError(f"controller: {exc}") from None


def open_loop_command(scenario: Scenario) -> tuple[float, float] | None:
    """(gamma_td, tau_s) of an open-loop scenario, else None."""
    data = scenario.controller
    if data.get("kind") != OPEN_LOOP:
        return None
    try:
        return tuple(float(data[key]) for key in _OPEN_LOOP_KEYS)
    except (KeyError, TypeError, ValueError):
        raise ScenarioError("controller: open_loop needs numbers touchdown_angle_rad and "
                            "stance_torque_Nm") from None


def initial_estimate(plant: Plant) -> StateEstimate:
    """What the robot knows at release: its state (apex, given speed) in the plant's frame."""
    body = plant.body
    return StateEstimate(t=0.0, x=body.x, y=body.y, vx=body.vx, vy=body.vy, in_contact=False)


def check_feasible(scenario: Scenario, config: ControllerConfig) -> None:
    """Refuse a scenario whose initial targets lie beyond the robot's gait limits on this
    body (:mod:`monopod_control.feasibility`). Later changes beyond them (``commands``) are
    clamped during the run, logged and reported (``infeasible`` in the summary)."""
    problem = infeasible_targets(scenario.robot, scenario.gravity_mps2, config.xmp,
                                 config.min_foot_clearance_m)
    if problem is not None:
        raise ScenarioError(f"controller: {problem}")


def controller_setup(scenario: Scenario, plant: Plant | None = None) -> ControllerSetup:
    """Everything the scenario's controller is built from, released with the plant's initial
    state; also what ``monopod launch`` hands the controller node as ROS parameters.

    ``plant`` is the run's plant (at its release state); without one a fresh plant of the
    scenario supplies the release state and the ground under it.
    """
    plant = plant if plant is not None else build_plant(scenario)
    config = controller_config(scenario)
    ground = float(plant.terrain.height(scenario.initial.x_m))
    config = dataclasses.replace(config, initial_ground_height_m=ground)
    check_feasible(scenario, config)
    return ControllerSetup(config, scenario.robot, scenario.gravity_mps2, scenario.sensors,
                           scenario.thresholds, initial_estimate(plant), scenario.commands)
