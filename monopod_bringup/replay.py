"""Replay a bag's sensor ticks through the controller core and compare stride commands.

The controller is a pure function of its setup and the sensor ticks it is fed
(docs/architecture.md), so a recorded run is a regression test: rebuild the controller from the
scenario exactly as ``monopod launch`` does (:func:`monopod_bringup.setups.controller_setup`),
feed it the bag's ticks (:func:`sensor_ticks`) and the commands must equal the recorded ones
(:func:`compare_commands`). Target changes apply by tick as in the controller node.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from monopod_bag import BagError, BagReader
from monopod_bringup.setups import controller_setup
from monopod_control.params import ControllerSetup, TargetSchedule
from monopod_msgs_py import convert, sensor_registry, topics
from monopod_msgs_py.samples import COL, N_SENSOR_FIELDS, StrideCommand
from monopod_sim import scenario as scenario_mod

SENSOR_NAMES = tuple(s.topic.name for s in sensor_registry.SENSORS)
# Per sensor topic: its registry entry, its fixed-layout decoder and its bit in a tick's mask.
_SENSORS = {s.topic.name: (s, decoder, 1 << i) for i, (s, decoder) in enumerate(
    zip(sensor_registry.SENSORS, sensor_registry.DECODERS))}


def scenario_path(bag: str | Path) -> Path | None:
    """The scenario file stored with a bag: ``<bag>.yaml`` next to it (golden bags) or
    ``scenario.yaml`` in its parent directory (``monopod launch`` output); None if neither."""
    bag = Path(bag)
    for candidate in (bag.with_name(bag.name + ".yaml"), bag.parent / "scenario.yaml"):
        if candidate.is_file():
            return candidate
    return None


def sensor_ticks(reader: BagReader) -> np.ndarray:
    """Every complete sensor tick of a bag as rows of ``SENSOR_FIELDS``, in stamp order.

    A tick missing one of its messages (one per registry sensor) raises BagError (the controller would see a
    different stream than the recorded one), except at the end of the bag, where a recorder
    stopped mid-tick: those ticks are dropped.
    """
    rows: dict[int, np.ndarray] = {}
    seen: dict[int, int] = {}
    # Rows are keyed by stamp, so file order will do.
    for m in reader.raw_messages(SENSOR_NAMES, log_time_order=False):
        sensor, decoder, bit = _SENSORS[m.topic]
        decoded = decoder.decode(m.data)
        if decoded is None:            # not the contract's fixed layout: decode it in full
            try:
                decoded = convert.sensor_values(sensor, reader.decode(m))
            except ValueError as exc:
                raise BagError(f"{reader.path}: malformed sensor message ({exc})") from None
        ns, values = decoded
        row = rows.get(ns)
        if row is None:
            row = rows[ns] = np.empty(N_SENSOR_FIELDS)
            row[COL["t"]] = ns / convert.NS_PER_S    # as convert.msgs_to_tick dates it
        for name, value in zip(sensor.column_names, values):
            row[COL[name]] = value
        seen[ns] = seen.get(ns, 0) | bit
    stamps = sorted(rows)
    whole = sensor_registry.COMPLETE_MASK
    complete = [ns for ns in stamps if seen[ns] == whole]
    if not complete:
        raise BagError(f"{reader.path}: no complete sensor tick (needs {', '.join(SENSOR_NAMES)})")
    holes = [ns for ns in stamps if ns < complete[-1] and seen[ns] != whole]
    if holes:
        missing = [name for name, (_, _, bit) in _SENSORS.items() if not seen[holes[0]] & bit]
        raise BagError(f"{reader.path}: {len(holes)} incomplete sensor ticks, the first at "
                       f"t={holes[0] / 1e9:.3f} s (no {', '.join(missing)})")
    return np.array([rows[ns] for ns in complete])


def recorded_commands(reader: BagReader) -> list[StrideCommand]:
    """The stride commands of a bag, in order of decision time."""
    try:
        cmds = [convert.msg_to_command(reader.decode(m))
                for m in reader.raw_messages([topics.STRIDE_COMMAND.name])]
    except ValueError as exc:
        raise BagError(f"{reader.path}: malformed stride command ({exc})") from None
    return sorted(cmds, key=lambda c: c.t)


def replay(setup: ControllerSetup, ticks: np.ndarray) -> list[StrideCommand]:
    """Stride commands a controller of ``setup`` issues for ``ticks``, stride 1's first.

    Ticks go in batches that end before each target change (the controller node applies a
    change dated tick k before tick k); within a batch the controller is bit-identical to
    one-tick-at-a-time feeding.
    """
    controller = setup.build()
    commands = [controller.initial_command()]
    schedule = TargetSchedule(setup)
    tick_index = np.round(ticks[:, COL["t"]] * setup.sensor_rate_hz).astype(np.int64)
    bounds = np.searchsorted(tick_index, schedule.ticks, side="left")
    start = 0
    for end in [*bounds.tolist(), len(ticks)]:
        commands += controller.process(ticks[start:end])
        start = end
        if end < len(ticks):
            for change in schedule.due(int(tick_index[end])):
                controller.set_targets(speed_mps=change.speed_mps,
                                       clearance_m=change.clearance_m)
    return commands


_COMMAND_FIELDS = ("t", "touchdown_angle", "stance_torque")


def compare_commands(expected: list[StrideCommand], actual: list[StrideCommand],
                     tol: float = 1e-9) -> str | None:
    """None if the command sequences agree (stride indices exactly, values to ``tol``),
    else a one-line description of the first difference."""
    for i, (want, got) in enumerate(zip(expected, actual)):
        if want.stride != got.stride:
            return (f"command {i + 1}: stride index {got.stride} != recorded {want.stride} "
                    f"(t={want.t:.3f} s)")
        for name in _COMMAND_FIELDS:
            a, b = getattr(want, name), getattr(got, name)
            if not abs(a - b) <= tol:
                return (f"first differing stride {want.stride} (t={want.t:.3f} s): {name} "
                        f"{b!r} != recorded {a!r} (diff {b - a:.3e}, tol {tol:g})")
    if len(expected) != len(actual):
        return (f"{len(actual)} commands != recorded {len(expected)} (the first "
                f"{min(len(expected), len(actual))} agree)")
    return None


def replay_bag(bag: str | Path, setup: ControllerSetup | None = None) -> tuple[
        list[StrideCommand], list[StrideCommand]]:
    """(recorded, replayed) stride commands of a bag; the setup defaults to the one built
    from the bag's scenario file (:func:`scenario_path`)."""
    if setup is None:
        path = scenario_path(bag)
        if path is None:
            raise BagError(f"{bag}: no scenario file next to the bag ({Path(bag).name}.yaml "
                           "or scenario.yaml)")
        setup = controller_setup(scenario_mod.load(path))
    with BagReader(bag) as reader:
        ticks = sensor_ticks(reader)
        recorded = recorded_commands(reader)
    return recorded, replay(setup, ticks)
