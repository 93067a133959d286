"""Run metrics (monopod_bringup.metrics): actuator work and the cost of transport (eq 25)."""
import numpy as np
import pytest

from monopod_bringup.metrics import actuator_work, cost_of_transport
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
