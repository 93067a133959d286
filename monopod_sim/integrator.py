"""Dormand-Prince 5(4) steps with the 4th-order continuous extension (Hairer's DOPRI5).

Specialised to :func:`monopod_sim.dynamics.rhs` so numba inlines the model: an adaptive
explicit method is the right tool here because the stiffest mode (Hertz contact on stiff soil,
~250 rad/s) is resolved in a handful of steps, and every hybrid switch restarts the integration
at a located event anyway.
"""
from __future__ import annotations

import math

import numpy as np
from monopod_sim.jit import inline_kernel, kernel

from monopod_sim.dynamics import N_MECH, N_S, rhs

C2, C3, C4, C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
A21 = 1 / 5
A31, A32 = 3 / 40, 9 / 40
A41, A42, A43 = 44 / 45, -56 / 15, 32 / 9
A51, A52, A53, A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
A61, A62, A63, A64, A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
A71, A73, A74, A75, A76 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
E1, E3, E4, E5, E6, E7 = 71 / 57600, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40
D1, D3, D4 = -12715105075 / 11282082432, 87487479700 / 32700410799, -10690763975 / 1880347072
D5, D6, D7 = 701980252875 / 199316789632, -1453857185 / 822651844, 69997945 / 29380423

SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 5.0


@kernel
def new_work() -> np.ndarray:
    """Scratch space for :func:`step`: 7 stages, a stage argument and 5 dense coefficients."""
    return np.zeros((13, N_S))


@kernel
def step(s: np.ndarray, hyb: np.ndarray, p: np.ndarray, dt: float, rtol: float,
         atol: float, w: np.ndarray, s_new: np.ndarray) -> float:
    """One trial step of size ``dt`` from ``s``; ``w[0]`` must hold rhs(s).

    Writes the 5th-order solution to ``s_new`` and the stages to ``w``; returns the RMS error
    norm (accept when <= 1) over the mechanical components. The stage arguments carry only
    the mechanical components: the right-hand side does not read the energy integrals, which
    the final combination integrates with the same weights.
    """
    k1, k2, k3, k4, k5, k6, k7, tmp = w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7]
    for i in range(N_MECH):
        tmp[i] = s[i] + dt * A21 * k1[i]
    rhs(tmp, hyb, p, k2)
    for i in range(N_MECH):
        tmp[i] = s[i] + dt * (A31 * k1[i] + A32 * k2[i])
    rhs(tmp, hyb, p, k3)
    for i in range(N_MECH):
        tmp[i] = s[i] + dt * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i])
    rhs(tmp, hyb, p, k4)
    for i in range(N_MECH):
        tmp[i] = s[i] + dt * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i])
    rhs(tmp, hyb, p, k5)
    for i in range(N_MECH):
        tmp[i] = s[i] + dt * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i]
                              + A65 * k5[i])
    rhs(tmp, hyb, p, k6)
    for i in range(N_S):
        s_new[i] = s[i] + dt * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i]
                                + A76 * k6[i])
    rhs(s_new, hyb, p, k7)
    acc = 0.0
    for i in range(N_MECH):
        err = dt * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i]
                    + E7 * k7[i])
        sc = atol + rtol * max(abs(s[i]), abs(s_new[i]))
        acc += (err / sc) ** 2
    return math.sqrt(acc / N_MECH)


@inline_kernel
def next_step_size(dt: float, err: float) -> float:
    """Standard step-size update for a 5th-order pair."""
    if err == 0.0:
        return dt * MAX_FACTOR
    return dt * min(MAX_FACTOR, max(MIN_FACTOR, SAFETY * err ** -0.2))


@kernel
def prepare_dense(s: np.ndarray, s_new: np.ndarray, dt: float, w: np.ndarray) -> None:
    """Coefficients of the continuous extension of the last accepted step, into ``w[8:13]``."""
    k1, k3, k4, k5, k6, k7 = w[0], w[2], w[3], w[4], w[5], w[6]
    for i in range(N_S):
        r2 = s_new[i] - s[i]
        r3 = dt * k1[i] - r2
        w[8, i] = s[i]
        w[9, i] = r2
        w[10, i] = r3
        w[11, i] = r2 - dt * k7[i] - r3
        w[12, i] = dt * (D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i]
                         + D7 * k7[i])


@inline_kernel
def dense(w: np.ndarray, theta: float, out: np.ndarray) -> None:
    """State at fraction ``theta`` of the last accepted step (4th order)."""
    t1 = 1.0 - theta
    for i in range(N_S):
        out[i] = w[8, i] + theta * (w[9, i] + t1 * (w[10, i] + theta * (w[11, i]
                                                                        + t1 * w[12, i])))
