"""What the template driver node needs from a robot (one class per robot, ros2_control's
``SystemInterface`` reduced to this robot's one actuator and its sensors)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol


@dataclass(frozen=True)
class Reading:
    """One tick of the robot's measurements, in the contract's frames and units
    (:mod:`monopod_msgs_py.samples`).

    Attributes
    ----------
    force_axial, force_lateral : float
        Ground force on the foot in the ``foot_sensor`` frame [N] (compressive > 0). A leg
        load cell must be corrected for the foot's own inertia and weight first, so that the
        value reads 0 (plus noise) in flight (docs/contract.md, "Foot force").
    leg_angle, leg_length, leg_angle_rate, leg_length_rate : float
        Encoders [rad, m, rad/s, m/s].
    accel_x, accel_z, gyro_y : float
        IMU specific force [m/s^2] and pitch rate [rad/s] in ``base_link``.
    spring_force : float
        Leg spring force [N] (compression > 0), for ``joint_states.effort[1]``.
    """

    force_axial: float
    force_lateral: float
    leg_angle: float
    leg_length: float
    leg_angle_rate: float
    leg_length_rate: float
    accel_x: float
    accel_z: float
    gyro_y: float
    spring_force: float


class HardwareInterface(Protocol):
    """A robot as the driver node sees it."""

    def read(self, t_s: float) -> Reading:
        """Sample every sensor for the tick at driver time ``t_s`` [s from the release]
        (real hardware samples now and may ignore ``t_s``; a mock advances its model to it)."""

    def write(self, torque_Nm: float) -> None:
        """Command the hip torque to hold from now until the next :meth:`write`."""

    def failed(self) -> str | None:
        """Why the robot must stop (fall, limit switch), or None."""
