"""The controller on a real time base (contract v2): any origin, jitter, missing, late ticks.

The plant of the simulator stands in for the robot here (headless, fast); the stamps are what a
hardware driver would send. The mock-hardware test (test_hardware.py) does the same over ROS.
"""
from __future__ import annotations

import numpy as np
import pytest

from monopod_bringup import runner
from monopod_bringup.setups import build_plant, controller_setup
from monopod_control.tick_stream import TickStream
from monopod_msgs_py.driver import SAFE_COMMAND, SAFE_STRIDE, CommandSelector
from monopod_msgs_py.samples import StrideCommand, TargetChange
from monopod_msgs_py.timebase import TickClock, TimeBaseLimits, Verdict
from monopod_sim import engine
from monopod_sim import scenario as scenario_mod

EPOCH_NS = 1_765_432_100_123_456_789     # a wall-clock origin (not a whole millisecond)
TR = engine.TRUTH_COL


def _scenario(duration_s: float, preset: str = "fig4-mars-rough") -> scenario_mod.Scenario:
    return scenario_mod.load(preset).replace(duration_s=duration_s)


def _drive(sc, stamp, rng=None, drop=0.0, swap=0.0, tamper=None, may_fall=False):
    """Closed loop, tick by tick: the plant's tick k goes to the stream stamped ``stamp(k)``;
    a command applies from the next tick (one tick of latency, as on hardware)."""
    plant = build_plant(sc)
    stream = TickStream(controller_setup(sc, plant))
    plant.set_command(*_values(stream.initial_command().command))
    n = int(round(sc.duration_s * sc.sensors.rate_hz)) + 1
    truth, held = [], None
    dropped = 0
    for k in range(n):
        seg = plant.advance(1)
        truth.append(seg.truth[0])
        if may_fall and seg.status not in ("decision", "done"):
            break                 # the safe command does not keep a hopper going forever
        assert seg.status in ("decision", "done"), (seg.status, k)
        row = runner.as_received(seg.sensors)[0]
        ns = stamp(k) if tamper is None else tamper(k, stamp(k))
        batch = []
        if rng is not None and rng.random() < drop:
            dropped += 1
        elif rng is not None and held is None and rng.random() < swap:
            held = (ns, row)              # sent after the next tick: arrives out of order
        else:
            batch.append((ns, row))
            if held is not None:
                batch.append(held)
                held = None
        for ns_k, row_k in batch:
            for out in stream.push(ns_k, row_k.copy()):
                plant.set_command(*_values(out.command))
    return stream, np.array(truth), dropped


def _values(cmd: StrideCommand) -> tuple[float, float]:
    return cmd.touchdown_angle, cmd.stance_torque


def _apex_speeds(truth: np.ndarray) -> np.ndarray:
    vy = truth[:, TR["vy"]]
    k = np.flatnonzero((vy[:-1] >= 0) & (vy[1:] < 0))
    return truth[k, TR["vx"]]


def test_epoch_origin_gives_the_runners_commands_bit_for_bit():
    sc = _scenario(3.0)
    headless = runner.run(sc).commands
    # Zero latency as in the runner: feed each decision segment at once via the stream.
    for origin in (0, EPOCH_NS):
        plant = build_plant(sc)
        stream = TickStream(controller_setup(sc, plant))
        commands = [stream.initial_command().command]
        plant.set_command(*_values(commands[0]))
        period_ns = round(1e9 / sc.sensors.rate_hz)
        stamps = []
        done, n_total = 0, int(round(sc.duration_s * sc.sensors.rate_hz)) + 1
        while done < n_total:
            seg = plant.advance(min(2048, n_total - done))
            done += len(seg.sensors)
            for row in runner.as_received(seg.sensors):
                ns = origin + round(row[0] * 1e9)
                for out in stream.push(ns, row.copy()):
                    commands.append(out.command)
                    stamps.append(out.stamp_ns)
                    plant.set_command(*_values(out.command))
            if seg.status != "decision":
                break
        assert commands == headless and len(commands) >= 8
        # Commands carry the exact stamp of their liftoff tick, on the driver's clock.
        assert all((s - origin) % period_ns == 0 for s in stamps)
        assert [s - origin for s in stamps] == [round(c.t * 1e9) for c in commands[1:]]


def test_jitter_missing_and_out_of_order_ticks_still_hop_on_command():
    sc = _scenario(10.0)
    rng = np.random.default_rng(11)
    jitter = rng.uniform(-0.5e6, 0.5e6, 20000).astype(np.int64)
    stream, truth, dropped = _drive(sc, lambda k: EPOCH_NS + k * 1_000_000 + int(jitter[k]),
                                    rng, drop=0.01, swap=0.002)
    assert stream.fault is None
    assert 60 <= dropped <= 150
    assert stream.clock.late >= 5                          # the swapped ticks
    assert stream.clock.missing == pytest.approx(dropped + stream.clock.late, abs=3)
    speeds = _apex_speeds(truth)[8:]
    assert len(speeds) >= 20
    assert np.abs(speeds - 0.6).max() <= 0.1, speeds


def test_target_change_times_are_run_times():
    sc = _scenario(6.0).replace(commands=(TargetChange(3.0, speed_mps=0.4),))
    stream, truth, _ = _drive(sc, lambda k: EPOCH_NS + k * 1_000_000)
    log = stream.controller.stride_log
    before = [r for r in log if r["t_decision"] < 3.0]
    after = [r for r in log if r["t_decision"] >= 3.0]
    assert before and after
    assert all(r["speed_command"] == 0.6 for r in before)
    assert all(r["speed_command"] == 0.4 for r in after)


@pytest.mark.parametrize("when, step_ns, message", [
    (1500, -20_000_000, "stamps went backwards by 19.000 ms"),
    (1500, 60_000_000, "gap of 61.000 ms between ticks"),
])
def test_broken_time_base_sends_the_safe_command_once(when, step_ns, message):
    sc = _scenario(3.0)
    stream, truth, _ = _drive(sc, lambda k: EPOCH_NS + k * 1_000_000,
                              tamper=lambda k, ns: ns + (step_ns if k >= when else 0),
                              may_fall=True)
    assert stream.fault is not None and message in stream.fault, stream.fault
    safe = [c for c in stream.commands if c.stride == SAFE_STRIDE]
    assert len(safe) == 1 and stream.commands[-1] is safe[0]
    assert (safe[0].touchdown_angle, safe[0].stance_torque) == SAFE_COMMAND
    assert safe[0].t == pytest.approx((when - 1) / 1000.0)


def test_tick_clock_counts():
    clock = TickClock(1000.0, TimeBaseLimits(max_gap_s=0.01, max_backstep_s=0.002))
    assert clock.check(5_000_000) is Verdict.ACCEPT and clock.seconds(5_000_000) == 0.0
    assert clock.check(6_400_000) is Verdict.ACCEPT          # jitter: 1.4 ms
    assert clock.check(6_400_000) is Verdict.LATE            # duplicate
    assert clock.check(5_900_000) is Verdict.LATE            # out of order, 0.5 ms back
    assert clock.check(9_000_000) is Verdict.ACCEPT          # two ticks missing
    assert (clock.accepted, clock.late, clock.missing) == (3, 2, 2)
    assert clock.check(6_000_000) is Verdict.BROKEN and "backwards by 3.000 ms" in clock.error
    assert clock.check(9_500_000) is Verdict.BROKEN          # stays broken


def test_command_selector_matches_by_stride_then_stamp():
    sel = CommandSelector()
    assert sel.safe and sel.command == SAFE_COMMAND
    assert sel.offer(1, 0, 0.1, -1.0) and sel.command == (0.1, -1.0)
    assert sel.offer(2, 300, 0.2, -1.1)
    assert not sel.offer(1, 0, 0.1, -1.0)                   # late duplicate of stride 1
    assert sel.offer(2, 310, 0.25, -1.1)                    # graze: stride 2 re-sent later
    assert not sel.offer(2, 305, 0.3, -1.1)                 # older re-send
    assert sel.offer(4, 900, 0.4, -1.2) and sel.skipped == 1
    assert sel.offer(SAFE_STRIDE, 950, 0.0, 0.0) and sel.safe and sel.command == SAFE_COMMAND
    assert sel.ignored == 2
