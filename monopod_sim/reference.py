"""Reference integration of the hybrid plant with ``scipy.integrate.solve_ivp``.

The same model as :mod:`monopod_sim.engine`, integrated the straightforward way so that the
fast engine can be checked against it and timed against it: the right-hand side is
:func:`monopod_sim.dynamics.rhs` (eqs 8-13), the contact events of eqs 1-7 are solve_ivp
terminal events with direction +1 on :func:`monopod_sim.engine.event_value`, and a fired event
switches the hybrid mode with :func:`monopod_sim.engine.apply_event`. The motor driver is
sampled on the 1 kHz tick grid with zero-order hold (:func:`monopod_sim.engine.sample_sensors`,
:func:`monopod_sim.engine.driver_torque`), so every tick is its own solve_ivp call. Open loop
(the plant's current command every stride) and noiseless sensors; use a tight implicit method
(Radau, rtol 1e-10) as the accuracy reference.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp
from scipy.integrate._ivp.ivp import OdeResult

from monopod_msgs_py.samples import N_SENSOR_FIELDS
from monopod_sim import engine
from monopod_sim.dynamics import H_TAU, N_S, rhs
from monopod_sim.params import P_LO_THR, P_TD_THR
from monopod_sim.plant import Plant

REFERENCE_METHOD = "Radau"
REFERENCE_RTOL = 1e-10
REFERENCE_ATOL = 1e-12
MAX_EVENTS = 100_000
EVENT_KINDS = (engine.EV_TOUCHDOWN, engine.EV_MAX_COMPRESSION, engine.EV_IMPACT_END,
               engine.EV_SLIP, engine.EV_STICK, engine.EV_STICK_LIMIT, engine.EV_LEAVE_SLOW,
               engine.EV_SURFACE_CLEAR, engine.EV_RELOAD)


@dataclass
class ReferenceRun:
    """What :func:`simulate` produced.

    Attributes
    ----------
    truth : numpy.ndarray
        ``(n, N_TRUTH)`` ground truth at the ticks (engine.TRUTH_FIELDS).
    events : numpy.ndarray
        ``(m, N_EV_COLS)`` the located hybrid events (engine event-log layout).
    memory : numpy.ndarray
        The terrain's impact memory at the end.
    n_rhs : int
        Right-hand-side evaluations (Jacobian differences included).
    wall_s : float
        Wall-clock time of the integration.
    """

    truth: np.ndarray
    events: np.ndarray
    memory: np.ndarray
    n_rhs: int
    wall_s: float


def on_fired_side(event: Callable[[float, np.ndarray], float], sol: OdeResult, t_root: float,
                  t_end: float) -> tuple[float, np.ndarray]:
    """Time and state just past a located root, where the event has fired.

    solve_ivp's root may sit a hair before the crossing; the engine restarts after it (the
    upper end of its bracket), and the transitions test strict inequalities there (a stick
    attempt needs |v_t| < 1e-4 m/s), so step forward by the engine's root tolerance.
    """
    t_fire = t_root
    y = sol.sol(t_fire)
    while event(t_fire, y) <= 0.0 and t_fire < t_end:
        t_fire = min(t_fire + engine.ROOT_TOL_S, t_end)
        y = sol.sol(t_fire)
    return t_fire, y


def simulate(plant: Plant, n_ticks: int, method: str = REFERENCE_METHOD,
             rtol: float = REFERENCE_RTOL, atol: float = REFERENCE_ATOL) -> ReferenceRun:
    """Integrate ``n_ticks`` sensor ticks from a plant's current state with solve_ivp.

    The plant itself is left untouched (its terrain memory is copied). Its sensors are taken
    as noiseless and its command is held for the whole run.
    """
    p = plant.params.vector()
    terrain = plant.terrain.copy()
    table, x0, dx, memory = terrain.table, terrain.x0_m, terrain.dx_m, terrain.memory
    s, h = plant.state, plant.hybrid
    cmd = np.array(plant.command)
    clock = np.zeros(engine.N_C, dtype=np.int64)
    events = np.empty((MAX_EVENTS, engine.N_EV_COLS))
    row = np.zeros(N_SENSOR_FIELDS)
    no_noise, no_bias = np.zeros(engine.N_Z), np.zeros(3)
    acc = np.empty(N_S)
    truth = np.empty((n_ticks, engine.N_TRUTH))
    kinds = np.zeros(engine.MAX_ACTIVE_EVENTS, dtype=np.int64)
    n_rhs = 0

    def fun(_t: float, y: np.ndarray) -> np.ndarray:
        nonlocal n_rhs
        n_rhs += 1
        out = np.empty(N_S)
        rhs(np.ascontiguousarray(y), h, p, out)
        return out

    def event_fn(kind: int) -> Callable[[float, np.ndarray], float]:
        def g(_t: float, y: np.ndarray) -> float:
            return engine.event_value(kind, np.ascontiguousarray(y), h, p, table, x0, dx,
                                      memory)
        g.terminal = True
        g.direction = 1.0  # engine orientation: fires when rising through zero
        return g

    event_fns = {kind: event_fn(kind) for kind in EVENT_KINDS}

    def fire(kind: int, t: float) -> None:
        if not engine.apply_event(kind, t, s, h, p, table, x0, dx, memory, events, clock):
            raise RuntimeError("reference event log overflowed")

    in_contact = False
    wall0 = time.perf_counter()
    for k in range(n_ticks):
        t = engine.tick_time(k, p)
        rhs(s, h, p, acc)
        engine.sample_sensors(t, s, h, p, acc, no_noise, no_bias, row)
        engine.log_truth(t, s, h, p, table, x0, dx, truth[k])
        in_contact = engine.next_in_contact(in_contact, row[1], p[P_TD_THR], p[P_LO_THR])
        h[H_TAU] = engine.driver_torque(row, in_contact, cmd, p)
        t_end = engine.tick_time(k + 1, p)
        while t_end - t > engine.MIN_STEP_S:
            n_k = engine.active_events(h, kinds)
            watched = [int(kinds[j]) for j in range(n_k)]
            sol = solve_ivp(fun, (t, t_end), s, method=method, rtol=rtol, atol=atol,
                            events=[event_fns[kind] for kind in watched], dense_output=True)
            if not sol.success:
                raise RuntimeError(f"solve_ivp failed at t={t:.6f} s: {sol.message}")
            if sol.status != 1:
                s[:] = sol.y[:, -1]
                t = t_end
                continue
            j = min((j for j in range(n_k) if sol.t_events[j].size),
                    key=lambda j: sol.t_events[j][0])
            t, s[:] = on_fired_side(event_fns[watched[j]], sol, float(sol.t_events[j][0]),
                                    t_end)
            fire(watched[j], t)
            # As in the engine: a grazing impact can end at its maximum compression.
            if (watched[j] == engine.EV_MAX_COMPRESSION and
                    engine.event_value(engine.EV_IMPACT_END, s, h, p, table, x0, dx,
                                       memory) >= 0.0):
                fire(engine.EV_IMPACT_END, t)
    wall = time.perf_counter() - wall0
    return ReferenceRun(truth, events[:clock[engine.C_N_EV]].copy(), memory, n_rhs, wall)
