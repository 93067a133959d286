"""The hardware driver home: a template driver node and mock hardware (ros2_control style).

A driver replaces the simulator on the ROS graph (docs/contract.md). This package is built
like ros2_control's hardware components, in three rooms:

* :mod:`~monopod_hardware.interface` -- what the driver node needs from a robot: ``read``
  one tick of sensor values, ``write`` the hip torque to hold until the next tick. A real
  robot implements this (CAN/EtherCAT calls) and nothing else.
* :mod:`~monopod_hardware.mock_hopper` -- mock hardware: an independent two-mass hopper
  (not the simulator's physics: linear ground, viscous-capped friction, fixed-step
  semi-implicit Euler) for testing drivers and controllers without a robot, like
  ros2_control's ``mock_components``.
* :mod:`~monopod_hardware.driver_node` -- the template driver node (console script
  ``monopod_driver``): start-up handshake, a tick loop on the wall clock, the contract's
  driver law (:class:`monopod_msgs_py.driver.DriverLoop`), sensor and ``/diagnostics``
  publishing. It picks the hardware by its ``hardware`` parameter from :data:`HARDWARE`.

Nothing here imports the simulator, the controller or the bring-up: only the contract
(:mod:`monopod_msgs_py`), so that a driver written from this template needs nothing else.
"""
