"""Python API of the simulated robot: step the plant under any policy.

Example
-------
>>> from monopod_sim.plant import Plant, InitialState
>>> from monopod_sim.params import PlantParams, SOIL_PRESETS
>>> from monopod_sim import terrain
>>> plant = Plant(PlantParams(gravity_mps2=3.711), terrain.flat(SOIL_PRESETS["stiff"]),
...               InitialState(height_m=0.32, speed_mps=0.6), seed=0)
>>> plant.set_command(0.08, -1.4)          # gamma_td [rad], tau_s [N m] for stride 1
>>> seg = plant.advance(n_ticks=2000)      # until 2 s or the first liftoff tick
>>> seg.status, seg.sensors.shape[1]
('decision', 10)

:meth:`Plant.advance` stops at every *decision tick* (the liftoff tick of the contact rule)
so that a controller can set the next stride's command; the same plant runs inside the ROS
simulator node and the headless runner.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from monopod_msgs_py.ranges import bounded, check
from monopod_msgs_py.samples import N_SENSOR_FIELDS
from monopod_sim import engine
from monopod_sim.dynamics import (H_CPHI, H_LAMR, H_SLIPDIR, N_H, N_S, S_VX, S_VXF, S_VY,
                                  S_VYF, S_X, S_XF, S_Y, S_YF, mechanical_energy)
from monopod_sim.params import PlantParams
from monopod_sim.terrain import Terrain

STATUS_NAMES = {engine.ST_DONE: "done", engine.ST_DECISION: "decision", engine.ST_FALL: "fall",
                engine.ST_STUCK: "stuck", engine.ST_OFF_TERRAIN: "off_terrain",
                engine.ST_NUMERIC: "numeric_failure",
                engine.ST_EVENT_OVERFLOW: "contact_chatter"}
NOISE_BLOCK_TICKS = 4096
CHATTER_TICKS_PER_EVENT = 4
INITIAL_STEP_S = 1e-4


@dataclass(frozen=True)
class InitialState:
    """Release state: body at ``height_m`` above the ground under it, moving at ``speed_mps``.

    The leg is at rest length and ``leg_angle_rad``, moving rigidly with the body.
    """

    height_m: float = bounded(0.32, 0.0, 100.0, lo_open=True, unit="m")
    speed_mps: float = bounded(0.6, -10.0, 10.0, unit="m/s")
    x_m: float = bounded(0.0, -1e4, 1e4, unit="m")
    vertical_speed_mps: float = bounded(0.0, -10.0, 10.0, unit="m/s")
    leg_angle_rad: float = bounded(0.0, -1.5, 1.5, unit="rad")

    def __post_init__(self) -> None:
        check(self)


@dataclass(frozen=True)
class BodyState:
    """Position [m] and velocity [m/s] of the main body (world frame, x forward, y up)."""

    x: float
    y: float
    vx: float
    vy: float


@dataclass
class Segment:
    """What one :meth:`Plant.advance` produced.

    Attributes
    ----------
    status : str
        ``done``, ``decision`` (a liftoff tick: set the next command), or why the run failed
        (``fall``, ``stuck``, ``off_terrain``, ``numeric_failure``).
    sensors : numpy.ndarray
        ``(n, 10)`` sensor ticks (monopod_msgs_py.samples.SENSOR_FIELDS).
    truth : numpy.ndarray
        ``(n, 24)`` ground truth at the same ticks (columns engine.TRUTH_FIELDS).
    events : numpy.ndarray
        ``(m, 15)`` located hybrid events (columns engine.EVENT_FIELDS; engine.EV_* codes).
    """

    status: str
    sensors: np.ndarray
    truth: np.ndarray
    events: np.ndarray


class Plant:
    """The monopod on its terrain, with its sensors and embedded motor driver."""

    def __init__(self, params: PlantParams, terrain: Terrain, initial: InitialState,
                 seed: int = 0) -> None:
        self.params = params
        self.terrain = terrain
        self.seed = int(seed)
        self._p = params.vector()
        self._s = np.zeros(N_S)
        self._h = np.zeros(N_H)
        self._h[H_CPHI] = 1.0
        self._h[H_LAMR] = 1.0
        self._h[H_SLIPDIR] = 1.0
        self._c = np.zeros(engine.N_C, dtype=np.int64)
        self._row = np.zeros(N_SENSOR_FIELDS)
        self._cmd = np.zeros(2)
        self._dt_try = np.array([INITIAL_STEP_S])
        self._noise_cache: dict[int, np.ndarray] = {}
        sens = params.sensors
        self._noiseless = not any((sens.force_std_N, sens.leg_angle_rate_std,
                                   sens.leg_length_rate_std, sens.accel_std_mps2,
                                   sens.gyro_std_radps))
        self._set_initial(initial)
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(0,)))
        self._bias = rng.uniform(-1.0, 1.0, 3) * np.array(
            [sens.accel_bias_max_mps2, sens.accel_bias_max_mps2, sens.gyro_bias_max_radps])

    def _set_initial(self, ini: InitialState) -> None:
        length = self.params.robot.leg_rest_length_m
        ground = float(self.terrain.height(ini.x_m))
        s = self._s
        s[S_X], s[S_Y] = ini.x_m, ground + ini.height_m
        s[S_XF] = ini.x_m + length * np.sin(ini.leg_angle_rad)
        s[S_YF] = s[S_Y] - length * np.cos(ini.leg_angle_rad)
        s[S_VX] = s[S_VXF] = ini.speed_mps
        s[S_VY] = s[S_VYF] = ini.vertical_speed_mps
        if s[S_YF] <= float(self.terrain.height(s[S_XF])):
            raise ValueError(f"initial state puts the foot in the ground: height_m="
                             f"{ini.height_m} must exceed the leg length {length} m")
        self.initial_energy_J = float(mechanical_energy(s, self._p))

    # --- commands and state -------------------------------------------------------------
    def set_command(self, touchdown_angle_rad: float, stance_torque_Nm: float) -> None:
        """Command the driver: flight servo target and constant stance torque."""
        self._cmd[0] = touchdown_angle_rad
        self._cmd[1] = stance_torque_Nm

    @property
    def command(self) -> tuple[float, float]:
        """Current (gamma_td [rad], tau_s [N m])."""
        return float(self._cmd[0]), float(self._cmd[1])

    @property
    def tick(self) -> int:
        """Index of the current sensor tick."""
        return int(self._c[engine.C_TICK])

    @property
    def t(self) -> float:
        """Simulated time of the current tick [s]."""
        return float(engine.tick_time(self.tick, self._p))

    @property
    def stride(self) -> int:
        """Liftoffs detected so far by the contact rule."""
        return int(self._c[engine.C_STRIDE])

    @property
    def state(self) -> np.ndarray:
        """Copy of the continuous state (dynamics.S_* slots)."""
        return self._s.copy()

    @property
    def body(self) -> BodyState:
        """The main body's current position and velocity."""
        s = self._s
        return BodyState(float(s[S_X]), float(s[S_Y]), float(s[S_VX]), float(s[S_VY]))

    @property
    def hybrid(self) -> np.ndarray:
        """Copy of the hybrid state (dynamics.H_* slots)."""
        return self._h.copy()

    @property
    def energy_J(self) -> float:
        """Current mechanical energy [J]."""
        return float(mechanical_energy(self._s, self._p))

    # --- stepping ----------------------------------------------------------------------
    def _noise_block(self, block: int) -> np.ndarray:
        """Standard-normal draws of ticks [block*B, (block+1)*B): reproducible per seed
        whatever the chunking of the calls."""
        if block not in self._noise_cache:
            if self._noiseless:
                draws = np.zeros((NOISE_BLOCK_TICKS, engine.N_Z))
            else:
                rng = np.random.default_rng(
                    np.random.SeedSequence(self.seed, spawn_key=(1, block)))
                draws = rng.standard_normal((NOISE_BLOCK_TICKS, engine.N_Z))
            self._noise_cache = {block: draws}
        return self._noise_cache[block]

    def advance(self, n_ticks: int, stop_on_decision: bool = True,
                sensors_out: np.ndarray | None = None,
                truth_out: np.ndarray | None = None) -> Segment:
        """Simulate up to ``n_ticks`` new sensor ticks (see :class:`Segment`).

        ``sensors_out`` and ``truth_out``, C-contiguous float64 arrays of at least
        ``n_ticks`` rows, receive the ticks in place (the segment's arrays are views of them):
        a caller that keeps the logs in buffers of its own spares a copy and fresh pages per
        call. By default each call allocates its own.
        """
        n_ticks = int(n_ticks)
        if n_ticks < 0:
            raise ValueError(f"n_ticks must be >= 0, got {n_ticks}")
        sensors = _output(sensors_out, n_ticks, N_SENSOR_FIELDS, "sensors_out")
        truth = _output(truth_out, n_ticks, engine.N_TRUTH, "truth_out")
        event_parts = []
        done, status = 0, engine.ST_DONE
        while done < n_ticks and status == engine.ST_DONE:
            block, offset = divmod(self.tick + int(self._c[engine.C_SAMPLED]),
                                   NOISE_BLOCK_TICKS)
            chunk = min(n_ticks - done, NOISE_BLOCK_TICKS - offset)
            # The event log of a chunk is bounded: a contact that needs more than one
            # hybrid event per CHATTER_TICKS_PER_EVENT ticks over a whole chunk is chattering
            # (hundreds of 0.4 ms contacts), and the run ends as "contact_chatter".
            events = np.empty((64 + chunk // CHATTER_TICKS_PER_EVENT, engine.N_EV_COLS))
            status = engine.advance(
                self._s, self._h, self._c, self._row, self._cmd, self._p,
                self.terrain.table, self.terrain.x0_m, self.terrain.dx_m, self.terrain.memory,
                self._noise_block(block)[offset:offset + chunk], self._bias, chunk,
                stop_on_decision, self._dt_try, sensors[done:done + chunk],
                truth[done:done + chunk], events)
            done += int(self._c[engine.C_N_SENS])
            event_parts.append(events[:int(self._c[engine.C_N_EV])])
        return Segment(STATUS_NAMES[status], sensors[:done], truth[:done],
                       np.concatenate(event_parts) if event_parts
                       else np.empty((0, engine.N_EV_COLS)))


def _output(buffer: np.ndarray | None, n_rows: int, n_cols: int, name: str) -> np.ndarray:
    """``buffer`` checked as an output of ``n_rows`` x ``n_cols`` float64, or a new one."""
    if buffer is None:
        return np.empty((n_rows, n_cols))
    if (buffer.dtype != np.float64 or buffer.ndim != 2 or buffer.shape[0] < n_rows
            or buffer.shape[1] != n_cols or not buffer.flags.c_contiguous):
        raise ValueError(f"{name} must be a C-contiguous float64 array of >= {n_rows} rows "
                         f"and {n_cols} columns, got {buffer.dtype} {buffer.shape}")
    return buffer
