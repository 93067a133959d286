"""Bags: rosbag2 MCAP layout, third-party readers, damage handling, recorder and player nodes."""
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from monopod_msgs_py import convert, topics
from monopod_msgs_py.samples import N_SENSOR_FIELDS, StateEstimate, StrideCommand
from monopod_bag import BagError, BagReader, BagWriter, recover
from monopod_msgs_py import msgdef
from monopod_bag.info import bag_info
from monopod_tools.cmd_bag import bag_info_main
from monopod_bag.writer import DEFAULT_CHUNK_DURATION_S

REPO = Path(__file__).resolve().parents[1]
N_TICKS = 3000


def _markers(t: float) -> MarkerArray:
    line = Marker(type=Marker.LINE_STRIP, id=1, ns="terrain", action=Marker.ADD,
                  points=[Point(x=float(i), z=0.01 * i) for i in range(5)],
                  colors=[ColorRGBA(r=1.0, a=1.0)] * 5)
    line.header.stamp = convert.seconds_to_time(t)
    line.header.frame_id = topics.FRAME_ODOM
    line.scale.x = 0.01
    body = Marker(type=Marker.SPHERE, id=0, ns="body", text="body")
    body.header = line.header
    return MarkerArray(markers=[body, line])


def sample_messages(n_ticks: int = N_TICKS) -> list[tuple[str, object, int]]:
    """(topic, message, log time ns) for every contract topic, in time order."""
    rng = np.random.default_rng(7)
    out = []
    for k in range(n_ticks):
        row = rng.normal(size=10)
        row[0] = k / 1000.0
        ns = convert.seconds_to_ns(row[0])
        for topic, msg in zip(topics.SENSOR_TOPICS, convert.tick_to_msgs(row, (0.5, 30.0))):
            out.append((topic.name, msg, ns))
        if k % 100 == 0:
            est = StateEstimate(row[0], 0.1 * k, 0.4, 1.0, -0.2, False)
            out.append((topics.STRIDE_COMMAND.name,
                        convert.command_to_msg(StrideCommand(row[0], k // 100 + 1, 0.2, -2.0)), ns))
            out.append((topics.STATE_ESTIMATE.name, convert.estimate_to_odometry(est), ns))
            out.append((topics.GROUND_TRUTH.name, convert.estimate_to_odometry(est), ns))
            out.append((topics.GROUND_TRUTH_TERRAIN.name, convert.terrain_to_msg(row[0], 0.05), ns))
            out.append((topics.MARKERS.name, _markers(row[0]), ns))
            out.append((topics.CLOCK.name, convert.clock_msg(row[0]), ns))
    return out


def write_bag(path: Path, messages) -> Path:
    with BagWriter(path) as bag:
        for t in topics.ALL_TOPICS:
            bag.add_topic(t.name, t.ros_type, t.qos)
        for name, msg, ns in messages:
            bag.write_message(name, msg, ns, ns + 1)
    return path


@pytest.fixture(scope="module")
def messages():
    return sample_messages()


@pytest.fixture(scope="module")
def bag(tmp_path_factory, messages):
    return write_bag(tmp_path_factory.mktemp("bags") / "run", messages)


def _by_time(messages):
    return sorted(messages, key=lambda m: (m[2], m[0]))


def assert_same(ref, other, path="msg"):
    """Field-by-field equality of an rclpy message with any reader's decoded object."""
    if hasattr(ref, "get_fields_and_field_types"):
        for name in ref.get_fields_and_field_types():
            assert_same(getattr(ref, name), getattr(other, name), f"{path}.{name}")
    elif isinstance(ref, (str, bool, int, float)):
        assert ref == other, f"{path}: {ref!r} != {other!r}"
    elif isinstance(ref, bytes) and isinstance(other, int):
        # a ROS `byte` field (DiagnosticStatus.level): rclpy gives b'\x01', readers an int
        assert len(ref) == 1 and ref[0] == other, f"{path}: {ref!r} != {other!r}"
    else:
        ref_items, other_items = list(ref), list(other)
        assert len(ref_items) == len(other_items), f"{path}: lengths differ"
        for i, (a, b) in enumerate(zip(ref_items, other_items)):
            assert_same(a, b, f"{path}[{i}]")


# -- layout ------------------------------------------------------------------------------------

def test_schema_text_concatenates_dependencies_once():
    text = msgdef.full_text("geometry_msgs/msg/WrenchStamped")
    share = msgdef.share_dir("geometry_msgs")
    assert text.startswith((share / "msg" / "WrenchStamped.msg").read_text())
    blocks = text.split("\n" + "=" * 80 + "\n")
    names = [b.split("\n", 1)[0] for b in blocks[1:]]
    # depth first, each dependency once, dependencies of a file in sorted order
    assert names == ["MSG: geometry_msgs/Wrench", "MSG: geometry_msgs/Vector3",
                     "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]
    assert blocks[4].split("\n", 1)[1] == \
        (msgdef.share_dir("builtin_interfaces") / "msg" / "Time.msg").read_text()


def test_share_dir_found_without_ament(monkeypatch):
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    msgdef.share_dir.cache_clear()
    assert (msgdef.share_dir("sensor_msgs") / "msg" / "Imu.msg").is_file()


def test_mcap_records(bag):
    from mcap.reader import make_reader
    with open(bag / "run_0.mcap", "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
            assert qos[0]["reliability"] == topics.BY_NAME[ch.topic].qos.reliability
            assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
        meta = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        assert len(meta) == 1
        stored = yaml.safe_load(meta[0].metadata["serialized_metadata"])
        assert stored["message_count"] == summary.statistics.message_count


def test_metadata_yaml_counts(bag, messages):
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["run_0.mcap"]
    assert info["message_count"] == len(messages)
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in info["topics_with_message_count"]}
    for t in topics.ALL_TOPICS:
        assert counts[t.name] == sum(1 for name, _, _ in messages if name == t.name)
    assert info["duration"]["nanoseconds"] == messages[-1][2] - messages[0][2]


# -- readers -----------------------------------------------------------------------------------

def test_own_reader_decodes(bag, messages):
    with BagReader(bag) as reader:
        got = list(reader.messages())
        assert len(got) == len(messages)
        for (name, msg, ns), (stored, decoded) in zip(messages, got):
            assert (stored.topic, stored.log_time_ns, stored.publish_time_ns) == (name, ns, ns + 1)
            assert decoded == msg
        imu = list(reader.raw_messages([topics.IMU.name], start_ns=10**9, end_ns=2 * 10**9))
        assert len(imu) == 1000 and imu[0].log_time_ns == 10**9


def test_rosbags_reads_and_decodes(bag, messages):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.EMPTY)  # only the bag's own schemas: proves they are complete
    with Reader(bag) as reader:
        for conn in reader.connections:
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        assert reader.message_count == len(messages)
        got = [(conn.topic, t, store.deserialize_cdr(raw, conn.msgtype))
               for conn, t, raw in reader.messages()]
    assert len(got) == len(messages)
    # readers may order messages with equal log times differently; (time, topic) is unique
    got.sort(key=lambda g: (g[1], g[0]))
    for (name, msg, ns), (topic, t, decoded) in zip(_by_time(messages), got):
        assert (topic, t) == (name, ns)
        assert_same(msg, decoded)


def test_mcap_ros2_decodes(bag, messages):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(bag / "run_0.mcap", "rb") as f:
        got = list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert len(got) == len(messages)
    got.sort(key=lambda g: (g[2].log_time, g[1].topic))
    for (name, msg, ns), (_, channel, message, decoded) in zip(_by_time(messages), got):
        assert (channel.topic, message.log_time) == (name, ns)
        assert_same(msg, decoded)


def test_info(bag, capsys):
    text = bag_info(bag)
    assert f"Messages:          {N_TICKS * 3 + 6 * N_TICKS // 100}" in text
    assert "Topic: /monopod/imu" in text and "Count: 3000" in text
    assert bag_info_main([str(bag)]) == 0
    assert bag_info_main([str(bag / "nope")]) == 2
    assert "no such bag" in capsys.readouterr().err


# -- damage ------------------------------------------------------------------------------------

def _truncated_copy(bag: Path, dest: Path, fraction: float) -> Path:
    dest.mkdir()
    data = (bag / "run_0.mcap").read_bytes()
    (dest / "run_0.mcap").write_bytes(data[:int(len(data) * fraction)])
    return dest


def test_missing_and_not_a_bag(tmp_path):
    with pytest.raises(BagError, match="no such bag"):
        BagReader(tmp_path / "missing")
    (tmp_path / "junk.mcap").write_bytes(b"hello world, not mcap")
    with pytest.raises(BagError, match="not an MCAP file"):
        BagReader(tmp_path / "junk.mcap")


def _chunk_message_counts(path: Path, chunk_indexes) -> list[tuple[int, int]]:
    """(end offset, number of messages) of every chunk, in file order."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk
    out = []
    with path.open("rb") as f:
        for ci in sorted(chunk_indexes, key=lambda c: c.chunk_start_offset):
            f.seek(ci.chunk_start_offset + 9)  # opcode + record length
            records = breakup_chunk(Chunk.read(ReadDataStream(f)))
            out.append((ci.chunk_start_offset + ci.chunk_length,
                        sum(isinstance(r, Message) for r in records)))
    return out


def test_truncated_bag_error_and_recover(bag, tmp_path):
    cut = _truncated_copy(bag, tmp_path / "cut", 0.8)
    with pytest.raises(BagError, match="truncated") as err:
        BagReader(cut)
    assert "\n" not in str(err.value)

    size = (cut / "run_0.mcap").stat().st_size
    with BagReader(bag) as full:
        counts = _chunk_message_counts(full.path, full._summary.chunk_indexes)
        all_msgs = list(full.raw_messages())
    expected = sum(n for end, n in counts if end <= size)
    before_cut = expected + next(n for end, n in counts if end > size)  # incl. the cut chunk

    result = recover(cut)
    assert result.path == tmp_path / "cut_recovered" and not result.complete_source
    assert result.message_count == expected >= 0.95 * before_cut
    with BagReader(result.path) as rec:
        assert rec.message_count == expected
        for a, b in zip(rec.raw_messages(), all_msgs):
            assert (a.topic, a.log_time_ns, a.data) == (b.topic, b.log_time_ns, b.data)


def test_corrupted_chunk(bag, tmp_path):
    dest = tmp_path / "bad"
    dest.mkdir()
    data = bytearray((bag / "run_0.mcap").read_bytes())
    with BagReader(bag) as full:
        chunk = full._summary.chunk_indexes[len(full._summary.chunk_indexes) // 2]
    start = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[start:start + 64] = bytes(64)
    (dest / "run_0.mcap").write_bytes(bytes(data))
    with BagReader(dest) as reader, pytest.raises(BagError, match="corrupted") as err:
        for _ in reader.raw_messages():
            pass
    assert "\n" not in str(err.value)


_KILLED_WRITER = textwrap.dedent("""
    import sys
    import numpy as np
    from monopod_msgs_py import convert, topics
    from monopod_bag import BagWriter
    from rclpy.serialization import serialize_message
    n_stop = int(sys.argv[2])
    bag = BagWriter(sys.argv[1])
    for t in topics.SENSOR_TOPICS:
        bag.add_topic(t.name, t.ros_type, t.qos)
    k = 0
    while True:
        row = np.full(10, 0.5)
        row[0] = k / 1000.0
        for t, m in zip(topics.SENSOR_TOPICS, convert.tick_to_msgs(row, (1.0, 2.0))):
            bag.write(t.name, serialize_message(m), convert.seconds_to_ns(row[0]))
        k += 1
        if bag.message_count == n_stop:
            print(bag.message_count, flush=True)
            sys.stdin.readline()  # hold here, mid-run, until killed
""")


def test_sigkill_mid_recording_then_recover(tmp_path):
    n = 30_000
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_WRITER, str(tmp_path / "killed"),
                             str(n)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            cwd=REPO)
    try:
        assert proc.stdout.readline().strip() == str(n)
    finally:
        proc.kill()  # SIGKILL
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (tmp_path / "killed" / "metadata.yaml").exists()
    with pytest.raises(BagError, match="not closed"):
        BagReader(tmp_path / "killed")
    result = recover(tmp_path / "killed")
    assert not result.complete_source and not result.closed_source and not result.lost_chunks
    assert "not closed" in result.report() and "complete" not in result.report()
    # lost: only the open chunk, i.e. at most chunk_duration_s of log time (3 messages per ms)
    assert n - result.message_count <= 3 * (DEFAULT_CHUNK_DURATION_S * 1000 + 1)
    with BagReader(result.path) as reader:
        assert reader.message_count == result.message_count
        stamps = [m.log_time_ns for m in reader.raw_messages([topics.IMU.name])]
        assert stamps == [k * 1_000_000 for k in range(len(stamps))]


# -- nodes over DDS ----------------------------------------------------------------------------

_PUBLISHER = textwrap.dedent("""
    import sys, time
    import numpy as np
    import rclpy
    from rclpy.experimental import EventsExecutor
    from monopod_msgs_py import convert, topics
    n = int(sys.argv[1])
    rclpy.init()
    node = rclpy.create_node("test_publisher")
    pubs = [node.create_publisher(t.msg_class(), t.name, t.qos.profile())
            for t in topics.SENSOR_TOPICS]
    executor = EventsExecutor()
    executor.add_node(node)
    while not all(p.get_subscription_count() >= 1 for p in pubs):
        executor.spin_once(timeout_sec=0.01)
    for k in range(n):
        row = np.arange(10.0) + k
        row[0] = k / 1000.0
        for p, m in zip(pubs, convert.tick_to_msgs(row, (1.0, 2.0))):
            p.publish(m)
        time.sleep(0.001)  # sensor rate; a burst could overrun KEEP_LAST queues
    for p in pubs:
        p.wait_for_all_acked()
    print("done", flush=True)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
""")


def _ros_env() -> dict:
    env = dict(os.environ)  # conftest set the loopback / domain / log variables
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    return env


def test_recorder_node_records_until_sigint(tmp_path):
    n = 300
    sensor_names = [t.name for t in topics.SENSOR_TOPICS]
    recorder = subprocess.Popen(
        [sys.executable, "-m", "monopod_bag.record_node", "--ros-args",
         "-p", f"output:={tmp_path / 'rec'}"], env=_ros_env(), cwd=tmp_path,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        publisher = subprocess.run([sys.executable, "-c", _PUBLISHER, str(n)], env=_ros_env(),
                                   capture_output=True, text=True, timeout=120)
        assert publisher.stdout.strip() == "done", publisher.stderr
    finally:
        recorder.send_signal(signal.SIGINT)
        out, _ = recorder.communicate(timeout=60)
    assert recorder.returncode == 0, out
    info = yaml.safe_load((tmp_path / "rec" / "metadata.yaml").read_text())
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in info["rosbag2_bagfile_information"]["topics_with_message_count"]}
    with BagReader(tmp_path / "rec") as reader:
        assert reader.message_count == info["rosbag2_bagfile_information"]["message_count"] > 0
        for name in sensor_names:
            got = list(reader.messages([name]))
            assert len(got) == counts[name] > 0
            # what arrived is the published stream, in order, stamped by the header
            ticks = [convert.time_to_ns(msg.header.stamp) // 1_000_000 for _, msg in got]
            assert ticks == sorted(set(ticks)) and ticks[-1] < n
            # log time = header stamp (viewers' timeline), publish time = wall-clock receipt
            assert all(m.log_time_ns == convert.time_to_ns(msg.header.stamp)
                       for m, msg in got)
            assert all(m.publish_time_ns > 1.6e18 for m, _ in got)


def test_player_publishes_bag(bag, tmp_path):
    """play_node republishes a bag; a recorder records it back."""
    names = [topics.FOOT_FORCE.name, topics.STRIDE_COMMAND.name]
    short = write_bag(tmp_path / "short", [m for m in sample_messages(200) if m[0] in names])
    recorder = subprocess.Popen(
        [sys.executable, "-m", "monopod_bag.record_node", "--ros-args",
         "-p", f"output:={tmp_path / 'back'}", "-p", f"topics:={names!r}".replace("'", '"')],
        env=_ros_env(), cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True)
    try:
        player = subprocess.run(
            [sys.executable, "-c", "import sys; from monopod_tools.cmd_bag import play_main; "
             "sys.exit(play_main(sys.argv[1:]))", str(short), "--rate", "4",
             "--wait-for-subscribers", "1", "--wait-for-topics", *names],
            env=_ros_env(), capture_output=True, text=True, timeout=120)
        assert player.returncode == 0, player.stderr
    finally:
        recorder.send_signal(signal.SIGINT)
        out, _ = recorder.communicate(timeout=60)
    assert recorder.returncode == 0, out
    with BagReader(short) as src, BagReader(tmp_path / "back") as back:
        for name in names:
            sent = [msg for _, msg in src.messages([name])]
            got = [msg for _, msg in back.messages([name])]
            assert 0 < len(got) <= len(sent)
            assert got == sent[:len(got)] or all(g in sent for g in got)


def test_play_main_bad_input(tmp_path, capsys):
    from monopod_tools.cmd_bag import play_main
    assert play_main([str(tmp_path / "none")]) == 2
    assert "no such bag" in capsys.readouterr().err
    assert play_main([str(tmp_path), "--rate", "0"]) == 2


def test_writer_refuses_existing_bag(bag):
    with pytest.raises(BagError, match="already exists"):
        BagWriter(bag)


def test_writer_unknown_topic(tmp_path):
    with BagWriter(tmp_path / "b") as writer, pytest.raises(BagError, match="not added"):
        writer.write("/nope", b"", 0)
    shutil.rmtree(tmp_path / "b")


@pytest.mark.parametrize("origin_ns", [0, 1_765_000_000_123_456_789])
def test_sensor_gaps_count_from_the_first_tick(tmp_path, origin_ns):
    """Epoch stamps (a hardware driver's) are counted from the run's first tick (``monopod
    launch --hardware mock`` once counted ~1.8e12 ticks from 0 and never ended)."""
    from monopod_bag.completeness import sensor_gaps
    period = 1_000_000
    lost = {topics.IMU.name: {3, 7}, topics.JOINT_STATES.name: {0}}     # ticks not in the bag
    with BagWriter(tmp_path / "b") as bag:
        for t in topics.SENSOR_TOPICS:
            bag.add_topic(t.name, t.ros_type, t.qos)
        for k in range(20):
            # +-0.3 ms of stamp jitter still dates each message to its tick
            ns = origin_ns + k * period + (300_000 if k % 2 else -300_000) * (k > 0)
            msgs = convert.tick_to_msgs(np.zeros(N_SENSOR_FIELDS), (0.0, 0.0))
            for t, msg in zip(topics.SENSOR_TOPICS, msgs):
                msg.header.stamp = convert.ns_to_time(ns)
                if k not in lost.get(t.name, ()):
                    bag.write_message(t.name, msg, k + 1, k + 1)
    last = origin_ns + 21 * period             # two more ticks published, none recorded
    assert sensor_gaps(tmp_path / "b", period, origin_ns, last) == {topics.FOOT_FORCE.name: 2, topics.IMU.name: 4,
                    topics.JOINT_STATES.name: 3}
    # Without the first stamp: from the earliest recorded (tick 0 of foot_force)
    assert sensor_gaps(tmp_path / "b", period, None) == {topics.IMU.name: 2,
                                                          topics.JOINT_STATES.name: 1}


@pytest.mark.parametrize("main, argv", [
    ("play_main", ["BAG", "--rate", "fast"]),
    ("record_main", ["--chunk-size", "big"]),
    ("bag_info_main", []),
])
def test_standalone_scripts_refuse_bad_options_on_one_line(tmp_path, capsys, main, argv):
    """The console scripts' argparse errors are one line naming the option, exit 2 (argparse
    prints its whole usage first)."""
    from monopod_tools import cmd_bag
    with pytest.raises(SystemExit) as done:
        getattr(cmd_bag, main)([str(tmp_path) if a == "BAG" else a for a in argv])
    err = capsys.readouterr().err.strip()
    assert done.value.code == 2
    assert len(err.splitlines()) == 1 and "error:" in err and "--help" in err, err
    assert argv[-1] in err if argv else "required" in err, err


def _cdr(msg) -> bytes:
    from rclpy.serialization import serialize_message
    return serialize_message(msg)


def test_recorder_logs_what_precedes_the_run_at_its_first_tick(tmp_path):
    """Stride 1 is stamped 0 (the contract: no tick exists yet); on a driver's epoch clock the
    recorder logs it at the first tick's stamp, so the bag spans the run, not 56 years."""
    import rclpy
    from rclpy.parameter import Parameter

    from monopod_bag.record_node import BagRecorder
    origin = 1_797_000_000_123_456_789
    names = [topics.FOOT_FORCE.name, topics.STRIDE_COMMAND.name]
    rclpy.init(args=[])
    try:
        recorder = BagRecorder(parameter_overrides=[
            Parameter("output", value=str(tmp_path / "bag")), Parameter("topics", value=names)])
        command = convert.command_to_msg(StrideCommand(0.0, 1, 0.1, -2.0))
        command.header.stamp = convert.ns_to_time(0)
        recorder._writer_for(topics.STRIDE_COMMAND.name)(_cdr(command))
        force = convert.tick_to_msgs(np.zeros(N_SENSOR_FIELDS), (0.0, 0.0))[0]
        for k in range(3):
            force.header.stamp = convert.ns_to_time(origin + k * 1_000_000)
            recorder._writer_for(topics.FOOT_FORCE.name)(_cdr(force))
        recorder.close()
        recorder.destroy_node()
    finally:
        rclpy.try_shutdown()
    with BagReader(tmp_path / "bag") as reader:
        times = {m.topic: m.log_time_ns for m in reader.raw_messages()}
        stride1 = convert.msg_to_command(reader.decode(next(
            reader.raw_messages([topics.STRIDE_COMMAND.name]))))
    assert times[topics.STRIDE_COMMAND.name] == origin      # logged at tick 0 ...
    assert stride1.stride == 1                              # ... as sent (stamp 0)
    with BagReader(tmp_path / "bag") as reader:
        stamps = [m.log_time_ns for m in reader.raw_messages()]
    assert min(stamps) == origin and max(stamps) == origin + 2_000_000
