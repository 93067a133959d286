"""The robot-and-contact section every node reads: robot, gravity, sensor model, contact rule.

One source of truth for the simulator (from its scenario), the controller (its estimator
weights the measurements with ``sensors``), the template hardware driver and the viz node:
``monopod launch`` and the checked-in ``config/<body>.yaml`` give each node's section the same
keys from one generator (:func:`to_parameters`), and each node logs :func:`RobotSection.describe`
at start, so a test compares what they run with.

Parameter keys: ``gravity_mps2``, ``robot.<field>`` (:class:`RobotParams`), ``sensors.<field>``
(:class:`SensorNoise`) and, only where a scenario sets them explicitly,
``thresholds.touchdown_N`` / ``thresholds.liftoff_N``: explicit thresholds reach every node or
none; without them every node derives the same rule in one function
(:func:`monopod_msgs_py.contact_rule.contact_thresholds`).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, Mapping

from monopod_msgs_py.contact_rule import ContactThresholds, contact_thresholds
from monopod_msgs_py.ranges import GRAVITY_MPS2, bounded_by, build, check, flatten
from monopod_msgs_py.robot import RobotParams
from monopod_msgs_py.sensors import SensorNoise

LOG_PREFIX = "robot section: "
"""Start of the line every node logs (followed by JSON: :meth:`RobotSection.log_record`)."""


@dataclass(frozen=True)
class RobotSection:
    """Robot, gravity, sensor model and (optionally explicit) contact rule of one robot.

    Attributes
    ----------
    robot : RobotParams
        The robot (Table 2 by default).
    gravity_mps2 : float
        g [m/s^2].
    sensors : SensorNoise
        The robot's sensor model: what the simulator samples with and the estimator assumes.
    thresholds : ContactThresholds or None
        Explicit contact rule; None: derived from robot, g and force noise.
    """

    robot: RobotParams = field(default_factory=RobotParams)
    gravity_mps2: float = bounded_by(9.81, GRAVITY_MPS2)
    sensors: SensorNoise = field(default_factory=SensorNoise)
    thresholds: ContactThresholds | None = None

    def __post_init__(self) -> None:
        check(self)

    @property
    def contact_thresholds(self) -> ContactThresholds:
        """The contact rule in force: explicit, or derived (one function for every node)."""
        return contact_thresholds(self.thresholds, self.robot.total_mass_kg,
                                  self.gravity_mps2, self.sensors.force_std_N)

    def log_record(self) -> dict[str, Any]:
        """What a node logs: every parameter, and the contact rule in force with its origin."""
        rule = self.contact_thresholds
        return {**to_parameters(self), "contact.touchdown_N": rule.touchdown_N,
                "contact.liftoff_N": rule.liftoff_N,
                "contact.origin": "derived" if self.thresholds is None else "explicit"}

    def describe(self) -> str:
        """One log line: ``robot section: {...}`` (JSON, floats in full)."""
        return LOG_PREFIX + json.dumps(self.log_record(), sort_keys=True)


def to_parameters(section: RobotSection) -> dict[str, float]:
    """The section as flat ROS parameters (thresholds only when explicit)."""
    return {key: float(value) for key, value in flatten(RobotSection, "", section).items()
            if value is not None}


def parameter_names() -> list[str]:
    """Every key of the section (the thresholds included)."""
    return list(flatten(RobotSection, ""))


def from_parameters(values: Mapping[str, Any]) -> RobotSection:
    """The section from flat parameter values (a key left None or NaN: its default, or for
    the thresholds: derived). RangeError naming the key if a value is wrong."""
    return build(RobotSection, "", values)


def parse_log_line(line: str) -> dict[str, Any] | None:
    """The record of a node's ``robot section:`` log line (None if the line has none)."""
    at = line.find(LOG_PREFIX)
    if at < 0:
        return None
    return json.loads(line[at + len(LOG_PREFIX):])
