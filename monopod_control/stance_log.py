"""The controller's record of one stance: what x-MP identifies its equivalent model from.

One row per stance tick (contact rule true), from the touchdown tick up to the tick before
liftoff, holding the estimated body and foot states, the leg encoders and the ground force in
the world frame.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from monopod_msgs_py.samples import COL

# Columns of the array built by :func:`stance_rows` (and of StanceLog.rows), as plain ints
# for the numba kernels and as slices for numpy.
T = 0
BODY_X, BODY_Y, BODY_VX, BODY_VY = 1, 2, 3, 4
FOOT_X, FOOT_Y, FOOT_VX, FOOT_VY = 5, 6, 7, 8
LEG_LENGTH, LEG_LENGTH_RATE, LEG_ANGLE, LEG_ANGLE_RATE = 9, 10, 11, 12
FORCE_X, FORCE_Y = 13, 14
N_COLUMNS = 15
BODY, FOOT, FORCE = slice(BODY_X, BODY_VY + 1), slice(FOOT_X, FOOT_VY + 1), slice(FORCE_X,
                                                                                FORCE_Y + 1)


def world_force(force_axial: np.ndarray, force_lateral: np.ndarray,
                leg_angle: np.ndarray) -> np.ndarray:
    """Ground force on the foot in the world frame, ``(n, 2)`` [N].

    Frame formula of :mod:`monopod_msgs_py.samples`:
    ``F = F_axial (-sin g, cos g) + F_lateral (cos g, sin g)``.
    """
    s, c = np.sin(leg_angle), np.cos(leg_angle)
    return np.column_stack((-force_axial * s + force_lateral * c,
                            force_axial * c + force_lateral * s))


def stance_rows(ticks: np.ndarray, estimates: np.ndarray) -> np.ndarray:
    """Stance-log rows for ticks and their estimator output ``(n, 9)``."""
    ticks = np.atleast_2d(ticks)
    gamma = ticks[:, COL["leg_angle"]]
    return np.column_stack((
        ticks[:, COL["t"]], estimates[:, 0:4], estimates[:, 4:8],
        ticks[:, COL["leg_length"]], ticks[:, COL["leg_length_rate"]], gamma,
        ticks[:, COL["leg_angle_rate"]],
        world_force(ticks[:, COL["force_axial"]], ticks[:, COL["force_lateral"]], gamma)))


@dataclass(frozen=True)
class StanceLog:
    """One stance as arrays (see the column constants of this module).

    Attributes
    ----------
    rows : (n, N_COLUMNS) array
        Stance ticks.
    foot_velocity_td : (2,) array
        Estimated foot velocity on the last flight tick before touchdown [m/s] (the foot-arrest
        loss of spec 4.1 needs the velocity before the impact has started braking it).
    t_liftoff : float
        Time of the liftoff tick that ended the stance [s].
    """

    rows: np.ndarray
    foot_velocity_td: np.ndarray
    t_liftoff: float

    @property
    def t(self) -> np.ndarray:
        return self.rows[:, T]

    @property
    def body(self) -> np.ndarray:
        return self.rows[:, BODY]

    @property
    def foot(self) -> np.ndarray:
        return self.rows[:, FOOT]

    @property
    def leg_length(self) -> np.ndarray:
        return self.rows[:, LEG_LENGTH]

    @property
    def leg_length_rate(self) -> np.ndarray:
        return self.rows[:, LEG_LENGTH_RATE]

    @property
    def leg_angle(self) -> np.ndarray:
        return self.rows[:, LEG_ANGLE]

    @property
    def leg_angle_rate(self) -> np.ndarray:
        return self.rows[:, LEG_ANGLE_RATE]

    @property
    def force(self) -> np.ndarray:
        return self.rows[:, FORCE]

    @property
    def duration(self) -> float:
        """Stance duration [s], touchdown tick to liftoff tick."""
        return float(self.t_liftoff - self.t[0])
