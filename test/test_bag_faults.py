"""Bags under faults: SIGKILL of a real recorder, corrupted golden bags, bad input, --help."""
import argparse
import contextlib
import io
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from mcap.data_stream import ReadDataStream
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk

from monopod_msgs_py import topics
from monopod_tools import cli
from monopod_bag import BagError, BagReader, recover
from monopod_bag.scan import scan
from monopod_tools.cmd_bag import bag_info_main, play_main
from monopod_bringup import launch

REPO = Path(__file__).resolve().parents[1]
GOLDEN = REPO / "bags" / "fig4-mars-rough"


def _ros_env() -> dict:
    env = dict(os.environ)  # conftest set the loopback / domain / log variables
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    return env


# -- corruption --------------------------------------------------------------------------------

def _golden_chunks() -> list[tuple[int, int, int]]:
    """(offset, length, messages) of every chunk of the golden bag, from its own index."""
    with BagReader(GOLDEN) as reader:
        indexes = sorted(reader._summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    out = []
    with (GOLDEN / "fig4-mars-rough_0.mcap").open("rb") as f:
        for ci in indexes:
            f.seek(ci.chunk_start_offset + 9)  # opcode + record length
            records = breakup_chunk(Chunk.read(ReadDataStream(f)))
            out.append((ci.chunk_start_offset, ci.chunk_length,
                        sum(isinstance(r, Message) for r in records)))
    return out


def _damaged_copy(tmp_path: Path, flips: list[int], name: str = "bad") -> Path:
    dest = tmp_path / name
    shutil.copytree(GOLDEN, dest)
    path = dest / "fig4-mars-rough_0.mcap"
    data = bytearray(path.read_bytes())
    for start in flips:
        data[start:start + 64] = bytes(b ^ 0xA5 for b in data[start:start + 64])
    path.write_bytes(bytes(data))
    return dest


def _chunk_at(chunks, offset: int) -> int:
    return next(i for i, (o, n, _) in enumerate(chunks) if o <= offset < o + n)


def test_flipped_bytes_mid_file_info_names_chunk_and_recover_salvages(tmp_path, capsys):
    chunks = _golden_chunks()
    size = (GOLDEN / "fig4-mars-rough_0.mcap").stat().st_size
    # The chunk nearest mid-file, hit in the middle of its data (between two chunks lie their
    # message indexes, which a flip there would hit instead).
    nearest = min(range(len(chunks)), key=lambda i: abs(chunks[i][0] - size // 2))
    flip = chunks[nearest][0] + chunks[nearest][1] // 2
    hit = _chunk_at(chunks, flip)
    assert hit == nearest
    bag = _damaged_copy(tmp_path, [flip])

    assert bag_info_main([str(bag)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert f"chunk {hit} (offset {chunks[hit][0]}, log time +" in err and "CRC" in err, err

    result = recover(bag, tmp_path / "saved")
    intact = sum(n for i, (_, _, n) in enumerate(chunks) if i != hit)
    assert result.message_count >= 0.99 * intact
    assert result.message_count == intact  # in fact every one
    assert [c.index for c in result.lost_chunks] == [hit]
    assert result.lost_chunks[0].message_count == chunks[hit][2]  # from its message index
    assert result.lost_messages == chunks[hit][2]
    text = result.report()
    assert "complete" not in text and f"chunk {hit}" in text and "damaged" in text, text
    assert f"{chunks[hit][2]} of {intact + chunks[hit][2]} messages lost" in text
    with BagReader(result.path) as saved:
        saved.verify()
        assert saved.message_count == intact


def test_recover_salvages_between_two_damaged_chunks_and_a_destroyed_length(tmp_path):
    chunks = _golden_chunks()
    a, b = len(chunks) // 4, 3 * len(chunks) // 4
    # chunk a: data hit; chunk b: its record length field hit (no way to skip it by length)
    bag = _damaged_copy(tmp_path, [chunks[a][0] + chunks[a][1] // 2, chunks[b][0] + 1])
    report = scan(bag / "fig4-mars-rough_0.mcap")
    assert [c.index for c in report.damaged] == [a, b]
    assert report.damaged[1].start_ns is not None  # from the summary's chunk index
    result = recover(bag, tmp_path / "saved")
    intact = sum(n for i, (_, _, n) in enumerate(chunks) if i not in (a, b))
    assert result.message_count == intact
    with BagReader(GOLDEN) as ref, BagReader(result.path) as saved:
        lost = {(m.topic, m.log_time_ns) for m in ref.raw_messages()} - \
            {(m.topic, m.log_time_ns) for m in saved.raw_messages()}
    assert len(lost) == chunks[a][2] + chunks[b][2]


def test_damaged_summary_is_reported(tmp_path, capsys):
    size = (GOLDEN / "fig4-mars-rough_0.mcap").stat().st_size
    bag = _damaged_copy(tmp_path, [size - 300])  # inside the summary section
    assert bag_info_main([str(bag)]) == 2
    err = capsys.readouterr().err
    assert "summary" in err and len(err.strip().splitlines()) == 1, err
    result = recover(bag, tmp_path / "saved")
    assert not result.complete_source and "summary" in result.report()
    with BagReader(GOLDEN) as ref:
        assert result.message_count == ref.message_count


def test_intact_golden_verifies(capsys):
    assert bag_info_main([str(GOLDEN)]) == 0
    assert "Messages:" in capsys.readouterr().out


# -- SIGKILL of the real recorder -----------------------------------------------------------

_WALL_PUBLISHER = textwrap.dedent("""
    import sys, time
    import numpy as np
    import rclpy
    from rclpy.experimental import EventsExecutor
    from monopod_msgs_py import convert, topics
    kill_after, seconds_after = int(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("wall_publisher")
    pubs = [node.create_publisher(t.msg_class(), t.name, t.qos.profile())
            for t in topics.SENSOR_TOPICS]
    executor = EventsExecutor()
    executor.add_node(node)
    while not all(p.get_subscription_count() >= 1 for p in pubs):
        executor.spin_once(timeout_sec=0.01)
    stamps = []
    start = time.monotonic()
    killed_at = None
    k = 0
    # The kill after a number of ticks, not of seconds: a loaded machine slows the Python
    # publisher below its 1 kHz schedule, and the test needs a second's worth of chunks.
    while killed_at is None or time.monotonic() - killed_at < seconds_after:
        row = np.arange(10.0) + k
        row[0] = time.time()       # header stamp = wall clock: comparable with the kill time
        for p, m in zip(pubs, convert.tick_to_msgs(row, (1.0, 2.0))):
            p.publish(m)
        stamps.append(convert.seconds_to_ns(row[0]))
        k += 1
        if killed_at is None and k >= kill_after:
            print("kill", flush=True)
            killed_at = time.monotonic()
        time.sleep(max(0.0, start + k * 0.001 - time.monotonic()))  # 1 kHz
    print(" ".join(map(str, stamps)), flush=True)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
""")


def test_sigkill_of_recorder_node_loses_at_most_the_open_chunk(tmp_path):
    """A recording recorder is SIGKILLed; recover keeps all but the last ~100 ms."""
    names = [t.name for t in topics.SENSOR_TOPICS]
    recorder = subprocess.Popen(
        [sys.executable, "-m", "monopod_bag.record_node", "--ros-args",
         "-p", f"output:={tmp_path / 'rec'}", "-p", f"topics:={names!r}".replace("'", '"'),
         # as monopod launch runs it in real time: busy processes on the machine do not
         # starve its receive and flush threads (what this test bounds is the recorder's
         # own loss, the open chunk)
         "-p", f"realtime_priority:={launch.RECORD_RT_PRIORITY}"],
        env=_ros_env(), cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    publisher = subprocess.Popen([sys.executable, "-c", _WALL_PUBLISHER, "2500", "1.5"],
                                 env=_ros_env(), stdout=subprocess.PIPE, text=True)
    try:
        assert publisher.stdout.readline().strip() == "kill"
        recorder.send_signal(signal.SIGKILL)
        kill_ns = time.time_ns()
        recorder.wait(timeout=60)
        out, _ = publisher.communicate(timeout=300)
    finally:
        recorder.kill()
        publisher.kill()
    assert recorder.returncode == -signal.SIGKILL
    published = [int(s) for s in out.split()]
    before_kill = [s for s in published if s < kill_ns]
    # a precondition on the harness, not on the recorder: the publisher sent 2500 ticks
    # before the kill (>= 12 chunks of 80 ms at 1 kHz)
    assert len(before_kill) >= 2500

    raw = tmp_path / "rec" / "rec_0.mcap"
    # the raw killed file is valid MCAP (provisional footer): third-party readers read it
    from mcap.reader import make_reader
    with raw.open("rb") as f:
        raw_count = sum(1 for _ in make_reader(f).iter_messages())
    result = recover(tmp_path / "rec")
    assert result.message_count == raw_count > 0
    assert not result.closed_source and not result.lost_chunks
    with BagReader(result.path) as reader:
        imu = list(reader.raw_messages([topics.IMU.name]))
    # log time = header stamp (here the publisher's wall clock), publish time = receipt
    stamps = [m.log_time_ns for m in imu]
    assert stamps == sorted(stamps) and set(stamps) <= set(published)
    window_s = (kill_ns - imu[-1].publish_time_ns) / 1e9
    share = len(imu) / len(before_kill)
    print(f"SIGKILL: recovered {len(imu)} of {len(before_kill)} IMU ticks published before the "
          f"kill ({100 * share:.1f} %), last recovered received {window_s * 1e3:.0f} ms "
          "before the kill")
    # documented: the open chunk, <= 80 ms of receive time + one 20 ms flush period; the
    # margin is for a recorder starved of CPU by the other test processes.
    assert window_s <= 0.25
    assert share >= 0.9


# -- --help on every subcommand --------------------------------------------------------------

def _commands(parser: argparse.ArgumentParser, prefix: list[str]):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield prefix + [name]
                yield from _commands(sub, prefix + [name])


ALL_COMMANDS = list(_commands(cli.build_parser(), []))


def test_every_command_is_listed():
    for cmd in (["play"], ["record"], ["bag", "info"], ["bag", "recover"], ["bag", "plot"],
                ["launch"], ["run"], ["sweep"]):
        assert cmd in ALL_COMMANDS


@pytest.mark.parametrize("cmd", ALL_COMMANDS, ids=" ".join)
def test_help(cmd):
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as exc:
        cli.main(cmd + ["--help"])
    assert exc.value.code == 0
    assert out.getvalue().startswith(f"usage: monopod {' '.join(cmd)}")


@pytest.mark.parametrize("argv", [["monopod", "play", "--help"],
                                  ["monopod", "bag", "info", "-h"],
                                  ["monopod_play", "--help"], ["monopod_record", "--help"]])
def test_help_console_scripts(argv):
    exe = Path(sys.executable).parent / argv[0]
    proc = subprocess.run([str(exe), *argv[1:]], env=_ros_env(), capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usage:")


# -- bad input: one line, exit 2 --------------------------------------------------------------

def _one_line_error(proc) -> str:
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


@pytest.fixture(scope="module")
def small_bag(tmp_path_factory):
    from test_bag import sample_messages, write_bag
    return write_bag(tmp_path_factory.mktemp("b") / "small", sample_messages(50))


def _bad_inputs(tmp: Path, bag: Path) -> dict:
    (tmp / "empty").mkdir()
    (tmp / "binmeta").mkdir()
    (tmp / "binmeta" / "metadata.yaml").write_bytes(bytes(range(256)))
    (tmp / "junk.mcap").write_bytes(b"\x00" * 100)
    (tmp / "zero.mcap").write_bytes(b"")
    return {
        "missing bag": (["monopod", "play", str(tmp / "nope")], "no such bag"),
        "directory without mcap": (["monopod", "play", str(tmp / "empty")], "no .mcap"),
        "binary metadata.yaml": (["monopod", "bag", "info", str(tmp / "binmeta")],
                                 "not a rosbag2 metadata file"),
        "not mcap": (["monopod", "bag", "info", str(tmp / "junk.mcap")], "not an MCAP"),
        "empty file recover": (["monopod", "bag", "recover", str(tmp / "zero.mcap")],
                               "nothing to recover"),
        "rate 0": (["monopod", "play", str(bag), "--rate", "0"], "--rate"),
        "rate nan": (["monopod", "play", str(bag), "--rate", "nan"], "--rate"),
        "record existing": (["monopod", "record", "-o", str(bag)], "already exists"),
        "node rate:=abc": (["monopod_play", "--ros-args", "-p", f"bag:={bag}",
                            "-p", "rate:=abc"], "parameter rate: expected a number > 0"),
        "node rate:=-1": (["monopod_play", "--ros-args", "-p", f"bag:={bag}",
                           "-p", "rate:=-1.0"], "parameter rate"),
        "node clock_rate_hz:=0": (["monopod_play", "--ros-args", "-p", f"bag:={bag}",
                                   "-p", "clock_rate_hz:=0"], "clock_rate_hz"),
        "node no bag": (["monopod_play"], "parameter bag"),
        "bare rate:=abc": (["monopod_play", "rate:=abc"], "--ros-args -p rate:=abc"),
        "missing params file": (["monopod_play", "--ros-args", "--params-file",
                                 str(tmp / "none.yaml")], "none.yaml: no such file"),
        "binary params file": (["monopod_play", "--ros-args", "--params-file",
                                str(tmp / "binmeta" / "metadata.yaml")], "not a YAML file"),
        "record chunk_size:=abc": (["monopod_record", "--ros-args", "-p", "chunk_size:=abc"],
                                   "parameter chunk_size: expected an integer"),
        "record unknown topic": (["monopod_record", "--ros-args", "-p",
                                  f"output:={tmp / 'r'}", "-p", 'topics:=["/nope"]'],
                                 "not a contract topic"),
    }


def test_bad_input_one_line_exit_2(tmp_path, small_bag):
    failures = []
    for label, (argv, expected) in _bad_inputs(tmp_path, small_bag).items():
        exe = Path(sys.executable).parent / argv[0]
        proc = subprocess.run([str(exe), *argv[1:]], env=_ros_env(), capture_output=True,
                              text=True, timeout=60, cwd=tmp_path)
        try:
            line = _one_line_error(proc)
            assert expected in line, line
        except AssertionError as exc:
            failures.append(f"{label}: {exc}")
    assert not failures, "\n".join(failures)


def test_killed_bag_info_and_play_say_recover(tmp_path, small_bag, capsys):
    dest = tmp_path / "killed"
    dest.mkdir()
    data = (small_bag / "small_0.mcap").read_bytes()
    (dest / "killed_0.mcap").write_bytes(data[:len(data) // 2])
    assert bag_info_main([str(dest)]) == 2
    err = capsys.readouterr().err
    assert "recover" in err and len(err.strip().splitlines()) == 1
    with pytest.raises(BagError, match="recover"):
        BagReader(dest)


# -- chunk bounds ------------------------------------------------------------------------------

def test_chunks_bounded_in_log_time_and_file_valid_after_each(tmp_path):
    from monopod_bag import BagWriter
    from monopod_bag.writer import DEFAULT_CHUNK_DURATION_S
    bound_ns = int(DEFAULT_CHUNK_DURATION_S * 1e9)
    with BagWriter(tmp_path / "slow") as bag:
        bag.add_topic(topics.STRIDE_COMMAND.name, topics.STRIDE_COMMAND.ros_type,
                      topics.STRIDE_COMMAND.qos)
        for k in range(2000):  # 2 s at 1 kHz of a tiny message: 32 KiB would hold ~10 s
            bag.write(topics.STRIDE_COMMAND.name, b"\x00\x01\x00\x00" + bytes(16), k * 10**6)
            if k == 1000:
                # mid-recording, the file on disk is already valid MCAP with every closed chunk
                mid = scan(bag.path / "slow_0.mcap")
                assert mid.footer is not None and not mid.closed and not mid.damaged
                assert sum(c.message_count for c in mid.chunks) >= 1000 - 81
        assert not bag.flush_stale(1999 * 10**6)          # open chunk still young
        assert bag.flush_stale(1999 * 10**6 + bound_ns)   # ... and written once stale
    report = scan(tmp_path / "slow" / "slow_0.mcap")
    assert report.closed and not report.damaged and report.data_crc_ok and report.summary_crc_ok
    spans = [c.end_ns - c.start_ns for c in report.chunks]
    assert len(spans) >= 2000 * 10**6 // bound_ns - 1 and max(spans) <= bound_ns


# -- damage anywhere: recover keeps every intact chunk -------------------------------------------

def _summary_schema_offset() -> int:
    """File offset of the first Schema record of the golden bag's summary section."""
    report = scan(GOLDEN / "fig4-mars-rough_0.mcap")
    data = (GOLDEN / "fig4-mars-rough_0.mcap").read_bytes()
    pos = report.footer.summary_start
    while data[pos] != 0x03:                       # Schema opcode; the summary opens with them
        pos += 9 + int.from_bytes(data[pos + 1:pos + 9], "little")
    return pos


@pytest.mark.parametrize("where", ["summary schemas", "header magic"])
def test_recover_keeps_every_intact_chunk_whatever_else_is_damaged(tmp_path, where):
    chunks = _golden_chunks()
    indexed = sum(n for _, _, n in chunks)
    if where == "header magic":
        bag = _damaged_copy(tmp_path, [])
        path = bag / "fig4-mars-rough_0.mcap"
        data = bytearray(path.read_bytes())
        data[:8] = bytes(b ^ 0xA5 for b in data[:8])
        path.write_bytes(bytes(data))
    else:
        bag = _damaged_copy(tmp_path, [_summary_schema_offset() + 20])
    assert bag_info_main([str(bag)]) == 2
    result = recover(bag, tmp_path / "saved")
    assert result.message_count == indexed, result.report()
    assert result.chunks_kept == len(chunks) == result.chunks_total
    assert result.indexed_messages == indexed
    text = result.report()
    assert f"kept {len(chunks)} of {len(chunks)} chunks, {indexed} of {indexed} messages by " \
           f"the chunk index" in text, text
    assert "complete" not in text
    with BagReader(result.path) as saved, BagReader(GOLDEN) as ref:
        saved.verify()
        assert {n: t.message_count for n, t in saved.topics.items()} == \
            {n: t.message_count for n, t in ref.topics.items()}


def test_recover_of_random_bytes_is_one_line(tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(os.urandom(1 << 20))
    with pytest.raises(BagError, match="nothing to recover"):
        recover(junk, tmp_path / "out")


# -- play: gaps of years refused, stop signals obeyed -------------------------------------------

def _gap_bag(tmp_path: Path, gap_s: float) -> tuple[Path, int]:
    """A small bag whose last three messages come ``gap_s`` after the others; its count."""
    from test_bag import sample_messages, write_bag
    messages = sample_messages(20)
    late = [(n, m, ns + int(gap_s * 1e9)) for n, m, ns in messages[-3:]]
    return write_bag(tmp_path / "gap", messages + late), len(messages) + len(late)


def test_play_refuses_stamps_jumping_by_years(tmp_path, capsys):
    bag, count = _gap_bag(tmp_path, 56 * 365.25 * 86400)
    assert play_main([str(bag)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "jumps by 56.0 years" in err \
        and "--skip-gaps" in err, err
    proc = subprocess.run([sys.executable, "-m", "monopod_tools.cli", "play", str(bag),
                           "--skip-gaps"], env=_ros_env(), capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert f"played {count} messages" in proc.stderr, proc.stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["INT", "TERM"])
@pytest.mark.parametrize("waiting", ["sleep", "subscribers"])
def test_play_stops_within_half_a_second_whatever_it_waits_for(tmp_path, sig, waiting):
    bag, _ = _gap_bag(tmp_path, 3600.0)            # an hour's pause: played as a sleep
    extra = ["--wait-for-subscribers", "1"] if waiting == "subscribers" else []
    proc = subprocess.Popen([sys.executable, "-m", "monopod_tools.cli", "play", str(bag),
                             *extra], env=_ros_env(), stderr=subprocess.PIPE, text=True)
    want = "waiting for 1 subscriber" if waiting == "subscribers" else "playing "
    lines = []
    while not any(want in ln for ln in lines):
        line = proc.stderr.readline()
        assert line, "".join(lines)
        lines.append(line)
    time.sleep(0.5)                                  # well into the wait
    sent = time.time()
    proc.send_signal(sig)
    rest = proc.communicate(timeout=30)[1]
    text = "".join(lines) + rest
    assert proc.returncode in (0, 130), text
    assert "Traceback" not in text
    if waiting == "sleep":
        # The player's own log stamp of its last line: when its loop noticed the stop
        # (the interpreter's exit afterwards is not the player's wait).
        stamp = float(next(ln for ln in rest.splitlines() if "played " in ln)
                      .split("[", 2)[2].split("]")[0])
        assert stamp - sent < 0.5, (stamp - sent, text)
