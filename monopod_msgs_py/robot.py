"""Robot description shared by the plant and the controller (paper Table 2).

The controller needs "only an estimate of the robot parameters" (paper section 4.4); a
hardware driver publishes the same description for its robot. All values SI.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RobotParams:
    """Monopod parameters of eqs 8-11.

    Attributes
    ----------
    body_mass_kg : float
        Main body mass M [kg].
    foot_mass_kg : float
        Equivalent leg + foot mass m [kg].
    leg_rest_length_m : float
        Leg free length L [m].
    leg_stiffness_N_per_m : float
        Leg spring stiffness k [N/m].
    leg_damping_Ns_per_m : float
        Leg viscous damping b [N*s/m].
    torque_limit_Nm : float
        Hip actuator torque limit |tau| <= tau_max [N*m] (assumption iii; not given in the
        paper, chosen so that the flight servo and stance torques of section 4 fit).
    """

    body_mass_kg: float = 4.0
    foot_mass_kg: float = 0.5
    leg_rest_length_m: float = 0.3
    leg_stiffness_N_per_m: float = 12000.0
    leg_damping_Ns_per_m: float = 3.0
    torque_limit_Nm: float = 10.0

    def __post_init__(self) -> None:
        for name in ("body_mass_kg", "foot_mass_kg", "leg_rest_length_m",
                     "leg_stiffness_N_per_m", "torque_limit_Nm"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"robot.{name} must be > 0, got {getattr(self, name)!r}")
        if self.leg_damping_Ns_per_m < 0.0:
            raise ValueError(
                f"robot.leg_damping_Ns_per_m must be >= 0, got {self.leg_damping_Ns_per_m!r}")

    @property
    def total_mass_kg(self) -> float:
        """M + m [kg]."""
        return self.body_mass_kg + self.foot_mass_kg
