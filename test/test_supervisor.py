"""The supervisor reads every node alike, by its heartbeat: a node that stops beating is hung,
and so is one that never beats (hung while it was built), after a start-up deadline."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from types import SimpleNamespace

import pytest

from monopod_bringup import supervisor


@pytest.fixture
def processes():
    procs = {role: subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
             for role in ("simulator", "viz", "recorder")}
    yield procs
    for proc in procs.values():
        proc.kill()
        proc.wait()


def _graph(procs):
    return SimpleNamespace(processes=procs, names={"simulator": "monopod_driver",
                                                   "viz": "monopod_viz",
                                                   "recorder": "monopod_recorder"})


@pytest.mark.parametrize("role, name", [("viz", "monopod_viz"), ("recorder", "monopod_recorder")])
def test_a_node_that_never_beats_is_hung_after_the_start_up_deadline(tmp_path, processes, role,
                                                                   name):
    for node in _graph(processes).names.values():
        if node != name:
            (tmp_path / node).touch()            # the others beat
    watch = supervisor.Supervisor(_graph(processes), tmp_path, hang_timeout_s=30.0,
                                  startup_timeout_s=1.0)
    assert watch._problem(role) is None           # within the deadline: still starting
    time.sleep(1.2)
    problem = watch.watch(timeout_s=5.0)
    assert problem is not None and problem.startswith(f"{name} ({role}) hung: no heartbeat")


def test_a_stale_heartbeat_is_named_by_the_graph_node_name(tmp_path, processes):
    for node in _graph(processes).names.values():
        (tmp_path / node).touch()
    old = time.time() - 20.0
    os.utime(tmp_path / "monopod_driver", (old, old))
    watch = supervisor.Supervisor(_graph(processes), tmp_path, hang_timeout_s=10.0)
    problem = watch.watch(timeout_s=5.0)
    assert problem == "monopod_driver (simulator) hung: no heartbeat for 20 s"
