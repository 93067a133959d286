"""Touchdown ground-point prediction (paper section 4.1, eqs 18-24).

At each liftoff the controller measures where the previous touchdown hit the ground
(eqs 18-19), estimates the local slope from the last two such points (eq 20) and intersects
the coming ballistic flight with that slope (eqs 21-23, solved in closed form here). The
desired apex height of the next stride is the commanded clearance above the predicted
touchdown point (eq 24).

Point states are ``(4,)`` float arrays ``[x, y, vx, vy]`` in the world frame (x forward, y up).

Each equation is one numba kernel on plain floats (``*_kernel``, the single definition the
compiled controller loop :mod:`monopod_control.tick_loop` calls); the functions with named
types around them are for Python callers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from monopod_msgs_py.robot import RobotParams


@dataclass(frozen=True)
class GroundPoint:
    """A point of the terrain profile [m] (world frame)."""

    x: float
    y: float


@dataclass(frozen=True)
class TouchdownPrediction:
    """Solution of eqs 21-23.

    Attributes
    ----------
    x, y : float
        Predicted touchdown ground point (x_gnd,td^j, y_gnd,td^j) [m].
    flight_time : float
        Predicted time from the state used to the touchdown [s].
    flagged : bool
        True when the flight cannot reach the estimated ground (negative discriminant); the
        apex point is used instead.
    """

    x: float
    y: float
    flight_time: float
    flagged: bool


def ground_point(x_body: float, y_body: float, leg_length: float,
                 leg_angle: float) -> GroundPoint:
    """Terrain point under the foot at touchdown from the body state and encoders (eqs 18-19).

    Parameters
    ----------
    x_body, y_body : float
        Body position at the touchdown tick [m].
    leg_length, leg_angle : float
        Encoder leg length l_td [m] and leg angle gamma_td [rad] at that tick.
    """
    return GroundPoint(*ground_point_kernel(float(x_body), float(y_body), float(leg_length),
                                            float(leg_angle)))


@njit(cache=True, error_model="numpy")
def ground_point_kernel(x_body, y_body, leg_length, leg_angle):
    """:func:`ground_point` as ``(x, y)``."""
    return (x_body + leg_length * math.sin(leg_angle),
            y_body - leg_length * math.cos(leg_angle))


def slope_estimate(previous: GroundPoint | None, last: GroundPoint | None,
                   min_dx_m: float, max_slope_rad: float) -> float:
    """Terrain inclination phi^(j-1) from the last two touchdown points (eq 20) [rad].

    Zero while fewer than two points exist (strides 1 and 2, paper section 4.1) and when the
    points are closer than ``min_dx_m`` horizontally (hopping in place: the ratio of eq 20 is
    then dominated by estimation noise). Clipped to ``+-max_slope_rad`` because a larger
    value can only come from a state-estimation glitch on the terrains the controller is
    rated for.
    """
    if previous is None or last is None:
        return 0.0
    return chord_slope_kernel(previous.x, previous.y, last.x, last.y, min_dx_m, max_slope_rad)


@njit(cache=True, error_model="numpy")
def chord_slope_kernel(x_prev, y_prev, x_last, y_last, min_dx_m, max_slope_rad):
    """:func:`slope_estimate` of two points that exist."""
    dx = x_last - x_prev
    if abs(dx) < min_dx_m:
        return 0.0
    phi = math.atan((y_last - y_prev) / dx)
    return min(max(phi, -max_slope_rad), max_slope_rad)


def center_of_mass(body: np.ndarray, foot: np.ndarray, robot: RobotParams) -> np.ndarray:
    """CoM state ``[x, y, vx, vy]`` of body + foot; it is exactly ballistic in flight."""
    return center_of_mass_kernel(np.asarray(body, dtype=np.float64),
                                 np.asarray(foot, dtype=np.float64), robot.body_mass_kg,
                                 robot.foot_mass_kg)


@njit(cache=True, error_model="numpy")
def center_of_mass_kernel(body, foot, mass_m, mass_f):
    """:func:`center_of_mass` of two ``(4,)`` arrays and the two masses."""
    out = np.empty(4)
    for i in range(4):
        out[i] = (mass_m * body[i] + mass_f * foot[i]) / (mass_m + mass_f)
    return out


def com_leg_length(robot: RobotParams) -> float:
    """Distance L_c = M*L/(M+m) from the CoM to the foot of a leg at rest length [m]."""
    return robot.body_mass_kg * robot.leg_rest_length_m / robot.total_mass_kg


def predict_touchdown(com: np.ndarray, leg_angle: float, ground: GroundPoint,
                      slope_rad: float, leg_length_com: float,
                      gravity_mps2: float) -> TouchdownPrediction:
    """Closed-form solution of eqs 21-23 for (x_gnd,td^j, y_gnd,td^j, dt_f^j).

    With the CoM refinement of the spec (section 3): the ballistic point is the CoM, whose
    foot offset is ``L_c * (sin g, -cos g)``. Substituting eq 22 and eq 23 into eq 21 gives
    ``(g/2) T^2 - B T - C0 = 0`` with ``B = vy - s vx`` and
    ``C0 = y - L_c cos g - y_p - s (x + L_c sin g - x_p)``, ``s = tan(phi)``. The larger root
    is the descending crossing on flat, uphill and downhill ground (the smaller one is a
    spurious crossing just after liftoff, or negative). A negative discriminant (the flight
    cannot reach the estimated plane) falls back to the apex time ``max(B, 0)/g`` and flags
    the result.

    Parameters
    ----------
    com : (4,) array
        CoM state at liftoff (or at any instant of the flight) ``[x, y, vx, vy]``.
    leg_angle : float
        Touchdown angle assumed for the prediction, gamma_td^(j-1) (assumption ii) [rad].
    ground : GroundPoint
        Last measured touchdown point (x_gnd,td^(j-1), y_gnd,td^(j-1)) (eqs 18-19).
    slope_rad : float
        Estimated inclination phi^(j-1) (eq 20).
    leg_length_com : float
        L_c, see :func:`com_leg_length` (pass L for the paper's body-only form).
    gravity_mps2 : float
        g [m/s^2].
    """
    x, y, vx, vy = (float(v) for v in com)
    x_td, y_td, t_flight, flagged = touchdown_kernel(
        x, y, vx, vy, float(leg_angle), float(ground.x), float(ground.y), float(slope_rad),
        float(leg_length_com), float(gravity_mps2))
    return TouchdownPrediction(x_td, y_td, t_flight, flagged)


@njit(cache=True, error_model="numpy")
def touchdown_kernel(x, y, vx, vy, leg_angle, ground_x, ground_y, slope_rad, leg_length_com,
                     gravity_mps2):
    """:func:`predict_touchdown` as ``(x_td, y_td, flight_time, flagged)``."""
    s = math.tan(slope_rad)
    dx_foot = leg_length_com * math.sin(leg_angle)
    dy_foot = leg_length_com * math.cos(leg_angle)
    b_coef = vy - s * vx
    c0 = y - dy_foot - ground_y - s * (x + dx_foot - ground_x)
    disc = b_coef * b_coef + 2.0 * gravity_mps2 * c0
    flagged = disc < 0.0
    if flagged:
        t_flight = max(b_coef, 0.0) / gravity_mps2
    else:
        t_flight = (b_coef + math.sqrt(disc)) / gravity_mps2
    x_td = x + vx * t_flight + dx_foot                      # eq 22
    y_td = ground_y + s * (x_td - ground_x)                 # eq 23
    return x_td, y_td, t_flight, flagged


def apex_from_liftoff(com: np.ndarray, robot: RobotParams,
                      gravity_mps2: float) -> tuple[float, float]:
    """Apex (body height, forward speed) the flight starting at ``com`` will reach (spec 4.4).

    ``h = y_cm + max(vy_cm, 0)^2 / (2 g) + m L / (M + m)``, ``v = vx_cm``.
    """
    return apex_kernel(float(com[1]), float(com[2]), float(com[3]), robot.foot_mass_kg,
                       robot.leg_rest_length_m, robot.total_mass_kg, float(gravity_mps2))


@njit(cache=True, error_model="numpy")
def apex_kernel(com_y, com_vx, com_vy, foot_mass, rest_length, total_mass, gravity_mps2):
    """:func:`apex_from_liftoff` of the CoM's y, vx, vy."""
    vy = max(com_vy, 0.0)
    return (com_y + vy * vy / (2.0 * gravity_mps2) + foot_mass * rest_length / total_mass,
            com_vx)


@njit(cache=True, error_model="numpy")
def desired_apex_height(clearance_m: float, ground_y: float) -> float:
    """Desired body apex height h_des = dh_cl,des + y_gnd,td^j (eq 24) [m]."""
    return clearance_m + ground_y
