"""The robot's measurements and commands as plain Python / numpy data.

One *sensor tick* holds what the robot measures at one instant: the foot force sensor, the
two leg encoders and the IMU. In the ROS graph each goes on its own topic (see
:mod:`monopod_msgs_py.topics`) with the same stamp; in-process code passes ticks as rows of a
``(n, N_SENSOR_FIELDS)`` float64 array whose columns are :data:`SENSOR_FIELDS`.

Frames (planar model, paper Fig. 1, x forward, y up; in ROS the paper's y is the z axis):

* ``foot_sensor`` frame: attached to the leg. +z along the leg from the foot toward the hip,
  +x perpendicular to the leg in the sagittal plane, forward when the leg is vertical. The
  sensor reports the force the ground exerts on the foot. With leg angle gamma, the world force
  is ``F_axial * (-sin g, cos g) + F_lateral * (cos g, sin g)``.
* ``base_link`` (IMU) frame: body axes; the body does not pitch (paper assumption iv), so they
  are the world axes. The accelerometer measures specific force ``a - g_vec`` (reads +g up at
  rest), the gyro the pitch rate about ROS +y.
* leg angle gamma: from the downward vertical to the leg, positive when the foot is ahead of the
  hip (+x); leg length l: hip to foot [m].
"""
from __future__ import annotations

from dataclasses import dataclass

from monopod_msgs_py import sensor_registry
from monopod_msgs_py.ranges import bounded, check

SENSOR_FIELDS: tuple[str, ...] = sensor_registry.TICK_COLUMNS
"""Columns of a sensor tick: ``t`` [s] (the stamp), then every sensor's columns in registry
order (:data:`monopod_msgs_py.sensor_registry.SENSORS`: names, units, message fields):
force_axial, force_lateral [N]; leg_angle [rad], leg_length [m], their rates [rad/s, m/s];
accel_x, accel_z [m/s^2], gyro_y [rad/s]."""
N_SENSOR_FIELDS = len(SENSOR_FIELDS)
COL = {name: i for i, name in enumerate(SENSOR_FIELDS)}
"""Column index of each field in a sensor-tick array."""


@dataclass(frozen=True)
class StrideCommand:
    """The controller's decision for one stride (paper section 4).

    Attributes
    ----------
    t : float
        Time of the decision [s] (the liftoff tick that ended the previous stance, or the
        start of the run for stride 1).
    stride : int
        Index j of the stride the command is for (1 = first touchdown after release).
    touchdown_angle : float
        Desired leg angle gamma_td^j at touchdown [rad]; the flight servo tracks it.
    stance_torque : float
        Constant hip torque tau_s^j during stance j [N*m] (negative does positive work).
    """

    t: float
    stride: int
    touchdown_angle: float
    stance_torque: float


@dataclass(frozen=True)
class StateEstimate:
    """The controller's body-state estimate (world frame, paper x forward / y up).

    Attributes
    ----------
    t : float
        Time [s].
    x, y : float
        Body position [m].
    vx, vy : float
        Body velocity [m/s].
    in_contact : bool
        Contact state from the force sensor rule.
    """

    t: float
    x: float
    y: float
    vx: float
    vy: float
    in_contact: bool


@dataclass(frozen=True)
class TargetChange:
    """A change of the controller's targets at time ``t_s`` (None = unchanged).

    Scenario files list them under ``commands``; the controller node receives them as
    parameters and applies each before the sensor tick it dates.

    Attributes
    ----------
    t_s : float
        Time of the change [s].
    speed_mps : float or None
        New forward-speed target [m/s].
    clearance_m : float or None
        New apex-clearance target [m].
    """

    t_s: float = bounded(0.0, 0.0, unit="s")
    speed_mps: float | None = bounded(None, -10.0, 10.0, unit="m/s")
    clearance_m: float | None = bounded(None, 0.0, 100.0, lo_open=True, unit="m")

    def __post_init__(self) -> None:
        check(self)
