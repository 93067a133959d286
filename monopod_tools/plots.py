"""Figures laid out like the paper's panels (Figs 4, 6, 7, 8, 9), drawn with matplotlib's Agg.

Every figure is drawn from plain arrays or tables (:func:`run_series`, the stride table, the
sweep table) so that the CSV an experiment writes next to a PNG holds exactly what is drawn.
"""
from __future__ import annotations

import functools
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from monopod_sim import engine
from monopod_sim.terrain import Terrain

if TYPE_CHECKING:
    import matplotlib.pyplot as plt

    from monopod_bringup.runner import RunResult

TR = engine.TRUTH_COL
DPI = 150  # readable on a screen and in print; PNGs stay a few hundred kB
LEGEND_PT = 8.5   # legend and annotation text [pt]
LABEL_PT = 8.0    # named-body labels (Figs 8-9) [pt]
HEADROOM = 0.45   # Figs 8-9: extra y range above the data for the body labels
UPHILL_DEG = 1.0  # |terrain slope| above which a stride counts as up- or downhill (Fig 7)


@functools.cache
def pyplot():
    """matplotlib's pyplot on the headless Agg backend (CI, sweep workers: no display),
    imported on first use: the ``monopod`` command line imports this module to register its
    commands, and pyplot's import took a second of every command's start-up (``launch``)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot
    return matplotlib.pyplot


def run_series(result: "RunResult", terrain: Terrain | None = None) -> dict[str, np.ndarray]:
    """Time series of one run: what Figs 4, 6 and 7 draw.

    Parameters
    ----------
    result : RunResult
        A finished run.
    terrain : Terrain, optional
        The run's terrain; rebuilt (undeformed) from the scenario if omitted.

    Returns
    -------
    dict of numpy.ndarray
        ``t`` [s], ``x`` body [m], ``y`` body height [m], ``vx`` forward velocity [m/s],
        ``ground`` undeformed terrain height under the body [m], ``height_over_ground`` [m],
        ``leg_angle`` gamma [rad] (foot ahead of hip > 0), ``tau`` motor torque [N m] and
        ``stance`` (1 in stance).
    """
    terrain = terrain if terrain is not None else result.scenario.build_terrain()
    tr = result.truth
    x, y = tr[:, TR["x"]], tr[:, TR["y"]]
    ground = np.asarray(terrain.height(x), dtype=float)
    return {
        "t": tr[:, TR["t"]], "x": x, "y": y, "vx": tr[:, TR["vx"]], "ground": ground,
        "height_over_ground": y - ground,
        "leg_angle": np.arctan2(tr[:, TR["x_ft"]] - x, -(tr[:, TR["y_ft"]] - y)),
        "tau": tr[:, TR["tau"]], "stance": (tr[:, TR["phase"]] > 0).astype(float),
    }


def slope_class(slope_rad: np.ndarray) -> np.ndarray:
    """``uphill``, ``downhill`` or ``flat`` for terrain slopes under the touchdown points."""
    deg = np.degrees(np.asarray(slope_rad, dtype=float))
    return np.where(deg > UPHILL_DEG, "uphill", np.where(deg < -UPHILL_DEG, "downhill", "flat"))


def _command_line(ax: plt.Axes, value: float | None, label: str) -> None:
    if value is not None:
        ax.axhline(value, color="k", ls="--", lw=0.8, label=label)


def _velocity_panel(ax: plt.Axes, s: Mapping[str, np.ndarray], key: str,
                    speed_cmd: float | None) -> None:
    ax.plot(s[key], s["vx"], lw=0.8, label="body")
    _command_line(ax, speed_cmd, "command")
    ax.set_ylabel("forward velocity [m/s]")


def _height_panel(ax: plt.Axes, s: Mapping[str, np.ndarray], key: str,
                  clearance_cmd: float | None) -> None:
    ax.plot(s[key], s["y"], lw=0.8, label="body")
    ax.plot(s[key], s["ground"], color="saddlebrown", lw=1.0, label="terrain")
    if clearance_cmd is not None:
        ax.plot(s[key], s["ground"] + clearance_cmd, "k--", lw=0.8, label="terrain + clearance")
    ax.set_ylabel("body height [m]")


def _targets(result: "RunResult") -> tuple[float | None, float | None]:
    ctrl = result.scenario.controller
    return ctrl.get("speed_mps"), ctrl.get("clearance_m")


def _save(fig: plt.Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    pyplot().close(fig)
    return path


def plot_run(result: "RunResult", out_dir: str | Path, against: str = "x",
             filename: str = "fig4_panels.png") -> Path:
    """Fig 4 panels of one run: (a) forward velocity, (b) body height with the terrain.

    Parameters
    ----------
    result : RunResult
        The run.
    out_dir : str or Path
        Directory for the PNG.
    against : {"x", "t"}
        Abscissa: body position or time.
    filename : str
        Name of the PNG.

    Returns
    -------
    Path
        The PNG written.
    """
    if against not in ("x", "t"):
        raise ValueError(f"against must be 'x' or 't', got {against!r}")
    s = run_series(result)
    speed_cmd, clearance_cmd = _targets(result)
    fig, (ax_v, ax_h) = pyplot().subplots(2, 1, figsize=(7, 5.5), sharex=True)
    _velocity_panel(ax_v, s, against, speed_cmd)
    ax_v.set_title(f"(a) forward velocity - {result.scenario.name}", fontsize=9)
    _height_panel(ax_h, s, against, clearance_cmd)
    ax_h.set_title("(b) main body height", fontsize=9)
    ax_h.set_xlabel("x [m]" if against == "x" else "t [s]")
    ax_v.legend(fontsize=LEGEND_PT, loc="lower right")
    ax_h.legend(fontsize=LEGEND_PT, loc="center right")    # between the body and the ground
    for ax in (ax_v, ax_h):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, Path(out_dir) / filename)


def plot_fig6(results: Mapping[str, "RunResult"], path: Path) -> Path:
    """Fig 6: one row per gravity; (a, c, e) forward velocity, (b, d, f) height over ground.

    Parameters
    ----------
    results : mapping of str to RunResult
        Runs keyed by a row label (e.g. ``Earth (9.81 m/s^2)``), drawn top to bottom.
    path : Path
        PNG to write.
    """
    fig, axes = pyplot().subplots(len(results), 2, figsize=(10, 2.6 * len(results)),
                                  sharex=True, squeeze=False)
    letters = "abcdefghij"
    for i, (label, result) in enumerate(results.items()):
        s = run_series(result)
        speed_cmd, clearance_cmd = _targets(result)
        ax_v, ax_h = axes[i]
        _velocity_panel(ax_v, s, "x", speed_cmd)
        ax_h.plot(s["x"], s["height_over_ground"], lw=0.8, label="body over ground")
        _command_line(ax_h, clearance_cmd, "clearance command")
        ax_h.set_ylabel("height over ground [m]")
        ax_v.set_title(f"({letters[2 * i]}) forward velocity - {label}"
                       f"{'' if result.status == 'completed' else ' [' + result.status + ']'}",
                       fontsize=9)
        ax_h.set_title(f"({letters[2 * i + 1]}) main body height - {label}", fontsize=9)
        for ax in (ax_v, ax_h):
            _shade_crater(ax, result)
            ax.grid(alpha=0.3)
    # Below the panels, so that no entry hides a curve.
    handles, labels = axes[0, 0].get_legend_handles_labels()
    for h, lab in zip(*axes[0, 1].get_legend_handles_labels()):
        if lab not in labels:
            handles.append(h)
            labels.append(lab)
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=LEGEND_PT,
               frameon=False)
    for ax in axes[-1]:
        ax.set_xlabel("x [m]")
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return _save(fig, path)


def _shade_crater(ax: plt.Axes, result: "RunResult") -> None:
    """Shade the crater's span; the shading is labelled so that the legend explains it."""
    spec = result.scenario.terrain
    if spec.kind == "crater":
        half = spec.width_m / 2
        lo, hi = spec.centre_x_m - half, spec.centre_x_m + half
        ax.axvspan(lo, hi, color="tan", alpha=0.25, lw=0,
                   label=f"crater, x = {lo:g}-{hi:g} m (stiff rims, soft centre)")


def plot_fig7(results: Mapping[str, "RunResult"], path: Path) -> Path:
    """Fig 7: one row per gravity; (a, c, e) leg angle, (b, d, f) commanded stance torques.

    Leg-angle panels draw gamma(x) with the touchdown angles as markers; torque panels draw
    each stride's constant stance torque at its touchdown x. Markers are coloured by the
    terrain slope at touchdown (:func:`slope_class`).
    """
    colours = {"uphill": "tab:red", "downhill": "tab:blue", "flat": "0.4"}
    means = {"uphill": f"slope > {UPHILL_DEG:g} deg", "downhill": f"slope < -{UPHILL_DEG:g} deg",
             "flat": f"|slope| <= {UPHILL_DEG:g} deg"}
    fig, axes = pyplot().subplots(len(results), 2, figsize=(10, 2.6 * len(results)),
                                  sharex=True, squeeze=False)
    letters = "abcdefghij"
    for i, (label, result) in enumerate(results.items()):
        s = run_series(result)
        rows = result.strides
        x_td = np.array([r["touchdown_x_actual"] for r in rows])
        gamma_td = np.degrees([r["gamma_td_commanded"] for r in rows])
        tau = np.array([r["tau_s"] for r in rows])
        cls = slope_class(np.array([r["slope_true_rad"] for r in rows]))
        ax_g, ax_t = axes[i]
        ax_g.plot(s["x"], np.degrees(s["leg_angle"]), lw=0.6, color="0.6", label="gamma")
        ax_t.axhline(0.0, color="k", lw=0.5)
        for name, colour in colours.items():
            sel = cls == name
            ax_g.plot(x_td[sel], gamma_td[sel], "o", ms=3, color=colour,
                      label=f"gamma_td, {name} ({means[name]})")
            ax_t.plot(x_td[sel], tau[sel], "s", ms=3, color=colour, label=name)
        ax_g.set_ylabel("leg angle [deg]")
        ax_t.set_ylabel("stance torque [N m]")
        ax_g.set_title(f"({letters[2 * i]}) leg angle response - {label}", fontsize=9)
        ax_t.set_title(f"({letters[2 * i + 1]}) commanded stance torques - {label}", fontsize=9)
        for ax in (ax_g, ax_t):
            _shade_crater(ax, result)
            ax.grid(alpha=0.3)
    # Below the panels: eight entries would hide the markers of the top row.
    handles, labels = axes[0, 0].get_legend_handles_labels()
    torque_handles, torque_labels = axes[0, 1].get_legend_handles_labels()
    extra = [(h, f"tau_s, {lab}") for h, lab in zip(torque_handles, torque_labels)
             if lab in colours]
    fig.legend(handles + [h for h, _ in extra], labels + [lab for _, lab in extra],
               loc="lower center", ncol=4, fontsize=LEGEND_PT, frameon=False)
    for ax in axes[-1]:
        ax.set_xlabel("x [m]")
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return _save(fig, path)


def plot_gravity_sweep(g: Sequence[float], value: Sequence[float], ylabel: str, title: str,
                       bodies: Mapping[str, float], path: Path, fit_line: bool = False,
                       failed_g: Sequence[float] = ()) -> Path:
    """Figs 8 and 9: a quantity against gravity, named bodies marked.

    Parameters
    ----------
    g, value : sequence of float
        Gravity [m/s^2] and the quantity of the runs that crossed the crater.
    ylabel, title : str
        Axis label and title.
    bodies : mapping of str to float
        Named bodies' gravities, drawn as labelled vertical lines.
    path : Path
        PNG to write.
    fit_line : bool
        Draw the least-squares line (Fig 8: W linear in g) with its R^2.
    failed_g : sequence of float
        Gravities whose runs did not cross the crater, marked on the axis.
    """
    g, value = np.asarray(g, float), np.asarray(value, float)
    fig, ax = pyplot().subplots(figsize=(6.5, 4.2))
    ax.plot(g, value, "o-", ms=4, lw=1.0, label="simulation")
    if fit_line and g.size >= 2:
        slope, intercept, r2 = linear_fit(g, value)
        gg = np.linspace(g.min(), g.max(), 2)
        ax.plot(gg, intercept + slope * gg, "k--", lw=0.8,
                label=f"fit {intercept:.2f} + {slope:.2f} g  (R$^2$ = {r2:.3f})")
    if len(failed_g):
        ax.plot(failed_g, np.full(len(failed_g), np.nanmin(value) if value.size else 0.0), "rx",
                ms=7, label="did not cross the crater")
    ax.set_xlabel("acceleration of gravity g [m/s$^2$]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    bottom, top = ax.get_ylim()
    ax.set_ylim(bottom, top + HEADROOM * (top - bottom))    # room for the body labels
    # Fig 8 rises (free lower right), Fig 9 falls (free upper right, beyond the labels).
    ax.legend(fontsize=LEGEND_PT, loc="lower right" if fit_line else "upper right")
    fig.tight_layout()
    _label_bodies(fig, ax, {n: gb for n, gb in bodies.items()
                            if g.size and g.min() <= gb <= g.max()})
    return _save(fig, path)


def _label_bodies(fig: plt.Figure, ax: plt.Axes, bodies: Mapping[str, float]) -> None:
    """Named bodies as thin vertical lines with labels at the top of the axes. Labels closer
    than one text height on the page are moved apart (left to right) and joined to their
    line by a short leader, so that none overlap (the icy moons sit within 0.2 m/s^2)."""
    fig.canvas.draw()
    lo, hi = ax.get_xlim()
    width_in = ax.get_window_extent().width / fig.dpi
    gap = (LABEL_PT * 1.3 / 72.0) / width_in * (hi - lo)   # one label's height, in g
    placed: list[float] = []
    ordered = sorted(bodies.items(), key=lambda kv: kv[1])
    for name, gb in ordered:
        placed.append(max(gb, placed[-1] + gap) if placed else gb)
    shift = max(0.0, placed[-1] - hi + gap / 2) if placed else 0.0   # keep the last inside
    trans = ax.get_xaxis_transform()
    for (name, gb), x in zip(ordered, placed):
        x = max(x - shift, gb - 2 * gap) if shift else x
        ax.plot([gb, gb, x], [0.0, 0.70, 0.76], color="0.75", lw=0.6, zorder=0,
                transform=trans)
        ax.text(x, 0.77, name, rotation=90, va="bottom", ha="center", fontsize=LABEL_PT,
                color="0.3", transform=trans)


def linear_fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """Least-squares line: (slope, intercept, R^2)."""
    slope, intercept = np.polyfit(x, y, 1)
    resid = y - (intercept + slope * x)
    total = np.sum((y - y.mean()) ** 2)
    r2 = float(1.0 - np.sum(resid ** 2) / total) if total > 0 else 1.0
    return float(slope), float(intercept), r2


def plot_bag_series(s: Mapping[str, np.ndarray], commands: Mapping[str, np.ndarray],
                    title: str, targets: tuple[float | None, float | None],
                    height_label: str, path: str | Path) -> Path:
    """The Fig 4/6/7 panels of a recorded run against time (``monopod bag plot``).

    Parameters
    ----------
    s : mapping of str to numpy.ndarray
        Body series (:func:`monopod_tools.bag_plot.bag_series`): ``t``, ``vx``, ``height``
        and, when recorded, ``t_estimate``, ``vx_estimate``; sensor series ``t_sensor``,
        ``leg_angle`` [rad].
    commands : mapping of str to numpy.ndarray
        Stride commands: ``t`` (decision times), ``touchdown_angle`` [rad],
        ``stance_torque`` [N m]; each holds until the next decision.
    title : str
        Figure title (bag and scenario names).
    targets : (float or None, float or None)
        Speed and clearance targets drawn as dashed lines.
    height_label : str
        What ``height`` is (over the ground, or absolute when the terrain is unknown).
    path : str or Path
        PNG to write.
    """
    speed_cmd, clearance_cmd = targets
    fig, (ax_v, ax_h, ax_g, ax_t) = pyplot().subplots(4, 1, figsize=(8.5, 8.5), sharex=True)
    ax_v.plot(s["t"], s["vx"], lw=0.8, label="body")
    if "vx_estimate" in s:
        ax_v.plot(s["t_estimate"], s["vx_estimate"], lw=0.6, alpha=0.8, label="estimate")
    _command_line(ax_v, speed_cmd, "command")
    ax_v.set_ylabel("forward velocity [m/s]")
    ax_v.set_title("(a) forward velocity", fontsize=9)
    ax_h.plot(s["t"], s["height"], lw=0.8, label="body")
    _command_line(ax_h, clearance_cmd, "clearance command")
    ax_h.set_ylabel(height_label)
    ax_h.set_title("(b) main body height", fontsize=9)
    ax_g.plot(s["t_sensor"], np.degrees(s["leg_angle"]), lw=0.6, color="0.5", label="gamma")
    ax_g.step(commands["t"], np.degrees(commands["touchdown_angle"]), where="post", lw=0.8,
              label="gamma_td commanded")
    ax_g.set_ylabel("leg angle [deg]")
    ax_g.set_title("(c) leg angle response", fontsize=9)
    ax_t.axhline(0.0, color="k", lw=0.5)
    ax_t.step(commands["t"], commands["stance_torque"], where="post", lw=0.8,
              label="tau_s commanded")
    ax_t.set_ylabel("stance torque [N m]")
    ax_t.set_title("(d) commanded stance torque", fontsize=9)
    ax_t.set_xlabel("t [s]")
    for ax in (ax_v, ax_h, ax_g, ax_t):
        # Beside the panel: every corner of these panels holds data.
        ax.legend(fontsize=LEGEND_PT, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  borderaxespad=0.0)
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, Path(path))


SOIL_MAP_DPI = 150   # the soil-map figure is read point by point: finer than DPI


def plot_soil_map(results: Mapping[str, "RunResult"], path: Path,
                  span_m: tuple[float, float] = (2.0, 6.0),
                  x_range_m: tuple[float, float] = (0.0, 8.0)) -> Path:
    """Estimated (markers, 1-sigma bars) against true (line) k_g and permanent sinkage per
    footprint along the path, one column per run; the crater span shaded."""
    fig, axes = pyplot().subplots(2, len(results), figsize=(4.0 * len(results), 6.0),
                                  sharex=True, sharey="row", squeeze=False)
    for j, (label, r) in enumerate(results.items()):
        rows = [row for row in r.soil_map if x_range_m[0] <= row["true_x"] <= x_range_m[1]]
        col = {k: np.array([float(row[k]) for row in rows]) for k in rows[0]} if rows else {}
        top, bottom = axes[0, j], axes[1, j]
        for ax in (top, bottom):
            ax.axvspan(*span_m, color="0.92", zorder=0)
            ax.grid(True, alpha=0.3)
        if col:
            top.plot(col["true_x"], col["true_k_g"], "k-", lw=1.2, label="true")
            top.errorbar(col["x"], col["k_g"], yerr=col["k_g_std"], fmt="o", ms=3,
                         color="tab:blue", ecolor="tab:blue", elinewidth=0.8,
                         label="estimated")
            bottom.plot(col["true_x"], 1e3 * col["true_sinkage_m"], "k-", lw=1.2,
                        label="true")
            bottom.errorbar(col["x"], 1e3 * col["sinkage_m"], yerr=1e3 * col["sinkage_std_m"],
                            fmt="o", ms=3, color="tab:orange", ecolor="tab:orange",
                            elinewidth=0.8, label="estimated")
        top.set_yscale("log")
        top.set_ylim(3e4, 1e6)
        top.set_title(label)
        bottom.set_xlabel("x [m]")
    axes[0, 0].set_ylabel("k_g [N/m^1.5]")
    axes[1, 0].set_ylabel("permanent sinkage [mm]")
    axes[0, 0].legend(loc="lower left", fontsize=8)
    axes[1, 0].legend(loc="upper left", fontsize=8)
    fig.suptitle("Soil map from proprioception: the crater (shaded), estimated vs true")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=SOIL_MAP_DPI)
    pyplot().close(fig)
    return path
