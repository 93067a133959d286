"""The paper's section-5 claims on our runs (Figs 4, 6-9), and the sweep and animation tools.

Claims our model does not reproduce are kept as written and marked xfail(strict=True) with the
measured numbers, so a fix elsewhere (controller, physics) shows up as an XPASS to act on.
"""
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from monopod_sim import scenario as scenario_mod
from monopod_sim.scenario import ScenarioError
from monopod_tools import animate, experiments as ex, plots, sweep
from monopod_bringup.runner import run

BODIES = ("Earth", "Mars", "Moon")


@pytest.fixture(scope="module")
def gravity_table(tmp_path_factory):
    """The Figs 8-9 sweep as the experiment runs it (all local cores)."""
    out = tmp_path_factory.mktemp("gravity-sweep")
    return ex.work_table(ex.gravity_sweep(out, progress=False))


def _tiny_spec(tmp_path, grid="gravity: [1.0, 2.0, 3.0, 4.0]", window=True):
    text = f"base: flat-stiff\nset: {{duration_s: 0.6}}\ngrid:\n  {grid}\n"
    if window:
        text += "window_m: [0.0, 0.1]\n"
    path = tmp_path / "spec.yaml"
    path.write_text(text)
    return sweep.load_spec(path)


# ---- Fig 4 ---------------------------------------------------------------------------------

def test_fig4_tracks_speed_and_clearance_after_transient():
    r = ex.fig4_run()
    assert r.status == "completed"
    _, dv, dh = ex.apex_errors(r)
    assert len(dv) > 3 * ex.SETTLE_STRIDES
    assert np.max(np.abs(dv[ex.SETTLE_STRIDES:])) <= 0.05
    assert np.max(np.abs(dh[ex.SETTLE_STRIDES:])) <= 0.02


def test_fig4_experiment_writes_regenerable_outputs(tmp_path):
    ex.fig4(tmp_path)
    d = tmp_path / "fig4"
    assert {p.name for p in d.iterdir()} >= {"fig4.png", "series.csv", "strides.csv",
                                            "scenario.yaml"}
    assert scenario_mod.load(d / "scenario.yaml").to_dict() == ex.fig4_run().scenario.to_dict()
    assert list(pd.read_csv(d / "series.csv").columns) == ["body", "g", "t", "x", "y", "ground",
                                                          "vx"]


# ---- Fig 6 ---------------------------------------------------------------------------------

@pytest.mark.parametrize("body", BODIES)
def test_fig6_converges_to_commands(body):
    r = ex.crater_runs()[body]
    assert r.status == "completed", f"{body}: {r.status} at x = {r.truth[-1, 1]:.2f} m"
    dv, dh = ex.final_tracking(r)
    assert dv <= ex.SPEED_TOL_MPS and dh <= ex.CLEARANCE_TOL_M


def test_fig6_height_converges_in_a_longer_distance_at_lower_g():
    """Released away from the command (0.4 m/s, 0.36 m for 0.6 m/s, 0.32 m) on flat stiff
    ground: the apex clearance settles in the same number of strides on every body, so in a
    longer distance where strides are longer (lower g), as the paper's Fig 6 shows."""
    c = {b: ex.convergence(r) for b, r in ex.offset_start_runs().items()}
    assert all(r.status == "completed" for r in ex.offset_start_runs().values())
    d = {b: v["clearance_distance_m"] for b, v in c.items()}
    assert all(math.isfinite(v) for v in d.values()), c
    assert d["Earth"] < d["Mars"] < d["Moon"], c
    assert all(v["clearance_strides"] <= 8 for v in c.values()), c


@pytest.mark.xfail(strict=True, reason=(
    "measured from the offset start: the apex speed enters |dv| <= 0.01 m/s after 1.24 m"
    " (9 strides) on Earth, 0.48 m (2) on Mars, 0.68 m (2) on the Moon: speed does not"
    " converge more slowly at lower g, height does (test above)"))
def test_fig6_speed_converges_in_a_longer_distance_at_lower_g():
    c = {b: ex.convergence(r) for b, r in ex.offset_start_runs().items()}
    d = {b: v["speed_distance_m"] for b, v in c.items()}
    assert d["Earth"] < d["Mars"] < d["Moon"], c


# ---- Fig 7 ---------------------------------------------------------------------------------

@pytest.mark.parametrize("body", BODIES)
def test_fig7_uphill_larger_commands_than_downhill(body):
    m = ex.command_means(ex.crater_runs()[body])
    assert m["uphill"]["n"] >= 3 and m["downhill"]["n"] >= 3, m
    assert m["uphill"]["gamma_td_deg"] > m["downhill"]["gamma_td_deg"], m
    assert m["uphill"]["abs_tau_Nm"] > m["downhill"]["abs_tau_Nm"], m


def test_fig7_softer_ground_larger_commands():
    stiff, soft = (ex.command_means(ex.soil_runs()[s])["flat"] for s in ("stiff", "soft"))
    assert soft["gamma_td_deg"] > stiff["gamma_td_deg"]
    assert soft["abs_tau_Nm"] > stiff["abs_tau_Nm"]


def test_fig7_larger_g_needs_larger_stance_torque():
    tau = [ex.command_means(ex.gravity_runs()[b])["flat"]["abs_tau_Nm"] for b in BODIES]
    assert tau[0] > tau[1] > tau[2], tau


@pytest.mark.xfail(strict=True, reason=(
    "measured mean gamma_td on flat stiff ground: Earth 5.48, Mars 4.40, Moon 4.01 deg (spread"
    " 32 % of the mean), about as large as the torque's (|tau_s| 1.82, 1.43, 1.31 N m: 34 %)"))
def test_fig7_gravity_barely_changes_touchdown_angle():
    # "Barely": across a 6x range of g the mean touchdown angles spread by < 20 % of their mean.
    gamma = np.array([ex.command_means(ex.gravity_runs()[b])["flat"]["gamma_td_deg"]
                      for b in BODIES])
    assert np.ptp(gamma) / gamma.mean() < 0.2, gamma


# ---- Figs 8 and 9 --------------------------------------------------------------------------

def test_gravity_sweep_crosses_crater_at_every_g(gravity_table):
    failed = gravity_table[~gravity_table["crossed"] | (gravity_table["status"] != "completed")]
    assert len(gravity_table) >= 20 and gravity_table["g"].min() <= 0.5 \
        and gravity_table["g"].max() >= 12.0
    assert failed.empty, failed[["g", "status", "x_max_m"]].to_dict("records")


def test_fig8_work_linear_in_g(gravity_table):
    ok = gravity_table[gravity_table["crossed"]]
    assert len(ok) >= 10
    _, _, r2 = plots.linear_fit(ok["g"].to_numpy(), ok["work_abs_J"].to_numpy())
    assert r2 >= 0.98, r2


def test_fig9_cot_decreases_with_g_and_flattens(gravity_table):
    ok = gravity_table[gravity_table["crossed"]]
    low, high = ok[ok["g"] <= 2.0], ok[ok["g"] >= 6.0]
    assert len(low) >= 2 and len(high) >= 2, ok["g"].tolist()
    rho = stats.spearmanr(ok["g"], ok["cot_abs"])[0]
    assert rho <= -0.9, rho
    slope_low = np.polyfit(low["g"], low["cot_abs"], 1)[0]
    slope_high = np.polyfit(high["g"], high["cot_abs"], 1)[0]
    assert abs(slope_high) <= 0.1 * abs(slope_low), (slope_low, slope_high)


# ---- sweep machinery -----------------------------------------------------------------------

def test_sweep_resumes_without_redoing_runs(tmp_path, monkeypatch):
    spec = _tiny_spec(tmp_path)
    out = tmp_path / "results.csv"
    real = sweep.run_point
    calls = []

    def interrupted(sc, window):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(sc.gravity_mps2)
        return real(sc, window)

    monkeypatch.setattr(sweep, "run_point", interrupted)
    with pytest.raises(KeyboardInterrupt):
        sweep.run_sweep(spec, out, workers=1, progress=False)
    assert len(pd.read_csv(out)) == 2
    with out.open("a") as f:  # a row cut short by a kill: dropped, that run redone
        f.write("deadbeef,3.0,compl")
    redone = []

    def counting(sc, window):
        redone.append(sc.gravity_mps2)
        return real(sc, window)

    monkeypatch.setattr(sweep, "run_point", counting)
    table = sweep.run_sweep(spec, out, workers=1, progress=False)
    assert sorted(redone) == [3.0, 4.0]
    assert sorted(table["gravity"]) == [1.0, 2.0, 3.0, 4.0]
    assert table["run_key"].is_unique
    redone.clear()
    sweep.run_sweep(spec, out, workers=1, progress=False)
    assert redone == []


def test_sweep_on_dask_local_cluster_matches_serial(tmp_path):
    spec = _tiny_spec(tmp_path, grid="gravity: [1.622, 9.81]")
    serial = sweep.run_sweep(spec, tmp_path / "serial.csv", workers=1, progress=False)
    local = sweep.run_sweep(spec, tmp_path / "local.parquet", workers=2, progress=False)
    with sweep.local_cluster(1) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        remote = sweep.run_sweep(spec, tmp_path / "remote.csv",
                                 scheduler=cluster.scheduler_address, progress=False)
    for table in (local, remote):
        merged = serial.merge(table, on="run_key", suffixes=("", "_other"))
        assert len(merged) == 2
        np.testing.assert_array_equal(merged["work_abs_J"], merged["work_abs_J_other"])
    assert not (tmp_path / ("local.parquet" + sweep.PARTIAL_SUFFIX)).exists()


def test_sweep_table_columns(tmp_path):
    spec = _tiny_spec(tmp_path, grid="gravity: [3.711]\n  terrain.soil: [stiff, soft]")
    table = sweep.run_sweep(spec, tmp_path / "t.csv", workers=1, progress=False)
    assert list(table.columns) == ["run_key", "gravity", "terrain.soil",
                                   *sweep.RESULT_COLUMNS, *sweep.WINDOW_COLUMNS]
    assert list(pd.read_csv(tmp_path / "t.csv").columns) == list(table.columns)
    assert sorted(table["terrain.soil"]) == ["soft", "stiff"]
    assert list(ex.work_table(table).columns) == ["g", "body", "status", "crossed", "x_max_m",
                                                  "d_m", "work_abs_J", "work_pos_J", "cot_abs",
                                                  "cot_pos"]


def test_sweep_spec_names_bad_field(tmp_path):
    with pytest.raises(ScenarioError, match="robot.body_mass"):
        _tiny_spec(tmp_path, grid="robot.body_mass: [4.0]")


# ---- animation -----------------------------------------------------------------------------

def test_animate_gif_and_mp4_error(tmp_path):
    run(scenario_mod.load("flat-stiff").replace(duration_s=1.0)).write(tmp_path / "run")
    gif = animate.animate(tmp_path / "run", tmp_path / "a.gif", fps=10)
    from PIL import Image
    with Image.open(gif) as im:
        assert im.n_frames == 10
    if animate.importlib.util.find_spec("imageio_ffmpeg") is None:
        with pytest.raises(animate.AnimateError, match="imageio-ffmpeg"):
            animate.animate(tmp_path / "run", tmp_path / "a.mp4")


@pytest.mark.parametrize("n_jobs, workers", [(1, 2), (7, 2), (35, 2), (900, 2), (900, 16)])
def test_sweep_batches_cover_every_run_once_in_order(n_jobs, workers):
    jobs = list(range(n_jobs))
    tasks = sweep.batches(jobs, workers)
    assert [j for batch in tasks for j in batch] == jobs
    assert max(len(b) for b in tasks) <= sweep.MAX_BATCH_RUNS
    # enough tasks to balance the workers, of nearly equal size
    assert len(tasks) == max(math.ceil(n_jobs / sweep.MAX_BATCH_RUNS),
                             min(n_jobs, sweep.TASKS_PER_WORKER * workers))
    assert max(len(b) for b in tasks) - min(len(b) for b in tasks) <= 1


def test_run_point_takes_a_scenario_or_its_dict():
    sc = scenario_mod.load("crater-mars").replace(duration_s=2.0)
    a, b = sweep.run_point(sc, None), sweep.run_point(sc.to_dict(), None)
    a.pop("wall_s"), b.pop("wall_s")
    assert a == b and a["strides"] > 0


def test_soil_map_experiment_writes_figure_csv_and_accuracy(tmp_path):
    """``monopod experiment soil-map``: the figure (>= 150 dpi), the per-footprint CSV of the
    three crater runs, and the accuracy table meeting the issue's bars on every body."""
    from PIL import Image

    lines = ex.soil_map(tmp_path)
    d = tmp_path / "soil-map"
    with Image.open(d / "soil_map.png") as png:
        assert min(png.info["dpi"]) >= 149.5
    table = pd.read_csv(d / "soil_map.csv")
    assert set(table["body"]) == {"Earth", "Mars", "Moon"}
    assert {"k_g", "true_k_g", "sinkage_m", "true_sinkage_m"} <= set(table.columns)
    acc = pd.read_csv(d / "accuracy.csv")
    assert len(acc) == 12 and (acc["status"] == "completed").all(), lines
    assert (acc["median_k_g_error"] <= 0.15).all()
    assert (acc["max_sinkage_error_m"] <= 2e-3).all()
    assert (acc["mu_bound_above_truth"] == 0).all()
    uniform = acc[acc["ground"] != "crater"]
    assert (uniform["class_right"] >= 0.98).all()
    crater = acc[acc["ground"] == "crater"]
    assert (crater["class_right_in_span"] >= 0.90).all()
    assert (crater["spearman_rho_in_span"] >= 0.9).all()
    assert len(list((d / "scenarios").glob("*.yaml"))) == 12
