"""Run metrics (monopod_bringup.metrics): actuator work and the cost of transport (eq 25)."""
import numpy as np
import pytest

from monopod_bringup.metrics import (actuator_work, cost_of_transport, mark_segments,
                                     segment_tracking)
from monopod_msgs_py.robot import RobotParams

ROBOT = RobotParams()


def test_metrics_eq25():
    t = np.linspace(0.0, 1.0, 1001)
    torque, rate = np.ones_like(t), np.where(t < 0.5, 1.0, -1.0)
    w = actuator_work(t, torque, rate)
    assert w["abs"] == pytest.approx(1.0, abs=2e-3)
    assert w["positive"] == pytest.approx(0.5, abs=2e-3)
    assert w["net"] == pytest.approx(0.0, abs=2e-3)
    assert cost_of_transport(4.5 * 9.81, ROBOT, 9.81, 2.0) == pytest.approx(0.5)


def _rows(commands):
    """Stride rows under the given per-stride (speed, clearance) commands: apex speed error
    1.0 on the first stride after every change, 0.01 otherwise."""
    rows = []
    for i, (v, c) in enumerate(commands):
        step = i == 0 or commands[i - 1] != (v, c)
        rows.append({"stride": i + 1, "t_touchdown": 0.3 * i, "speed_command": v,
                     "clearance_command": c, "speed_effective": v, "clearance_effective": c,
                     "apex_forward_speed": v + (1.0 if step else 0.01),
                     "apex_clearance": c})
    mark_segments(rows)
    return rows


def test_tracking_is_per_command_segment_after_its_own_settling_strides():
    rows = _rows([(0.6, 0.32)] * 20 + [(1.2, 0.32)] * 12 + [(1.2, 0.36)] * 5)
    assert [r["segment"] for r in rows] == [0] * 20 + [1] * 12 + [2] * 5
    assert [r["settling"] for r in rows] == ([1] * 10 + [0] * 10 + [1] * 8 + [0] * 4
                                             + [1] * 5)
    track = segment_tracking(rows)
    first, second, third = track["segments"]
    assert (first["first_stride"], first["settled_strides"]) == (1, 10)
    assert (second["first_stride"], second["speed_command"]) == (21, 1.2)
    assert second["vs_commanded"]["max_abs_speed_error_mps"] == pytest.approx(0.01)
    assert third["settled_strides"] == 0 and third["vs_commanded"] is None
    # the step transient (error 1.0) is in no segment's figure; the worst is over segments
    assert track["vs_commanded"]["max_abs_speed_error_mps"] == pytest.approx(0.01)


def test_tracking_worst_segment_is_reported():
    rows = _rows([(0.6, 0.32)] * 12 + [(0.3, 0.32)] * 10)
    rows[-1]["apex_forward_speed"] = 0.3 + 0.2
    track = segment_tracking(rows)
    assert track["vs_commanded"]["max_abs_speed_error_mps"] == pytest.approx(0.2)
    assert track["segments"][0]["vs_commanded"]["max_abs_speed_error_mps"] == \
        pytest.approx(0.01)
