"""Zombie FastDDS shared-memory files are removed, live ones kept."""
from __future__ import annotations

import fcntl

from monopod_bringup import shm


def _files(tmp_path, *names):
    for name in names:
        (tmp_path / name).write_bytes(b"x")


def test_unlocked_files_go_and_locked_ones_stay(tmp_path):
    _files(tmp_path, "fastrtps_0123456789abcdef", "fastrtps_0123456789abcdef_el",
           "fastrtps_port7411", "fastrtps_port7411_el", "sem.fastrtps_port7411_mutex",
           "fastrtps_fedcba9876543210", "fastrtps_fedcba9876543210_el",
           "fastrtps_port7413", "fastrtps_port7413_el", "sem.fastrtps_port7413_mutex",
           "fastrtps_port7000", "lttng-ust-wait-6", "other_el")
    # a live participant: its locks held on open files
    held = [(tmp_path / n).open("rb") for n in ("fastrtps_fedcba9876543210_el",
                                                 "fastrtps_port7413_el")]
    for f in held:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    try:
        report = shm.clean_zombies(tmp_path)
    finally:
        for f in held:
            f.close()
    assert sorted(p.name for p in report.removed) == sorted([
        "fastrtps_0123456789abcdef", "fastrtps_0123456789abcdef_el",
        "fastrtps_port7411", "fastrtps_port7411_el", "sem.fastrtps_port7411_mutex"])
    assert report.in_use == 2
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == sorted(["fastrtps_fedcba9876543210", "fastrtps_fedcba9876543210_el",
                           "fastrtps_port7413", "fastrtps_port7413_el",
                           "sem.fastrtps_port7413_mutex", "fastrtps_port7000",
                           "lttng-ust-wait-6", "other_el"])


def test_cli_reports_in_one_line(tmp_path, capsys):
    _files(tmp_path, "fastrtps_port7411", "fastrtps_port7411_el")
    assert shm.main([str(tmp_path)]) == 0
    assert capsys.readouterr().out == ("FastDDS shared memory: removed 2 zombie files, "
                                       "0 locks in use\n")
    assert shm.main(["a", "b"]) == 2
    assert shm.clean_zombies(tmp_path / "missing").removed == []


def test_zombie_files_of_another_user_are_left_and_reported(tmp_path, monkeypatch, capsys):
    _files(tmp_path, "fastrtps_port7411", "fastrtps_port7411_el")
    real_unlink = shm.Path.unlink

    def unlink(self, *args, **kwargs):
        if self.name == "fastrtps_port7411":
            raise PermissionError(13, "Operation not permitted")
        return real_unlink(self, *args, **kwargs)

    monkeypatch.setattr(shm.Path, "unlink", unlink)
    assert shm.main([str(tmp_path)]) == 0
    assert capsys.readouterr().out == ("FastDDS shared memory: removed 1 zombie files, "
                                       "0 locks in use, 1 of other users left\n")
