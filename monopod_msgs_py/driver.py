"""The robot's embedded motor driver law: what a hardware driver must do with each sensor tick.

The simulator's engine (:mod:`monopod_sim.engine`) compiles these same functions with numba,
so the simulated robot and a hardware driver that calls them run one law. Per sensor tick k
(docs/architecture.md, zero-order hold until tick k+1):

1. **Contact rule.** ``in_contact = next_in_contact(in_contact, force_axial, touchdown_N,
   liftoff_N)`` on the *published* (noisy) axial foot force
   (:mod:`monopod_msgs_py.contact_rule`); the controller applies the same rule to the same
   samples, so both agree on every stance.
2. **Hip torque.** :func:`hip_torque`: in flight a PD servo on the measured leg angle toward
   the stride command's touchdown angle, in stance the command's constant stance torque;
   either saturated at the actuator's torque limit (paper assumption iii).
3. **Safe hold.** Without a stride command for a decision tick (a liftoff tick, or t0) within
   the driver's timeout, it commands :data:`SAFE_COMMAND`: leg to neutral, no stance torque.

The functions are plain Python on floats (no numpy, no ROS), callable as they are from a
driver node and compilable by numba.
"""
from __future__ import annotations

from dataclasses import dataclass

from monopod_msgs_py.contact_rule import ContactThresholds, next_in_contact

__all__ = ["SAFE_COMMAND", "ContactThresholds", "DriverParams", "hip_torque", "next_in_contact"]

SAFE_COMMAND: tuple[float, float] = (0.0, 0.0)
"""(touchdown angle [rad], stance torque [N*m]) held when stride commands stop coming."""


@dataclass(frozen=True)
class DriverParams:
    """The robot's embedded motor driver: flight PD servo, run at the sensor rate.

    Defaults: critically damped at 60 rad/s for the swing inertia mu*L^2 ~ 0.040 kg m^2
    (design note 4.5).

    Attributes
    ----------
    kp_Nm_per_rad : float
        Proportional gain of the flight servo [N*m/rad].
    kd_Nms_per_rad : float
        Derivative gain on the measured leg angle rate [N*m*s/rad].
    """

    kp_Nm_per_rad: float = 144.0
    kd_Nms_per_rad: float = 4.8

    def __post_init__(self) -> None:
        if self.kp_Nm_per_rad < 0 or self.kd_Nms_per_rad < 0:
            raise ValueError("driver gains must be >= 0")


def hip_torque(in_contact: bool, touchdown_angle: float, stance_torque: float,
               leg_angle: float, leg_angle_rate: float, kp: float, kd: float,
               torque_limit: float) -> float:
    """Hip torque [N*m] the driver holds from this tick to the next (design note 4.5).

    Parameters
    ----------
    in_contact : bool
        Contact state after this tick's force sample (the contact rule).
    touchdown_angle, stance_torque : float
        The stride command in force: gamma_td [rad] and tau_s [N*m].
    leg_angle, leg_angle_rate : float
        This tick's measured leg angle [rad] and rate [rad/s].
    kp, kd : float
        Flight servo gains (:class:`DriverParams`).
    torque_limit : float
        Actuator limit |tau| <= torque_limit [N*m].

    Returns
    -------
    float
        Flight: ``kp (gamma_td - gamma) - kd gamma_dot``; stance: ``tau_s``; both saturated.
    """
    if in_contact:
        tau = stance_torque
    else:
        tau = kp * (touchdown_angle - leg_angle) - kd * leg_angle_rate
    return min(torque_limit, max(-torque_limit, tau))
