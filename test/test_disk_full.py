"""A full disk: refused up front where the size is known, one line and exit 5 mid-run,
never a half-written file that looks valid, and the recorder keeps a valid bag.

The disk is a real one: a 3 MiB tmpfs mounted for the test (root, as on the CI machines).
Where mounting is not permitted the tests fall back to a file size limit (RLIMIT_FSIZE:
writes past it fail with EFBIG, which the code treats as a full disk) -- except the up-front
check, which needs a file system that is really small (skipped then).
"""
from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from monopod_msgs_py import files

SIZE = 3 * 1024 * 1024
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def small_disk(tmp_path):
    """(directory on a 3 MiB file system, preexec_fn for the commands, whether it is real)."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    mounted = os.geteuid() == 0 and subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={SIZE}", "tmpfs", str(mnt)],
        capture_output=True).returncode == 0
    limit = None if mounted else \
        (lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (SIZE, SIZE)))
    try:
        yield mnt, limit, mounted
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(mnt)], check=False)


def _monopod(args: list[str], preexec, timeout: float = 600) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))
    return subprocess.run([sys.executable, "-m", "monopod_tools.cli", *args], env=env,
                          capture_output=True, text=True, timeout=timeout, preexec_fn=preexec)


def _leftovers(path: Path) -> list[str]:
    return sorted(p.name for p in path.rglob("*") if ".tmp-" in p.name)


def test_run_refused_up_front_when_the_output_cannot_fit(small_disk):
    out, preexec, mounted = small_disk
    if not mounted:
        pytest.skip("the up-front check needs a really small file system (mount not permitted)")
    proc = _monopod(["run", "fig4-mars-rough", "--duration", "120", "--out", str(out / "r")],
                    preexec)
    assert proc.returncode == 2, proc.stderr
    line = proc.stderr.strip()
    assert len(line.splitlines()) == 1 and "not enough free space" in line \
        and "MiB free" in line, line
    assert not (out / "r").exists() or not any((out / "r").iterdir())


def test_run_filling_the_disk_leaves_no_half_written_file(small_disk):
    out, preexec, _ = small_disk
    # Fits the up-front lower bound, not the disk: the trajectory fills it.
    proc = _monopod(["run", "fig4-mars-rough", "--duration", "8", "--format", "csv",
                     "--out", str(out / "r")], preexec)
    assert proc.returncode == files.EXIT_DISK_FULL, (proc.returncode, proc.stderr)
    line = proc.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line, line
    assert f"disk full writing {out / 'r' / 'trajectory.csv'}" in line and " free)" in line, line
    assert not (out / "r" / "trajectory.csv").exists()
    assert not (out / "r" / "summary.json").exists()
    assert _leftovers(out) == []


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path):
    target = tmp_path / "summary.json"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with files.atomic_write(target) as f:
            f.write("half")
            raise RuntimeError("disk gone")
    assert target.read_text() == "old" and _leftovers(tmp_path) == []
    with files.atomic_write(target) as f:
        f.write("new")
    assert target.read_text() == "new"


def test_launch_says_the_disk_is_full_and_keeps_a_valid_bag(small_disk):
    from mcap.reader import make_reader

    from monopod_bag import recover
    from monopod_bringup import supervisor
    out, preexec, mounted = small_disk
    proc = _monopod(["launch", "fig4-mars-rough", "--duration", "20", "--out", str(out / "g"),
                     "--domain-id", str(40 + 69)], preexec, timeout=900)
    text = proc.stdout + proc.stderr
    assert proc.returncode == supervisor.EXIT_DISK_FULL, text
    last = [ln for ln in text.splitlines() if ln.startswith("monopod launch: ")][-1]
    assert f"disk full writing {out / 'g' / 'bag'}" in last and "the recorder stopped" in last, \
        last
    assert "Traceback" not in text
    mcap = out / "g" / "bag" / "bag_0.mcap"
    with mcap.open("rb") as f:                    # a valid MCAP file: every chunk readable
        kept = sum(1 for _ in make_reader(f).iter_messages())
    assert kept > 0
    status = out / "g" / "log" / "monopod_sim.status.json"
    assert not status.exists() or status.stat().st_size > 0
    assert _leftovers(out) == []
    if mounted:
        _assert_closed(out / "g" / "bag", kept)
    saved = recover(out / "g" / "bag", out.parent / "saved")
    assert saved.message_count == kept


WRITER_FILLS = """
import sys
from monopod_bag.writer import BagDiskFull, BagWriter
from monopod_msgs_py import topics
bag = BagWriter(sys.argv[1], chunk_size=64 * 1024)
bag.add_topic(topics.IMU.name, topics.IMU.ros_type, topics.IMU.qos)
n = 0
try:
    while True:
        bag.write(topics.IMU.name, bytes(range(256)) * 4, n * 1_000_000)
        n += 1
except BagDiskFull as exc:
    print(n, exc)
bag.close()
"""


def test_bag_writer_keeps_a_valid_file_when_the_disk_fills(small_disk):
    from mcap.reader import make_reader

    from monopod_bag import recover
    out, preexec, mounted = small_disk
    proc = subprocess.run([sys.executable, "-c", WRITER_FILLS, str(out / "bag")],
                          capture_output=True, text=True, timeout=300, preexec_fn=preexec,
                          env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert proc.returncode == 0, proc.stderr
    written, message = proc.stdout.split(" ", 1)
    assert f"disk full writing {out / 'bag' / 'bag_0.mcap'}" in message
    with (out / "bag" / "bag_0.mcap").open("rb") as f:
        kept = sum(1 for _ in make_reader(f).iter_messages())
    # Every whole chunk before the one that did not fit (64 KiB of 1 KiB messages each).
    assert 0.9 * int(written) - 64 <= kept <= int(written)
    assert [p.name for p in (out / "bag").iterdir() if "reserve" in p.name] == []
    if mounted:     # a full disk (not a file size limit): the reserve's room closes the bag
        _assert_closed(out / "bag", kept)
    saved = recover(out / "bag", out.parent / "saved")
    assert saved.message_count == kept


def _assert_closed(bag: Path, kept: int) -> None:
    """A closed bag of ``kept`` messages: summary (every CRC checks), ``metadata.yaml`` with
    the same count, readable by rosbags."""
    from rosbags.rosbag2 import Reader

    from monopod_bag import BagReader
    with BagReader(bag) as reader:
        reader.verify()
        assert reader.message_count == kept
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == kept
    with Reader(bag) as reader:
        assert reader.message_count == kept
