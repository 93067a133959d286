"""FastDDS shared-memory files that killed processes left behind in ``/dev/shm``.

A FastDDS participant holds an advisory lock on a ``_el`` (or ``_sl``) file next to each
shared-memory segment and port it has open, and removes them when it closes. A process that
is killed keeps no lock, so its files stay: the test suite kills nodes on purpose. A file is
a zombie when its lock can be taken; the segment or port, its lock file and the port's
mutex (``sem.<port>_mutex``) then go. Files whose lock is held belong to a live process (of
any user or graph on the machine) and are left alone, unlike ``rm /dev/shm/fastrtps_*``,
which breaks every running graph. The rule is the one of FastDDS's own ``fastdds shm clean``.

Run: ``python -m monopod_bringup.shm [DIR]`` (``make test`` does, before the suite).
"""
from __future__ import annotations

import fcntl
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

SHM_DIR = Path("/dev/shm")
LOCK_FILE = re.compile(r"^fastrtps_(port\d{1,5}|[0-9a-z]{16})_(el|sl)$")


@dataclass
class CleanReport:
    """What :func:`clean_zombies` found: the files it removed, the locks in use, and the
    zombie files it may not remove (another user's)."""

    removed: list[Path] = field(default_factory=list)
    in_use: int = 0
    skipped: list[Path] = field(default_factory=list)


def is_locked(path: Path) -> bool:
    """Whether another open file holds the advisory lock of ``path``."""
    try:
        with path.open("rb") as f:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return False
    except BlockingIOError:
        return True
    except OSError:   # closed by its owner meanwhile, or not ours to open (another user's)
        return True


def clean_zombies(shm_dir: Path = SHM_DIR) -> CleanReport:
    """Remove the FastDDS files of ``shm_dir`` that no live process holds."""
    report = CleanReport()
    try:
        names = sorted(p.name for p in shm_dir.iterdir())
    except FileNotFoundError:
        return report
    for name in names:
        match = LOCK_FILE.match(name)
        if match is None:
            continue
        lock = shm_dir / name
        if is_locked(lock):
            report.in_use += 1
            continue
        base = name[:-3]
        victims = [lock, shm_dir / base]
        if match.group(1).startswith("port"):
            victims.append(shm_dir / f"sem.{base}_mutex")
        for path in victims:
            try:
                path.unlink()
                report.removed.append(path)
            except FileNotFoundError:
                pass
            except PermissionError:   # another user's, in a sticky /dev/shm: theirs to clean
                report.skipped.append(path)
    return report


def main(argv: list[str] | None = None) -> int:
    """Clean the directory named on the command line (default ``/dev/shm``)."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) > 1:
        print("usage: python -m monopod_bringup.shm [DIR]", file=sys.stderr)
        return 2
    report = clean_zombies(Path(args[0]) if args else SHM_DIR)
    skipped = f", {len(report.skipped)} of other users left" if report.skipped else ""
    print(f"FastDDS shared memory: removed {len(report.removed)} zombie files, "
          f"{report.in_use} locks in use{skipped}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
