"""``monopod experiment NAME``: the paper's section-5 experiments (Figs 4, 6, 7, 8, 9), and
the soil map the robot reads from its footsteps (``soil-map``).

Each experiment writes into ``OUT/NAME/`` the PNG laid out like the paper's panels, the data
drawn as CSV, and the scenario files run, so that any figure regenerates exactly. Figs 8 and 9
share one gravity sweep (:mod:`monopod_tools.sweep`) kept in ``OUT/gravity-sweep/``; the second
of them reuses its finished runs.

Choices (design doc section 7):

- Crater runs last :data:`CRATER_RUN_S` so that the body reaches :data:`WINDOW_M` ``[1]`` at a
  mean speed down to 0.45 m/s; the crater spans x in [2, 6] m.
- Work and CoT (eq 25) are counted over a fixed distance, from the release at x = 0 to 2 m past
  the crater's far rim (:data:`WINDOW_M`), so that every gravity pays for the same ground.
- The figures use W = integral |tau gammadot| dt (``work_abs_J``): the motor spends energy
  both driving and braking the leg (no regeneration). Positive-only work is in the CSV too.
"""
from __future__ import annotations

import argparse
import dataclasses
import functools
import math
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np
import yaml

from monopod_sim import scenario as scenario_mod
from monopod_sim.params import GRAVITY_PRESETS_MPS2
from monopod_sim.scenario import Scenario
from monopod_tools import plots
from monopod_bringup.runner import run, write_csv

if TYPE_CHECKING:
    import pandas as pd

    from monopod_bringup.runner import RunResult

FIG4_PRESET = "fig4-mars-rough"
CRATER_PRESETS = {"Earth": "crater-earth", "Mars": "crater-mars", "Moon": "crater-moon"}
SOIL_PRESETS = {"stiff": "flat-stiff", "soft": "flat-soft"}
CRATER_RUN_S = 18.0
WINDOW_M = (0.0, 8.0)
CRATER_START_M = 2.0  # x of the crater's near rim in the crater presets
SWEEP_G = [round(0.5 * i, 3) for i in range(1, 25)]  # 0.5 ... 12 m/s^2, 24 values
SPEED_TOL_MPS, CLEARANCE_TOL_M = 0.05, 0.02  # "tracks the command" band (Fig 4 test)
# "Converged" band for Fig 6's convergence distance: a fifth of the tracking band in speed, a
# quarter in clearance, since the release state already lies inside the tracking band.
CONVERGED_SPEED_MPS, CONVERGED_CLEARANCE_M = 0.01, 0.005
SETTLE_STRIDES = 8  # Fig 4's "short transient" (monopod_bringup.metrics)
FINAL_TRACKING_M = 2.0  # Fig 6 convergence: the apexes on the last metres of the run
# Fig 6's convergence claim needs a start away from the command: released at 0.4 m/s with a
# 0.36 m apex for the 0.6 m/s, 0.32 m command, and watched for this long.
OFFSET_START = (0.4, 0.36)
OFFSET_RUN_S = 20.0


def named_bodies(g_min: float = SWEEP_G[0], g_max: float = SWEEP_G[-1]) -> dict[str, float]:
    """Named bodies whose surface gravity lies in [g_min, g_max]."""
    return {name: g for name, g in GRAVITY_PRESETS_MPS2.items() if g_min <= g <= g_max}


def _label(name: str, sc: Scenario) -> str:
    return f"{name} ({sc.gravity_mps2:g} m/s$^2$)"


def _write_scenario(sc: Scenario, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(sc.to_yaml())
    return path


# ---- runs ----------------------------------------------------------------------------------

@functools.lru_cache(maxsize=1)
def fig4_run() -> "RunResult":
    """The Fig 4 run (preset as shipped)."""
    return run(scenario_mod.load(FIG4_PRESET))


def crater_scenario(preset: str) -> Scenario:
    """A crater preset lasting :data:`CRATER_RUN_S`."""
    return scenario_mod.load(preset).replace(duration_s=CRATER_RUN_S)


@functools.lru_cache(maxsize=1)
def crater_runs() -> dict[str, "RunResult"]:
    """Figs 6 and 7: the crater on Earth, Mars and Moon, keyed ``Earth`` etc."""
    return {name: run(crater_scenario(p)) for name, p in CRATER_PRESETS.items()}


@functools.lru_cache(maxsize=1)
def gravity_runs() -> dict[str, "RunResult"]:
    """Section 5.2's gravity claim in isolation: flat stiff ground on Earth, Mars, Moon."""
    base = scenario_mod.load(SOIL_PRESETS["stiff"])
    return {name: run(base.replace(name=f"flat-stiff-{name.lower()}",
                                   gravity=crater_scenario(p).gravity))
            for name, p in CRATER_PRESETS.items()}


@functools.lru_cache(maxsize=1)
def offset_start_runs() -> dict[str, "RunResult"]:
    """Fig 6's "converges more slowly at lower g" tested as the paper means it: released away
    from the command (:data:`OFFSET_START`) on flat stiff ground, on Earth, Mars and Moon."""
    base = scenario_mod.load(SOIL_PRESETS["stiff"])
    speed, height = OFFSET_START
    return {name: run(base.replace(
        name=f"offset-start-{name.lower()}", gravity=crater_scenario(p).gravity,
        initial=dataclasses.replace(base.initial, speed_mps=speed, height_m=height),
        duration_s=OFFSET_RUN_S))
        for name, p in CRATER_PRESETS.items()}


def convergence(result: "RunResult") -> dict[str, float]:
    """Distance from the release [m] and strides until the apex speed, and the apex
    clearance, enter the converged band for good (``inf``: never)."""
    x, dv, dh = apex_errors(result)
    out = {}
    for name, err, band in (("speed", dv, CONVERGED_SPEED_MPS),
                            ("clearance", dh, CONVERGED_CLEARANCE_M)):
        outside = np.flatnonzero(np.abs(err) > band)
        if outside.size and outside[-1] == err.size - 1:
            out[f"{name}_distance_m"] = out[f"{name}_strides"] = math.inf
            continue
        first = int(outside[-1]) + 1 if outside.size else 0
        out[f"{name}_distance_m"] = float(x[first] - result.scenario.initial.x_m)
        out[f"{name}_strides"] = float(first)
    return out


@functools.lru_cache(maxsize=1)
def soil_runs() -> dict[str, "RunResult"]:
    """Section 5.2's soil claim: flat stiff vs flat soft ground (Earth presets)."""
    return {name: run(scenario_mod.load(p)) for name, p in SOIL_PRESETS.items()}


# ---- analysis ------------------------------------------------------------------------------

def apex_errors(result: "RunResult") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(apex x, speed error, clearance error) per stride, against the scenario's commands."""
    ctrl = result.scenario.controller
    rows = result.strides
    tr = result.truth
    t = tr[:, plots.TR["t"]]
    apex_x = np.interp([r["apex_t"] for r in rows], t, tr[:, plots.TR["x"]])
    speed = np.array([r["apex_forward_speed"] for r in rows]) - ctrl["speed_mps"]
    clear = np.array([r["apex_clearance"] for r in rows]) - ctrl["clearance_m"]
    return apex_x, speed, clear


def settle_distance(result: "RunResult", x_end: float = CRATER_START_M) -> float:
    """Distance from the release to the first apex after which every apex before ``x_end``
    stays within the converged band; ``inf`` if it never does."""
    x, dv, dh = apex_errors(result)
    sel = x < x_end
    inside = ((np.abs(dv[sel]) <= CONVERGED_SPEED_MPS)
              & (np.abs(dh[sel]) <= CONVERGED_CLEARANCE_M))
    if not inside.size or not inside[-1]:
        return math.inf
    last_out = np.flatnonzero(~inside)
    first = 0 if not last_out.size else int(last_out[-1]) + 1
    return float(x[sel][first] - result.scenario.initial.x_m)


def final_tracking(result: "RunResult") -> tuple[float, float]:
    """Max |speed error| and |clearance error| over the apexes on the run's last metres."""
    x, dv, dh = apex_errors(result)
    sel = x >= x.max() - FINAL_TRACKING_M
    return float(np.max(np.abs(dv[sel]))), float(np.max(np.abs(dh[sel])))


def stride_records(result: "RunResult", label: str) -> list[dict]:
    """Fig 7 data: per stride, touchdown point and slope, commanded gamma_td and tau_s."""
    rows = result.strides
    cls = plots.slope_class(np.array([r["slope_true_rad"] for r in rows]))
    return [{"body": label, "g": result.scenario.gravity_mps2, "stride": r["stride"],
             "touchdown_x_m": r["touchdown_x_actual"],
             "slope_deg": math.degrees(r["slope_true_rad"]), "slope_class": c,
             "gamma_td_cmd_deg": math.degrees(r["gamma_td_commanded"]),
             "gamma_td_actual_deg": math.degrees(r["gamma_td_actual"]),
             "tau_s_Nm": r["tau_s"]} for r, c in zip(rows, cls)]


def command_means(result: "RunResult", skip: int = SETTLE_STRIDES) -> dict[str, dict]:
    """Mean commanded gamma_td [deg] and |tau_s| [N m] per slope class (after ``skip``
    strides), with the stride count."""
    # A stride without a command (the one a fall interrupts) has NaN and is left out.
    recs = [r for r in stride_records(result, "")[skip:] if np.isfinite(r["tau_s_Nm"])]
    out = {}
    for cls in ("uphill", "downhill", "flat"):
        sel = [r for r in recs if r["slope_class"] == cls]
        out[cls] = {"n": len(sel),
                    "gamma_td_deg": float(np.mean([r["gamma_td_cmd_deg"] for r in sel]))
                    if sel else math.nan,
                    "abs_tau_Nm": float(np.mean([abs(r["tau_s_Nm"]) for r in sel]))
                    if sel else math.nan}
    return out


def gravity_spec(out_dir: Path) -> Path:
    """Write the Figs 8-9 sweep: the crater over :data:`SWEEP_G` plus the named bodies."""
    out_dir.mkdir(parents=True, exist_ok=True)
    base = _write_scenario(scenario_mod.load(CRATER_PRESETS["Earth"]), out_dir / "crater.yaml")
    values = sorted(set(SWEEP_G) | set(named_bodies().values()))
    spec = {"base": base.name, "set": {"duration_s": CRATER_RUN_S},
            "grid": {"gravity": values}, "window_m": list(WINDOW_M), "out": "results.csv"}
    path = out_dir / "spec.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def gravity_sweep(out_dir: Path, workers: int | None = None, scheduler: str | None = None,
                  progress: bool = True) -> "pd.DataFrame":
    """Run (or resume) the Figs 8-9 sweep in ``out_dir``; the table sorted by g."""
    from monopod_tools.sweep import load_spec, run_sweep
    table = run_sweep(load_spec(gravity_spec(out_dir)), workers=workers, scheduler=scheduler,
                      progress=progress)
    return table.sort_values("g_mps2", ignore_index=True)


def work_table(sweep: "pd.DataFrame") -> "pd.DataFrame":
    """Figs 8-9 data: g, body, status, crossed, d and W (both notions), CoT (eq 25)."""
    bodies = {round(g, 6): name for name, g in named_bodies().items()}
    names = {"g_mps2": "g", "status": "status", "crossed": "crossed", "x_max_m": "x_max_m",
             "window_d_m": "d_m", "window_work_abs_J": "work_abs_J",
             "window_work_pos_J": "work_pos_J", "window_cot_abs": "cot_abs",
             "window_cot_pos": "cot_pos"}
    # Selected before renaming: the sweep's whole-run work columns share the short names.
    out = sweep[list(names)].rename(columns=names)
    out.insert(1, "body", [bodies.get(round(g, 6), "") for g in out["g"]])
    out["crossed"] = out["crossed"].astype(str).str.lower() == "true"
    return out


# ---- experiments ---------------------------------------------------------------------------

def _series_csv(results: dict[str, "RunResult"], path: Path,
                keys: tuple[str, ...]) -> Path:
    rows = []
    for name, r in results.items():
        s = plots.run_series(r)
        cols = np.column_stack([s[k] for k in keys])
        rows.append((name, r.scenario.gravity_mps2, cols))
    with path.open("w") as f:
        f.write(",".join(("body", "g", *keys)) + "\n")
        for name, g, cols in rows:
            for line in cols:
                f.write(f"{name},{g}," + ",".join(f"{v:.6g}" for v in line) + "\n")
    return path


def _status_lines(results: dict[str, "RunResult"]) -> list[str]:
    return [f"{name}: {r.status} at x = {r.truth[-1, plots.TR['x']]:.2f} m, "
            f"t = {r.truth[-1, plots.TR['t']]:.2f} s" for name, r in results.items()
            if r.status != "completed"]


def fig4(out: Path, **_: object) -> list[str]:
    """Fig 4: Mars, +-2 deg random rough stiff ground."""
    d = out / "fig4"
    r = fig4_run()
    png = plots.plot_run(r, d, filename="fig4.png")
    _series_csv({"Mars": r}, d / "series.csv", ("t", "x", "y", "ground", "vx"))
    write_csv(d / "strides.csv", r.strides)
    _write_scenario(r.scenario, d / "scenario.yaml")
    _, dv, dh = apex_errors(r)
    return [str(png), f"status {r.status}; after stride {SETTLE_STRIDES}: max |speed error| = "
            f"{np.max(np.abs(dv[SETTLE_STRIDES:])):.4f} m/s, max |clearance error| = "
            f"{np.max(np.abs(dh[SETTLE_STRIDES:])):.4f} m over {len(dv)} strides"]


def fig6(out: Path, **_: object) -> list[str]:
    """Fig 6: crater on Earth, Mars, Moon - forward velocity and height over ground."""
    d = out / "fig6"
    d.mkdir(parents=True, exist_ok=True)
    runs = crater_runs()
    png = plots.plot_fig6({_label(n, r.scenario): r for n, r in runs.items()}, d / "fig6.png")
    _series_csv(runs, d / "series.csv", ("t", "x", "vx", "y", "ground", "height_over_ground"))
    lines = [str(png)]
    summary = []
    for name, r in runs.items():
        _write_scenario(r.scenario, d / "scenarios" / f"{CRATER_PRESETS[name]}.yaml")
        fv, fh = final_tracking(r)
        settle = settle_distance(r)
        summary.append({"body": name, "g": r.scenario.gravity_mps2, "status": r.status,
                        "x_end_m": r.truth[-1, plots.TR["x"]], "settle_distance_m": settle,
                        "final_max_abs_speed_error_mps": fv,
                        "final_max_abs_clearance_error_m": fh})
        lines.append(f"{name}: {r.status}, settle distance {settle:.2f} m, last "
                     f"{FINAL_TRACKING_M:g} m: |dv| <= {fv:.3f} m/s, |dh| <= {fh:.3f} m")
    write_csv(d / "convergence.csv", summary)
    offset = []
    for name, r in offset_start_runs().items():
        c = convergence(r)
        offset.append({"body": name, "g": r.scenario.gravity_mps2, "status": r.status,
                       "start_speed_mps": OFFSET_START[0], "start_height_m": OFFSET_START[1],
                       **c})
        lines.append(f"{name} from {OFFSET_START[0]} m/s, {OFFSET_START[1]} m: height "
                     f"converged after {c['clearance_distance_m']:.2f} m "
                     f"({c['clearance_strides']:.0f} strides), speed after "
                     f"{c['speed_distance_m']:.2f} m ({c['speed_strides']:.0f} strides)")
    write_csv(d / "offset_start_convergence.csv", offset)
    return lines + _status_lines(runs)


def fig7(out: Path, **_: object) -> list[str]:
    """Fig 7: crater on Earth, Mars, Moon - leg angle and commanded stance torques."""
    d = out / "fig7"
    d.mkdir(parents=True, exist_ok=True)
    runs = crater_runs()
    png = plots.plot_fig7({_label(n, r.scenario): r for n, r in runs.items()}, d / "fig7.png")
    _series_csv(runs, d / "leg_angle.csv", ("t", "x", "leg_angle", "tau", "stance"))
    write_csv(d / "strides.csv", [rec for n, r in runs.items()
                                  for rec in stride_records(r, n)])
    means = [{"case": f"crater {n}", "g": r.scenario.gravity_mps2, "slope_class": cls,
              **stats} for n, r in runs.items() for cls, stats in command_means(r).items()]
    soils = soil_runs()
    means += [{"case": f"flat {n} (Earth)", "g": r.scenario.gravity_mps2,
               "slope_class": "flat", **command_means(r)["flat"]} for n, r in soils.items()]
    gravities = gravity_runs()
    # Earth's flat stiff run is the soil comparison's stiff run: listed once.
    means += [{"case": f"flat stiff ({n})", "g": r.scenario.gravity_mps2,
               "slope_class": "flat", **command_means(r)["flat"]} for n, r in gravities.items()
              if n != "Earth"]
    write_csv(d / "command_means.csv", means)
    for name, r in runs.items():
        _write_scenario(r.scenario, d / "scenarios" / f"{CRATER_PRESETS[name]}.yaml")
    for name, r in soils.items():
        _write_scenario(r.scenario, d / "scenarios" / f"{SOIL_PRESETS[name]}.yaml")
    for name, r in gravities.items():
        if name != "Earth":
            _write_scenario(r.scenario, d / "scenarios" / f"{r.scenario.name}.yaml")
    lines = [str(png)] + [f"{m['case']:<20s} {m['slope_class']:<8s} n={m['n']:3d} "
                          f"gamma_td={m['gamma_td_deg']:6.2f} deg |tau_s|={m['abs_tau_Nm']:.2f}"
                          f" N m" for m in means]
    return lines + _status_lines(runs)


def _gravity_figure(out: Path, which: str, workers: int | None, scheduler: str | None,
                    progress: bool) -> list[str]:
    table = work_table(gravity_sweep(out / "gravity-sweep", workers, scheduler, progress))
    d = out / which
    d.mkdir(parents=True, exist_ok=True)
    ok = table[table["crossed"]]
    failed = table[~table["crossed"]]
    if which == "fig8":
        table.to_csv(d / "work.csv", index=False)
        png = plots.plot_gravity_sweep(
            ok["g"], ok["work_abs_J"], "total actuator work W = |tau gammadot| [J]",
            f"Fig 8 - work over d = {WINDOW_M[1] - WINDOW_M[0]:g} m across the crater",
            named_bodies(), d / "fig8.png", fit_line=True, failed_g=failed["g"])
        slope, intercept, r2 = plots.linear_fit(ok["g"].to_numpy(), ok["work_abs_J"].to_numpy())
        head = f"W_abs = {intercept:.2f} + {slope:.3f} g J, R^2 = {r2:.4f} ({len(ok)} runs)"
    else:
        table.to_csv(d / "cot.csv", index=False)
        png = plots.plot_gravity_sweep(
            ok["g"], ok["cot_abs"], "CoT = W / ((M + m) g d)  (eq 25, W = |tau gammadot|)",
            "Fig 9 - cost of transport across the crater", named_bodies(), d / "fig9.png",
            failed_g=failed["g"])
        head = " ".join(f"{g:g}:{c:.3f}" for g, c in zip(ok["g"], ok["cot_abs"]))
        head = f"CoT by g: {head}"
    lines = [str(png), head]
    lines += [f"g = {row.g:g}: {row.status} at x = {row.x_max_m:.2f} m (crater not crossed)"
              for row in failed.itertuples()]
    return lines


def fig8(out: Path, workers: int | None = None, scheduler: str | None = None,
         progress: bool = True) -> list[str]:
    """Fig 8: total work against gravity (the shared gravity sweep)."""
    return _gravity_figure(out, "fig8", workers, scheduler, progress)


def fig9(out: Path, workers: int | None = None, scheduler: str | None = None,
         progress: bool = True) -> list[str]:
    """Fig 9: cost of transport against gravity (the shared gravity sweep)."""
    return _gravity_figure(out, "fig9", workers, scheduler, progress)


# Uniform soils of the soil-map experiment: +-5 deg rough ground per soil and body, on
# terrains never used to develop the estimate (seeds from SOIL_MAP_SEED).
SOIL_MAP_SEED = 3000
SOIL_MAP_RUN_S = 20.0


def uniform_soil_scenario(soil: str, body: str, seed: int) -> Scenario:
    """+-5 deg rough ground of one soil on one body (the robustness campaign's terrain)."""
    base = scenario_mod.load(FIG4_PRESET)
    return base.replace(gravity=body.lower(), duration_s=SOIL_MAP_RUN_S,
                        terrain=dataclasses.replace(base.terrain, soil=soil, seed=seed,
                                                    max_inclination_deg=5.0))


def soil_map(out: Path, **_: object) -> list[str]:
    """The soil map from proprioception: estimated vs true k_g and sinkage along the crater
    on Earth, Mars, Moon (figure + CSV), and its accuracy on uniform soils."""
    from monopod_bringup.metrics import soil_map_accuracy

    d = out / "soil-map"
    d.mkdir(parents=True, exist_ok=True)
    runs = crater_runs()
    png = plots.plot_soil_map({_label(n, r.scenario): r for n, r in runs.items()},
                              d / "soil_map.png", span_m=(CRATER_START_M, CRATER_START_M + 4.0),
                              x_range_m=WINDOW_M)
    write_csv(d / "soil_map.csv", [{"body": name, **row} for name, r in runs.items()
                                   for row in r.soil_map])
    accuracy, lines = [], [str(png)]
    for name, r in runs.items():
        _write_scenario(r.scenario, d / "scenarios" / f"{CRATER_PRESETS[name]}.yaml")
        acc = soil_map_accuracy(r.soil_map, span_m=(CRATER_START_M, CRATER_START_M + 4.0))
        accuracy.append({"body": name, "ground": "crater", "status": r.status, **acc})
    for i, soil in enumerate(("soft", "moderate", "stiff")):
        for j, name in enumerate(CRATER_PRESETS):
            sc = uniform_soil_scenario(soil, name, SOIL_MAP_SEED + 10 * i + j)
            r = run(sc)
            _write_scenario(sc, d / "scenarios" / f"rough-{soil}-{name.lower()}.yaml")
            accuracy.append({"body": name, "ground": f"rough {soil}", "status": r.status,
                             **soil_map_accuracy(r.soil_map)})
    write_csv(d / "accuracy.csv", accuracy)
    for a in accuracy:
        line = (f"{a['body']} {a['ground']}: {a['footprints']} footprints, median |k_g err| "
                f"{100 * a['median_k_g_error']:.1f} %, class right "
                f"{100 * a['class_right']:.1f} %, max |sinkage err| "
                f"{1e3 * a['max_sinkage_error_m']:.2f} mm, mu bound above truth "
                f"{a['mu_bound_above_truth']}")
        if "spearman_rho_in_span" in a:
            line += (f"; in the crater: {a['footprints_in_span']} footprints, class right "
                     f"{100 * a['class_right_in_span']:.1f} %, rho "
                     f"{a['spearman_rho_in_span']:.3f}")
        lines.append(line)
    return lines


EXPERIMENTS: dict[str, Callable[..., list[str]]] = {
    "fig4": fig4, "fig6": fig6, "fig7": fig7, "fig8": fig8, "fig9": fig9,
    "soil-map": soil_map}


def _cli(args: argparse.Namespace) -> int:
    names = list(EXPERIMENTS) if args.name == "all" else [args.name]
    out = Path(args.out)
    for name in names:
        print(f"== {name}")
        for line in EXPERIMENTS[name](out, workers=args.workers, scheduler=args.scheduler,
                                      progress=not args.no_progress):
            print(line)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``experiment`` subcommand."""
    p = sub.add_parser("experiment", help="regenerate one of the paper's figures "
                                          "(PNG, CSV data, scenario files)")
    p.add_argument("name", choices=[*EXPERIMENTS, "all"])
    p.add_argument("--out", default="out/experiments", help="output directory")
    p.add_argument("--workers", type=int, help="sweep worker processes (fig8/fig9; default: "
                                               "all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="existing Dask scheduler (fig8/fig9)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cli)
