"""What the template driver node needs from a robot (one class per robot, ros2_control's
``SystemInterface`` reduced to this robot's one actuator and its sensors)."""
from __future__ import annotations

from dataclasses import make_dataclass
from typing import Protocol

from monopod_msgs_py import sensor_registry


Reading = make_dataclass("Reading", [(name, float) for name in sensor_registry.HARDWARE_VALUES],
                         frozen=True)
Reading.__module__ = __name__
Reading.__doc__ = """One tick of the robot's measurements, in the contract's frames and units
(:mod:`monopod_msgs_py.samples`): one float field per entry of
:data:`monopod_msgs_py.sensor_registry.HARDWARE_VALUES` (the sensor-tick columns but ``t``,
then the sensor extras the robot measures), so that a sensor added to the registry is a field
here.

Fields (today): ``force_axial``, ``force_lateral`` -- ground force on the foot in the
``foot_sensor`` frame [N] (compressive > 0); a leg load cell must be corrected for the foot's
own inertia and weight first, so that the value reads 0 (plus noise) in flight
(docs/contract.md, "Foot force"). ``leg_angle``, ``leg_length``, ``leg_angle_rate``,
``leg_length_rate`` -- encoders [rad, m, rad/s, m/s]. ``accel_x``, ``accel_z``, ``gyro_y`` --
IMU specific force [m/s^2] and pitch rate [rad/s] in ``base_link``. ``spring_force`` -- leg
spring force [N] (compression > 0), for ``joint_states.effort[1]``.
"""


class HardwareInterface(Protocol):
    """A robot as the driver node sees it."""

    def read(self, t_s: float) -> Reading:
        """Sample every sensor for the tick at driver time ``t_s`` [s from the release]
        (real hardware samples now and may ignore ``t_s``; a mock advances its model to it)."""

    def write(self, torque_Nm: float) -> None:
        """Command the hip torque to hold from now until the next :meth:`write`."""

    def failed(self) -> str | None:
        """Why the robot must stop (fall, limit switch), or None."""
