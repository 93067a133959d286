"""Throughput of the body-state estimator in batch mode (target >= 1 M ticks/s).

Feeds a synthetic hopping-like tick stream (alternating flight and stance, simulator noise) in
one batch and prints ticks per second; also the one-tick-per-call rate of the ROS node's use.
"""
from __future__ import annotations

import math
import time

import numpy as np

from monopod_control.estimator import BodyEstimator
from monopod_msgs_py.contact_rule import ContactThresholds
from monopod_msgs_py.robot import RobotParams
from monopod_msgs_py.samples import COL, N_SENSOR_FIELDS, StateEstimate

N_TICKS = 1_000_000
N_SINGLE = 20_000
STRIDE_TICKS, STANCE_TICKS = 210, 80      # Earth-like stride at 1 kHz
RATE_HZ = 1000.0


def synthetic_ticks(n: int, seed: int = 0) -> np.ndarray:
    """Sensor ticks with stance force pulses and a swinging leg (not a physical trajectory:
    throughput only depends on the branch mix)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE_HZ
    phase = np.arange(n) % STRIDE_TICKS
    stance = phase < STANCE_TICKS
    ticks = np.zeros((n, N_SENSOR_FIELDS))
    ticks[:, COL["t"]] = t
    pulse = np.sin(math.pi * phase / STANCE_TICKS)
    ticks[:, COL["force_axial"]] = (np.where(stance, 180.0 * pulse, 0.0)
                                    + 0.2 * rng.standard_normal(n))
    ticks[:, COL["force_lateral"]] = np.where(stance, -6.0, 0.0) + 0.2 * rng.standard_normal(n)
    ticks[:, COL["leg_angle"]] = 0.09 * np.cos(2 * math.pi * phase / STRIDE_TICKS)
    ticks[:, COL["leg_length"]] = 0.3 - np.where(stance, 0.015 * pulse, 0.0)
    ticks[:, COL["leg_angle_rate"]] = 0.01 * rng.standard_normal(n)
    ticks[:, COL["leg_length_rate"]] = 0.001 * rng.standard_normal(n)
    ticks[:, COL["accel_x"]] = 0.05 * rng.standard_normal(n)
    ticks[:, COL["accel_z"]] = 9.81 + np.where(stance, 30.0 * pulse, -9.81)
    return ticks


def main() -> None:
    robot = RobotParams()
    initial = StateEstimate(0.0, 0.0, 0.32, 0.6, 0.0, False)
    ticks = synthetic_ticks(N_TICKS)
    warm = BodyEstimator(robot, 9.81, ContactThresholds(), initial)
    warm.update(ticks[:1000])                       # JIT compile / cache load
    est = BodyEstimator(robot, 9.81, ContactThresholds(), initial)
    t0 = time.perf_counter()
    est.update(ticks)
    batch_rate = N_TICKS / (time.perf_counter() - t0)
    est = BodyEstimator(robot, 9.81, ContactThresholds(), initial)
    t0 = time.perf_counter()
    for i in range(N_SINGLE):
        est.update(ticks[i:i + 1])
    single_rate = N_SINGLE / (time.perf_counter() - t0)
    print(f"estimator batch : {batch_rate / 1e6:.2f} M ticks/s ({N_TICKS} ticks)")
    print(f"estimator single: {single_rate / 1e3:.1f} k ticks/s (one tick per call)")


if __name__ == "__main__":
    main()
