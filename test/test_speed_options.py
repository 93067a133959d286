"""Options that trade detail of the outputs for speed or memory, checked against the default."""
from __future__ import annotations

import numpy as np
import pytest

from monopod_bringup.runner import Recorder, run
from monopod_bringup.setups import build_plant
from monopod_sim import engine, scenario


@pytest.fixture(scope="module")
def full_and_decimated():
    sc = scenario.load("crater-mars").replace(duration_s=8.0)
    return run(sc), run(sc, truth_every=10, record_sensors=False)


def test_decimated_run_simulates_the_same_run(full_and_decimated):
    full, dec = full_and_decimated
    # the simulation is untouched: same commands, same events, same last tick
    assert [c.touchdown_angle for c in dec.commands] == [c.touchdown_angle for c in full.commands]
    assert np.array_equal(dec.events, full.events)
    assert np.array_equal(dec.truth[-1], full.truth[-1])
    assert np.array_equal(dec.truth[:-1], full.truth[::10][:dec.truth.shape[0] - 1])
    assert dec.sensors.shape == (0, full.sensors.shape[1])


def test_decimated_strides_agree_with_the_full_table(full_and_decimated):
    full, dec = full_and_decimated
    assert len(dec.strides) == len(full.strides)
    for a, b in zip(full.strides, dec.strides):
        assert b["apex_height"] == pytest.approx(a["apex_height"], abs=5e-4)
        assert b["apex_forward_speed"] == pytest.approx(a["apex_forward_speed"], abs=1e-9)
        assert b["t_touchdown"] == a["t_touchdown"]
    for key in ("distance_m", "actuator_work_abs_J", "energy_balance_residual_J", "cot_abs"):
        assert dec.summary[key] == full.summary[key]


@pytest.mark.parametrize("every", [1, 3, 7])
def test_recorder_keeps_the_grid_and_the_last_tick(every):
    rng = np.random.default_rng(0)
    truth = rng.standard_normal((50, engine.N_TRUTH))
    sensors = rng.standard_normal((50, 10))
    rec = Recorder(50, every)
    for a, b in ((0, 13), (13, 14), (14, 40), (40, 50)):
        rec.add(truth[a:b], sensors[a:b])
    kept_truth, kept_sensors, _ = rec.arrays()
    idx = sorted(set(range(0, 50, every)) | {49})
    assert np.array_equal(kept_truth, truth[idx])
    assert np.array_equal(kept_sensors, sensors[idx])


@pytest.mark.parametrize("every, keep_sensors", [(1, True), (1, False), (4, True)])
def test_plant_writing_into_the_recorder_slots_keeps_the_same_logs(every, keep_sensors):
    sc = scenario.load("crater-mars").replace(duration_s=1.0)
    n = 1001
    lent, copied = Recorder(n, every, keep_sensors), Recorder(n, every, keep_sensors)
    plant_a, plant_b = (build_plant(sc) for _ in range(2))
    for plant in (plant_a, plant_b):
        plant.set_command(0.08, -1.0)
    done = 0
    while done < n:
        horizon = min(n - done, 97)
        truth, sensors = lent.slots(horizon)
        seg_a = plant_a.advance(horizon, stop_on_decision=False, sensors_out=sensors,
                                truth_out=truth)
        lent.add(seg_a.truth, seg_a.sensors)
        seg_b = plant_b.advance(horizon, stop_on_decision=False)
        copied.add(seg_b.truth, seg_b.sensors)
        done += horizon
    for a, b in zip(lent.arrays(), copied.arrays()):
        assert a.shape == b.shape and np.array_equal(a, b)
    assert lent.arrays()[0].shape[0] == len(range(0, n, every)) + ((n - 1) % every != 0)


def test_plant_refuses_an_output_buffer_of_the_wrong_shape():
    plant = build_plant(scenario.load("crater-mars"))
    with pytest.raises(ValueError, match="truth_out must be a C-contiguous float64 array"):
        plant.advance(10, truth_out=np.empty((5, engine.N_TRUTH)))
    with pytest.raises(ValueError, match="sensors_out"):
        plant.advance(10, sensors_out=np.empty((10, 3)))


@pytest.mark.parametrize("rate_hz", [10.0, 250.0, 1000.0, 1024.0, 3000.0, 100000.0])
def test_stamps_are_exact_when_rounding_to_the_stamp_changes_no_tick_time(rate_hz):
    from monopod_bringup.runner import as_received, stamps_are_exact
    k = np.arange(0, 2_000_000, 7, dtype=float)
    ticks = np.zeros((k.size, 10))
    ticks[:, 0] = k / rate_hz
    unchanged = np.array_equal(as_received(ticks)[:, 0], ticks[:, 0])
    assert stamps_are_exact(rate_hz, 2_000_000) == unchanged
    assert unchanged == (rate_hz in (10.0, 250.0, 1000.0, 100000.0))


def test_logs_keep_the_sampled_tick_times_at_any_rate():
    sc = scenario.load("crater-mars").replace(duration_s=1.0)
    sc = sc.replace(sensors=type(sc.sensors)(**{**sc.sensors.__dict__, "rate_hz": 3000.0}))
    result = run(sc)
    assert np.array_equal(result.sensors[:, 0], result.truth[:, 0])
    assert np.array_equal(result.truth[:, 0], np.arange(result.truth.shape[0]) / 3000.0)


def test_a_run_without_touchdowns_has_an_empty_stride_table():
    result = run(scenario.load("crater-mars").replace(duration_s=0.05))
    assert result.status == "completed" and result.strides == []
    assert result.summary["strides"] == 0
