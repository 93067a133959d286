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

from monopod_msgs_py.ranges import bounded, check

# The paper's impact-end force (section 5: 5 N) for its 4.5 kg robot on Earth, as a fraction
# of the robot's weight: the touchdown threshold is this share of the weight, so the rule
# means the same on every body (5 N is 4x the whole weight on Ceres).
TOUCHDOWN_WEIGHT_FRACTION = 5.0 / (4.5 * 9.81)
# ... but never closer to zero than this many standard deviations of the force noise: one
# flight sample in ~5e8 crosses it (a 1 kHz, 30 s run has 3e4), where 0.14 N on Ceres would
# be crossed by noise several times a second.
TOUCHDOWN_NOISE_SIGMAS = 6.0
# Liftoff at half the touchdown force: the hysteresis keeps noise from chattering the phase.
LIFTOFF_FRACTION = 0.5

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

    # No upper bound: an unreachable threshold (servo in flight throughout) is a valid test.
    touchdown_N: float = bounded(5.0, 0.0, lo_open=True, unit="N")
    liftoff_N: float = bounded(2.5, 0.0, lo_open=True, unit="N")

    @classmethod
    def for_robot(cls, total_mass_kg: float, gravity_mps2: float,
                  force_std_N: float) -> "ContactThresholds":
        """The rule scaled to the robot's weight and its force sensor's noise.

        ``touchdown_N = max(TOUCHDOWN_WEIGHT_FRACTION * (M + m) g,
        TOUCHDOWN_NOISE_SIGMAS * force_std_N)`` and ``liftoff_N = LIFTOFF_FRACTION *
        touchdown_N``: 5.0 / 2.5 N for the paper's robot on Earth, 1.89 / 0.95 N on Mars,
        1.2 / 0.6 N (the noise floor of a 0.2 N sensor) on the Moon and below.

        Parameters
        ----------
        total_mass_kg : float
            Body + foot mass M + m [kg].
        gravity_mps2 : float
            g [m/s^2].
        force_std_N : float
            Standard deviation of the axial force sensor's noise per sample [N].
        """
        touchdown = max(TOUCHDOWN_WEIGHT_FRACTION * total_mass_kg * gravity_mps2,
                        TOUCHDOWN_NOISE_SIGMAS * force_std_N)
        return cls(touchdown, LIFTOFF_FRACTION * touchdown)

    def __post_init__(self) -> None:
        check(self)
        if not 0.0 < self.liftoff_N <= self.touchdown_N:
            raise ValueError(
                "contact thresholds need 0 < liftoff_N <= touchdown_N, got "
                f"liftoff_N={self.liftoff_N!r}, touchdown_N={self.touchdown_N!r}")


def contact_thresholds(explicit: ContactThresholds | None, total_mass_kg: float,
                       gravity_mps2: float, force_std_N: float) -> ContactThresholds:
    """The contact rule a node runs: ``explicit`` if given, else
    :meth:`ContactThresholds.for_robot` of the robot, g and force noise. The one place the
    choice is made (simulator, controller, driver and viz node all call it through
    :class:`monopod_msgs_py.robot_section.RobotSection`)."""
    if explicit is not None:
        return explicit
    return ContactThresholds.for_robot(total_mass_kg, gravity_mps2, force_std_N)


def next_in_contact(in_contact: bool, force_axial_N: float,
                    touchdown_N: float, liftoff_N: float) -> bool:
    """Contact state after one force sample (plain function so numba can compile it too)."""
    if in_contact:
        return force_axial_N >= liftoff_N
    return force_axial_N >= touchdown_N
