"""``monopod animate RUN_DIR | trajectory.npz``: the run as a GIF (or MP4) of terrain,
footprints, body and leg.

Footprints show what the soil did: from each touchdown the foot's sinkage below the
undeformed surface while it is in the ground, then the permanent depth y_e the impact left
(eqs 4-6; the impact-end event's value), coloured on a depth scale fitted to the run (its
deepest footprint) with a colour bar.

A run directory (``monopod run --out DIR``) holds ``trajectory.npz`` and ``scenario.yaml``; the
scenario rebuilds the terrain. GIFs are written with Pillow; MP4 needs imageio-ffmpeg.
"""
from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

import numpy as np

from monopod_sim import engine
from monopod_sim import scenario as scenario_mod
from monopod_tools.errors import UsageError
from monopod_viz.movie import VIEW_M, follow_frame, write_movie

TR = engine.TRUTH_COL
EV = engine.EVENT_COL


class AnimateError(ValueError):
    """Unusable input or output (reported on one line by the CLI)."""


def load_run(source: str | Path) -> tuple[np.ndarray, np.ndarray, scenario_mod.Scenario]:
    """(truth, events, scenario) of a run directory or its ``trajectory.npz``."""
    path = Path(source)
    npz = path / "trajectory.npz" if path.is_dir() else path
    if not npz.is_file() or npz.suffix != ".npz":
        raise AnimateError(f"{source}: expected a run directory or a trajectory.npz")
    scen = npz.parent / "scenario.yaml"
    if not scen.is_file():
        raise AnimateError(f"{scen}: missing (needed for the terrain)")
    with np.load(npz) as data:
        if list(data["truth_fields"]) != list(engine.TRUTH_FIELDS):
            raise AnimateError(f"{npz}: truth columns differ from this version's")
        return data["truth"], data["events"], scenario_mod.load(scen)


def footprint_depths(events: np.ndarray, truth: np.ndarray, t: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Footprints at instant ``t``: touchdown x, surface y and depth [m], one per impact so
    far (the sinkage while the foot is in, the permanent depth after its impact end)."""
    td = events[(events[:, EV["code"]] == engine.EV_TOUCHDOWN) & (events[:, EV["t"]] <= t)]
    ends = events[events[:, EV["code"]] == engine.EV_IMPACT_END]
    depth = np.zeros(len(td))
    for i, row in enumerate(td):
        after = ends[ends[:, EV["t"]] >= row[EV["t"]]]
        if len(after) and after[0, EV["t"]] <= t:
            depth[i] = after[0, EV["aux1"]]
        else:                                            # in the ground now: the sinkage
            k = min(int(np.searchsorted(truth[:, TR["t"]], t)), len(truth) - 1)
            depth[i] = max(0.0, row[EV["y_g"]] - truth[k, TR["y_ft"]])
    return td[:, EV["x_g"]], td[:, EV["y_g"]], depth


def frame_rows(t: np.ndarray, fps: float) -> np.ndarray:
    """Row index of each frame, real time at ``fps``."""
    return np.searchsorted(t, np.arange(t[0], t[-1], 1.0 / fps))


def animate(source: str | Path, out: str | Path, fps: float = 25.0, dpi: int = 80) -> Path:
    """Render a run to ``out`` (.gif, or .mp4 with imageio-ffmpeg).

    Parameters
    ----------
    source : str or Path
        Run directory or trajectory.npz (with scenario.yaml beside it), or a bag
        (:mod:`monopod_viz.animate_bag`: drawn from the bag alone).
    out : str or Path
        Output file; the extension picks the format.
    fps : float
        Frames per second of real (simulated) time.
    dpi : int
        Resolution of the 8 x 3.6 inch frames.
    """
    out = Path(out)
    if out.suffix not in (".gif", ".mp4"):
        raise AnimateError(f"{out}: output must be .gif or .mp4")
    if out.suffix == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise AnimateError("MP4 needs imageio-ffmpeg (pip install imageio-ffmpeg); "
                           "or write a .gif")
    if not fps > 0:
        raise AnimateError(f"fps must be > 0, got {fps}")
    from monopod_viz.animate_bag import animate_bag, is_bag
    if is_bag(source):
        try:
            return animate_bag(source, out, fps, dpi)
        except ValueError as exc:   # BagError is reported by the CLI as well
            raise AnimateError(str(exc)) from None
    truth, events, sc = load_run(source)
    from monopod_tools.plots import pyplot
    plt = pyplot()

    terrain = sc.build_terrain()
    xs = terrain.x_m
    t = truth[:, TR["t"]]
    fig, ax = plt.subplots(figsize=(8, 3.6), dpi=dpi)
    ax.plot(xs, terrain.height(xs), color="saddlebrown", lw=1.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D
    from monopod_viz import markers
    cmap = markers.depth_colormap()
    ends = events[events[:, EV["code"]] == engine.EV_IMPACT_END]
    deepest = float(ends[:, EV["aux1"]].max()) if len(ends) else 0.0
    norm = Normalize(0.0, max(deepest, markers.MIN_DEPTH_SCALE_M) * 1e3)
    prints = ax.scatter([], [], c=[], s=22, marker="s", zorder=3, cmap=cmap, norm=norm)
    leg, = ax.plot([], [], "-", color="tab:gray", lw=2)
    body, = ax.plot([], [], "o", color="tab:blue", ms=12)
    label = ax.text(0.01, 0.95, "", transform=ax.transAxes, va="top", fontsize=8)
    ax.legend(handles=[Line2D([], [], ls="none", marker="s", color=cmap(0.5), ms=6,
                              label="footprint (colour: depth)"),
                       Line2D([], [], ls="none", marker="o", color="tab:blue", ms=8,
                              label="body")], loc="upper right", fontsize=8)
    bar = fig.colorbar(prints, ax=ax, fraction=0.03, pad=0.01)
    bar.set_label("footprint depth [mm]", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    fig.tight_layout()
    frames = []
    y_mid = float(np.median(truth[:, TR["y"]]))
    for k in frame_rows(t, fps):
        x, y = truth[k, TR["x"]], truth[k, TR["y"]]
        px, py, depth = footprint_depths(events, truth, t[k])
        prints.set_offsets(np.column_stack([px, py - depth]))
        prints.set_array(depth * 1e3)
        leg.set_data([x, truth[k, TR["x_ft"]]], [y, truth[k, TR["y_ft"]]])
        body.set_data([x], [y])
        label.set_text(f"{sc.name}  t = {t[k]:5.2f} s  vx = {truth[k, TR['vx']]:.2f} m/s")
        frames.append(follow_frame(fig, ax, x, y_mid))
    plt.close(fig)
    return write_movie(frames, out, fps)


def _cli(args: argparse.Namespace) -> int:
    src = Path(args.source)
    from monopod_bag import BagError
    from monopod_viz.animate_bag import is_bag
    default = src.with_suffix(".gif") if is_bag(src) else \
        (src if src.is_dir() else src.parent) / "run.gif"   # never inside a bag directory
    out = args.out or str(default)
    try:
        print(f"wrote {animate(src, out, args.fps)}")
    except (AnimateError, BagError) as exc:
        raise UsageError(str(exc)) from None
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``animate`` subcommand."""
    p = sub.add_parser("animate", help="animate a run: terrain, footprints, body, leg")
    p.add_argument("source", help="run directory (monopod run --out), trajectory.npz, or a bag")
    p.add_argument("--out", help="output .gif or .mp4 (default: SOURCE_DIR/run.gif)")
    p.add_argument("--fps", type=float, default=25.0, help="frames per simulated second")
    p.set_defaults(func=_cli)
