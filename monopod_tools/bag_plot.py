"""``monopod bag plot``: the paper's Fig 4/6/7 panels from a recorded bag.

Forward velocity and body height come from ``/monopod/ground_truth`` (simulated runs) or, in
a hardware bag, from ``/monopod/state_estimate``; the leg angle from ``/monopod/joint_states``;
the commanded touchdown angle and stance torque from ``/monopod/stride_command``. The ground
under the body is not on any topic: it comes from the scenario file stored with the bag
(:func:`monopod_bringup.replay.scenario_path`, or ``--scenario``), without one the height panel
shows the absolute body height.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from monopod_bag.reader import BagError, BagReader
from monopod_bringup.replay import recorded_commands, scenario_path, sensor_ticks
from monopod_msgs_py import convert, topics
from monopod_msgs_py.samples import COL
from monopod_sim import scenario as scenario_mod
from monopod_tools import plots
from monopod_tools.errors import UsageError


def _odometry(reader: BagReader, topic: str) -> np.ndarray:
    """(t, x, y_paper, vx) rows of an odometry topic."""
    rows = [(convert.time_to_seconds(m.header.stamp), m.pose.pose.position.x,
             m.pose.pose.position.z, m.twist.twist.linear.x)
            for _, m in reader.messages([topic])]
    return np.array(rows, dtype=float).reshape(-1, 4)


def bag_series(reader: BagReader, sc: scenario_mod.Scenario | None
               ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], str]:
    """Series drawn by :func:`monopod_tools.plots.plot_bag_series`: (body and sensor series,
    stride commands, height label)."""
    available = {name for name, info in reader.topics.items() if info.message_count}
    source = next((t.name for t in (topics.GROUND_TRUTH, topics.STATE_ESTIMATE)
                   if t.name in available), None)
    if source is None:
        raise BagError(f"{reader.path}: no body state to plot (needs "
                       f"{topics.GROUND_TRUTH.name} or {topics.STATE_ESTIMATE.name})")
    body = _odometry(reader, source)
    s = {"t": body[:, 0], "vx": body[:, 3]}
    if source == topics.GROUND_TRUTH.name and topics.STATE_ESTIMATE.name in available:
        est = _odometry(reader, topics.STATE_ESTIMATE.name)
        s["t_estimate"], s["vx_estimate"] = est[:, 0], est[:, 3]
    if sc is not None:
        s["height"] = body[:, 2] - np.asarray(sc.build_terrain().height(body[:, 1]), float)
        label = "height over ground [m]"
    else:
        s["height"] = body[:, 2]
        label = "body height [m] (no scenario: ground unknown)"
    ticks = sensor_ticks(reader)
    s["t_sensor"], s["leg_angle"] = ticks[:, COL["t"]], ticks[:, COL["leg_angle"]]
    cmds = recorded_commands(reader)
    commands = {"t": np.array([c.t for c in cmds]),
                "touchdown_angle": np.array([c.touchdown_angle for c in cmds]),
                "stance_torque": np.array([c.stance_torque for c in cmds])}
    return s, commands, label


def plot_bag(bag: str | Path, out: str | Path | None = None,
             scenario: str | Path | None = None) -> Path:
    """Draw a bag's panels into ``out`` (default ``<bag>.png`` next to the bag); the PNG."""
    source = scenario if scenario is not None else scenario_path(bag)
    sc = scenario_mod.load(source) if source is not None else None
    with BagReader(bag) as reader:
        series, commands, label = bag_series(reader, sc)
    if not len(commands["t"]):
        raise BagError(f"{bag}: no {topics.STRIDE_COMMAND.name} messages to plot")
    bag_path = Path(bag)
    png = Path(out) if out is not None else bag_path.with_name(bag_path.name + ".png")
    ctrl = sc.controller if sc is not None else {}
    title = f"{bag_path.name}" + (f" - {sc.name} (g = {sc.gravity_mps2:g} m/s$^2$)" if sc else "")
    return plots.plot_bag_series(series, commands, title,
                                 (ctrl.get("speed_mps"), ctrl.get("clearance_m")), label, png)


def plot_main(args: argparse.Namespace) -> int:
    """``monopod bag plot BAG [--out PNG] [--scenario YAML]``; BagError -> exit 2, one line."""
    try:
        png = plot_bag(args.bag, args.out, args.scenario)
    except BagError as exc:
        raise UsageError(str(exc)) from None
    print(f"wrote {png}")
    return 0
