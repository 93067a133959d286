"""``monopod animate BAG``: robot, terrain, footprints and force arrow from a bag alone.

Everything drawn comes from the bag's own topics, so no scenario is needed:

* the robot -- body box, telescoping leg and foot -- from ``/tf`` (the measured joint states
  and the estimated body, as the robot saw itself), or, in older bags without ``/tf``, from
  ``/monopod/ground_truth`` (else the estimate) and ``/monopod/joint_states``;
* the terrain profile coloured by soil and the footprints at their permanent depth at that
  instant, from the simulator's soil truth (``/monopod/sim/terrain``,
  ``/monopod/sim/footprints``), coloured on a depth scale fitted to the bag (its deepest
  footprint) with a colour bar; in older bags from ``/monopod/markers``;
* the predicted touchdown points from ``/monopod/predicted_touchdown``;
* the ground reaction force arrow from ``/monopod/foot_force`` (in ``foot_sensor``, rotated by
  the measured leg angle), with its scale.

A hardware bag has no ``/monopod/markers``: the animation then shows the robot, the force and
the predictions over a plain baseline.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from monopod_msgs_py import topics
from monopod_bag import BagReader
from monopod_msgs_py.cdr import joint_states, stamp_ns, wrench
from monopod_msgs_py.point_cloud import from_cloud
from monopod_viz import kinematics, markers as viz_markers
from monopod_bag.log_time import stamped_sequence_first as stamp_of_tf
from monopod_viz.movie import VIEW_M, follow_frame, write_movie
from monopod_viz.tf_stream import transforms_of

FORCE_SCALE_M_PER_N = viz_markers.FORCE_SCALE_M_PER_N
FORCE_KEY_N = 50.0        # the arrow scale's reference force


@dataclass
class BagScene:
    """Time series read from a bag (stamps in seconds, sorted)."""

    name: str
    t_pose: np.ndarray = field(default_factory=lambda: np.empty(0))
    pose: np.ndarray = field(default_factory=lambda: np.empty((0, 4)))    # x, z, gamma, l
    t_force: np.ndarray = field(default_factory=lambda: np.empty(0))
    force: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))   # axial, lateral
    t_markers: list[float] = field(default_factory=list)
    markers: list = field(default_factory=list)                          # MarkerArray
    predicted: list[tuple[float, float, float]] = field(default_factory=list)  # t, x, z
    terrain: dict | None = None                      # /monopod/sim/terrain columns
    t_prints: list[float] = field(default_factory=list)
    prints: list[dict] = field(default_factory=list)  # /monopod/sim/footprints columns

    @property
    def deepest_m(self) -> float:
        """The bag's deepest footprint [m] (the colour scale's end)."""
        return max((float(p["depth_m"].max()) for p in self.prints if len(p["depth_m"])),
                   default=0.0)


def _series(reader: BagReader, name: str, decode) -> list:
    return [decode(m) for m in reader.raw_messages([name], log_time_order=False)] \
        if name in reader.topics and reader.topics[name].message_count else []


def read_bag(path: str | Path) -> BagScene:
    """The series :func:`animate_bag` draws (raises ``BagError`` on a damaged bag)."""
    with BagReader(path) as reader:
        scene = BagScene(Path(path).name)
        tf = _series(reader, topics.TF.name, lambda m: transforms_of(reader.decode(m)))
        if tf:
            rows = []
            for tfs in tf:
                body = kinematics.origin_in(tfs, topics.FRAME_ODOM, topics.FRAME_BASE)
                foot = kinematics.origin_in(tfs, topics.FRAME_BASE, topics.FRAME_FOOT)
                length = math.hypot(foot[0], foot[2])
                rows.append((body[0], body[2], math.atan2(foot[0], -foot[2]), length))
            # the header stamp (older bags logged the receive time)
            t = np.array(_series(reader, topics.TF.name, lambda m: stamp_of_tf(m.data))) * 1e-9
            scene.t_pose, scene.pose = t, np.array(rows)
        else:
            body_topic = next((n for n in (topics.GROUND_TRUTH.name, topics.STATE_ESTIMATE.name)
                               if n in reader.topics and reader.topics[n].message_count), None)
            joints = np.array(_series(reader, topics.JOINT_STATES.name,
                                      lambda m: joint_states(m.data)[:3]))
            if body_topic is None or not len(joints):
                raise ValueError(f"{path}: no /tf, and no body state with joint states to draw")
            bodies = []
            for m in reader.raw_messages([body_topic], log_time_order=False):
                p = reader.decode(m).pose.pose.position
                bodies.append((stamp_ns(m.data), p.x, p.z))
            bodies.sort()
            order = np.argsort(joints[:, 0])
            joints = joints[order]
            idx = np.clip(np.searchsorted(joints[:, 0], [b[0] for b in bodies]), 0,
                          len(joints) - 1)
            scene.t_pose = np.array([b[0] for b in bodies]) * 1e-9
            scene.pose = np.array([(b[1], b[2], joints[i, 1], joints[i, 2])
                                   for b, i in zip(bodies, idx)])
        forces = np.array(_series(reader, topics.FOOT_FORCE.name, lambda m: wrench(m.data)))
        if len(forces):
            forces = forces[np.argsort(forces[:, 0])]
            scene.t_force, scene.force = forces[:, 0] * 1e-9, forces[:, 1:3]
        marks = sorted(_series(reader, topics.MARKERS.name, reader.decode),
                       key=lambda a: _first_stamp(a))
        scene.markers = marks
        scene.t_markers = [_first_stamp(a) for a in marks]
        for m in reader.raw_messages([topics.PREDICTED_TOUCHDOWN.name], log_time_order=False) \
                if topics.PREDICTED_TOUCHDOWN.name in reader.topics else ():
            p = reader.decode(m)
            scene.predicted.append((stamp_ns(m.data) * 1e-9, p.point.x, p.point.z))
        scene.predicted.sort()
        clouds = _series(reader, topics.SIM_TERRAIN.name, reader.decode)
        if clouds:
            scene.terrain = from_cloud(clouds[-1], ("x", "z", "k_g"))
            prints = sorted(((stamp_ns(m.data) * 1e-9, from_cloud(reader.decode(m), (
                "x", "z", "depth_m"))) for m in reader.raw_messages(
                    [topics.SIM_FOOTPRINTS.name], log_time_order=False)
                if topics.SIM_FOOTPRINTS.name in reader.topics), key=lambda p: p[0])
            scene.t_prints = [t for t, _ in prints]
            scene.prints = [p for _, p in prints]
    order = np.argsort(scene.t_pose)
    scene.t_pose, scene.pose = scene.t_pose[order], scene.pose[order]
    return scene


def _draw_soil(scene: BagScene, t: float, x: float, ground, prints, actual) -> None:
    """Terrain and footprints of instant ``t`` from the soil truth."""
    terr = scene.terrain
    lo, hi = np.searchsorted(terr["x"], [x - VIEW_M, x + VIEW_M])
    pts = np.column_stack([terr["x"][lo:hi], terr["z"][lo:hi]])
    if len(pts) > 1:
        ground.set_segments(np.stack([pts[:-1], pts[1:]], axis=1))
        ground.set_color(viz_markers.soil_rgb(terr["k_g"][lo:hi - 1]))
    j = bisect.bisect_right(scene.t_prints, t) - 1
    p = scene.prints[j] if j >= 0 else {"x": np.empty(0), "z": np.empty(0),
                                        "depth_m": np.empty(0)}
    # Each touched cell at its permanent bottom, coloured by its depth on the bag's scale.
    prints.set_offsets(np.column_stack([p["x"], p["z"] - p["depth_m"]]))
    prints.set_array(p["depth_m"] * 1e3)
    actual.set_data(p["x"], p["z"])


def _first_stamp(array) -> float:
    if not array.markers:
        return -math.inf
    s = array.markers[0].header.stamp
    return s.sec + s.nanosec * 1e-9


def _by_ns(array) -> dict:
    return {m.ns: m for m in array.markers}


def animate_bag(path: str | Path, out: str | Path, fps: float = 25.0, dpi: int = 80) -> Path:
    """Render a bag to ``out`` (.gif, or .mp4 with imageio-ffmpeg); see the module docstring."""
    scene = read_bag(path)
    if not len(scene.t_pose):
        raise ValueError(f"{path}: nothing to draw (no poses)")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Rectangle

    fig, ax = plt.subplots(figsize=(8, 3.6), dpi=dpi)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ground = LineCollection([], linewidths=2, zorder=2)
    ax.add_collection(ground)
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D
    cmap = viz_markers.depth_colormap()
    scale_m = max(scene.deepest_m, viz_markers.MIN_DEPTH_SCALE_M)
    norm = Normalize(0.0, scale_m * 1e3)
    prints = ax.scatter([], [], c=[], s=22, marker="s", zorder=3, cmap=cmap, norm=norm)
    actual, = ax.plot([], [], "x", color="k", ms=6, label="touchdown (true)")
    predicted, = ax.plot([], [], "o", mfc="none", color="m", ms=7, label="touchdown (predicted)")
    upper, = ax.plot([], [], "-", color="0.35", lw=4, solid_capstyle="butt")
    lower, = ax.plot([], [], "-", color="0.35", lw=2)
    foot, = ax.plot([], [], "o", color="tab:orange", ms=7)
    body = Rectangle((0, 0), 0.16, 0.08, color="tab:blue")
    ax.add_patch(body)
    arrow = ax.quiver([0], [0], [0], [0], angles="xy", scale_units="xy", scale=1,
                      color="tab:red", width=0.006)
    label = ax.text(0.01, 0.95, "", transform=ax.transAxes, va="top", fontsize=8)
    ax.quiverkey(arrow, 0.80, 0.06, FORCE_KEY_N * FORCE_SCALE_M_PER_N,
                 f"force {FORCE_KEY_N:g} N", labelpos="E", coordinates="axes",
                 fontproperties={"size": 8})
    handles, _ = ax.get_legend_handles_labels()
    # The legend's footprint square in the scale's middle colour (a scatter's own handle
    # would show matplotlib's default blue).
    handles.insert(0, Line2D([], [], ls="none", marker="s", color=cmap(0.5), ms=6,
                             label="footprint (colour: depth)"))
    ax.legend(handles=handles, loc="upper right", fontsize=8)
    bar = fig.colorbar(prints, ax=ax, fraction=0.03, pad=0.01)
    bar.set_label("footprint depth [mm]", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    fig.tight_layout()
    t0, t1 = scene.t_pose[0], scene.t_pose[-1]
    y_mid = float(np.median(scene.pose[:, 1]))
    frames = []
    for t in np.arange(t0, t1, 1.0 / fps):
        k = min(int(np.searchsorted(scene.t_pose, t)), len(scene.t_pose) - 1)
        x, z, g, length = scene.pose[k]
        fx, fz = kinematics.foot_position(x, z, g, length)
        s, c = math.sin(g), math.cos(g)
        upper.set_data([x, x + 0.2 * s], [z, z - 0.2 * c])
        lower.set_data([fx, fx - 0.16 * s], [fz, fz + 0.16 * c])
        foot.set_data([fx], [fz])
        body.set_xy((x - 0.08, z - 0.04))
        if len(scene.t_force):
            j = min(int(np.searchsorted(scene.t_force, t)), len(scene.t_force) - 1)
            axial, lateral = scene.force[j]
            # foot_sensor -> world: axial along (-sin g, cos g), lateral along (cos g, sin g)
            wx = (-axial * s + lateral * c) * FORCE_SCALE_M_PER_N
            wz = (axial * c + lateral * s) * FORCE_SCALE_M_PER_N
            arrow.set_offsets([[fx, fz]])
            arrow.set_UVC([wx], [wz])
        i = bisect.bisect_right(scene.t_markers, t) - 1
        if scene.terrain is not None:
            _draw_soil(scene, t, x, ground, prints, actual)
        elif i >= 0:
            marks = _by_ns(scene.markers[i])
            if "terrain" in marks:
                pts = np.array([(p.x, p.z) for p in marks["terrain"].points])
                if len(pts) > 1:
                    ground.set_segments(np.stack([pts[:-1], pts[1:]], axis=1))
                    ground.set_color([(col.r, col.g, col.b) for col in
                                      marks["terrain"].colors[:-1]])
            if "footprints" in marks and marks["footprints"].points:
                fp = marks["footprints"]
                prints.set_offsets([(p.x, p.z) for p in fp.points])
                prints.set_color([(col.r, col.g, col.b) for col in fp.colors])
            else:
                prints.set_offsets(np.empty((0, 2)))
            if "touchdown/actual" in marks:
                pts = marks["touchdown/actual"].points
                actual.set_data([p.x for p in pts], [p.z for p in pts])
        elif not scene.markers:
            ground.set_segments([[(x - VIEW_M, 0.0), (x + VIEW_M, 0.0)]])
            ground.set_color("saddlebrown")
        seen = [(px, pz) for tp, px, pz in scene.predicted if tp <= t]
        predicted.set_data([p[0] for p in seen], [p[1] for p in seen])
        label.set_text(f"{scene.name}  t = {t:5.2f} s")
        frames.append(follow_frame(fig, ax, x, y_mid))
    plt.close(fig)
    return write_movie(frames, out, fps)


def is_bag(source: str | Path) -> bool:
    """Whether ``source`` names a bag (a directory with ``metadata.yaml`` or an ``.mcap``)."""
    path = Path(source)
    return (path.is_dir() and ((path / "metadata.yaml").is_file() or any(path.glob("*.mcap")))
            ) or (path.is_file() and path.suffix == ".mcap")
