"""Output directories checked before a run starts, not when its results are written."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from monopod_msgs_py import files
from monopod_tools.errors import UsageError


def check_writable(path: str | Path, option: str = "--out") -> Path:
    """Refuse an output directory that cannot be created or written; writes nothing.

    The nearest existing ancestor must be a directory in which a file can be created: the
    probe creates and removes a temporary file there, since permission bits alone lie for
    root and for read-only mounts.

    Raises
    ------
    UsageError
        ``--out out/x: is a file``, ``--out /proc/x: not writable (Permission denied)``.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{option} {path}: is a file, not a directory")
    existing = path
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise UsageError(f"{option} {path}: {existing} is a file, not a directory")
    try:
        fd, probe = tempfile.mkstemp(prefix=".monopod-probe-", dir=existing)
    except OSError as exc:
        raise UsageError(f"{option} {path}: not writable ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)
    return path


def check_free(path: str | Path, need_bytes: int, option: str = "--out") -> None:
    """Refuse an output directory whose file system has less than ``need_bytes`` free.

    ``need_bytes`` is a lower bound of what the command will write, so a refusal is certain
    to be right; a disk that fills anyway is reported when it happens
    (:data:`monopod_msgs_py.files.EXIT_DISK_FULL`).

    Raises
    ------
    UsageError
        ``--out /mnt/small: not enough free space: the run writes at least 12.0 MiB, 3.0 MiB
        free``.
    """
    free = files.free_bytes(path)
    if free is not None and free < need_bytes:
        raise UsageError(f"{option} {path}: not enough free space: the run writes at least "
                         f"{files.size_text(need_bytes)}, {files.size_text(free)} free")
