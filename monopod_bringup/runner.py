"""Headless runner: the plant and the controller coupled in one process.

The same controller object the ROS controller node wraps is fed the plant's sensor ticks in
batches that end at each decision tick (docs/architecture.md), so the command sequence equals
the lockstep node graph's. Plant and controller come from the scenario through
:mod:`monopod_bringup.setups`. This is also the engine of sweeps and experiments.
"""
from __future__ import annotations

import json
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from monopod_bringup.metrics import footprint_truth, soil_map_table, stride_table, summarize
from monopod_bringup.setups import build_plant, controller_setup, open_loop_command
from monopod_control.controller import Controller, make_controller
from monopod_control.estimator import OUTPUT_FIELDS, BodyEstimator
from monopod_control.soil_map import SoilMapper, SoilModel
from monopod_control.params import TargetSchedule
from monopod_msgs_py.files import atomic_write
from monopod_msgs_py.samples import SENSOR_FIELDS, StrideCommand
from monopod_sim import engine
from monopod_sim.scenario import Scenario

MAX_SEGMENT_TICKS = 2048
# A closed-loop run whose mean forward speed over the last STALL_WINDOW_S falls below
# STALL_SPEED_FRACTION of the lowest target speed it followed in that window has stalled: it
# is shuffling in place (620 contacts at 0.07 m/s in one soft-Moon run) and ends as a failure,
# wherever it is (past a campaign's success line too). The target is the one the policy aims
# at: the command within the gait limits, ramped by at most 0.1 m/s per stride. Against the
# command itself, a clamped 4 m/s on Mars (2.31 effective) and a feasible 0.3 -> 2.1 m/s step
# on the Moon both ended as "stalled" while the robot was still accelerating on its ramp.
STALL_WINDOW_S = 5.0
STALL_SPEED_FRACTION = 0.5


@dataclass
class RunResult:
    """Everything a run produced.

    Attributes
    ----------
    scenario : Scenario
        What was run.
    status : str
        ``completed``, ``stalled`` (see ``STALL_WINDOW_S``) or the plant's failure
        (``fall``, ``stuck``, ``off_terrain``, ``contact_chatter``, ...).
    truth, sensors, events : numpy.ndarray
        Ground truth and sensor ticks (same rows), and the located hybrid events.
    estimate : numpy.ndarray
        The controller's state estimate at the same rows (:data:`ESTIMATE_FIELDS`; empty for
        open loop or a prebuilt controller).
    commands : list of StrideCommand
        Every command in force, stride 1 first.
    controller_log : list of dict
        The controller's per-stride records (empty for open loop).
    strides : list of dict
        Per-stride table (:func:`monopod_bringup.metrics.stride_table`).
    summary : dict
        Totals and tracking figures (:func:`monopod_bringup.metrics.summarize`).
    infeasible : list of dict
        Target changes clamped to the gait limits (commanded and effective targets).
    soil_map : list of dict
        One row per footprint: the soil the controller side estimated from its sensors
        (:mod:`monopod_control.soil_map`) beside the truth of the terrain
        (:func:`monopod_bringup.metrics.footprint_truth`); empty when the run has no
        estimate.
    wall_s : float
        Wall-clock time of the simulation loop.
    cpu_s : float
        CPU time of this thread in the simulation loop (what the loop costs when the
        machine is shared; not in the summary).
    """

    scenario: Scenario
    status: str
    truth: np.ndarray
    sensors: np.ndarray
    events: np.ndarray
    commands: list[StrideCommand]
    estimate: np.ndarray = field(default_factory=lambda: np.empty((0, len(ESTIMATE_FIELDS))))
    controller_log: list[dict] = field(default_factory=list)
    strides: list[dict] = field(default_factory=list)
    summary: dict = field(default_factory=dict)
    infeasible: list[dict] = field(default_factory=list)
    soil_map: list[dict] = field(default_factory=list)
    wall_s: float = 0.0
    cpu_s: float = 0.0

    def write(self, out_dir: str | Path, trajectory_format: str = "npz") -> Path:
        """Write trajectory (npz or csv), strides.csv, soil_map.csv (closed loop),
        summary.json and scenario.yaml.

        Each file is complete or absent (:func:`monopod_msgs_py.files.atomic_write`): a full
        disk raises OSError (``files.is_disk_full``) and leaves no half-written file.
        """
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        if trajectory_format == "npz":
            with atomic_write(out / "trajectory.npz", "wb") as f:
                np.savez_compressed(f, truth=self.truth, sensors=self.sensors,
                                    events=self.events, estimate=self.estimate,
                                    truth_fields=np.array(engine.TRUTH_FIELDS),
                                    sensor_fields=np.array(SENSOR_FIELDS),
                                    estimate_fields=np.array(ESTIMATE_FIELDS))
        elif trajectory_format == "csv":
            table, names = self.truth, list(engine.TRUTH_FIELDS)
            if self.estimate.shape[0] == self.truth.shape[0]:
                table, names = np.hstack((table, self.estimate)), names + list(ESTIMATE_FIELDS)
            with atomic_write(out / "trajectory.csv") as f:
                np.savetxt(f, table, delimiter=",", header=",".join(names), comments="")
        else:
            raise ValueError(f"trajectory format must be npz or csv, got {trajectory_format!r}")
        write_csv(out / "strides.csv", self.strides)
        if self.soil_map:
            write_csv(out / "soil_map.csv", self.soil_map)
        with atomic_write(out / "summary.json") as f:
            f.write(json.dumps(self.summary, indent=2) + "\n")
        with atomic_write(out / "scenario.yaml") as f:
            f.write(self.scenario.to_yaml())
        return out


def write_csv(path: Path, rows: list[dict]) -> None:
    """Rows of dicts with the same keys as CSV (header from the first row); complete or
    absent (:func:`monopod_msgs_py.files.atomic_write`)."""
    if not rows:
        with atomic_write(path):
            pass
        return
    keys = list(rows[0])
    lines = [",".join(keys)]
    lines += [",".join("" if r.get(k) is None else repr(float(r[k])) if isinstance(
        r.get(k), (float, np.floating)) else str(r.get(k)) for k in keys) for r in rows]
    with atomic_write(path) as f:
        f.write("\n".join(lines) + "\n")


def as_received(sensors: np.ndarray) -> np.ndarray:
    """Sensor ticks as a controller receives them over ROS: times rounded to the nanosecond
    stamp (``monopod_msgs_py.convert.seconds_to_ns``, ties to even, then ``ns / 1e9``).

    The plant dates tick k as ``k / rate``; when the period is not a whole number of
    nanoseconds that is not the double the stamp decodes to, so feeding the controller the
    decoded times keeps headless and ROS lockstep bit-identical at any rate.
    """
    out = sensors.copy()
    out[:, 0] = np.round(sensors[:, 0] * 1e9) / 1e9
    return out


def stamps_are_exact(rate_hz: float, n_ticks: int) -> bool:
    """Whether :func:`as_received` leaves the times ``k / rate_hz`` of ticks ``k < n_ticks``
    unchanged, so the runner can hand the controller the plant's ticks without a copy.

    True when the period is a whole number P of nanoseconds (1 kHz: 10^6) and k P < 2^51:
    then ``k / rate * 1e9`` is within far less than 0.5 of the integer k P, which rounds
    back to it exactly, and ``k P / 1e9`` and ``k / rate`` are the same real number,
    correctly rounded to the same double.
    """
    period_ns = round(1e9 / rate_hz)
    return (period_ns > 0 and period_ns * rate_hz == 1e9 and 1e9 / period_ns == rate_hz
            and n_ticks * period_ns < 2 ** 51)


TRUTH_T, TRUTH_X = engine.TRUTH_COL["t"], engine.TRUTH_COL["x"]
# The controller's estimate beside the truth in the run's outputs: body and foot position and
# velocity (world frame) and the contact flag, as the estimator gives them (est_ + its names).
ESTIMATE_FIELDS: tuple[str, ...] = tuple(f"est_{name}" for name in OUTPUT_FIELDS)


class EstimateTap:
    """The controller's estimator, keeping the output of its last batch (``last``) so the run
    can log the estimate without a second estimator; the numerics are the estimator's own."""

    def __init__(self, estimator: BodyEstimator) -> None:
        self.estimator = estimator
        self.last = np.empty((0, len(OUTPUT_FIELDS)))

    def update(self, ticks: np.ndarray) -> np.ndarray:
        """:meth:`BodyEstimator.update`, remembered."""
        self.last = self.estimator.update(ticks)
        return self.last


class StallWatch:
    """Detects a stalled run from the body's progress (see ``STALL_WINDOW_S``)."""

    def __init__(self) -> None:
        self._history: deque[tuple[float, float, float]] = deque()

    def stalled(self, x_m: float, t_s: float, target_speed_mps: float) -> bool:
        """Record the body's position at ``t_s`` and the speed target the policy follows
        then (effective and ramped: ``speed_target`` of the controller's stride log); True
        when the run has stalled."""
        history = self._history
        history.append((t_s, x_m, target_speed_mps))
        while len(history) > 1 and t_s - history[1][0] >= STALL_WINDOW_S:
            history.popleft()
        t0, x0, _ = history[0]
        if t_s - t0 < STALL_WINDOW_S:
            return False
        slowest = min(abs(v) for _, _, v in history)
        return abs(x_m - x0) / (t_s - t0) < STALL_SPEED_FRACTION * slowest


def followed_speed(ctrl: Controller) -> float:
    """The speed target the policy aimed at in its last decision: the command within the
    gait limits, ramped (``speed_target`` of the stride log; the command before any)."""
    log = ctrl.stride_log
    return float(log[-1]["speed_target"]) if log else float(ctrl.effective_targets.speed_mps)


class Recorder:
    """The run's trajectory, written into buffers sized once for the whole run.

    Keeps every ``truth_every``-th tick of the ground truth (counted from tick 0) and the
    last tick, and the sensor ticks alike unless ``sensors`` is False. One allocation per log
    instead of a list of segments concatenated at the end: the peak memory of a long run is
    one copy of what is kept, and with decimation it grows by 1/``truth_every`` of the full
    logs per simulated second. :meth:`slots` lends the plant the place of the next ticks, so a
    kept tick is written once, where it stays.
    """

    def __init__(self, n_ticks: int, truth_every: int = 1, sensors: bool = True,
                 estimate: bool = False) -> None:
        if truth_every < 1:
            raise ValueError(f"truth_every must be >= 1, got {truth_every!r}")
        self.every = int(truth_every)
        n_keep = (n_ticks - 1) // self.every + 2   # the decimated grid and the last tick
        self._truth = np.empty((n_keep, engine.N_TRUTH))
        self._estimate = np.empty((n_keep if estimate else 0, len(ESTIMATE_FIELDS)))
        self._last_estimate = None
        self._sensors = np.empty((n_keep if sensors else 0, len(SENSOR_FIELDS)))
        self._keep_sensors = sensors
        self._scratch_truth = np.empty((0, engine.N_TRUTH))
        self._scratch_sensors = np.empty((0, len(SENSOR_FIELDS)))
        self._in_place = (False, False)   # the last slots were the logs themselves
        self._n = 0            # rows kept
        self._ticks = 0        # ticks seen
        self._last_kept = True
        self._last_truth = self._last_sensors = None

    def slots(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(truth, sensors) buffers of ``n`` rows for the next ticks: the kept logs
        themselves when every tick is kept, else scratch reused from segment to segment."""
        in_place = (self.every == 1 and self._n + n <= self._truth.shape[0],
                    self.every == 1 and self._keep_sensors
                    and self._n + n <= self._sensors.shape[0])
        if in_place[0]:
            truth = self._truth[self._n:self._n + n]
        else:
            self._scratch_truth = _at_least(self._scratch_truth, n)
            truth = self._scratch_truth[:n]
        if in_place[1]:
            sensors = self._sensors[self._n:self._n + n]
        else:
            self._scratch_sensors = _at_least(self._scratch_sensors, n)
            sensors = self._scratch_sensors[:n]
        self._in_place = in_place
        return truth, sensors

    def add(self, truth: np.ndarray, sensors: np.ndarray,
            estimate: np.ndarray | None = None) -> None:
        """Append one segment (its rows are ticks ``self._ticks ...``), written into the
        buffers of the last :meth:`slots` or anywhere else, with the controller's estimate
        of the same ticks when the recorder keeps one."""
        in_place, self._in_place = self._in_place, (False, False)
        n = truth.shape[0]
        if n == 0:
            return
        if self.every == 1:
            rows = slice(None)
        else:
            first = (-self._ticks) % self.every
            rows = slice(first, n, self.every)
        kept_truth = truth[rows]
        k = kept_truth.shape[0]
        if not (in_place[0] and truth.base is self._truth):
            self._truth[self._n:self._n + k] = kept_truth
        if self._keep_sensors and not (in_place[1] and sensors.base is self._sensors):
            self._sensors[self._n:self._n + k] = sensors[rows]
        if estimate is not None and self._estimate.shape[0]:
            self._estimate[self._n:self._n + k] = estimate[rows]
            self._last_estimate = estimate[-1].copy()
        self._n += k
        self._ticks += n
        self._last_kept = (self._ticks - 1) % self.every == 0
        # copies: a scratch row is overwritten by the next segment
        self._last_truth, self._last_sensors = truth[-1].copy(), sensors[-1].copy()

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(truth, sensors, estimate) as kept, the run's last tick included."""
        n = self._n
        if not self._last_kept and self._last_truth is not None:
            self._truth[n] = self._last_truth
            if self._keep_sensors:
                self._sensors[n] = self._last_sensors
            if self._last_estimate is not None:
                self._estimate[n] = self._last_estimate
            n += 1
        sensors = self._sensors[:n] if self._keep_sensors else self._sensors
        estimate = self._estimate[:n] if self._estimate.shape[0] else self._estimate
        return self._truth[:n], sensors, estimate


def _at_least(buffer: np.ndarray, n: int) -> np.ndarray:
    """``buffer``, or a larger one of the same columns when it has fewer than ``n`` rows."""
    return buffer if buffer.shape[0] >= n else np.empty((n, buffer.shape[1]))


def run(scenario: Scenario, open_loop: tuple[float, float] | None = None,
        controller: Controller | None = None, truth_every: int = 1,
        record_sensors: bool = True, on_segment=None) -> RunResult:
    """Simulate a scenario closed-loop (or open-loop with fixed per-stride commands).

    Parameters
    ----------
    scenario : Scenario
        The run.
    open_loop : (float, float), optional
        Fixed (gamma_td [rad], tau_s [N m]) for every stride; overrides the scenario's
        controller.
    controller : Controller, optional
        A prebuilt controller (replay tests, custom policies with the facade's interface).
    truth_every : int
        Keep every n-th tick of the ground truth (and of the sensors) in the result, plus
        the last; 1 (default) keeps all. The simulation itself is unchanged; the stride table
        and summary are computed from what is kept, so with n > 1 an apex is found on the
        coarser grid (crater-mars, n = 10: apex heights within 0.08 mm of the full table,
        apex speeds equal, run totals equal; tested to 0.5 mm) and a stride's work is counted
        between kept ticks. For long runs: the result grows by 1/n of the full logs per
        simulated second.
    record_sensors : bool
        Keep the sensor ticks in the result (False: an empty array; the controller still
        sees every tick).
    on_segment : callable, optional
        ``on_segment(seg, plant, commands, ctrl)`` after each segment's commands are set
        (live views: :mod:`monopod_viz.headless_live`); it must not change the plant.
    """
    open_loop = open_loop if open_loop is not None else open_loop_command(scenario)
    plant = build_plant(scenario)
    ctrl = schedule = tap = mapper = None
    if open_loop is None:
        setup = controller_setup(scenario, plant)
        if controller is None:
            tap = EstimateTap(BodyEstimator(setup.robot, setup.gravity_mps2, setup.contact_thresholds,
                                            setup.initial, setup.controller.estimator))
            ctrl = make_controller(setup.controller, setup.robot, setup.gravity_mps2,
                                   setup.contact_thresholds, setup.initial, estimator=tap)
            mapper = SoilMapper(SoilModel.of_estimator(setup.robot, setup.gravity_mps2,
                                                       setup.controller.estimator),
                                setup.controller.min_stance_s)
        else:
            ctrl = controller
        schedule = TargetSchedule(setup)  # the controller node's rule for target changes
        first = ctrl.initial_command()
    else:
        first = StrideCommand(0.0, 1, float(open_loop[0]), float(open_loop[1]))
    commands = [first]
    plant.set_command(first.touchdown_angle, first.stance_torque)
    n_total = int(round(scenario.duration_s * scenario.sensors.rate_hz)) + 1
    recorder = Recorder(n_total, truth_every, record_sensors, estimate=tap is not None)
    exact_stamps = stamps_are_exact(scenario.sensors.rate_hz, n_total)
    parts_ev = []
    status = "completed"
    done = 0
    progress = StallWatch() if ctrl is not None else None
    wall0, cpu0 = time.perf_counter(), time.thread_time()
    while done < n_total:
        # A stride is a few hundred ticks; asking for more only allocates (and pages in)
        # output buffers that a decision leaves unused.
        horizon = min(n_total - done, MAX_SEGMENT_TICKS)
        if schedule is not None:
            for change in schedule.due(done):
                ctrl.set_targets(speed_mps=change.speed_mps, clearance_m=change.clearance_m)
            pending = next((tick for tick in schedule.ticks if tick > done), None)
            if pending is not None:
                horizon = min(horizon, pending - done)
        truth_slot, sensors_slot = recorder.slots(horizon)
        seg = plant.advance(horizon, sensors_out=sensors_slot, truth_out=truth_slot)
        done += seg.sensors.shape[0]
        parts_ev.append(seg.events)
        received = seg.sensors if exact_stamps or ctrl is None else as_received(seg.sensors)
        new = ctrl.process(received) if ctrl is not None else []
        recorder.add(seg.truth, seg.sensors, tap.last if tap is not None else None)
        if mapper is not None:
            mapper.update(received, tap.last[:, :4], tap.last[:, 8])
        if seg.status not in ("decision", "done"):
            # the run ended (fall, stuck, ...) on this tick, possibly a liftoff tick too
            status = seg.status
            break
        if progress is not None and progress.stalled(
                float(seg.truth[-1, TRUTH_X]), float(seg.truth[-1, TRUTH_T]),
                followed_speed(ctrl)):
            status = "stalled"
            break
        if seg.status == "decision":
            if ctrl is None:
                cmd = StrideCommand(float(seg.sensors[-1, 0]), plant.stride + 1,
                                    float(open_loop[0]), float(open_loop[1]))
            elif len(new) != 1:
                raise RuntimeError(f"controller returned {len(new)} commands at the liftoff "
                                   f"tick t={seg.sensors[-1, 0]:.3f} s (expected 1)")
            else:
                cmd = new[0]
            commands.append(cmd)
            plant.set_command(cmd.touchdown_angle, cmd.stance_torque)
        elif new:
            raise RuntimeError("controller detected a liftoff the motor driver did not")
        if on_segment is not None:
            on_segment(seg, plant, commands, ctrl)
    wall, cpu = time.perf_counter() - wall0, time.thread_time() - cpu0
    truth, sensors, estimate = recorder.arrays()
    result = RunResult(scenario, status, truth, sensors, np.concatenate(parts_ev), commands,
                       estimate,
                       list(ctrl.stride_log) if ctrl is not None else [],
                       infeasible=list(ctrl.infeasible) if ctrl is not None else [],
                       wall_s=wall, cpu_s=cpu)
    if mapper is not None:
        result.soil_map = soil_map_table(mapper.rows(), footprint_truth(result, plant.terrain))
    result.strides = stride_table(result, plant.terrain)
    result.summary = summarize(result, plant.terrain)
    return result
