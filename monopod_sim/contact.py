"""The viscoplastic Hunt-Crossley foot-terrain contact (paper eqs 1-6) and friction (eq 7).

Plain scalar functions compiled with numba so that the integrator's right-hand side can call
them; they are equally callable from Python (tests compare them with closed forms).
"""
from __future__ import annotations

import math

from monopod_sim.jit import inline_kernel, kernel


@inline_kernel
def damping_coefficient(k_g: float, c_a: float) -> float:
    """b_g = 1.5 c_a k_g (eq 2, the Marhefka-Orin form)."""
    return 1.5 * c_a * k_g


@kernel
def lambda_r(i: int, a: float, beta: float) -> float:
    """Coefficient of permanent deformation after impact i: 1 + a (1 - exp(-i beta)) (eq 4)."""
    return 1.0 + a * (1.0 - math.exp(-i * beta))


@kernel
def lambda_c(i: int, lambda_r_prev: float) -> float:
    """Compression coefficient of impact i: 1 for the first, lambda_r^(i-1) after (eq 3)."""
    return 1.0 if i == 1 else lambda_r_prev


@kernel
def final_depth(y_cmax: float, y_e_prev: float, lam_c: float, lam_r: float, n: float) -> float:
    """Permanent depth y_e^i after impact i (eq 6), from force continuity at y_c,max (eq 5)."""
    q = (lam_c / lam_r) ** (1.0 / n)
    return y_cmax * (1.0 - q) + y_e_prev * q


@inline_kernel
def normal_force(y_g: float, ydot_g: float, y_ref: float, lam: float, k_g: float,
                 b_g: float, n: float) -> float:
    """Hunt-Crossley normal force (eq 1), clamped at 0 (no adhesion).

    Parameters
    ----------
    y_g, ydot_g : float
        Penetration below the undeformed surface [m] and its rate [m/s] (> 0 into the ground).
    y_ref : float
        y_e^(i-1) in compression, y_e^i in restitution [m].
    lam : float
        lambda_c^i in compression, lambda_r^i in restitution.
    """
    d = y_g - y_ref
    if d <= 0.0:
        return 0.0
    f = (lam * k_g + b_g * ydot_g) * d ** n
    return f if f > 0.0 else 0.0


@inline_kernel
def friction_force(sticking: bool, f_parallel: float, f_normal: float, v_t: float,
                   slip_dir: float, mu_c: float, stick_speed: float) -> float:
    """Tangential ground force F_t (eq 7).

    In stick the ground cancels the tangential sum of all other forces ``f_parallel`` (the
    caller leaves stick once |f_parallel| reaches mu_s F_n); in slip it is Coulomb friction
    against the sliding direction, which below ``stick_speed`` is the direction the foot is
    being pushed (``slip_dir``), since sgn(v) is meaningless there.
    """
    if sticking:
        return -f_parallel
    direction = slip_dir
    if abs(v_t) >= stick_speed:
        direction = 1.0 if v_t > 0.0 else -1.0
    return -mu_c * f_normal * direction
