"""The controller's record of one stance: what x-MP identifies its equivalent model from.

One row per stance tick (contact rule true), from the touchdown tick up to the tick before
liftoff, holding the estimated body and foot states, the leg encoders and the ground force in
the world frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from monopod_msgs_py.samples import COL

# Sensor-tick columns as plain ints for the kernel.
_T, _FA, _FL, _GAM, _LEN, _LDOT, _GDOT = (
    COL[k] for k in ("t", "force_axial", "force_lateral", "leg_angle", "leg_length",
                     "leg_length_rate", "leg_angle_rate"))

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
    out = np.empty((ticks.shape[0], N_COLUMNS))
    _fill_rows(ticks, np.atleast_2d(estimates), out)
    return out


@njit(cache=True)
def _fill_rows(ticks: np.ndarray, estimates: np.ndarray, out: np.ndarray) -> None:
    """:func:`stance_rows` in one pass (a column_stack of ten arrays cost ~30 us a stance).

    The force is :func:`world_force` term by term; math.sin/cos here and np.sin/cos there
    both call the C library on this machine's numpy (no AVX-512 SVML path), so the rows are
    bit-identical to the numpy version.
    """
    for n in range(ticks.shape[0]):
        gamma = ticks[n, _GAM]
        s, c = math.sin(gamma), math.cos(gamma)
        fa, fl = ticks[n, _FA], ticks[n, _FL]
        out[n, T] = ticks[n, _T]
        for j in range(8):
            out[n, BODY_X + j] = estimates[n, j]
        out[n, LEG_LENGTH] = ticks[n, _LEN]
        out[n, LEG_LENGTH_RATE] = ticks[n, _LDOT]
        out[n, LEG_ANGLE] = gamma
        out[n, LEG_ANGLE_RATE] = ticks[n, _GDOT]
        out[n, FORCE_X] = -fa * s + fl * c
        out[n, FORCE_Y] = fa * c + fl * s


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
