"""The common main of every node (``monopod_msgs_py.node_main.run_node``): bad input is what goes
wrong while a node is built (one line, exit 2); a failure while it runs is a node failure (a
traceback in its log, exit ``EXIT_NODE_FAILED``), never exit 2; every node it runs beats its
heartbeat and publishes ``/diagnostics``."""
from __future__ import annotations

import itertools
import os
import subprocess
import sys
import textwrap

import pytest

from monopod_bringup import launch
from monopod_msgs_py.node_main import EXIT_BAD_PARAMETERS, EXIT_NODE_FAILED

_BASE = int(os.environ.get("MONOPOD_GRAPH_DOMAIN_BASE", "40"))
_DOMAINS = itertools.cycle(range(_BASE + 25, _BASE + 30))

NODE = textwrap.dedent('''
    import sys
    from rclpy.node import Node
    from monopod_msgs_py.diagnostics import Level, Status
    from monopod_msgs_py.node_main import run_node, spin_until
    from monopod_msgs_py.node_params import declare

    class Probe(Node):
        def __init__(self):
            super().__init__("probe")
            self.when = declare(self, "fail", "never", "never, build or run", str)
            if self.when == "build":
                raise ValueError("parameter fail: bad at build")
            self.beats = 0

        def diagnostics(self):
            self.beats += 1
            return [Status("probe: health", Level.OK, "fine")]

    def body(node, executor):
        # runs long enough for a diagnostics message, then fails with a ValueError
        published = spin_until(executor, lambda: node.beats >= 1, 20.0)
        if node.when == "run":
            raise ValueError("a bug while running")
        return 0 if published else 5

    sys.exit(run_node(Probe, label="probe", args=sys.argv, body=body, executor="events"))
''')


def _probe(tmp_path, fail: str) -> subprocess.CompletedProcess:
    env = launch.graph_env(next(_DOMAINS), tmp_path, heartbeat_dir=tmp_path / "beat")
    (tmp_path / "beat").mkdir(exist_ok=True)
    return subprocess.run([sys.executable, "-c", NODE, "--ros-args", "-p", f"fail:={fail}"],
                          env=env, capture_output=True, text=True, timeout=120)


def test_bad_input_while_building_is_one_line_exit_2(tmp_path):
    result = _probe(tmp_path, "build")
    assert result.returncode == EXIT_BAD_PARAMETERS, result.stderr
    assert result.stderr.strip().splitlines() == ["probe: parameter fail: bad at build"]


def test_a_value_error_while_running_is_a_node_failure_with_a_traceback(tmp_path):
    result = _probe(tmp_path, "run")
    assert result.returncode == EXIT_NODE_FAILED != EXIT_BAD_PARAMETERS, result.stderr
    assert "Traceback" in result.stderr and "ValueError: a bug while running" in result.stderr
    # in the node's ROS log file too
    logs = "".join(p.read_text() for p in tmp_path.rglob("*.log"))
    assert "ValueError: a bug while running" in logs
    assert (tmp_path / "beat" / "probe").is_file()      # it beat its heartbeat


def test_every_node_publishes_diagnostics_through_the_common_main(tmp_path):
    result = _probe(tmp_path, "never")
    assert result.returncode == 0, result.stderr
    # the body waited for node.diagnostics() to be called by the common 1 Hz publisher
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize("module", [launch.VIZ_MODULE, launch.RECORD_MODULE, launch.SIM_MODULE,
                                    launch.CONTROL_MODULE, launch.DRIVER_MODULE])
def test_every_node_module_enters_the_common_main(module):
    import importlib
    import inspect
    source = inspect.getsource(importlib.import_module(module))
    assert "run_node(" in source and "rclpy.init(" not in source, module
    assert "DiagnosticArray" not in source, module      # /diagnostics: node_main's only


def test_throttled_log_sums_events_between_lines(monkeypatch):
    """Lost ticks are logged at most once a second per key, summed (a log line costs ~1 ms;
    one per lost tick made a loaded recorder lose more)."""
    from monopod_msgs_py import diagnostics
    now = [100.0]
    monkeypatch.setattr(diagnostics.time, "monotonic", lambda: now[0])
    lines: list[str] = []
    log = diagnostics.ThrottledLog(lines.append, period_s=1.0)
    log.event("/imu", 3, lambda n: f"imu {n}")           # the first at once
    for _ in range(5):
        now[0] += 0.1
        log.event("/imu", 2, lambda n: f"imu {n}")
    log.event("/force", 1, lambda n: f"force {n}")       # another key: its own period
    now[0] += 0.6
    log.event("/imu", 1, lambda n: f"imu {n}")           # 1.1 s after the first line
    assert lines == ["imu 3", "force 1", "imu 11"]


def test_a_heartbeat_whose_file_was_removed_makes_it_again(tmp_path):
    """The heartbeat never fails a node: a launch's output directory deleted mid-run once
    killed every node with a FileNotFoundError traceback from the heartbeat timer."""
    from monopod_msgs_py.node_main import _beat
    path = tmp_path / "out" / "log" / "heartbeat" / "monopod_sim"
    _beat(path)
    assert path.is_file()
    os.utime(path, (0, 0))
    _beat(path)
    assert path.stat().st_mtime > 0
