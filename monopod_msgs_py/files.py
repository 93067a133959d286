"""Output files that are complete or absent, and a full disk said in one line.

A run's outputs (trajectory, CSVs, summary, the simulator's status file) are written to a
temporary name in the same directory and renamed over the final name only once complete
(:func:`atomic_write`): a full disk, a kill or a crash mid-write leaves no half-written file
that looks valid (a cut CSV, a ``trajectory.npz`` that is not a zip, a 0-byte status).
"""
from __future__ import annotations

import contextlib
import errno
import os
import shutil
from pathlib import Path
from typing import IO, Iterator

DISK_FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})
"""``OSError.errno`` values that mean "no room": device full, quota, file size limit."""
EXIT_DISK_FULL = 5
"""Exit code of ``monopod`` commands and of the recorder when the disk fills mid-run."""


def is_disk_full(exc: BaseException) -> bool:
    """Whether ``exc`` is an OSError saying there is no room to write."""
    return isinstance(exc, OSError) and exc.errno in DISK_FULL_ERRNOS


def free_bytes(path: str | Path) -> int | None:
    """Free bytes (for unprivileged users) on the file system holding ``path`` or its nearest
    existing ancestor; None if unknown."""
    p = Path(path).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        return shutil.disk_usage(p).free
    except OSError:
        return None


def size_text(n: int | None) -> str:
    """``3.0 MiB``, ``512 B``; ``unknown`` for None."""
    if n is None:
        return "unknown"
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if value < 1024 or unit == "TiB":
            break
        value /= 1024
    return f"{n} B" if unit == "B" else f"{value:.1f} {unit}"


def disk_full_message(path: str | Path) -> str:
    """``disk full writing PATH (12.0 KiB free)``."""
    return f"disk full writing {path} ({size_text(free_bytes(path))} free)"


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "w") -> Iterator[IO]:
    """Open a temporary file next to ``path``; on success rename it to ``path``, on any
    error remove it (and leave an older ``path`` as it was).

    ``mode`` is ``"w"`` (text) or ``"wb"``.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, mode) as f:
            yield f
            f.flush()
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if is_disk_full(exc):
            # Named by the file the user asked for, not the temporary one.
            raise OSError(exc.errno, exc.strerror, str(path)) from None
        raise
