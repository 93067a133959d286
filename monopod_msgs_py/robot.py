"""Robot description shared by the plant and the controller (paper Table 2).

The controller needs "only an estimate of the robot parameters" (paper section 4.4); a
hardware driver publishes the same description for its robot. All values SI.
"""
from __future__ import annotations

from dataclasses import dataclass

from monopod_msgs_py.ranges import bounded, check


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

    body_mass_kg: float = bounded(4.0, 0.0, 1000.0, lo_open=True, unit="kg")
    foot_mass_kg: float = bounded(0.5, 0.0, 1000.0, lo_open=True, unit="kg")
    leg_rest_length_m: float = bounded(0.3, 0.0, 10.0, lo_open=True, unit="m")
    leg_stiffness_N_per_m: float = bounded(12000.0, 0.0, 1e8, lo_open=True, unit="N/m")
    leg_damping_Ns_per_m: float = bounded(3.0, 0.0, 1e6, unit="N s/m")
    torque_limit_Nm: float = bounded(10.0, 0.0, 1e5, lo_open=True, unit="N m")

    def __post_init__(self) -> None:
        check(self)

    @property
    def total_mass_kg(self) -> float:
        """M + m [kg]."""
        return self.body_mass_kg + self.foot_mass_kg
