"""Closed-loop acceptance of the x-MP controller on the simulated robot (issue: x-MP).

Every run goes through the headless runner: plant sensors -> estimator -> x-MP -> motor driver,
with the default sensor noise. Bands are the paper's (Fig 4): forward speed within +-0.05 m/s and
apex clearance within +-0.02 m.
"""
from __future__ import annotations

import dataclasses
import logging
import re
from pathlib import Path

import numpy as np
import pytest

from monopod_bringup.runner import StallWatch, run
from monopod_msgs_py.samples import TargetChange
from monopod_sim import scenario
from monopod_sim.scenario import ScenarioError

SPEED_BAND_MPS = 0.05
CLEARANCE_BAND_M = 0.02
SETTLE_STRIDES = 8
CRATER_END_X_M = 6.0  # the Fig 5 crater spans x in [2, 6] m


def worst_errors(rows: list[dict], speed: float, clearance: float) -> tuple[float, float]:
    """Largest |speed error| and |clearance error| over the given strides."""
    sp = max(abs(r["apex_forward_speed"] - speed) for r in rows)
    cl = max(abs(r["apex_clearance"] - clearance) for r in rows)
    return sp, cl


@pytest.fixture(scope="module")
def fig4():
    return run(scenario.load("fig4-mars-rough").replace(duration_s=14.0))


def test_fig4_tracks_within_bands_for_40_strides(fig4):
    rows = [r for r in fig4.strides if r["stride"] > SETTLE_STRIDES]
    assert fig4.status == "completed" and len(fig4.strides) >= 40
    sp, cl = worst_errors(rows[:40 - SETTLE_STRIDES], 0.6, 0.32)
    assert sp <= SPEED_BAND_MPS, f"speed error {sp:.3f} m/s"
    assert cl <= CLEARANCE_BAND_M, f"clearance error {cl:.3f} m"


def test_touchdown_prediction_mean_error_below_1cm_on_2deg_terrain(fig4):
    err = fig4.summary["touchdown_prediction_error_m"]
    assert err["mean"] < 0.01, err


def test_energy_balance_closes_in_closed_loop(fig4):
    s = fig4.summary
    assert abs(s["energy_balance_residual_J"]) < 1e-6 * s["actuator_work_abs_J"] * 100


@pytest.mark.parametrize("preset", ["crater-earth", "crater-mars", "crater-moon"])
def test_crater_converges_after_the_soft_centre(preset):
    res = run(scenario.load(preset))
    assert res.status == "completed"
    after = [r for r in res.strides if r["touchdown_x_actual"] > CRATER_END_X_M + 1.0]
    assert len(after) >= 10
    sp, cl = worst_errors(after, 0.6, 0.32)
    assert sp <= SPEED_BAND_MPS and cl <= CLEARANCE_BAND_M, (sp, cl)


@pytest.mark.parametrize("soil", ["soft", "moderate", "stiff"])
def test_every_soil_converges(soil):
    res = run(scenario.load(f"flat-{soil}").replace(duration_s=12.0))
    assert res.status == "completed"
    tail = res.strides[-20:]
    sp, cl = worst_errors(tail, 0.6, 0.32)
    assert sp <= SPEED_BAND_MPS and cl <= CLEARANCE_BAND_M, (sp, cl)


def test_5deg_random_terrain_converges():
    base = scenario.load("fig4-mars-rough")
    sc = base.replace(terrain=dataclasses.replace(base.terrain, max_inclination_deg=5.0, seed=3),
                      duration_s=20.0)
    res = run(sc)
    assert res.status == "completed"
    sp, cl = worst_errors(res.strides[SETTLE_STRIDES:], 0.6, 0.32)
    assert sp <= SPEED_BAND_MPS and cl <= CLEARANCE_BAND_M, (sp, cl)


def test_command_changes_are_tracked():
    changes = ((10.0, 0.3, 0.32), (20.0, 0.9, 0.32), (30.0, 0.9, 0.36))
    sc = scenario.load("fig4-mars-rough").replace(
        duration_s=40.0, commands=tuple(TargetChange(t, speed_mps=v, clearance_m=c)
                                        for t, v, c in changes))
    res = run(sc)
    assert res.status == "completed"
    segments = [(0.0, 0.6, 0.32), *changes, (40.0, None, None)]
    for (t0, v, c), (t1, _, _) in zip(segments, segments[1:]):
        # the last three apexes before the next change have settled on this segment's targets
        rows = [r for r in res.strides if t0 < r["apex_t"] < t1][-3:]
        sp, cl = worst_errors(rows, v, c)
        assert sp <= SPEED_BAND_MPS and cl <= CLEARANCE_BAND_M, (t0, v, c, sp, cl)
    # summary.json: one tracking figure per segment, each after its own settling strides
    tracking = res.summary["tracking"]
    assert [(s["speed_command"], s["clearance_command"]) for s in tracking["segments"]] == \
        [(v, c) for _, v, c in segments[:-1]]
    for seg in tracking["segments"]:
        err = seg["vs_commanded"]
        assert err["max_abs_speed_error_mps"] <= SPEED_BAND_MPS, seg
        assert err["max_abs_clearance_error_m"] <= CLEARANCE_BAND_M, seg
    settling = [r["stride"] for r in res.strides if r["settling"]]
    assert settling[:10] == list(range(1, 11)) and len(settling) == 10 + 3 * 8


@pytest.mark.parametrize("targets, bound", [
    ({"clearance_m": 0.25}, "clearance 0.25 m is below the 0.31 m the leg needs"),
    ({"speed_mps": 50.0}, "speed 50 m/s exceeds the"),
    ({"speed_mps": -50.0}, "speed -50 m/s exceeds the"),
])
def test_infeasible_initial_command_is_refused_at_load_naming_the_bound(targets, bound):
    sc = scenario.load("fig4-mars-rough").replace(
        controller={"kind": "xmp", "speed_mps": 0.6, "clearance_m": 0.32, **targets})
    with pytest.raises(ScenarioError, match=re.escape(f"controller: {bound}")):
        run(sc)


def test_infeasible_change_mid_run_is_clamped_logged_and_reported(caplog):
    sc = scenario.load("fig4-mars-rough").replace(
        duration_s=14.0, commands=(TargetChange(4.0, clearance_m=0.25),))
    with caplog.at_level(logging.WARNING, logger="monopod_control"):
        res = run(sc)
    assert res.status == "completed"
    assert len([r for r in caplog.records if "infeasible" in r.getMessage()]) == 1
    (report,) = res.summary["infeasible"]
    assert report["commanded"]["clearance_m"] == 0.25
    assert report["effective"]["clearance_m"] == pytest.approx(0.31)
    last = res.controller_log[-1]
    assert last["clearance_command"] == 0.25
    assert last["clearance_effective"] == pytest.approx(0.31)
    assert abs(res.strides[-1]["apex_clearance"] - 0.31) <= CLEARANCE_BAND_M
    settled = res.summary["tracking"]
    assert settled["vs_commanded"]["max_abs_clearance_error_m"] >= 0.05
    assert settled["vs_effective"]["max_abs_clearance_error_m"] <= CLEARANCE_BAND_M


def test_stall_watch_follows_the_ramped_target_not_the_command():
    watch = StallWatch()
    # ramping 0.3 -> 2.1 m/s at ~0.1 m/s per 0.5 s while the body keeps up with the ramp:
    # the commanded 2.1 m/s would call it stalled, the followed target does not
    x = 0.0
    for k in range(40):
        t = 0.25 * k
        target = min(2.1, 0.3 + 0.05 * k)
        x += 0.25 * 0.9 * target
        assert not watch.stalled(x, t, target), (t, x, target)


def test_stall_after_the_success_line_is_still_a_stall():
    watch = StallWatch()
    # crossed 15 m at 0.6 m/s, then shuffles in place at x = 16 m
    verdicts = [watch.stalled(min(16.0, 0.6 * t), t, 0.6) for t in np.arange(0.0, 40.0, 0.25)]
    assert not any(verdicts[:int(16.0 / 0.6 / 0.25)])
    assert verdicts[-1]


def test_feasible_speed_step_near_the_limit_is_not_a_stall():
    """Moon, 0.3 -> 2.1 m/s (limit 2.18): the robot ramps up for ~18 strides; it stalled at
    15.3 s when the stall watch compared with the commanded 2.1 m/s."""
    base = scenario.load("crater-moon")
    sc = base.replace(duration_s=24.0, controller={"kind": "xmp", "speed_mps": 0.3,
                                                   "clearance_m": 0.32},
                      initial=dataclasses.replace(base.initial, speed_mps=0.3),
                      commands=(TargetChange(10.0, speed_mps=2.1),))
    res = run(sc)
    assert res.status == "completed"
    assert res.strides[-1]["apex_forward_speed"] > 1.9


def test_raibert_baseline_runs_on_the_same_plant_and_tracks_worse(fig4):
    sc = scenario.load("fig4-mars-rough").replace(
        duration_s=14.0, controller={"kind": "raibert", "speed_mps": 0.6, "clearance_m": 0.32})
    res = run(sc)
    assert res.status == "completed"
    assert res.summary["cot_abs"] > 0 and np.isfinite(res.summary["cot_abs"])
    xmp_err = fig4.summary["tracking"]["vs_commanded"]["max_abs_speed_error_mps"]
    raibert_err = res.summary["tracking"]["vs_commanded"]["max_abs_speed_error_mps"]
    assert raibert_err > xmp_err


ROBUSTNESS_SPEC = Path(__file__).resolve().parents[1] / "sweeps" / "robustness.yaml"
CROSSING_M = 15.0


@pytest.fixture(scope="module")
def robustness(tmp_path_factory):
    """The campaign of sweeps/robustness.yaml, one row per run."""
    from monopod_tools.sweep import load_spec, run_sweep
    spec = load_spec(ROBUSTNESS_SPEC)
    table = run_sweep(spec, out=tmp_path_factory.mktemp("robust") / "robustness.csv",
                      workers=2, progress=False)
    return table


# The campaign's bars (issue: x-MP on every body): >= 99 % of the runs cross 15 m, every
# gravity x soil cell >= 97 %, stiff and moderate ground 100 %. Another CPU's floating point
# perturbs a chaotic run like a different sensor-noise draw, only far less, so each terrain
# is run with two noise seeds: a pass that hinged on one trajectory would show here. Margins
# measured on this grid: 0 of 900 runs fail (the bars allow 9 overall and 3 per cell of 100),
# and on 100 terrains never used here (seeds 1000-1099, one noise seed) 1 of 900.
OVERALL_BAR, CELL_BAR = 0.99, 0.97


def _crossed(table):
    """Runs that succeeded: crossed 15 m and ended as completed (a run that stalls or falls
    after the line is a failure too)."""
    return (table["x_max_m"] >= CROSSING_M) & (table["status"] == "completed")


def _failures(table) -> str:
    cols = ["terrain.seed", "terrain.soil", "gravity", "seed", "status", "x_max_m"]
    return table.loc[~_crossed(table), cols].to_string()


def test_robustness_campaign_crosses_15m_in_99_percent(robustness):
    ok = _crossed(robustness)
    assert ok.mean() >= OVERALL_BAR, f"{ok.mean():.1%} crossed; failures:\n{_failures(robustness)}"


def test_robustness_campaign_every_cell_at_least_97_percent(robustness):
    cells = robustness.assign(ok=_crossed(robustness)).groupby(["gravity", "terrain.soil"])
    share = cells["ok"].mean()
    assert (share >= CELL_BAR).all(), f"{share.to_dict()}\n{_failures(robustness)}"


def test_robustness_campaign_stiff_and_moderate_never_fail(robustness):
    firm = robustness[robustness["terrain.soil"].isin(["stiff", "moderate"])]
    assert len(firm) == 600
    assert _crossed(firm).all(), _failures(firm)


def test_robustness_campaign_is_complete_and_every_failure_has_a_status(robustness):
    assert len(robustness) == 900
    assert set(robustness["terrain.seed"]) == set(range(50))
    assert set(robustness["seed"]) == {0, 1}
    # a run that did not cross ended with a failure status (fall, stalled, ...), never as
    # "completed" short of the goal: the table lists every failure
    short = robustness[~_crossed(robustness)]
    assert (short["status"] != "completed").all(), _failures(robustness)


class _EstimatorOnly:
    """The default estimator behind the facade's generic path (update() per batch, then the
    compiled contact/decision loop) instead of its one compiled call per batch."""

    def __init__(self, estimator) -> None:
        self._estimator = estimator

    def update(self, ticks: np.ndarray) -> np.ndarray:
        return self._estimator.update(ticks)


@pytest.mark.parametrize("preset", ["crater-mars", "flat-soft"])
def test_compiled_tick_loop_equals_generic_path_in_any_batching(preset):
    """The controller's compiled loop over a simulated run, fed by liftoff segments, one tick
    at a time and in random batches, equals the BodyEstimator.update path to the bit."""
    from monopod_bringup.setups import build_plant, controller_setup
    from monopod_control.controller import make_controller
    from monopod_control.estimator import BodyEstimator

    sc = scenario.load(preset).replace(duration_s=6.0)
    res = run(sc)
    setup = controller_setup(sc, build_plant(sc))
    ticks = np.ascontiguousarray(res.sensors)

    def replay(sizes, generic=False):
        estimator = None
        if generic:
            estimator = _EstimatorOnly(BodyEstimator(setup.robot, setup.gravity_mps2,
                                                     setup.contact_thresholds, setup.initial,
                                                     setup.controller.estimator))
        ctrl = make_controller(setup.controller, setup.robot, setup.gravity_mps2,
                               setup.contact_thresholds, setup.initial, estimator)
        commands, start = [ctrl.initial_command()], 0
        for n in sizes:
            commands += ctrl.process(ticks[start:start + n])
            start += n
        return commands, ctrl.stride_log, ctrl.estimate

    rng = np.random.default_rng(1)
    sizes = []
    while sum(sizes) < len(ticks):
        sizes.append(int(min(rng.integers(1, 700), len(ticks) - sum(sizes))))
    reference = replay([len(ticks)], generic=True)
    assert reference[0] == res.commands                  # as the runner's run
    assert len(res.commands) > 10
    for result in (replay(sizes), replay([1] * len(ticks)), replay(sizes, generic=True)):
        assert result[0] == reference[0]
        assert result[2] == reference[2]
        assert len(result[1]) == len(reference[1])
        for a, b in zip(result[1], reference[1]):
            assert a.keys() == b.keys()
            for key in a:
                assert a[key] == b[key] or (a[key] != a[key] and b[key] != b[key]), key
