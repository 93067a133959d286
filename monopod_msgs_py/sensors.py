"""The sensor model of the contract: rate, noise, biases and resolutions of the robot's sensors.

One source of truth for both sides: the simulator samples its sensors with these values and
the controller's estimator weights the measurements with them (its configuration defaults to
:data:`NOMINAL`). A hardware driver publishes its own robot's values here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from monopod_msgs_py.ranges import bounded, check


@dataclass(frozen=True)
class SensorNoise:
    """Sensor model: noise standard deviations, biases and resolutions (all SI).

    Attributes
    ----------
    rate_hz : float
        Sensor tick rate [Hz].
    force_std_N : float
        Foot force noise per axis and sample [N].
    leg_angle_resolution_rad, leg_length_resolution_m : float
        Encoder quantisation steps (0 = exact).
    leg_angle_rate_std, leg_length_rate_std : float
        Noise of the encoder rate channels [rad/s], [m/s].
    accel_std_mps2 : float
        Accelerometer noise per axis and sample [m/s^2].
    accel_bias_max_mps2 : float
        Bound of the constant accelerometer bias per axis [m/s^2].
    gyro_std_radps, gyro_bias_max_radps : float
        Gyro noise and bias bound [rad/s].
    """

    # Rates from 10 Hz (the controller needs several samples per stance) to 100 kHz.
    rate_hz: float = bounded(1000.0, 10.0, 1e5, unit="Hz")
    force_std_N: float = bounded(0.2, 0.0, 100.0, unit="N")
    leg_angle_resolution_rad: float = bounded(2.0 * math.pi / 2**14, 0.0, 0.1, unit="rad")
    leg_length_resolution_m: float = bounded(1e-5, 0.0, 0.01, unit="m")
    leg_angle_rate_std: float = bounded(0.01, 0.0, 100.0, unit="rad/s")
    leg_length_rate_std: float = bounded(0.001, 0.0, 10.0, unit="m/s")
    accel_std_mps2: float = bounded(0.05, 0.0, 100.0, unit="m/s^2")
    accel_bias_max_mps2: float = bounded(0.02, 0.0, 100.0, unit="m/s^2")
    gyro_std_radps: float = bounded(0.005, 0.0, 100.0, unit="rad/s")
    gyro_bias_max_radps: float = bounded(0.001, 0.0, 100.0, unit="rad/s")

    def __post_init__(self) -> None:
        check(self)

    @classmethod
    def noiseless(cls, rate_hz: float = 1000.0) -> "SensorNoise":
        """Perfect sensors at ``rate_hz``."""
        return cls(rate_hz, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


NOMINAL = SensorNoise()
"""The robot's sensors as specified (the defaults of the simulator and of the estimator)."""
