"""Stopping the node processes a test started."""
from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path
from typing import Callable


def stop(proc: subprocess.Popen, timeout_s: float) -> int:
    """Ctrl-C ``proc`` if it still runs, kill it after ``timeout_s``; its exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


SIMULATOR_RUNNING = "[monopod_sim]: running "
"""The simulator node's log line once its run starts (after the handshake). Not just
``running``: the controller's "no sensor messages ... (is the simulator or hardware driver
running?)" warning, logged while the simulator is still loading, contains that word too."""


def wait_for_log(log: Path, text: str, timeout_s: float,
                 alive: Callable[[], bool] = lambda: True) -> None:
    """Return once ``text`` is in the file ``log``; fail the test (showing the log) when
    ``timeout_s`` passes or ``alive()`` turns False first."""
    deadline = time.monotonic() + timeout_s
    while text not in log.read_text():
        assert alive() and time.monotonic() < deadline, log.read_text()
        time.sleep(0.1)
