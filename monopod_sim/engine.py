"""The hybrid simulation loop: contact events, the sampled motor driver and the sensors.

One numba kernel, :func:`advance`, integrates the plant tick by tick (the sensor grid of
``docs/architecture.md``). Inside a tick the Dormand-Prince integrator runs with the contact
events of the paper located in time on its continuous extension:

* touchdown: the foot reaches the (permanently deformed) surface below it;
* maximum compression: y_g-dot changes sign, compression -> restitution (eqs 1, 5, 6);
* impact end: F_n falls below the section-5 threshold (5 N); the terrain cell remembers
  i, lambda_r^i and y_e^i (eqs 3-4, 6);
* slip -> stick when the tangential foot speed falls below 1e-4 m/s and the static limit holds;
  stick -> slip when |F_parallel| reaches mu_s F_n (eq 7).

At every tick the sensors are sampled, and the motor driver law of :mod:`monopod_msgs_py.driver`
(the contract's contact rule on the measured axial force, then the servo / stance torque) sets
the hip torque held until the next tick: the engine compiles the contract's own functions.

The kernels work on flat float64 arrays; :data:`TRUTH_FIELDS` and :data:`EVENT_FIELDS` name
the columns of the two logs they fill (:data:`TRUTH_COL`, :data:`EVENT_COL` by name).
"""
from __future__ import annotations

import math

import numpy as np
from monopod_sim.jit import inline_kernel, kernel

from monopod_msgs_py import driver
from monopod_msgs_py.samples import COL
from monopod_sim.contact import final_depth, lambda_c, lambda_r
from monopod_sim.dynamics import (COMPRESSION, FLIGHT, H_A, H_BETA, H_BRANCH, H_CELL, H_CPHI,
                                  H_IMPACT_I, H_KG, H_LAMC, H_LAMR, H_MUC, H_MUS, H_PHASE,
                                  H_IN_HOLE, H_REENTRY, H_SLIPDIR, H_SLOW, H_SPHI, H_STICK, H_T_TD,
                                  H_TAU, H_XG, H_YCMAX, H_YE, H_YE_PREV, H_YG, N_S,
                                  RESTITUTION, S_E_DAMP, S_VX, S_VXF, S_VY, S_VYF, S_W_ABS,
                                  S_W_FRICTION, S_W_NET, S_W_NORMAL, S_W_POS, S_X, S_XF, S_Y,
                                  S_YF, STANCE, ground_force, leg_geometry, mechanical_energy,
                                  rhs)
from monopod_sim.integrator import dense, new_work, next_step_size, prepare_dense, step
from monopod_sim.params import (P_ATOL, P_FALL_H, P_FEND, P_G, P_KD, P_KP, P_L,
                                P_LO_THR, P_MAX_STANCE, P_MF, P_N, P_QA, P_QL, P_RATE, P_RTOL, P_SACC,
                                P_SAR, P_SF, P_SGYR, P_SLR, P_TAUMAX, P_TD_THR, P_VSTICK)
from monopod_sim.terrain import MEM_I, MEM_LAM, MEM_YE, T_A, T_BETA, T_KG, T_MUC, T_MUS, T_Y

next_in_contact = kernel(driver.next_in_contact)
hip_torque = kernel(driver.hip_torque)

# Event kinds (also the codes of the event log).
EV_TOUCHDOWN, EV_MAX_COMPRESSION, EV_IMPACT_END, EV_SLIP, EV_STICK = 1, 2, 3, 4, 5
# "Slow slip": the foot moves slower than the stick speed but the static limit is exceeded.
# There it sticks as soon as |F_par| <= mu_s F_n, or becomes an ordinary slip once it is
# faster than the stick speed; watching both keeps the friction force from chattering.
EV_STICK_LIMIT, EV_LEAVE_SLOW = 6, 7
# An impact that ends (F_n below the section-5 threshold) with the foot still under the
# surface: the next touchdown is where the foot comes back to that release depth, unless it
# first clears the surface, after which it is the surface again. Without this a foot that
# never leaves the ground (standing, a bounce that only unloads the leg) sinks forever.
EV_SURFACE_CLEAR = 8
# Re-loading: in restitution the penetration exceeds the impact's maximum compression again
# (a foot that rebounds and is driven back in, e.g. by the body landing after the foot's
# impact spike). The soil then follows its virgin (compression) law again from y_c,max, where
# the two laws give the same force (eq 5), and the next maximum compression sets a new
# permanent depth (eq 6). Without it a re-loaded soil stayed on the stiffer restitution law
# for the rest of the impact.
EV_RELOAD = 9
MAX_ACTIVE_EVENTS = 4
# Event-log columns: the code, the time, the 8 mechanical states (S_X..S_VYF) at the event,
# the contact point (x_g, y_g), the contact-frame slope phi [rad], and two event-specific values:
# touchdown: impact index i, y_e before; max compression: y_g, new y_e; impact end: y_e,
# lambda_r; slip: F_parallel, 0; stick: stick flag, 0; re-loading: y_c,max, y_e.
EVENT_FIELDS = ("code", "t", "x", "y", "x_ft", "y_ft", "vx", "vy", "vx_ft", "vy_ft", "x_g", "y_g",
                "slope", "aux1", "aux2")
EVENT_COL = {name: i for i, name in enumerate(EVENT_FIELDS)}
N_EV_COLS = len(EVENT_FIELDS)

# Clock / driver state (int64 vector).
C_TICK, C_SAMPLED, C_IN_CONTACT, C_STRIDE, C_N_SENS, C_N_EV, C_STEPS = 0, 1, 2, 3, 4, 5, 6
N_C = 7

# Truth-log columns.
TRUTH_FIELDS = ("t", "x", "y", "x_ft", "y_ft", "vx", "vy", "vx_ft", "vy_ft", "F_x", "F_y",
                "F_n", "F_t", "tau", "phase", "stick", "slope", "W_net", "W_pos", "W_abs",
                "E_leg_damping", "W_ground_normal", "W_ground_friction", "E_mech")
N_TRUTH = len(TRUTH_FIELDS)
TRUTH_COL = {name: i for i, name in enumerate(TRUTH_FIELDS)}
# Both logs hold the mechanical state in S_X..S_VYF order from these columns on.
EV_STATE, TR_STATE = EVENT_COL["x"], TRUTH_COL["x"]
assert EVENT_FIELDS[EV_STATE:EV_STATE + 8] == TRUTH_FIELDS[TR_STATE:TR_STATE + 8]

# Kernel exit codes.
ST_DONE, ST_DECISION, ST_FALL, ST_STUCK, ST_OFF_TERRAIN, ST_NUMERIC, ST_EVENT_OVERFLOW = range(7)

# Sensor-noise slots (columns of the standard-normal draws) and biases.
Z_FA, Z_FL, Z_AR, Z_LR, Z_AX, Z_AZ, Z_GY = range(7)
N_Z = 7
B_AX, B_AZ, B_GY = 0, 1, 2

# Column indices as module-level ints, which numba compiles as constants.
(_EV_CODE, _EV_T, _EV_XG, _EV_YG, _EV_SLOPE, _EV_AUX1, _EV_AUX2) = (
    EVENT_COL[k] for k in ("code", "t", "x_g", "y_g", "slope", "aux1", "aux2"))
(_TR_T, _TR_FX, _TR_FY, _TR_FN, _TR_FT, _TR_TAU, _TR_PHASE, _TR_STICK, _TR_SLOPE, _TR_W_NET,
 _TR_W_POS, _TR_W_ABS, _TR_E_DAMP, _TR_W_NORMAL, _TR_W_FRICTION, _TR_E_MECH) = (
    TRUTH_COL[k] for k in ("t", "F_x", "F_y", "F_n", "F_t", "tau", "phase", "stick", "slope",
                           "W_net", "W_pos", "W_abs", "E_leg_damping", "W_ground_normal",
                           "W_ground_friction", "E_mech"))
(_S_T, _S_FA, _S_FL, _S_ANGLE, _S_LENGTH, _S_ANGLE_RATE, _S_LENGTH_RATE, _S_AX, _S_AZ,
 _S_GY) = (COL[k] for k in ("t", "force_axial", "force_lateral", "leg_angle", "leg_length",
                            "leg_angle_rate", "leg_length_rate", "accel_x", "accel_z", "gyro_y"))

MIN_STEP_S = 1e-13
ROOT_TOL_S = 1e-12


@inline_kernel
def surface(x: float, table: np.ndarray, x0: float, dx: float) -> tuple:
    """Undeformed height, tan(phi) and node index at x (linear between nodes)."""
    n = table.shape[0]
    u = (x - x0) / dx
    j = int(math.floor(u))
    if j < 0:
        j = 0
    elif j > n - 2:
        j = n - 2
    tan_phi = (table[j + 1, T_Y] - table[j, T_Y]) / dx
    y = table[j, T_Y] + (u - j) * (table[j + 1, T_Y] - table[j, T_Y])
    cell = int(math.floor(u + 0.5))
    if cell < 0:
        cell = 0
    elif cell > n - 1:
        cell = n - 1
    return y, tan_phi, cell


@inline_kernel
def touchdown_gap(s: np.ndarray, table: np.ndarray, x0: float, dx: float,
                  memory: np.ndarray) -> float:
    """Penetration of the foot below the deformed surface under it (>= 0: in contact)."""
    y, tan_phi, cell = surface(s[S_XF], table, x0, dx)
    cphi = 1.0 / math.sqrt(1.0 + tan_phi * tan_phi)
    return -cphi * (s[S_YF] - y) - memory[cell, MEM_YE]


@inline_kernel
def hole_gap(s: np.ndarray, h: np.ndarray, table: np.ndarray, x0: float, dx: float,
             memory: np.ndarray) -> float:
    """Penetration of the foot below the bottom of the footprint it just left."""
    y, tan_phi, _ = surface(s[S_XF], table, x0, dx)
    cphi = 1.0 / math.sqrt(1.0 + tan_phi * tan_phi)
    return -cphi * (s[S_YF] - y) - memory[int(h[H_CELL]), MEM_YE]


@kernel
def event_value(kind: int, s: np.ndarray, h: np.ndarray, p: np.ndarray, table: np.ndarray,
                x0: float, dx: float, memory: np.ndarray) -> float:
    """Event function, oriented so that the event fires when it rises through zero."""
    if kind == EV_TOUCHDOWN:
        if h[H_IN_HOLE] == 1.0:
            return hole_gap(s, h, table, x0, dx, memory) - h[H_REENTRY]
        return touchdown_gap(s, table, x0, dx, memory)
    if kind == EV_SURFACE_CLEAR:
        return -(hole_gap(s, h, table, x0, dx, memory) + memory[int(h[H_CELL]), MEM_YE])
    _, _, f_n, _, f_par, v_t, y_g, ydot_g = ground_force(s, h, p)
    if kind == EV_MAX_COMPRESSION:
        return -ydot_g
    if kind == EV_RELOAD:
        return y_g - h[H_YCMAX]
    if kind == EV_IMPACT_END:
        return p[P_FEND] - f_n
    if kind == EV_SLIP:
        return abs(f_par) - h[H_MUS] * f_n
    if kind == EV_STICK_LIMIT:
        return h[H_MUS] * f_n - abs(f_par)
    if kind == EV_LEAVE_SLOW:
        return abs(v_t) - p[P_VSTICK]
    return p[P_VSTICK] - abs(v_t)  # EV_STICK


@kernel
def active_events(h: np.ndarray, out: np.ndarray) -> int:
    """Event kinds watched in the current hybrid mode, into ``out``; returns their number."""
    if h[H_PHASE] == FLIGHT:
        out[0] = EV_TOUCHDOWN
        if h[H_IN_HOLE] == 1.0:
            out[1] = EV_SURFACE_CLEAR
            return 2
        return 1
    n = 1
    if h[H_BRANCH] == COMPRESSION:
        out[0] = EV_MAX_COMPRESSION
    else:
        out[0] = EV_IMPACT_END
        out[1] = EV_RELOAD
        n = 2
    if h[H_STICK] == 1.0:
        out[n] = EV_SLIP
        return n + 1
    if h[H_SLOW] == 1.0:
        out[n] = EV_STICK_LIMIT
        out[n + 1] = EV_LEAVE_SLOW
        return n + 2
    out[n] = EV_STICK
    return n + 1


@kernel
def locate(kind: int, w: np.ndarray, dt: float, v_hi: float, h: np.ndarray, p: np.ndarray,
           table: np.ndarray, x0: float, dx: float, memory: np.ndarray, v_lo: float,
           tmp: np.ndarray) -> float:
    """Fraction of the last step at which event ``kind`` fires (Illinois on the dense output).

    Returns the upper end of the final bracket, so the state there is on the fired side.
    """
    lo, hi = 0.0, 1.0
    f_lo, f_hi = v_lo, v_hi
    side = 0
    for _ in range(100):
        if (hi - lo) * dt < ROOT_TOL_S:
            break
        th = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        if not (lo < th < hi):
            th = 0.5 * (lo + hi)
        dense(w, th, tmp)
        f = event_value(kind, tmp, h, p, table, x0, dx, memory)
        if f >= 0.0:
            hi, f_hi = th, f
            if side == 1:
                f_lo *= 0.5
            side = 1
        else:
            lo, f_lo = th, f
            if side == -1:
                f_hi *= 0.5
            side = -1
    return hi


@kernel
def log_event(code: int, t: float, s: np.ndarray, h: np.ndarray, aux1: float, aux2: float,
              events: np.ndarray, c: np.ndarray) -> bool:
    """Append an event row; False when the log is full."""
    k = c[C_N_EV]
    if k >= events.shape[0]:
        return False
    events[k, _EV_CODE] = code
    events[k, _EV_T] = t
    for i in range(8):
        events[k, EV_STATE + i] = s[S_X + i]
    events[k, _EV_XG] = h[H_XG]
    events[k, _EV_YG] = h[H_YG]
    events[k, _EV_SLOPE] = math.atan2(h[H_SPHI], h[H_CPHI])
    events[k, _EV_AUX1] = aux1
    events[k, _EV_AUX2] = aux2
    c[C_N_EV] = k + 1
    return True


@kernel
def try_stick(s: np.ndarray, h: np.ndarray, p: np.ndarray) -> None:
    """Enter stick if the static limit holds (eq 7), else keep slipping the way F_par pushes.

    Entering stick removes the residual tangential speed (< 1e-4 m/s); its kinetic energy is
    booked as friction loss so the energy balance still closes.
    """
    _, _, f_n, _, f_par, v_t, _, _ = ground_force(s, h, p)
    slow = abs(v_t) <= p[P_VSTICK]
    h[H_SLOW] = 0.0
    if abs(f_par) <= h[H_MUS] * f_n and slow:
        h[H_STICK] = 1.0
        s[S_VXF] -= v_t * h[H_CPHI]
        s[S_VYF] -= v_t * h[H_SPHI]
        s[S_W_FRICTION] -= 0.5 * p[P_MF] * v_t * v_t
    else:
        h[H_STICK] = 0.0
        if slow:
            h[H_SLOW] = 1.0
            h[H_SLIPDIR] = 1.0 if f_par > 0.0 else -1.0
        else:
            h[H_SLIPDIR] = 1.0 if v_t > 0.0 else -1.0


@kernel
def apply_event(kind: int, t: float, s: np.ndarray, h: np.ndarray, p: np.ndarray,
                table: np.ndarray, x0: float, dx: float, memory: np.ndarray,
                events: np.ndarray, c: np.ndarray) -> bool:
    """Switch the hybrid mode for a fired event and log it; False if the log overflowed."""
    if kind == EV_TOUCHDOWN:
        y, tan_phi, cell = surface(s[S_XF], table, x0, dx)
        if h[H_IN_HOLE] == 1.0:
            cell = int(h[H_CELL])  # still inside its footprint: lands on its bottom
        cphi = 1.0 / math.sqrt(1.0 + tan_phi * tan_phi)
        i = int(memory[cell, MEM_I]) + 1
        h[H_PHASE] = STANCE
        h[H_BRANCH] = COMPRESSION
        h[H_XG] = s[S_XF]
        h[H_YG] = y
        h[H_CPHI] = cphi
        h[H_SPHI] = tan_phi * cphi
        h[H_CELL] = cell
        h[H_IMPACT_I] = i
        h[H_KG] = table[cell, T_KG]
        h[H_MUS] = table[cell, T_MUS]
        h[H_MUC] = table[cell, T_MUC]
        h[H_A] = table[cell, T_A]
        h[H_BETA] = table[cell, T_BETA]
        h[H_YE_PREV] = memory[cell, MEM_YE]
        h[H_LAMC] = lambda_c(i, memory[cell, MEM_LAM])
        h[H_LAMR] = max(lambda_r(i, h[H_A], h[H_BETA]), h[H_LAMC])
        h[H_YE] = h[H_YE_PREV]
        h[H_T_TD] = t
        h[H_REENTRY] = 0.0
        h[H_IN_HOLE] = 0.0
        try_stick(s, h, p)
        return log_event(EV_TOUCHDOWN, t, s, h, i, h[H_YE_PREV], events, c)
    if kind == EV_MAX_COMPRESSION:
        y_g = -(-h[H_SPHI] * (s[S_XF] - h[H_XG]) + h[H_CPHI] * (s[S_YF] - h[H_YG]))
        h[H_YCMAX] = y_g
        h[H_YE] = final_depth(y_g, h[H_YE_PREV], h[H_LAMC], h[H_LAMR], p[P_N])
        h[H_BRANCH] = RESTITUTION
        return log_event(EV_MAX_COMPRESSION, t, s, h, y_g, h[H_YE], events, c)
    if kind == EV_RELOAD:
        h[H_BRANCH] = COMPRESSION
        return log_event(EV_RELOAD, t, s, h, h[H_YCMAX], h[H_YE], events, c)
    if kind == EV_IMPACT_END:
        cell = int(h[H_CELL])
        memory[cell, MEM_I] = h[H_IMPACT_I]
        memory[cell, MEM_LAM] = h[H_LAMR]
        memory[cell, MEM_YE] = h[H_YE]
        h[H_PHASE] = FLIGHT
        h[H_STICK] = 0.0
        h[H_SLOW] = 0.0
        # Until the foot rises above the undeformed surface it is inside its own footprint:
        # it can land again only on the footprint's bottom (at the depth it left from, if it
        # left below it), not on the rim of a neighbouring cell (no bulldozing, assumption ii).
        gap = hole_gap(s, h, table, x0, dx, memory)
        h[H_IN_HOLE] = 1.0 if gap + memory[cell, MEM_YE] > 0.0 else 0.0
        h[H_REENTRY] = max(0.0, gap) if h[H_IN_HOLE] == 1.0 else 0.0
        return log_event(EV_IMPACT_END, t, s, h, h[H_YE], h[H_LAMR], events, c)
    if kind == EV_SLIP:
        _, _, _, _, f_par, _, _, _ = ground_force(s, h, p)
        h[H_STICK] = 0.0
        h[H_SLOW] = 1.0
        h[H_SLIPDIR] = 1.0 if f_par > 0.0 else -1.0
        return log_event(EV_SLIP, t, s, h, f_par, 0.0, events, c)
    if kind == EV_LEAVE_SLOW:
        h[H_SLOW] = 0.0
        return True
    if kind == EV_SURFACE_CLEAR:
        h[H_REENTRY] = 0.0
        h[H_IN_HOLE] = 0.0
        return True
    try_stick(s, h, p)  # EV_STICK, EV_STICK_LIMIT
    return log_event(EV_STICK, t, s, h, h[H_STICK], 0.0, events, c)


@inline_kernel
def integrate_interval(t: float, t_end: float, s: np.ndarray, h: np.ndarray, p: np.ndarray,
                       table: np.ndarray, x0: float, dx: float, memory: np.ndarray,
                       dt_try: np.ndarray, w: np.ndarray, events: np.ndarray,
                       c: np.ndarray, scratch: np.ndarray, kinds: np.ndarray,
                       w0_valid: bool) -> int:
    """Integrate from t to t_end with the hybrid events; returns a kernel status code.

    ``w[0]`` is rhs(s) on return (the left-limit derivative at t_end, used by the IMU);
    ``w0_valid``: it already is rhs(s) for the current ``h`` on entry (the held torque did
    not change), so the first stage is not evaluated again. ``scratch`` (4 x N_S) and
    ``kinds`` are work space, allocated once per :func:`advance`.
    """
    s_new, tmp, v_old, v_new = scratch[0], scratch[1], scratch[2], scratch[3]
    if not w0_valid:
        rhs(s, h, p, w[0])
    rtol, atol = p[P_RTOL], p[P_ATOL]
    fresh = True  # event values at s must be (re)computed
    while t_end - t > MIN_STEP_S:
        left = t_end - t
        # Split what is left of the tick evenly rather than ending on a sliver of a step.
        dt = left / math.ceil(left / dt_try[0] - 1e-9)
        truncated = dt < dt_try[0]
        err = step(s, h, p, dt, rtol, atol, w, s_new)
        c[C_STEPS] += 1
        if not err <= 1.0:
            dt_try[0] = next_step_size(dt, err) if err == err else 0.1 * dt
            if dt_try[0] < MIN_STEP_S:
                return ST_NUMERIC
            continue
        n_k = active_events(h, kinds)
        best_kind = 0
        best_th = 2.0
        if fresh:
            for j in range(n_k):
                v_old[j] = event_value(kinds[j], s, h, p, table, x0, dx, memory)
            fresh = False
        prepared = False
        for j in range(n_k):
            v_new[j] = event_value(kinds[j], s_new, h, p, table, x0, dx, memory)
            # A touchdown function can start at exactly zero: an impact that ends with the
            # foot still sinking sets the re-entry depth to where the foot is. Leaving zero
            # upward is then a crossing; without it the foot fell through the ground.
            if (v_old[j] < 0.0 and v_new[j] >= 0.0) or (
                    kinds[j] == EV_TOUCHDOWN and v_old[j] == 0.0 and v_new[j] > 0.0):
                if not prepared:
                    prepare_dense(s, s_new, dt, w)
                    prepared = True
                th = locate(kinds[j], w, dt, v_new[j], h, p, table, x0, dx, memory,
                            v_old[j], tmp)
                if th < best_th:
                    best_th, best_kind = th, kinds[j]
        if best_kind != 0:
            dense(w, best_th, s)
            t += best_th * dt
            if not apply_event(best_kind, t, s, h, p, table, x0, dx, memory, events, c):
                return ST_EVENT_OVERFLOW
            # A grazing impact can already be below the end force at maximum compression.
            if (best_kind == EV_MAX_COMPRESSION and
                    event_value(EV_IMPACT_END, s, h, p, table, x0, dx, memory) >= 0.0):
                if not apply_event(EV_IMPACT_END, t, s, h, p, table, x0, dx, memory, events,
                                   c):
                    return ST_EVENT_OVERFLOW
            rhs(s, h, p, w[0])
            fresh = True
            continue
        for j in range(n_k):
            v_old[j] = v_new[j]
        s[:] = s_new
        t += dt
        w[0, :] = w[6]
        # A step shortened to fit the tick says nothing against the longer trial step.
        grown = next_step_size(dt, err)
        dt_try[0] = max(dt_try[0], grown) if truncated else grown
    return ST_DONE


@inline_kernel
def tick_time(tick: int, p: np.ndarray) -> float:
    """Time of sensor tick ``tick`` [s]: k / rate, which round-trips exactly through a
    nanosecond ROS stamp (k * (1 / rate) does not)."""
    return tick / p[P_RATE]


@inline_kernel
def quantize(value: float, resolution: float) -> float:
    """Encoder reading with the given resolution (0 = exact)."""
    if resolution <= 0.0:
        return value
    return resolution * math.floor(value / resolution + 0.5)


@inline_kernel
def sample_sensors(t: float, s: np.ndarray, h: np.ndarray, p: np.ndarray, acc: np.ndarray,
                   z: np.ndarray, bias: np.ndarray, row: np.ndarray) -> None:
    """Measurements at one tick into ``row`` (layout monopod_msgs_py.samples.SENSOR_FIELDS).

    ``acc`` is the state derivative just before the tick (the torque of the ending tick), so
    the IMU reading is causal.
    """
    fx, fy, _, _, _, _, _, _ = ground_force(s, h, p)
    l, sg, cg, ldot, gdot = leg_geometry(s)
    row[_S_T] = t
    row[_S_FA] = -fx * sg + fy * cg + p[P_SF] * z[Z_FA]
    row[_S_FL] = fx * cg + fy * sg + p[P_SF] * z[Z_FL]
    row[_S_ANGLE] = quantize(math.atan2(sg, cg), p[P_QA])
    row[_S_LENGTH] = quantize(l, p[P_QL])
    row[_S_ANGLE_RATE] = gdot + p[P_SAR] * z[Z_AR]
    row[_S_LENGTH_RATE] = ldot + p[P_SLR] * z[Z_LR]
    row[_S_AX] = acc[S_VX] + bias[B_AX] + p[P_SACC] * z[Z_AX]
    row[_S_AZ] = acc[S_VY] + p[P_G] + bias[B_AZ] + p[P_SACC] * z[Z_AZ]
    row[_S_GY] = bias[B_GY] + p[P_SGYR] * z[Z_GY]


@inline_kernel
def driver_torque(row: np.ndarray, in_contact: bool, cmd: np.ndarray, p: np.ndarray) -> float:
    """Hip torque of the embedded driver for the coming tick: the contract's
    :func:`monopod_msgs_py.driver.hip_torque` on the flat arrays (cmd = [gamma_td, tau_s])."""
    return hip_torque(in_contact, cmd[0], cmd[1], row[_S_ANGLE], row[_S_ANGLE_RATE], p[P_KP],
                      p[P_KD], p[P_TAUMAX])


@inline_kernel
def log_truth(t: float, s: np.ndarray, h: np.ndarray, p: np.ndarray, table: np.ndarray,
              x0: float, dx: float, row: np.ndarray) -> None:
    """Ground-truth row (columns TRUTH_FIELDS)."""
    fx, fy, f_n, f_t, _, _, _, _ = ground_force(s, h, p)
    row[_TR_T] = t
    for i in range(8):
        row[TR_STATE + i] = s[S_X + i]
    row[_TR_FX] = fx
    row[_TR_FY] = fy
    row[_TR_FN] = f_n
    row[_TR_FT] = f_t
    row[_TR_TAU] = h[H_TAU]
    row[_TR_PHASE] = h[H_PHASE]
    row[_TR_STICK] = h[H_STICK]
    if h[H_PHASE] == STANCE:
        row[_TR_SLOPE] = math.atan2(h[H_SPHI], h[H_CPHI])
    else:
        row[_TR_SLOPE] = math.atan(surface(s[S_XF], table, x0, dx)[1])
    row[_TR_W_NET] = s[S_W_NET]
    row[_TR_W_POS] = s[S_W_POS]
    row[_TR_W_ABS] = s[S_W_ABS]
    row[_TR_E_DAMP] = s[S_E_DAMP]
    row[_TR_W_NORMAL] = s[S_W_NORMAL]
    row[_TR_W_FRICTION] = s[S_W_FRICTION]
    row[_TR_E_MECH] = mechanical_energy(s, p)


@inline_kernel
def health(s: np.ndarray, h: np.ndarray, t: float, p: np.ndarray, table: np.ndarray,
           x0: float, dx: float) -> int:
    """ST_DONE while the run is healthy, else why it is not."""
    for i in range(8):
        if not math.isfinite(s[i]):
            return ST_NUMERIC
    x_end = x0 + dx * (table.shape[0] - 1)
    if not (x0 <= s[S_XF] <= x_end and x0 <= s[S_X] <= x_end):
        return ST_OFF_TERRAIN
    if s[S_Y] - surface(s[S_X], table, x0, dx)[0] < p[P_FALL_H]:
        return ST_FALL
    if h[H_PHASE] == STANCE and t - h[H_T_TD] > p[P_MAX_STANCE]:
        return ST_STUCK
    return ST_DONE


@kernel
def advance(s: np.ndarray, h: np.ndarray, c: np.ndarray, last_row: np.ndarray,
            cmd: np.ndarray, p: np.ndarray, table: np.ndarray, x0: float, dx: float,
            memory: np.ndarray, noise: np.ndarray, bias: np.ndarray, n_ticks: int,
            stop_on_decision: bool, dt_try: np.ndarray, sensors_out: np.ndarray,
            truth_out: np.ndarray, events_out: np.ndarray) -> int:
    """Run the plant for up to ``n_ticks`` new sensor ticks.

    Returns ST_DONE after the last tick, ST_DECISION right after sampling a liftoff tick (when
    ``stop_on_decision``; the caller sets ``cmd`` and calls again, which resumes at that tick),
    or a failure code. ``c`` carries the tick counter, the driver's contact flag and the
    output counts across calls; ``noise[j]`` are the standard-normal draws of the j-th new tick.
    """
    w = new_work()
    scratch = np.zeros((4, N_S))
    kinds = np.zeros(MAX_ACTIVE_EVENTS, dtype=np.int64)
    rhs(s, h, p, w[0])
    c[C_N_SENS] = 0
    c[C_N_EV] = 0
    while True:
        t = tick_time(c[C_TICK], p)
        if c[C_SAMPLED] == 0:
            j = c[C_N_SENS]
            if j >= n_ticks:
                return ST_DONE
            sample_sensors(t, s, h, p, w[0], noise[j], bias, last_row)
            sensors_out[j, :] = last_row
            log_truth(t, s, h, p, table, x0, dx, truth_out[j])
            c[C_N_SENS] = j + 1
            c[C_SAMPLED] = 1
            was = c[C_IN_CONTACT] == 1
            now = next_in_contact(was, last_row[_S_FA], p[P_TD_THR], p[P_LO_THR])
            c[C_IN_CONTACT] = 1 if now else 0
            status = health(s, h, t, p, table, x0, dx)
            if status != ST_DONE:
                return status
            if was and not now:
                c[C_STRIDE] += 1
                if stop_on_decision:
                    return ST_DECISION
        tau = driver_torque(last_row, c[C_IN_CONTACT] == 1, cmd, p)
        # w[0] = rhs(s) for the held torque (FSAL of the last step, or the rhs after an event):
        # with the same torque (a stance tick: constant tau_s) it is reused as it is. The
        # sign test keeps -0.0 and 0.0 apart, so reuse is bit-identical to re-evaluating.
        same_tau = tau == h[H_TAU] and math.copysign(1.0, tau) == math.copysign(1.0, h[H_TAU])
        h[H_TAU] = tau
        status = integrate_interval(t, tick_time(c[C_TICK] + 1, p), s, h, p, table, x0, dx,
                                    memory, dt_try, w, events_out, c, scratch,
                                    kinds, same_tau)
        if status != ST_DONE:
            return status
        c[C_TICK] += 1
        c[C_SAMPLED] = 0
