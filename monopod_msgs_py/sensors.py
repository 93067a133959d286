"""The sensor model of the contract: rate, noise, biases and resolutions of the robot's sensors.

One source of truth for both sides: the simulator samples its sensors with these values and
the controller's estimator weights the measurements with them (its configuration defaults to
:data:`NOMINAL`). A hardware driver publishes its own robot's values here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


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

    rate_hz: float = 1000.0
    force_std_N: float = 0.2
    leg_angle_resolution_rad: float = 2.0 * math.pi / 2**14
    leg_length_resolution_m: float = 1e-5
    leg_angle_rate_std: float = 0.01
    leg_length_rate_std: float = 0.001
    accel_std_mps2: float = 0.05
    accel_bias_max_mps2: float = 0.02
    gyro_std_radps: float = 0.005
    gyro_bias_max_radps: float = 0.001

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ValueError(f"sensors.rate_hz must be > 0, got {self.rate_hz!r}")
        for name, value in self.__dict__.items():
            if value < 0:
                raise ValueError(f"sensors.{name} must be >= 0, got {value!r}")

    @classmethod
    def noiseless(cls, rate_hz: float = 1000.0) -> "SensorNoise":
        """Perfect sensors at ``rate_hz``."""
        return cls(rate_hz, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


NOMINAL = SensorNoise()
"""The robot's sensors as specified (the defaults of the simulator and of the estimator)."""
