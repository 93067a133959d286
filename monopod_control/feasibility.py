"""Which hopping commands a robot can reach on a body (gait feasibility limits).

Two bounds, both derived from the robot and the gravity, never fixed numbers:

* **Clearance**: the body apex must stand at least the leg length plus a foot margin above
  the ground (``ControllerConfig.min_foot_clearance_m``); below that no flight phase exists
  in which the leg can swing (eq 24's clearance of 0.25 m with a 0.3 m leg).
* **Speed**: the largest forward speed at which the equivalent spring-mass model of x-MP
  (paper section 4.2, :func:`monopod_control.equivalent.stride`) has a periodic gait, apex to
  the same apex at the commanded clearance on level ground, whose stance torque stays within
  ``TORQUE_MARGIN`` of the actuator limit and whose touchdown angle lies inside x-MP's bounds.
  The model uses the leg's own stiffness and damping (stiff ground): softer ground needs more
  torque, so the bound is an upper one, and the margin leaves authority for disturbances.

A scenario whose command is out of these bounds is refused at load; a change beyond them
during a run is clamped (:class:`~monopod_control.controller.Controller` logs it once and
reports both the commanded and the effective target).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from monopod_control.xmp import CONVERGED, XmpConfig, solve_shooting
from monopod_msgs_py.robot import RobotParams

TORQUE_MARGIN = 0.8          # share of the actuator's torque limit a periodic gait may use
SPEED_RESOLUTION_MPS = 1e-3  # bisection stops when the bracket is this narrow
MAX_SPEED_SEARCH_MPS = 10.0  # upper end of the search (several times any gait found)


@dataclass(frozen=True)
class GaitLimits:
    """Reachable commands of one robot on one body.

    Attributes
    ----------
    min_clearance_m : float
        Lowest apex clearance with room for the swinging foot [m].
    max_speed_mps : float
        Largest forward speed of a periodic gait at the clearance it was computed for [m/s].
    clearance_m : float
        The clearance ``max_speed_mps`` belongs to [m].
    gravity_mps2 : float
        g [m/s^2].
    """

    min_clearance_m: float
    max_speed_mps: float
    clearance_m: float
    gravity_mps2: float

    def check(self, speed_mps: float, clearance_m: float) -> str | None:
        """None if the command is reachable, else a sentence naming the bound it breaks."""
        if clearance_m < self.min_clearance_m:
            return (f"clearance {clearance_m:g} m is below the {self.min_clearance_m:g} m the "
                    "leg needs (leg length + foot margin): no flight phase reaches it")
        if abs(speed_mps) > self.max_speed_mps:
            return (f"speed {speed_mps:g} m/s exceeds the {self.max_speed_mps:.2f} m/s this "
                    f"robot can sustain at g = {self.gravity_mps2:g} m/s^2 within "
                    f"{TORQUE_MARGIN:.0%} of its torque limit (feasible: |speed| <= "
                    f"{self.max_speed_mps:.2f} m/s)")
        return None

    def clamp(self, speed_mps: float, clearance_m: float) -> tuple[float, float]:
        """The nearest reachable command."""
        speed = min(max(speed_mps, -self.max_speed_mps), self.max_speed_mps)
        return speed, max(clearance_m, self.min_clearance_m)


def periodic_gait(speed_mps: float, clearance_m: float, robot: RobotParams,
                  gravity_mps2: float, config: XmpConfig) -> tuple[float, float] | None:
    """(gamma_td [rad], tau_s [N*m]) of the equivalent model's apex-to-apex periodic gait.

    None when the shooting solve does not converge within x-MP's bounds and the torque
    margin (no such gait).
    """
    mass_m, mass_f, rest = robot.body_mass_kg, robot.foot_mass_kg, robot.leg_rest_length_m
    total = mass_m + mass_f
    com_y = clearance_m - mass_f * rest / total     # foot hanging at rest length below the body
    st, so = config.stride, config.solver
    par = np.array([com_y, speed_mps, 0.0, 0.0, robot.leg_stiffness_N_per_m,
                    robot.leg_damping_Ns_per_m, mass_m, mass_f, rest, gravity_mps2, st.step_s,
                    st.max_stance_s, st.min_leg_fraction])
    tau_max = TORQUE_MARGIN * config.torque_limit(robot)
    gamma, tau, _, _, code = solve_shooting(
        0.0, 0.0, config.touchdown_angle_min_rad, config.touchdown_angle_max_rad, tau_max,
        clearance_m, speed_mps, so.height_scale_m, so.speed_scale_mps, par,
        st.liftoff_iterations, so.max_iterations, so.tolerance, so.fd_step_angle_rad,
        so.fd_step_torque_Nm, so.initial_damping, so.max_damping_increases)
    if code != CONVERGED:
        return None
    return gamma, tau


# Memoised: the bisection costs ~25 shooting solves (~5 ms), and every run computes the same
# limits twice (scenario check, controller), a sweep worker once per body and clearance. The
# arguments are frozen dataclasses and floats, the result a frozen dataclass: sharing is safe.
@functools.lru_cache(maxsize=256)
def gait_limits(robot: RobotParams, gravity_mps2: float, clearance_m: float,
                config: XmpConfig, min_foot_clearance_m: float) -> GaitLimits:
    """The reachable commands of ``robot`` at ``gravity_mps2`` (see the module docstring).

    Parameters
    ----------
    robot : RobotParams
        The robot.
    gravity_mps2 : float
        g [m/s^2].
    clearance_m : float
        Clearance at which the speed bound is computed (the commanded one) [m].
    config : XmpConfig
        x-MP's bounds and solver settings.
    min_foot_clearance_m : float
        Foot margin above the leg length [m].
    """
    lowest = robot.leg_rest_length_m + min_foot_clearance_m
    height = max(clearance_m, lowest)
    lo, hi = 0.0, MAX_SPEED_SEARCH_MPS
    if periodic_gait(hi, height, robot, gravity_mps2, config) is None:
        while hi - lo > SPEED_RESOLUTION_MPS:
            mid = 0.5 * (lo + hi)
            if periodic_gait(mid, height, robot, gravity_mps2, config) is None:
                hi = mid
            else:
                lo = mid
    else:
        lo = hi
    return GaitLimits(lowest, lo, height, gravity_mps2)
