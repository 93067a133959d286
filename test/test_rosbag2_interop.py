"""Bags written by real rosbag2 (its own test resources, test/fixtures/rosbag2/): info, read,
verify, recover and play; metadata versions 4-9, integer and string QoS, split bags."""
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml

from monopod_bag import BagError, BagReader, recover
from monopod_bag.info import bag_info
from monopod_tools.cmd_bag import bag_info_main
from monopod_bag.rosbag2_meta import playback_qos, topic_qos_from_metadata
from monopod_msgs_py.topics import DIAGNOSTIC_QOS

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO / "test" / "fixtures" / "rosbag2"
SUBPROCESS_TIMEOUT_S = 300
WITH_METADATA = ["talker_v4", "wbag_split_v4", "convert_a_v5", "seek_v6", "cdr_test_v7",
                 "service_events_v8", "talker_v9_handwritten"]
# rosbag2's metadata.yaml of these two test bags has made-up times that do not match the
# messages (starting_time 2623 ns vs first message at 1000 ns): counts and types still do.
SYNTHETIC_TIMES = {"wbag_split_v4", "convert_a_v5"}


def _meta(name: str) -> dict:
    return yaml.safe_load((FIXTURES / name / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"]


def test_fixture_set_covers_versions_4_to_9():
    versions = {_meta(n)["version"] for n in WITH_METADATA}
    assert versions == {4, 5, 6, 7, 8, 9}
    total = sum(f.stat().st_size for f in FIXTURES.rglob("*") if f.is_file())
    assert total < 1_000_000


@pytest.mark.parametrize("name", WITH_METADATA)
def test_counts_and_types_match_rosbag2_metadata(name, capsys):
    meta = _meta(name)
    with BagReader(FIXTURES / name) as reader:
        reader.verify()
        assert reader.message_count == meta["message_count"]
        assert len(reader.paths) == len(meta["relative_file_paths"])
        topics = reader.topics
        for entry in meta["topics_with_message_count"]:
            t = entry["topic_metadata"]
            if entry["message_count"] == 0 and t["name"] not in topics:
                continue  # rosbag2 lists topics it never wrote a channel for
            assert topics[t["name"]].ros_type == t["type"]
            assert topics[t["name"]].message_count == entry["message_count"]
        got = list(reader.raw_messages())
        assert len(got) == meta["message_count"]
        assert [m.log_time_ns for m in got] == sorted(m.log_time_ns for m in got)
        if name not in SYNTHETIC_TIMES:
            start = meta["starting_time"]["nanoseconds_since_epoch"]
            assert reader.start_ns == start
            assert reader.end_ns - start == meta["duration"]["nanoseconds"]
    assert bag_info_main([str(FIXTURES / name)]) == 0
    out = capsys.readouterr().out
    assert f"Messages:          {meta['message_count']}" in out


def test_split_bag_without_metadata_in_natural_order():
    with BagReader(FIXTURES / "multiple_files_nometa") as reader:
        assert [p.name for p in reader.paths] == [f"multiple_files_{i}.mcap" for i in range(3)]
        msgs = list(reader.raw_messages())
        assert len(msgs) == reader.message_count > 0
        in_file_order = list(reader.raw_messages(log_time_order=False))
        assert sorted(m.log_time_ns for m in in_file_order) == [m.log_time_ns for m in msgs]


def test_std_msgs_decode_like_rosbags():
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(FIXTURES / "wbag_split_v4") as theirs:
        ref = sorted((c.topic, t, store.deserialize_cdr(raw, c.msgtype).data)
                     for c, t, raw in theirs.messages())
    with BagReader(FIXTURES / "wbag_split_v4") as ours:
        got = sorted((m.topic, m.log_time_ns, msg.data) for m, msg in ours.messages())
    assert got == ref and len(got) == 6074


def test_integer_and_string_qos():
    with BagReader(FIXTURES / "talker_v4") as reader:
        topics = reader.topics
    # v4: history 3 (unknown) depth 0 (unspecified), reliability 1, durability 2 / 1
    topic = playback_qos(topics["/topic"].qos, DIAGNOSTIC_QOS)
    assert (topic.reliability, topic.durability, topic.history, topic.depth) == \
        ("reliable", "volatile", "keep_last", 10)
    rosout = playback_qos(topics["/rosout"].qos, DIAGNOSTIC_QOS)
    assert rosout.durability == "transient_local"
    # two publishers, one reliable (1), one best effort (2): the player offers best effort
    with BagReader(FIXTURES / "convert_a_v5") as reader:
        two = reader.topics["a_empty"].qos
    assert len(two) == 2
    assert playback_qos(two, DIAGNOSTIC_QOS).reliability == "best_effort"
    assert playback_qos(two, DIAGNOSTIC_QOS).depth == 2
    # v9: names (hand-written Jazzy metadata)
    v9 = topic_qos_from_metadata(_meta("talker_v9_handwritten"))
    q = playback_qos(v9["/rosout"], DIAGNOSTIC_QOS)
    assert (q.reliability, q.durability, q.depth) == ("reliable", "transient_local", 1000)
    assert playback_qos(v9["/parameter_events"], DIAGNOSTIC_QOS) == DIAGNOSTIC_QOS
    best = playback_qos([{"history": "keep_all", "reliability": "best_effort",
                          "durability": "volatile", "depth": 0}], DIAGNOSTIC_QOS)
    assert (best.history, best.reliability) == ("keep_all", "best_effort")


def test_recover_joins_a_split_bag(tmp_path):
    result = recover(FIXTURES / "wbag_split_v4", tmp_path / "joined")
    assert result.complete_source and "nothing lost" in result.report()
    with BagReader(tmp_path / "joined") as joined, BagReader(FIXTURES / "wbag_split_v4") as src:
        assert len(joined.paths) == 1
        assert [(m.topic, m.log_time_ns, m.data) for m in joined.raw_messages()] == \
            [(m.topic, m.log_time_ns, m.data) for m in src.raw_messages()]


def _copy(name: str, tmp_path: Path) -> Path:
    dest = tmp_path / name
    shutil.copytree(FIXTURES / name, dest)
    return dest


@pytest.mark.parametrize("edit, match", [
    (lambda m: m.update(version=10), "newer than supported"),
    (lambda m: m.update(storage_identifier="sqlite3"), "sqlite3"),
    (lambda m: m.update(compression_mode="FILE", compression_format="zstd"), "compression"),
    (lambda m: m.update(relative_file_paths=["talker.mcap", "gone.mcap"]), "gone.mcap"),
    (lambda m: m.update(relative_file_paths=[]), "relative_file_paths"),
])
def test_bad_metadata_is_one_line(tmp_path, capsys, edit, match):
    bag = _copy("talker_v4", tmp_path)
    meta = _meta("talker_v4")
    edit(meta)
    (bag / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": meta}))
    with pytest.raises(BagError, match=match) as err:
        BagReader(bag)
    assert "\n" not in str(err.value)
    assert bag_info_main([str(bag)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_binary_metadata_yaml(tmp_path, capsys):
    bag = _copy("talker_v4", tmp_path)
    (bag / "metadata.yaml").write_bytes(bytes(range(256)) * 4)
    with pytest.raises(BagError, match="not a rosbag2 metadata file"):
        bag_info(bag)
    assert bag_info_main([str(bag)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


# -- play over DDS -----------------------------------------------------------------------------

_COUNTER = textwrap.dedent("""
    import sys, time
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String
    topic, n, timeout = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    rclpy.init()
    node = rclpy.create_node("interop_counter")
    got = []
    # reliable, keep 1000: matches only a reliable player (what these bags' QoS say), and no
    # message is dropped on a loaded machine
    node.create_subscription(String, topic, lambda m: got.append(m.data),
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    print("ready", flush=True)
    end = time.monotonic() + timeout
    while len(got) < n and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    print("\\n".join(got), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
""")


def _ros_env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    return env


@pytest.mark.parametrize("name, topic, rate", [("talker_v4", "/topic", 8.0),
                                               ("talker_v9_handwritten", "/topic", 8.0),
                                               ("wbag_split_v4", "AAA", 1e-6)])
def test_play_rosbag2_bag(name, topic, rate):
    bag = FIXTURES / name
    with BagReader(bag) as reader:
        expected = [msg.data for _, msg in reader.messages([topic])]
    # The counter ends once it has every message; its window and the timeouts only bound a
    # hang, with room for a loaded machine (imports alone take tens of seconds there).
    counter = subprocess.Popen([sys.executable, "-c", _COUNTER, topic, str(len(expected)),
                                str(SUBPROCESS_TIMEOUT_S)],
                               env=_ros_env(), stdout=subprocess.PIPE, text=True)
    try:
        assert counter.stdout.readline().strip() == "ready"
        player = subprocess.run(
            [sys.executable, "-m", "monopod_tools.cli", "play", str(bag), "--rate", str(rate),
             "--topics", topic, "--wait-for-subscribers", "1"],
            env=_ros_env(), capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S)
        assert player.returncode == 0, player.stderr
        out, _ = counter.communicate(timeout=SUBPROCESS_TIMEOUT_S)
    finally:
        counter.kill()
    got = [line for line in out.splitlines() if line]
    assert got == expected, f"{len(got)} of {len(expected)} received; player: {player.stderr}"


def test_play_uninstalled_type_is_one_line(capsys):
    from monopod_tools.cmd_bag import play_main
    assert play_main([str(FIXTURES / "cdr_test_v7")]) == 2
    err = capsys.readouterr().err
    assert "test_msgs/msg/" in err and "not installed" in err and "--topics" in err
    assert len(err.strip().splitlines()) == 1
