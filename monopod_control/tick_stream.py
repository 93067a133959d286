"""Stamped sensor ticks in, stamped stride commands out: the controller on a real time base.

The controller node hands every complete tick (the three sensor messages of one stamp) to a
:class:`TickStream` with its integer stamp. The stream reads the stamps by the contract's time
base (:mod:`monopod_msgs_py.timebase`): the first tick is the run's start, later ticks are
dated by run time ``(stamp - origin) / 1e9`` (so the estimator's dt comes from the stamps,
whatever their origin, jitter or gaps), late and out-of-order ticks are dropped, and a broken
time base or a diverged estimate ends the run with the safe command. Commands are stamped
with the exact stamp of the tick they were computed on, as the driver matches them.

On an exact grid from 0 (the simulator) the rows the controller sees are bit-identical to
the headless runner's (``runner.as_received``); from any other origin the run times, and so
the commands, are the same too. Pure Python: the node and tests use it without ROS.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from monopod_control.controller import Controller
from monopod_control.params import ControllerSetup, TargetSchedule
from monopod_msgs_py.driver import SAFE_COMMAND, SAFE_STRIDE
from monopod_msgs_py.samples import COL, StrideCommand
from monopod_msgs_py.timebase import TickClock, TimeBaseLimits, Verdict

MAX_PLAUSIBLE_SPEED_MPS = 20.0
"""An estimated body speed beyond this is a diverged estimate, not a hopping robot."""


@dataclass(frozen=True)
class Stamped:
    """A stride command and the stamp [ns] it goes out with (its decision tick's)."""

    stamp_ns: int
    command: StrideCommand


class TickStream:
    """Feeds one controller from stamped ticks (module docstring).

    Parameters
    ----------
    setup : ControllerSetup
        The controller's configuration (its target changes are in run time).
    limits : TimeBaseLimits
        When the time base counts as broken.
    controller : Controller, optional
        A prebuilt controller of ``setup`` (default: ``setup.build()``).

    Attributes
    ----------
    clock : TickClock
        Stamps read so far (accepted, late, missing, errors).
    fault : str or None
        Why the stream stopped commanding (time base or estimate); None while running.
    """

    def __init__(self, setup: ControllerSetup, limits: TimeBaseLimits = TimeBaseLimits(),
                 controller: Controller | None = None) -> None:
        self.setup = setup
        self.controller = controller if controller is not None else setup.build()
        self.clock = TickClock(setup.sensor_rate_hz, limits)
        self._schedule = TargetSchedule(setup)
        self._rate_hz = setup.sensor_rate_hz
        self.fault: str | None = None
        self.commands: list[StrideCommand] = []

    def initial_command(self) -> Stamped:
        """Stride 1's command, stamped 0: no tick exists yet (the driver matches it by its
        stride index, and starts the run when it has it)."""
        cmd = self.controller.initial_command()
        self.commands.append(cmd)
        return Stamped(0, cmd)

    def push(self, stamp_ns: int, row: np.ndarray) -> list[Stamped]:
        """One complete tick (``row``'s time column is ignored: the stamp dates it).

        Returns
        -------
        list of Stamped
            The commands to publish: one on a liftoff tick, the safe command once when the
            stream faults, else none.
        """
        if self.fault is not None:
            return []
        verdict = self.clock.check(stamp_ns)
        if verdict is Verdict.LATE:
            return []
        if verdict is Verdict.BROKEN:
            return self._stop(f"time base broken: {self.clock.error}")
        t = self.clock.seconds(stamp_ns)
        row[COL["t"]] = t
        # A change dated t_s applies before the tick nearest to t_s (the headless runner's
        # rule on its exact grid, where round(t * rate) is the tick index).
        for change in self._schedule.due(round(t * self._rate_hz)):
            self.controller.set_targets(speed_mps=change.speed_mps,
                                        clearance_m=change.clearance_m)
        out = [Stamped(stamp_ns, cmd) for cmd in self.controller.process(row[np.newaxis, :])]
        est = self.controller.estimate
        if not (all(math.isfinite(v) for v in (est.x, est.y, est.vx, est.vy))
                and math.hypot(est.vx, est.vy) < MAX_PLAUSIBLE_SPEED_MPS):
            return self._stop(f"estimate diverged at run time {t:.3f} s (x={est.x:.3g} m, "
                              f"y={est.y:.3g} m, vx={est.vx:.3g} m/s, vy={est.vy:.3g} m/s)")
        self.commands.extend(s.command for s in out)
        return out

    def _stop(self, why: str) -> list[Stamped]:
        self.fault = why
        stamp = self.clock.last_ns if self.clock.last_ns is not None else 0
        t = self.clock.seconds(stamp) if self.clock.origin_ns is not None else 0.0
        safe = StrideCommand(t, SAFE_STRIDE, *SAFE_COMMAND)
        self.commands.append(safe)
        return [Stamped(stamp, safe)]

    @property
    def estimator_health(self) -> dict[str, float]:
        """Figures of the estimate for diagnostics."""
        est = self.controller.estimate
        return {"x_m": est.x, "y_m": est.y, "vx_mps": est.vx, "vy_mps": est.vy,
                "in_contact": float(est.in_contact)}
