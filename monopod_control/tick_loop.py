"""The controller's per-tick loop, compiled: estimator, contact rule, liftoff handling, decision.

One numba call per batch of sensor ticks (:func:`process`) runs the body-state estimator's
kernel (:mod:`monopod_control.estimator`), walks the contact column for touchdown and liftoff
ticks, measures each touchdown ground point (eqs 18-19, :mod:`monopod_control.touchdown`),
logs the stance rows (:mod:`monopod_control.stance_log`), tells a graze from a stance, ramps
the targets, and at a liftoff asks the x-MP decision kernel (:func:`monopod_control.xmp.
decide_kernel`) for the next command. It returns to Python after each command, so the facade
(:class:`monopod_control.controller.Controller`) only builds the command and its log record;
a policy without a kernel (the Raibert baseline) or an estimator other than the body-state
kernel (a true-state stand-in) is served at that edge: the loop returns
:data:`DECIDE_IN_PYTHON`, the facade calls the policy and records its answer with
:func:`record_decision`.

All state is in flat float64 arrays (slots below) owned by the facade; every decision depends
only on the logged ticks, so ticks fed one at a time or in batches give bit-identical results.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from monopod_control.estimator import _run as _estimate
from monopod_control.stance_log import T as _ROW_T
from monopod_control.stance_log import _fill_rows
from monopod_control.touchdown import ground_point_kernel
from monopod_control.xmp import N_LOG as N_POLICY_LOG
from monopod_control.xmp import decide_kernel
from monopod_msgs_py.samples import COL

_T, _LEN, _GAM = COL["t"], COL["leg_length"], COL["leg_angle"]
# Columns of the estimator output (monopod_control.estimator.OUTPUT_FIELDS).
EST_X, EST_FOOT_X, EST_FOOT_VX, EST_FOOT_VY, EST_CONTACT = 0, 4, 6, 7, 8

# What :func:`process` / :func:`walk` return after their last tick.
END = 0                  # the batch is done, no command on its last ticks
DECIDED = 1              # a stride was decided by the kernel: command and log row written
REISSUED = 2             # a graze ended: the pending command goes out again, re-dated
DECIDE_IN_PYTHON = 3     # a stride to decide by the facade's policy (inputs in the state)

# Controller state slots.
(C_IN_CONTACT, C_STRIDE, C_N_POINTS, C_P0_X, C_P0_Y, C_P1_X, C_P1_Y, C_HAS_TD, C_TD_X, C_TD_Y,
 C_HAS_CMD, C_CMD_T, C_CMD_STRIDE, C_CMD_GAMMA, C_CMD_TAU, C_GRAZES, C_STANCE_N, C_FV_TD_X,
 C_FV_TD_Y, C_LAST_FV_X, C_LAST_FV_Y, C_ACTIVE_SPEED, C_ACTIVE_CLEARANCE, C_EFFECTIVE_SPEED,
 C_EFFECTIVE_CLEARANCE, C_COMMANDED_SPEED, C_COMMANDED_CLEARANCE, C_HAS_ESTIMATE, C_EST_T,
 C_EST_X, C_EST_Y, C_EST_VX, C_EST_VY, C_EST_CONTACT, C_DECISION_TICK, C_HAS_STANCE,
 C_STANCE_DURATION) = range(37)
N_STATE = 37
# Constants of the run (ControllerConfig and the release point).
(K_MIN_STANCE, K_SPEED_STEP, K_CLEARANCE_STEP, K_INITIAL_X, K_INITIAL_GROUND_Y,
 K_KERNEL_POLICY) = range(6)
N_CONSTANTS = 6

# The facade's part of a stride's log row; the policy's log (x-MP: xmp.LOG_FIELDS) follows.
RECORD_FIELDS: tuple[str, ...] = (
    "stride", "t_decision", "gamma_td", "tau_s", "speed_target", "clearance_target",
    "speed_command", "clearance_command", "speed_effective", "clearance_effective",
    "measured_td_x", "measured_td_y", "stance_duration", "grazes")
N_RECORD = len(RECORD_FIELDS)
N_LOG_ROW = N_RECORD + N_POLICY_LOG


@njit(cache=True, error_model="numpy")
def _toward(now, goal, step):
    return now + min(step, max(-step, goal - now))


@njit(cache=True, error_model="numpy")
def record_decision(cs, stride, t, gamma, tau, has_stance, log):
    """A decided stride: the command in force, its record (``log[:N_RECORD]``), grazes reset."""
    log[0], log[1], log[2], log[3] = stride, t, gamma, tau
    log[4], log[5] = cs[C_ACTIVE_SPEED], cs[C_ACTIVE_CLEARANCE]
    log[6], log[7] = cs[C_COMMANDED_SPEED], cs[C_COMMANDED_CLEARANCE]
    log[8], log[9] = cs[C_EFFECTIVE_SPEED], cs[C_EFFECTIVE_CLEARANCE]
    n = int(cs[C_N_POINTS])
    if has_stance:
        log[10], log[11] = cs[C_P0_X + 2 * (n - 1)], cs[C_P0_Y + 2 * (n - 1)]
        log[12] = cs[C_STANCE_DURATION]
    else:
        log[10], log[11], log[12] = math.nan, math.nan, math.nan
    log[13] = cs[C_GRAZES]
    cs[C_GRAZES] = 0.0
    cs[C_HAS_CMD], cs[C_CMD_T], cs[C_CMD_STRIDE] = 1.0, t, stride
    cs[C_CMD_GAMMA], cs[C_CMD_TAU] = gamma, tau


@njit(cache=True, error_model="numpy")
def decide(cs, cp, ps, pp, stride, t, body, foot, rows, has_stance, log):
    """Decision for ``stride`` at ``t``: targets ramped one bounded step toward the effective
    ones, then the kernel policy (DECIDED) or the facade's (DECIDE_IN_PYTHON)."""
    cs[C_ACTIVE_SPEED] = _toward(cs[C_ACTIVE_SPEED], cs[C_EFFECTIVE_SPEED], cp[K_SPEED_STEP])
    cs[C_ACTIVE_CLEARANCE] = _toward(cs[C_ACTIVE_CLEARANCE], cs[C_EFFECTIVE_CLEARANCE],
                                     cp[K_CLEARANCE_STEP])
    cs[C_HAS_STANCE] = 1.0 if has_stance else 0.0
    if cp[K_KERNEL_POLICY] == 0.0:
        return DECIDE_IN_PYTHON
    n = int(cs[C_N_POINTS])
    points = np.empty((2, 2))
    points[0, 0], points[0, 1], points[1, 0], points[1, 1] = (cs[C_P0_X], cs[C_P0_Y],
                                                              cs[C_P1_X], cs[C_P1_Y])
    foot_velocity_td = np.empty(2)
    foot_velocity_td[0], foot_velocity_td[1] = cs[C_FV_TD_X], cs[C_FV_TD_Y]
    gamma, tau = decide_kernel(ps, pp, body, foot, cs[C_ACTIVE_SPEED], cs[C_ACTIVE_CLEARANCE],
                               points, n, cp[K_INITIAL_X], cp[K_INITIAL_GROUND_Y], has_stance,
                               rows, foot_velocity_td, int(cs[C_GRAZES]), log[N_RECORD:])
    record_decision(cs, stride, t, gamma, tau, has_stance, log)
    return DECIDED


@njit(cache=True, error_model="numpy")
def _on_touchdown(ticks, est, i, cs):
    """Touchdown tick i: its ground point (eqs 18-19) and the foot velocity before it."""
    if i > 0:
        cs[C_FV_TD_X], cs[C_FV_TD_Y] = est[i - 1, EST_FOOT_VX], est[i - 1, EST_FOOT_VY]
    else:
        cs[C_FV_TD_X], cs[C_FV_TD_Y] = cs[C_LAST_FV_X], cs[C_LAST_FV_Y]
    cs[C_TD_X], cs[C_TD_Y] = ground_point_kernel(est[i, EST_X], est[i, EST_X + 1],
                                                 ticks[i, _LEN], ticks[i, _GAM])
    cs[C_HAS_TD] = 1.0
    cs[C_STANCE_N] = 0.0


@njit(cache=True, error_model="numpy")
def _on_liftoff(ticks, est, i, cs, cp, stance, ps, pp, log):
    """Liftoff tick i: a graze re-issues the pending command, a stance is decided on."""
    t = ticks[i, _T]
    cs[C_DECISION_TICK] = i
    rows = stance[:int(cs[C_STANCE_N])]
    has_stance = False
    if cs[C_HAS_TD] != 0.0:              # else released in contact: no touchdown measured
        cs[C_STANCE_DURATION] = t - rows[0, _ROW_T]
        cs[C_HAS_TD] = 0.0
        if cs[C_STANCE_DURATION] < cp[K_MIN_STANCE] and cs[C_HAS_CMD] != 0.0:
            cs[C_GRAZES] += 1.0
            cs[C_CMD_T] = t
            return REISSUED
        if cs[C_N_POINTS] == 2.0:        # keep the last two (eq 20)
            cs[C_P0_X], cs[C_P0_Y] = cs[C_P1_X], cs[C_P1_Y]
        else:
            cs[C_N_POINTS] += 1.0
        n = int(cs[C_N_POINTS])
        cs[C_P0_X + 2 * (n - 1)], cs[C_P0_Y + 2 * (n - 1)] = cs[C_TD_X], cs[C_TD_Y]
        has_stance = True
    cs[C_STRIDE] += 1.0
    return decide(cs, cp, ps, pp, cs[C_STRIDE], t, est[i, EST_X:EST_X + 4],
                  est[i, EST_FOOT_X:EST_FOOT_X + 4], rows, has_stance, log)


@njit(cache=True, error_model="numpy")
def _log_stance(ticks, est, first, end, cs, stance):
    """Stance ticks ``first..end-1`` appended to the stance log."""
    k = int(cs[C_STANCE_N])
    _fill_rows(ticks[first:end], est[first:end], stance[k:k + end - first])
    cs[C_STANCE_N] = k + end - first


@njit(cache=True, error_model="numpy")
def walk(ticks, est, start, cs, cp, stance, ps, pp, log):
    """Ticks ``start...`` with their estimates ``est`` (``(n, 9)``), up to the first command.

    ``stance`` must have room for ``cs[C_STANCE_N] + n - start`` more rows. Returns
    ``(next tick, event)``; once the batch is done the last estimate is in the state.
    """
    n = ticks.shape[0]
    event = END
    i = start
    first = start              # first stance tick of this batch not yet in the stance log
    while i < n:
        contact = est[i, EST_CONTACT] > 0.5
        if contact != (cs[C_IN_CONTACT] != 0.0):
            cs[C_IN_CONTACT] = 1.0 if contact else 0.0
            if contact:
                _on_touchdown(ticks, est, i, cs)
                first = i
            else:
                _log_stance(ticks, est, first, i, cs, stance)
                event = _on_liftoff(ticks, est, i, cs, cp, stance, ps, pp, log)
                i += 1
                break
        i += 1
    if event == END and cs[C_IN_CONTACT] != 0.0:
        _log_stance(ticks, est, first, n, cs, stance)
    if i == n:
        cs[C_LAST_FV_X], cs[C_LAST_FV_Y] = est[n - 1, EST_FOOT_VX], est[n - 1, EST_FOOT_VY]
        cs[C_HAS_ESTIMATE], cs[C_EST_T] = 1.0, ticks[n - 1, _T]
        for j in range(4):
            cs[C_EST_X + j] = est[n - 1, EST_X + j]
        cs[C_EST_CONTACT] = 1.0 if est[n - 1, EST_CONTACT] > 0.5 else 0.0
    return i, event


@njit(cache=True, error_model="numpy")
def process(ticks, x, p, aux, k, initial, est, start, cs, cp, stance, ps, pp, log):
    """:func:`walk` on the body-state estimator's output of the batch (computed into ``est``
    on the first call of a batch, ``start == 0``; arguments after ``ticks`` up to
    ``initial`` are :meth:`BodyEstimator.kernel_arguments`)."""
    if start == 0:
        _estimate(ticks, x, p, aux, k, initial, est)
    return walk(ticks, est, start, cs, cp, stance, ps, pp, log)
