"""Stopping the node processes a test started."""
from __future__ import annotations

import signal
import subprocess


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
