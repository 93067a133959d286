"""The soil map from proprioception (monopod_control.soil_map) against the simulator's truth.

Closed-loop runs through the headless runner with the default sensor noise; the truth per
footprint comes from the terrain and the located events (monopod_bringup.metrics). The
terrains here (seeds 2000+) were not used to develop the estimate (that used seed 1001, the
flat presets and the three craters).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.stats import spearmanr

from monopod_bringup.runner import run
from monopod_control.soil_map import (FOOTPRINT_FIELDS, SOIL_CLASSES, SoilMapper, SoilModel,
                                      soil_class)
from monopod_sim import scenario

BODIES = ("earth", "mars", "moon")
SOILS = ("soft", "moderate", "stiff")
SKIP_FIRST = 3            # footprints before the accuracy counts (the bar)
CRATER = (2.0, 6.0)       # the Fig 5 crater spans x in [2, 6] m: the graded soil


def _rough(soil: str, body: str, seed: int):
    base = scenario.load("fig4-mars-rough")
    return base.replace(gravity=body, duration_s=20.0, terrain=dataclasses.replace(
        base.terrain, soil=soil, seed=seed, max_inclination_deg=5.0))


def _array(rows, key):
    return np.array([float(r[key]) for r in rows])


@pytest.mark.parametrize("body", BODIES)
@pytest.mark.parametrize("soil", SOILS)
def test_uniform_soil_on_rough_ground(soil, body):
    """±5° ground of one soil: median |k_g error| <= 15 %, class right >= 98 % after the first
    three footprints, sinkage within 2 mm, the mu lower bound never above the true mu_s."""
    seed = 2000 + 10 * SOILS.index(soil) + BODIES.index(body)
    res = run(_rough(soil, body, seed))
    assert res.status == "completed"
    rows = res.soil_map[SKIP_FIRST:]
    assert len(rows) >= 30 and all(math.isfinite(r["true_k_g"]) for r in rows)
    k, k_true = _array(rows, "k_g"), _array(rows, "true_k_g")
    err = np.abs(k / k_true - 1.0)
    assert np.median(err) <= 0.15, np.median(err)
    right = _array(rows, "soil_class") == _array(rows, "true_soil_class")
    assert right.mean() >= 0.98, (right.mean(), k[~right])
    sink_err = np.abs(_array(rows, "sinkage_m") - _array(rows, "true_sinkage_m"))
    assert sink_err.max() <= 2e-3, sink_err.max()
    assert np.all(_array(rows, "mu_lower_bound") <= _array(rows, "true_mu_s"))
    # the class names the soil that was laid
    assert SOIL_CLASSES[int(np.median(_array(rows, "soil_class")))] == soil


@pytest.mark.parametrize("body", BODIES)
def test_crater_graded_soil(body):
    """The crater's soil grades from stiff rims to a soft centre: class right >= 90 %,
    Spearman rho >= 0.9 between estimated and true k_g along the path through the crater,
    sinkage within 2 mm, mu lower bound never above the truth."""
    res = run(scenario.load(f"crater-{body}"))
    assert res.status == "completed"
    rows = res.soil_map[SKIP_FIRST:]
    x = _array(rows, "true_x")
    inside = [r for r, xi in zip(rows, x) if CRATER[0] < xi < CRATER[1]]
    assert len(inside) >= 10
    right = _array(inside, "soil_class") == _array(inside, "true_soil_class")
    assert right.mean() >= 0.90, right.mean()
    rho = spearmanr(_array(inside, "k_g"), _array(inside, "true_k_g"))[0]
    assert rho >= 0.9, rho
    sink_err = np.abs(_array(rows, "sinkage_m") - _array(rows, "true_sinkage_m"))
    assert sink_err.max() <= 2e-3
    assert np.all(_array(rows, "mu_lower_bound") <= _array(rows, "true_mu_s"))
    # the soft centre leaves the deepest footprints and is found softest
    centre = np.argmin(np.abs(_array(inside, "true_x") - 4.0))
    assert _array(inside, "k_g")[centre] < 1.5e5


def test_soil_map_csv_and_tick_by_tick_feeding(tmp_path):
    """Headless runs write soil_map.csv (estimate beside truth); the mapper fed one tick at a
    time (as the controller node feeds it) gives the same footprints as whole segments."""
    res = run(scenario.load("crater-mars").replace(duration_s=6.0))
    res.write(tmp_path)
    header = (tmp_path / "soil_map.csv").read_text().split("\n", 1)[0].split(",")
    assert header[:len(FOOTPRINT_FIELDS)] == list(FOOTPRINT_FIELDS)
    assert "true_k_g" in header and "true_sinkage_m" in header
    sc = res.scenario
    mapper = SoilMapper(SoilModel(sc.robot, sc.gravity_mps2))
    for tick, est in zip(res.sensors, res.estimate):
        mapper.update(tick[np.newaxis, :], est[np.newaxis, :4], est[np.newaxis, 8])
    assert len(mapper.footprints) == len(res.soil_map)
    for mine, theirs in zip(mapper.rows(), res.soil_map):
        for key in FOOTPRINT_FIELDS:
            assert mine[key] == pytest.approx(theirs[key], rel=1e-9, nan_ok=True), key


def test_uncertainties_are_finite_and_positive():
    res = run(scenario.load("flat-soft").replace(duration_s=6.0))
    rows = res.soil_map[SKIP_FIRST:]
    for key in ("k_g_std", "sinkage_std_m", "lambda_r_std", "friction_std", "slope_std_rad"):
        values = _array(rows, key)
        assert np.all(np.isfinite(values) & (values > 0.0)), key
    # soft soil stiffens on restitution (eq 4: lambda_r = 1 + a (1 - e^-beta) = 1.63)
    assert np.median(_array(rows, "lambda_r")) == pytest.approx(1.0 + 1.0 - math.exp(-1.0),
                                                               rel=0.05)


def test_soil_class_bounds():
    assert list(soil_class([8e4, 2e5, 4e5, 1.2e5, 1.3e5])) == [0, 1, 2, 0, 1]


def test_a_footprint_is_matched_to_the_true_stance_that_holds_its_touchdown_tick():
    """On soft lunar ground the force reaches the contact rule's threshold more than 5 ms
    after the true touchdown; the footprint still belongs to that stance, and one detected
    after the stance's end belongs to none."""
    from monopod_bringup.metrics import TRUE_FOOTPRINT_FIELDS, soil_map_table
    true = [dict.fromkeys(TRUE_FOOTPRINT_FIELDS, 0.0) | {"true_t": t0, "true_t_end": t1,
                                                         "true_k_g": k}
            for t0, t1, k in ((1.0, 1.1, 8e4), (1.5, 1.6, 4e5))]
    rows = soil_map_table([{"t": 1.0052}, {"t": 1.3}, {"t": 1.5}], true)
    assert [r["true_k_g"] for r in rows[::2]] == [8e4, 4e5]
    assert math.isnan(rows[1]["true_k_g"])
