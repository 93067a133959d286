"""The touchdown / liftoff rule applied to the foot force sensor.

The robot's embedded motor driver (or the simulator playing it) and the controller apply the
same rule to the same published force samples, so they agree on every stance without talking
to each other: the driver switches from the flight servo to the stance torque on the
touchdown sample, and the controller computes the next stride's command on the liftoff
sample (paper section 4.3: "after the leg touchdown, which is determined using a force sensor
at the robot foot, the constant torque is applied").
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ContactThresholds:
    """Hysteresis thresholds on the axial foot force [N] (sensor frame +z, compressive > 0).

    Attributes
    ----------
    touchdown_N : float
        Stance starts on the first sample whose axial force is >= this.
    liftoff_N : float
        Stance ends on the first sample whose axial force is < this. Lower than
        ``touchdown_N`` so that sensor noise cannot chatter the phase.
    """

    touchdown_N: float = 5.0
    liftoff_N: float = 2.5

    def __post_init__(self) -> None:
        if not 0.0 < self.liftoff_N <= self.touchdown_N:
            raise ValueError(
                "contact thresholds need 0 < liftoff_N <= touchdown_N, got "
                f"liftoff_N={self.liftoff_N!r}, touchdown_N={self.touchdown_N!r}")


def next_in_contact(in_contact: bool, force_axial_N: float,
                    touchdown_N: float, liftoff_N: float) -> bool:
    """Contact state after one force sample (plain function so numba can compile it too)."""
    if in_contact:
        return force_axial_N >= liftoff_N
    return force_axial_N >= touchdown_N
