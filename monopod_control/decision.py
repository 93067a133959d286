"""What a stride policy (x-MP or the Raibert baseline) sees and returns at a decision point."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from monopod_control.stance_log import StanceLog
from monopod_control.touchdown import GroundPoint


@dataclass(frozen=True)
class Targets:
    """Commanded hopping objectives.

    Attributes
    ----------
    speed_mps : float
        Desired forward speed xdot_des [m/s].
    clearance_m : float
        Desired body apex clearance above the touchdown ground point dh_cl,des [m] (eq 24).
    """

    speed_mps: float
    clearance_m: float

    def __post_init__(self) -> None:
        if not self.clearance_m > 0.0:
            raise ValueError(f"clearance_m must be > 0, got {self.clearance_m!r}")


@dataclass(frozen=True)
class StrideContext:
    """Inputs of the decision for stride j, taken at the liftoff of stride j-1 (or at t0).

    Attributes
    ----------
    stride : int
        j.
    t : float
        Decision time [s].
    body, foot : (4,) arrays
        Estimated body and foot states ``[x, y, vx, vy]`` at the decision tick.
    targets : Targets
        Objectives in force for stride j.
    ground_points : tuple of GroundPoint
        Measured touchdown ground points (eqs 18-19) of the last strides, oldest first (at
        most two are kept; empty at stride 1). When ``stance`` is given, the last one is its
        touchdown point.
    initial_ground : GroundPoint
        Ground point assumed under the release point, used until one is measured.
    stance : StanceLog or None
        Log of stance j-1 (None at stride 1).
    grazes : int
        Grazing contacts (too short to be a stance) since the previous decision: the stride
        just completed was disturbed and says little about the model.
    """

    stride: int
    t: float
    body: np.ndarray
    foot: np.ndarray
    targets: Targets
    ground_points: tuple[GroundPoint, ...]
    initial_ground: GroundPoint
    stance: StanceLog | None
    grazes: int = 0


@dataclass(frozen=True)
class StrideDecision:
    """A policy's output: the commands for stride j and what to log about them."""

    touchdown_angle: float
    stance_torque: float
    log: dict[str, Any] = field(default_factory=dict)


class StridePolicy(Protocol):
    """Interface of x-MP and of the Raibert baseline."""

    def decide(self, ctx: StrideContext) -> StrideDecision:
        """Commands for stride ``ctx.stride``."""
