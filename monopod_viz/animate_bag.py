"""``monopod animate BAG``: robot, terrain, footprints and force arrow from a bag alone.

Everything drawn comes from the bag's own topics, so no scenario is needed:

* the robot -- body box, telescoping leg and foot -- from ``/tf`` (the measured joint states
  and the estimated body, as the robot saw itself), or, in older bags without ``/tf``, from
  ``/monopod/ground_truth`` (else the estimate) and ``/monopod/joint_states``;
* the terrain profile coloured by soil, the footprints at their depth at that instant and the
  true touchdown points from the simulator's ``/monopod/markers``;
* the predicted touchdown points from ``/monopod/predicted_touchdown``;
* the ground reaction force arrow from ``/monopod/foot_force`` (in ``foot_sensor``, rotated by
  the measured leg angle).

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
from monopod_viz import kinematics
from monopod_bag.log_time import stamped_sequence_first as stamp_of_tf
from monopod_viz.movie import VIEW_M, follow_frame, write_movie
from monopod_viz.tf_stream import transforms_of

FORCE_SCALE_M_PER_N = 0.002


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
    order = np.argsort(scene.t_pose)
    scene.t_pose, scene.pose = scene.t_pose[order], scene.pose[order]
    return scene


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
    prints = ax.scatter([], [], s=22, marker="s", zorder=3, label="footprints (by depth)")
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
    ax.legend(loc="upper right", fontsize=7)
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
        if i >= 0:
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
