"""Record and replay: golden bags of the paper's scenarios as regression tests.

* The controller core fed a golden bag's sensor ticks reproduces its stride commands (1e-9).
* So does the controller *node*, fed over DDS by the player in lockstep.
* A changed controller fails the comparison, and the message names the first differing stride.
* Golden and freshly recorded bags open with ``rosbags`` and ``mcap_ros2`` and decode to the
  messages our reader decodes.
* Damaged copies give one-line BagErrors (or a recovered prefix), also through the CLI.

DDS tests run in ROS_DOMAIN_ID ``MONOPOD_REPLAY_DOMAIN_BASE`` .. +9 (default 60..69).
"""
from __future__ import annotations

import dataclasses
import itertools
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from monopod_bag import BagError, BagReader, BagWriter, recover
from monopod_msgs_py import cdr
from monopod_bringup.replay import (SENSOR_NAMES, compare_commands, recorded_commands, replay,
                                replay_bag, scenario_path, sensor_ticks)
from monopod_bringup import launch
from monopod_bringup.setups import controller_setup
from monopod_control.params import from_parameters
from monopod_msgs_py import convert, topics
from monopod_sim import scenario as scenario_mod
from monopod_tools import cli
from processes import stop
from test_bag import assert_same

REPO = Path(__file__).resolve().parents[1]
GOLDEN_DIR = REPO / "bags"
PRESETS = ("fig4-mars-rough", "crater-earth", "crater-mars", "crater-moon")
MAX_BAG_BYTES = 4_000_000
LOCKSTEP_PREFIX_S = 3.0        # the DDS replay plays this much of the Fig 4 bag (~10 strides)
_BASE = int(os.environ.get("MONOPOD_REPLAY_DOMAIN_BASE", "60"))
_DOMAINS = itertools.cycle(range(_BASE, _BASE + 10))


def _golden(name: str) -> Path:
    return GOLDEN_DIR / name


def _scenario(bag: Path) -> scenario_mod.Scenario:
    return scenario_mod.load(scenario_path(bag))


def _copy_bag(src: Path, dest: Path, end_s: float | None = None) -> Path:
    """A copy of a bag, optionally only the messages stamped before ``end_s``."""
    end_ns = None if end_s is None else convert.seconds_to_ns(end_s)
    with BagReader(src) as reader, BagWriter(dest) as writer:
        for info in reader.topics.values():
            writer.add_topic(info.name, info.ros_type, definition=reader.schema_text(
                info.ros_type), offered_qos=info.qos, type_hash=info.type_hash)
        for m in reader.raw_messages():
            if end_ns is None or cdr.stamp_ns(m.data) < end_ns:
                writer.write(m.topic, m.data, m.log_time_ns, m.publish_time_ns)
    return dest


# -- golden bags -------------------------------------------------------------------------------

@pytest.mark.parametrize("name", PRESETS)
def test_golden_bag_is_stored_with_its_scenario(name):
    bag = _golden(name)
    assert (bag / "metadata.yaml").is_file() and (bag / f"{name}_0.mcap").is_file()
    assert scenario_path(bag) == GOLDEN_DIR / f"{name}.yaml"
    sc = _scenario(bag)
    # The stored file is the preset, only the duration shortened.
    assert sc.replace(duration_s=30.0).to_dict() == scenario_mod.load(name).to_dict()
    assert sum(f.stat().st_size for f in bag.iterdir()) <= MAX_BAG_BYTES
    with BagReader(bag) as reader:
        info = reader.topics
        n_ticks = round(sc.duration_s * sc.sensors.rate_hz) + 1
        for name_ in SENSOR_NAMES:
            assert info[name_].message_count == n_ticks   # lockstep recording lost nothing
        assert info[topics.STRIDE_COMMAND.name].message_count >= 25   # Moon: ~2.6 hops/s
        # What a viewer needs (issue 12): the URDF, one /tf per estimate, both marker sets,
        # a predicted touchdown per stride and every /clock tick (reliable).
        counts = {t: i.message_count for t, i in info.items()}
        assert counts[topics.ROBOT_DESCRIPTION.name] == 1
        assert counts[topics.TF.name] == counts[topics.STATE_ESTIMATE.name] > 0
        assert counts[topics.CLOCK.name] == n_ticks
        assert info[topics.CLOCK.name].qos[0]["reliability"] == "reliable"
        assert counts[topics.MARKERS.name] > 0 and counts[topics.ROBOT_MARKERS.name] > 0
        assert counts[topics.PREDICTED_TOUCHDOWN.name] == counts[topics.STRIDE_COMMAND.name]


def test_crater_bags_cross_the_crater():
    for name in PRESETS[1:]:
        with BagReader(_golden(name)) as reader:
            x = [m.pose.pose.position.x for _, m in reader.messages([topics.GROUND_TRUTH.name])]
        assert x[0] < 0.1 and x[-1] > 6.0, (name, x[-1])      # crater spans x = 2..6 m


def test_replay_setup_is_the_controller_nodes(tmp_path):
    sc = _scenario(_golden("crater-mars"))
    files = launch.write_params(sc, tmp_path)
    node_params = yaml.safe_load(files.control_params.read_text())
    assert from_parameters(node_params[launch.CONTROL_NODE]["ros__parameters"]) == \
        controller_setup(sc)


def test_fast_sensor_decoding_equals_rclpy_conversion():
    with BagReader(_golden("fig4-mars-rough")) as reader:
        rows = sensor_ticks(reader)
        by_stamp: dict[int, list] = {}
        for raw, msg in reader.messages(SENSOR_NAMES, end_ns=reader.start_ns + 2 * 10**9):
            by_stamp.setdefault(convert.time_to_ns(msg.header.stamp), [None] * 3)[
                SENSOR_NAMES.index(raw.topic)] = msg
    ref = np.array([convert.msgs_to_tick(*by_stamp[ns]) for ns in sorted(by_stamp)
                    if None not in by_stamp[ns]])
    assert len(ref) > 1000
    np.testing.assert_array_equal(rows[:len(ref)], ref)     # bit for bit


# -- (a) replay through the controller core ---------------------------------------------------

@pytest.mark.parametrize("name", PRESETS)
def test_core_replay_reproduces_recorded_commands(name):
    recorded, replayed = replay_bag(_golden(name))
    assert len(recorded) >= 25
    assert compare_commands(recorded, replayed, tol=1e-9) is None


# -- (c) a changed controller is caught, and where ----------------------------------------------

@pytest.fixture(scope="module")
def fig4():
    bag = _golden("fig4-mars-rough")
    with BagReader(bag) as reader:
        return controller_setup(_scenario(bag)), sensor_ticks(reader), recorded_commands(reader)


def _xmp(setup, **changes):
    xmp = dataclasses.replace(setup.controller.xmp, **changes)
    return dataclasses.replace(setup, controller=dataclasses.replace(setup.controller, xmp=xmp))


_DIFF = re.compile(r"^first differing stride (\d+) \(t=([\d.]+) s\): (\w+) (\S+) != recorded "
                   r"(\S+) \(diff (\S+), tol 1e-09\)$")


@pytest.mark.parametrize("change", [{"speed_target_mps": 0.55},
                                    {"clearance_target_m": 0.32 + 1e-6}])
def test_changed_controller_fails_at_first_differing_stride(fig4, change):
    setup, ticks, recorded = fig4
    replayed = replay(_xmp(setup, **change), ticks)
    message = compare_commands(recorded, replayed)
    match = _DIFF.match(message or "")
    assert match, message
    stride, field = int(match.group(1)), match.group(3)
    first = next(i for i, (a, b) in enumerate(zip(recorded, replayed))
                 if abs(getattr(a, field) - getattr(b, field)) > 1e-9)
    assert recorded[first].stride == stride
    assert float(match.group(4)) == getattr(replayed[first], field)
    assert float(match.group(5)) == getattr(recorded[first], field)


def test_comparison_pinpoints_a_single_perturbed_command(fig4):
    _, _, recorded = fig4
    changed = list(recorded)
    changed[7] = dataclasses.replace(changed[7], stance_torque=changed[7].stance_torque + 2e-9)
    message = compare_commands(recorded, changed)
    assert message.startswith(f"first differing stride {recorded[7].stride} ")
    assert "stance_torque" in message
    assert compare_commands(recorded, recorded[:-2]) == \
        f"{len(recorded) - 2} commands != recorded {len(recorded)} (the first " \
        f"{len(recorded) - 2} agree)"


# -- (b) replay over DDS into the controller node, lockstep --------------------------------------

def _wait_for_line(proc_log: Path, text: str, proc: subprocess.Popen, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while text not in proc_log.read_text():
        assert proc.poll() is None and time.monotonic() < deadline, proc_log.read_text()
        time.sleep(0.1)


@pytest.fixture(scope="module")
def lockstep_replay(tmp_path_factory):
    """The Fig 4 bag's first seconds played to a live controller node: (prefix bag, bag the
    recorder wrote of the controller's commands, player output)."""
    tmp = tmp_path_factory.mktemp("lockstep_replay")
    golden = _golden("fig4-mars-rough")
    prefix = _copy_bag(golden, tmp / "prefix", end_s=LOCKSTEP_PREFIX_S)
    files = launch.write_params(_scenario(golden), tmp / "graph")
    env = launch.graph_env(next(_DOMAINS), tmp / "log")
    live = tmp / "live"
    logs = {name: tmp / f"{name}.log" for name in ("recorder", "controller")}
    procs: dict[str, subprocess.Popen] = {}
    try:
        # Recorder first, so that it is subscribed before the controller's first command.
        with logs["recorder"].open("w") as out:
            procs["recorder"] = subprocess.Popen(launch.node_command(
                launch.RECORD_MODULE, "-p", f"output:={live}",
                "-p", "topics:=" + json.dumps([topics.STRIDE_COMMAND.name])),
                env=env, stdout=out, stderr=subprocess.STDOUT)
        _wait_for_line(logs["recorder"], "recording", procs["recorder"], 60.0)
        with logs["controller"].open("w") as out:
            procs["controller"] = subprocess.Popen(launch.node_command(
                launch.CONTROL_MODULE, "--params-file", str(files.control_params),
                # the recorder and the player: stride 1 must reach the bag
                "-p", "wait_for_command_subscribers:=2"),
                env=env, stdout=out, stderr=subprocess.STDOUT)
        player = subprocess.run(
            [sys.executable, "-m", "monopod_tools.cli", "play", str(prefix), "--lockstep",
             "--wait-for-subscribers", "1"], env=env, capture_output=True, text=True,
            timeout=300)
    finally:
        codes = {name: stop(proc, 30) for name, proc in reversed(list(procs.items()))}
    assert player.returncode == 0, player.stdout + player.stderr
    assert codes == {"controller": 0, "recorder": 0}, codes
    return prefix, live, player.stdout + player.stderr


def test_lockstep_dds_replay_reproduces_recorded_commands(lockstep_replay):
    prefix, live, player_log = lockstep_replay
    assert "0 commands missed" in player_log, player_log
    with BagReader(prefix) as reader:
        recorded = recorded_commands(reader)
    with BagReader(live) as reader:
        replayed = recorded_commands(reader)
    assert len(recorded) >= 8
    assert compare_commands(recorded, replayed, tol=1e-9) is None


# -- (d) third-party readers --------------------------------------------------------------------

def _third_party_decodes(bag: Path) -> None:
    """Every message decodes with rosbags (from the bag's own schemas) and mcap_ros2; a
    sample of them field by field equal to our rclpy decoding."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    with BagReader(bag) as ours:
        count = ours.message_count
        sample = {(m.topic, m.log_time_ns, m.data): ours.decode(m)
                  for i, m in enumerate(ours.raw_messages())
                  if i % 97 == 0 or m.topic == topics.STRIDE_COMMAND.name}
        mcap_file = ours.path
    store = get_typestore(Stores.EMPTY)   # only the bag's own schemas: they must be complete
    # By key, not by count: a node repeats an unchanged /diagnostics status at the same stamp
    # once the run's clock stands (after the last tick, while the graph stops), byte for byte.
    checked = set()
    with Reader(bag) as reader:
        for conn in reader.connections:
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        assert reader.message_count == count
        for conn, t, raw in reader.messages():
            decoded = store.deserialize_cdr(raw, conn.msgtype)
            key = (conn.topic, t, bytes(raw))
            if key in sample:
                assert_same(sample[key], decoded)
                checked.add(key)
    assert checked == sample.keys()
    checked = set()
    with mcap_file.open("rb") as f:
        for _, channel, message, decoded in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                    log_time_order=False):
            key = (channel.topic, message.log_time, message.data)
            if key in sample:
                assert_same(sample[key], decoded)
                checked.add(key)
    assert checked == sample.keys()


@pytest.mark.parametrize("name", PRESETS)
def test_golden_bag_opens_with_rosbags_and_mcap(name):
    _third_party_decodes(_golden(name))


def test_recorded_bag_opens_with_rosbags_and_mcap(lockstep_replay):
    _, live, _ = lockstep_replay
    _third_party_decodes(live)


# -- (e) damaged golden bags --------------------------------------------------------------------

def _damaged(tmp_path: Path, how: str) -> Path:
    golden = _golden("fig4-mars-rough")
    dest = tmp_path / "fig4-mars-rough"
    dest.mkdir()
    (tmp_path / "fig4-mars-rough.yaml").write_bytes((GOLDEN_DIR / "fig4-mars-rough.yaml")
                                                    .read_bytes())
    meta = (golden / "metadata.yaml").read_bytes()
    data = bytearray((golden / "fig4-mars-rough_0.mcap").read_bytes())
    if how == "truncated":
        data = data[:int(len(data) * 0.6)]
    elif how == "header_only":
        data = data[:12]
    elif how == "corrupted_chunk":
        # A chunk that holds sensor ticks: what a replay reads (it skips chunks of other
        # topics, so damage there cannot reach it).
        with BagReader(golden) as reader:
            summary = reader._summary
            force = next(cid for cid, ch in summary.channels.items()
                         if ch.topic == topics.FOOT_FORCE.name)
            chunks = sorted((c for c in summary.chunk_indexes if force in c.message_index_offsets),
                            key=lambda c: c.chunk_start_offset)
        chunk = chunks[len(chunks) // 2]
        start = chunk.chunk_start_offset + chunk.chunk_length // 2
        data[start:start + 64] = bytes(64)
    elif how == "bad_metadata":
        meta = b"rosbag2_bagfile_information: [not, a, mapping\n"
    else:
        raise AssertionError(how)
    (dest / "metadata.yaml").write_bytes(meta)
    (dest / "fig4-mars-rough_0.mcap").write_bytes(bytes(data))
    return dest


DAMAGE = ("truncated", "header_only", "corrupted_chunk", "bad_metadata")


@pytest.mark.parametrize("how", DAMAGE)
def test_damaged_bag_replay_raises_one_line_bag_error(tmp_path, how):
    bag = _damaged(tmp_path, how)
    with pytest.raises(BagError) as err:
        replay_bag(bag)
    message = str(err.value)
    assert "\n" not in message and str(bag) in message, message


@pytest.mark.parametrize("how", DAMAGE)
@pytest.mark.parametrize("action", ["info", "plot"])
def test_damaged_bag_cli_exits_2_with_one_line(tmp_path, capsys, how, action):
    bag = _damaged(tmp_path, how)
    code = cli.main(["bag", action, str(bag)] + (["--out", str(tmp_path / "p.png")]
                                                 if action == "plot" else []))
    err = capsys.readouterr().err.strip()
    assert code == 2, err  # info verifies every chunk CRC: a corrupted chunk is exit 2 too
    if how == "corrupted_chunk" and action == "info":
        assert "chunk " in err and "offset " in err and "log time" in err, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err


def test_truncated_bag_info_process_exits_2(tmp_path):
    bag = _damaged(tmp_path, "truncated")
    result = subprocess.run([sys.executable, "-m", "monopod_tools.cli", "bag", "info", str(bag)],
                            capture_output=True, text=True, timeout=120, cwd=REPO)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "truncated bag" in lines[0], result.stderr


def test_truncated_bag_recovers_to_a_replayable_prefix(tmp_path, fig4):
    _, _, recorded = fig4
    result = recover(_damaged(tmp_path, "truncated"), tmp_path / "fig4-mars-rough_recovered")
    assert not result.complete_source and result.message_count > 0
    (tmp_path / "fig4-mars-rough_recovered.yaml").write_bytes(
        (GOLDEN_DIR / "fig4-mars-rough.yaml").read_bytes())
    prefix_recorded, replayed = replay_bag(result.path)
    assert 5 <= len(prefix_recorded) < len(recorded)
    assert compare_commands(recorded[:len(prefix_recorded)], prefix_recorded) is None
    # The replay ends where the salvaged ticks end, so it may find one more decision.
    assert compare_commands(prefix_recorded, replayed[:len(prefix_recorded)]) is None


# -- plot ---------------------------------------------------------------------------------------

def test_bag_plot_writes_png(tmp_path, capsys):
    png = tmp_path / "crater.png"
    assert cli.main(["bag", "plot", str(_golden("crater-moon")), "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size < 300_000
    assert f"wrote {png}" in capsys.readouterr().out
