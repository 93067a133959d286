"""Controller facade on synthetic tick data (stand-in estimator, no simulator)."""
import math

import numpy as np
import pytest

from monopod_control.controller import ControllerConfig, make_controller
from monopod_msgs_py.contact_rule import ContactThresholds
from monopod_msgs_py.robot import RobotParams
from monopod_msgs_py.samples import COL, StateEstimate

from synthetic_hopper import ReplayEstimator, SyntheticHopper

ROBOT = RobotParams()
MARS = 3.711
THRESHOLDS = ContactThresholds()
RELEASE = StateEstimate(0.0, 0.0, 0.32, 0.6, 0.0, False)


def closed_loop(n_strides, slope=0.0, config=None, targets_at=None):
    """Run the facade on the synthetic hopper; returns (controller, commands, ticks, truth)."""
    hopper = SyntheticHopper(ROBOT, MARS, slope=slope)
    est = ReplayEstimator(THRESHOLDS)
    ctrl = make_controller(config or ControllerConfig(), ROBOT, MARS, THRESHOLDS, RELEASE,
                           estimator=est)
    cmd = ctrl.initial_command()
    commands, all_ticks, all_truth = [cmd], [], []
    for j in range(n_strides):
        if targets_at is not None and j == targets_at[0]:
            ctrl.set_targets(**targets_at[1])
        ticks, truth = hopper.stride(cmd.touchdown_angle, cmd.stance_torque)
        est.feed(truth)
        out = ctrl.process(ticks)
        assert len(out) == 1, "one command per stride"
        cmd = out[0]
        commands.append(cmd)
        all_ticks.append(ticks)
        all_truth.append(truth)
    return ctrl, commands, np.vstack(all_ticks), np.vstack(all_truth), hopper


def test_commands_at_liftoff_ticks_with_increasing_stride():
    ctrl, commands, ticks, _, hopper = closed_loop(6)
    assert [c.stride for c in commands] == list(range(1, 8))
    assert commands[0].t == RELEASE.t
    force = ticks[:, COL["force_axial"]]
    for c in commands[1:]:
        i = int(np.flatnonzero(ticks[:, COL["t"]] == c.t)[0])
        assert force[i] < THRESHOLDS.liftoff_N <= force[i - 1]
    log = ctrl.stride_log
    assert [d["stride"] for d in log] == list(range(1, 8))
    for key in ("t_decision", "predicted_td_x", "predicted_td_y", "measured_td_x",
                "measured_td_y", "slope_est", "h_des", "gamma_td", "tau_s", "k_eq", "b_eq",
                "E_leg_damping", "E_ground", "flagged"):
        assert key in log[-1]
    # measured ground points (eqs 18-19) are the true touchdown foot positions
    for d, foot in zip(log[1:], hopper.touchdowns):
        assert d["measured_td_x"] == pytest.approx(foot[0], abs=1e-12)
        assert d["measured_td_y"] == pytest.approx(foot[1], abs=1e-12)
    assert math.isnan(log[0]["measured_td_x"])
    assert ctrl.estimate.t == ticks[-1, COL["t"]]


def test_converges_on_model_matched_hopper():
    ctrl, _, _, _, _ = closed_loop(12)
    log = ctrl.stride_log
    for prev, d in zip(log[5:-1], log[6:]):
        assert d["apex_vx_est"] == pytest.approx(0.6, abs=5e-3)
        assert d["apex_h_est"] == pytest.approx(prev["h_des"], abs=3e-3)
        assert d["solver_status"] == "converged"
    # the model matches this hopper: the hindcast bias stays small
    assert abs(log[-1]["bias_v"]) < 5e-3 and abs(log[-1]["bias_h"]) < 3e-3
    # the lossless stance is identified as the nominal leg
    assert log[-1]["k_eq"] == pytest.approx(ROBOT.leg_stiffness_N_per_m, rel=0.02)


@pytest.mark.parametrize("slope_deg", [3.0, -3.0])
def test_slope_estimate_on_inclined_ground(slope_deg):
    s = math.tan(math.radians(slope_deg))
    ctrl, _, _, _, _ = closed_loop(8, slope=s)
    log = ctrl.stride_log
    assert log[0]["slope_est"] == 0.0 and log[1]["slope_est"] == 0.0     # strides 1-2
    for d in log[2:]:
        assert d["slope_est"] == pytest.approx(math.radians(slope_deg), abs=math.radians(0.3))
    # predicted touchdown heights follow the incline
    for d in log[3:]:
        assert d["predicted_td_y"] == pytest.approx(s * d["predicted_td_x"], abs=2e-3)


def _replay(ticks, truth, chunks):
    est = ReplayEstimator(THRESHOLDS)
    est.feed(truth)
    ctrl = make_controller(ControllerConfig(), ROBOT, MARS, THRESHOLDS, RELEASE, estimator=est)
    commands = [ctrl.initial_command()]
    start = 0
    for n in chunks:
        commands += ctrl.process(ticks[start:start + n])
        start += n
    assert start == len(ticks)
    return commands, ctrl.stride_log


def _same_log(a, b):
    assert len(a) == len(b)
    for da, db in zip(a, b):
        assert da.keys() == db.keys()
        for k in da:
            if isinstance(da[k], float) and math.isnan(da[k]):
                assert math.isnan(db[k])
            else:
                assert da[k] == db[k], k


def test_batching_is_bit_identical():
    ctrl, commands, ticks, truth, _ = closed_loop(8)
    one_by_one = _replay(ticks, truth, [1] * len(ticks))
    rng = np.random.default_rng(0)
    sizes = []
    while sum(sizes) < len(ticks):
        sizes.append(int(min(rng.integers(1, 300), len(ticks) - sum(sizes))))
    chunked = _replay(ticks, truth, sizes)
    whole = _replay(ticks, truth, [len(ticks)])
    for cmds, log in (one_by_one, chunked, whole):
        assert cmds == commands                  # dataclass equality: exact floats
        _same_log(log, ctrl.stride_log)


def test_graze_reissues_pending_command():
    ctrl, commands, ticks, truth, _ = closed_loop(3)
    n_log = len(ctrl.stride_log)
    last_tick, last_truth = ticks[-1], truth[-1]
    graze = np.repeat(last_tick[None, :], 6, axis=0)
    graze[:, COL["t"]] = last_tick[COL["t"]] + 1e-3 * np.arange(1, 7)
    graze[1:4, COL["force_axial"]] = 10.0                 # 3 ms contact
    ctrl._estimator.feed(np.repeat(last_truth[None, :], 6, axis=0))
    out = ctrl.process(graze)
    assert len(out) == 1
    assert out[0].stride == commands[-1].stride
    assert (out[0].touchdown_angle, out[0].stance_torque) == (commands[-1].touchdown_angle,
                                                              commands[-1].stance_torque)
    assert out[0].t == graze[4, COL["t"]]
    assert len(ctrl.stride_log) == n_log


def test_set_targets_applies_to_next_decision_ramped_per_stride():
    ctrl, _, _, _, _ = closed_loop(5, targets_at=(3, {"speed_mps": 0.4}))
    log = ctrl.stride_log
    # max_speed_step_mps = 0.1: the new target is reached one bounded step per stride
    assert [d["speed_target"] for d in log] == pytest.approx([0.6] * 4 + [0.5, 0.4])
    assert [d["speed_command"] for d in log] == [0.6] * 4 + [0.4] * 2
    assert ctrl.targets.clearance_m == 0.32
    fast = ControllerConfig(max_speed_step_mps=1.0)
    ctrl, _, _, _, _ = closed_loop(5, config=fast, targets_at=(3, {"speed_mps": 0.4}))
    assert [d["speed_target"] for d in ctrl.stride_log] == [0.6] * 4 + [0.4] * 2


def test_raibert_selectable():
    ctrl, commands, _, _, _ = closed_loop(4, config=ControllerConfig(algorithm="raibert"))
    assert all(d["algorithm"] == "raibert" for d in ctrl.stride_log)
    assert all(abs(c.stance_torque) <= ROBOT.torque_limit_Nm for c in commands)
    with pytest.raises(ValueError):
        ControllerConfig(algorithm="mpc")
