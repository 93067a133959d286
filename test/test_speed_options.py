"""Options that trade detail of the outputs for speed or memory, checked against the default."""
from __future__ import annotations

import numpy as np
import pytest

from monopod_bringup.runner import Recorder, run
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
    kept_truth, kept_sensors = rec.arrays()
    idx = sorted(set(range(0, 50, every)) | {49})
    assert np.array_equal(kept_truth, truth[idx])
    assert np.array_equal(kept_sensors, sensors[idx])
