"""Equations of motion of the monopod (paper eqs 8-13) with energy bookkeeping.

State vector ``s`` (length :data:`N_S`): body x, y, foot x_ft, y_ft, their velocities, then
six running integrals for the energy balance. Hybrid state ``h`` (length :data:`N_H`): the
contact phase, the compression/restitution branch and stick/slip state of eqs 1 and 7, the
local contact frame of eqs 14-17 frozen at the collision point, the soil of that point, and the
hip torque held by the motor driver.
"""
from __future__ import annotations

import math

import numpy as np
from monopod_sim.jit import inline_kernel, kernel

from monopod_sim.contact import damping_coefficient, friction_force, normal_force
from monopod_sim.params import P_B, P_CA, P_G, P_K, P_L, P_M, P_MF, P_N, P_VSTICK

# Continuous state.
S_X, S_Y, S_XF, S_YF, S_VX, S_VY, S_VXF, S_VYF = range(8)
S_W_NET, S_W_POS, S_W_ABS, S_E_DAMP, S_W_NORMAL, S_W_FRICTION = range(8, 14)
N_S = 14
N_MECH = 8  # components under error control; the integrals follow them

# Hybrid state.
(H_PHASE, H_BRANCH, H_STICK, H_SLIPDIR, H_XG, H_YG, H_CPHI, H_SPHI, H_YE_PREV, H_YE,
 H_LAMC, H_LAMR, H_KG, H_MUS, H_MUC, H_A, H_BETA, H_YCMAX, H_CELL, H_IMPACT_I, H_TAU,
 H_T_TD, H_SLOW, H_REENTRY, H_IN_HOLE) = range(25)
N_H = 25
FLIGHT, STANCE = 0.0, 1.0
COMPRESSION, RESTITUTION = 0.0, 1.0


@inline_kernel
def leg_geometry(s: np.ndarray) -> tuple:
    """Leg length l, sin/cos of gamma, l-dot and gamma-dot from the body and foot states."""
    rx = s[S_XF] - s[S_X]
    ry = s[S_YF] - s[S_Y]
    vrx = s[S_VXF] - s[S_VX]
    vry = s[S_VYF] - s[S_VY]
    l = math.sqrt(rx * rx + ry * ry)
    sg = rx / l
    cg = -ry / l
    ldot = (rx * vrx + ry * vry) / l
    gdot = (-vrx * ry + rx * vry) / (l * l)
    return l, sg, cg, ldot, gdot


@inline_kernel
def leg_forces_on_foot(s: np.ndarray, tau: float, p: np.ndarray) -> tuple:
    """Spring, damper and hip-torque force on the foot (eqs 10-11 without F_x, F_y), and l."""
    l, sg, cg, ldot, gdot = leg_geometry(s)
    f_leg = p[P_K] * (p[P_L] - l) - p[P_B] * ldot
    fx = f_leg * sg + tau / l * cg
    fy = -f_leg * cg + tau / l * sg
    return fx, fy, l, sg, cg, ldot, gdot


@inline_kernel
def contact_kinematics(s: np.ndarray, h: np.ndarray) -> tuple:
    """Foot penetration y_g, its rate and the tangential speed in the contact frame (eqs 14-17)."""
    c, sn = h[H_CPHI], h[H_SPHI]
    dx = s[S_XF] - h[H_XG]
    dy = s[S_YF] - h[H_YG]
    y_g = -(-sn * dx + c * dy)
    ydot_g = -(-sn * s[S_VXF] + c * s[S_VYF])
    v_t = c * s[S_VXF] + sn * s[S_VYF]
    return y_g, ydot_g, v_t


@inline_kernel
def ground_force(s: np.ndarray, h: np.ndarray, p: np.ndarray) -> tuple:
    """Ground force on the foot: (F_x, F_y, F_n, F_t, F_parallel, v_t, y_g, ydot_g).

    F_parallel is the tangential component of every other force on the foot, its weight
    included, which static friction must balance (eq 7).
    """
    if h[H_PHASE] == FLIGHT:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    y_g, ydot_g, v_t = contact_kinematics(s, h)
    if h[H_BRANCH] == COMPRESSION:
        f_n = normal_force(y_g, ydot_g, h[H_YE_PREV], h[H_LAMC], h[H_KG],
                           damping_coefficient(h[H_KG], p[P_CA]), p[P_N])
    else:
        f_n = normal_force(y_g, ydot_g, h[H_YE], h[H_LAMR], h[H_KG],
                           damping_coefficient(h[H_KG], p[P_CA]), p[P_N])
    fx_o, fy_o, _, _, _, _, _ = leg_forces_on_foot(s, h[H_TAU], p)
    fy_o -= p[P_MF] * p[P_G]
    c, sn = h[H_CPHI], h[H_SPHI]
    f_par = c * fx_o + sn * fy_o
    f_t = friction_force(h[H_STICK] == 1.0, f_par, f_n, v_t, h[H_SLIPDIR], h[H_MUC],
                         p[P_VSTICK])
    # eqs 12-13: local (normal, tangential) -> inertial
    return (-f_n * sn + f_t * c, f_n * c + f_t * sn, f_n, f_t, f_par, v_t, y_g, ydot_g)


@inline_kernel
def rhs(s: np.ndarray, h: np.ndarray, p: np.ndarray, ds: np.ndarray) -> None:
    """Time derivative of ``s`` into ``ds`` (eqs 8-11; integrals of the energy balance)."""
    tau = h[H_TAU]
    fx_o, fy_o, l, sg, cg, ldot, gdot = leg_forces_on_foot(s, tau, p)
    fx, fy, f_n, f_t, _, v_t, _, ydot_g = ground_force(s, h, p)
    m_b, m_f, g = p[P_M], p[P_MF], p[P_G]
    ds[S_X] = s[S_VX]
    ds[S_Y] = s[S_VY]
    ds[S_XF] = s[S_VXF]
    ds[S_YF] = s[S_VYF]
    # The leg acts on body and foot with opposite forces (eqs 8-9 vs 10-11).
    ds[S_VX] = -fx_o / m_b
    ds[S_VY] = -fy_o / m_b - g
    ds[S_VXF] = (fx_o + fx) / m_f
    ds[S_VYF] = (fy_o + fy) / m_f - g
    power = tau * gdot
    ds[S_W_NET] = power
    ds[S_W_POS] = power if power > 0.0 else 0.0
    ds[S_W_ABS] = abs(power)
    ds[S_E_DAMP] = p[P_B] * ldot * ldot
    ds[S_W_NORMAL] = -f_n * ydot_g  # y_g grows into the ground, F_n pushes out
    ds[S_W_FRICTION] = f_t * v_t


@kernel
def mechanical_energy(s: np.ndarray, p: np.ndarray) -> float:
    """Kinetic + gravitational + leg-spring energy [J]."""
    l = math.sqrt((s[S_XF] - s[S_X]) ** 2 + (s[S_YF] - s[S_Y]) ** 2)
    return (0.5 * p[P_M] * (s[S_VX] ** 2 + s[S_VY] ** 2)
            + 0.5 * p[P_MF] * (s[S_VXF] ** 2 + s[S_VYF] ** 2)
            + p[P_G] * (p[P_M] * s[S_Y] + p[P_MF] * s[S_YF])
            + 0.5 * p[P_K] * (p[P_L] - l) ** 2)
