"""Time of one x-MP stride decision at release (target < 1 ms), min / median / max.

The decision runs once a stride at the liftoff tick, inside the controller's tick: its time is
the command latency the controller adds. Timed here rather than in a test, since a loaded
machine slows it by any factor.
"""
from __future__ import annotations

import statistics
import time

import numpy as np

from monopod_control.decision import GroundPoint, StrideContext, Targets
from monopod_control.xmp import XmpConfig, XmpPolicy
from monopod_msgs_py.robot import RobotParams

N_DECISIONS = 200
TARGET_S = 1e-3


def release_context(robot: RobotParams) -> StrideContext:
    """Stride 1 at the Table-2 release state (0.32 m, 0.6 m/s)."""
    body = np.array([0.0, 0.32, 0.6, 0.0])
    foot = body - np.array([0.0, robot.leg_rest_length_m, 0.0, 0.0])
    return StrideContext(1, 0.0, body, foot, Targets(0.6, 0.32), (), GroundPoint(0.0, 0.0), None)


def main() -> None:
    robot = RobotParams()
    policy = XmpPolicy(XmpConfig(), robot, 3.711)
    context = release_context(robot)
    policy.decide(context)                          # compile / warm the kernels
    times = []
    for _ in range(N_DECISIONS):
        t0 = time.perf_counter()
        policy.decide(context)
        times.append(time.perf_counter() - t0)
    med = statistics.median(times)
    print(f"x-MP decision at release (Mars, {N_DECISIONS} calls): min {min(times) * 1e3:.3f} / "
          f"median {med * 1e3:.3f} / max {max(times) * 1e3:.3f} ms  (target < "
          f"{TARGET_S * 1e3:g} ms: {'met' if med < TARGET_S else 'NOT met'})")


if __name__ == "__main__":
    main()
