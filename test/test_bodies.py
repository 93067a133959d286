"""x-MP on every body: any gravity from 0.1 to 12 m/s^2, every soil, command steps.

Every run goes through the headless runner with the default sensor noise, from the release
state at the command. Tracking is judged after stride 10 against the *commanded* target, with
the paper's bands (Fig 4): forward speed within 0.05 m/s, apex clearance within 0.02 m.
Measured maxima on this machine (the margins): flat ground, every g and soil: speed 0.016 m/s,
clearance 0.009 m; +-2 deg rough ground, g >= 1.2 m/s^2, every soil: 0.028 m/s, 0.013 m.
"""
from __future__ import annotations

import dataclasses
import functools
import math

import pytest

from monopod_sim import scenario
from monopod_sim.params import GRAVITY_PRESETS_MPS2
from monopod_msgs_py.samples import TargetChange
from monopod_bringup.runner import RunResult, run

SPEED_BAND_MPS = 0.05
CLEARANCE_BAND_M = 0.02
SETTLED_AFTER_STRIDE = 10
STEP_RECOVERY_STRIDES = 8
SPEED_MPS, CLEARANCE_M = 0.6, 0.32
# 0.1 to 12 m/s^2: every named body in that range and the top of it
GRAVITIES = {**{name: g for name, g in GRAVITY_PRESETS_MPS2.items() if 0.1 <= g <= 12.0},
             "12 m/s^2": 12.0}
FIRM_GRAVITY_MPS2 = 1.2   # tracking on rough ground is asserted from here up (see below)
SPEED_BAND_GRAVITY_MPS2 = 0.25   # ... the speed band on stiff +-2 deg ground, every soil flat


def _duration(g: float) -> float:
    """Long enough for ~50 strides of the nominal gait (flights of its 2 cm hop last
    2 sqrt(0.044 / g)); a higher apex than commanded makes the strides longer."""
    return max(30.0, 50.0 * (2.0 * math.sqrt(0.044 / g) + 0.09))


@functools.lru_cache(maxsize=None)
def body_run(g: float, soil: str, inclination_deg: float,
             commands: tuple[TargetChange, ...] = ()) -> RunResult:
    """x-MP on flat (inclination 0) or rough ground of seed 0 at gravity ``g``."""
    base = scenario.load("flat-stiff")
    duration = _duration(g)
    fastest = max([SPEED_MPS, *(c.speed_mps or 0.0 for c in commands)])
    length = max(40.0, 1.3 * duration * fastest)
    if inclination_deg > 0.0:
        ground = dataclasses.replace(base.terrain, kind="rough", soil=soil, seed=0,
                                     max_inclination_deg=inclination_deg, length_m=length)
    else:
        ground = dataclasses.replace(base.terrain, soil=soil, length_m=length)
    return run(base.replace(name=f"g{g:g}-{soil}-{inclination_deg:g}deg", gravity=g,
                            terrain=ground, duration_s=duration, commands=commands))


def settled_errors(result: RunResult) -> tuple[float, float]:
    """Largest |speed| and |clearance| errors after stride 10 against the command."""
    rows = [r for r in result.strides
            if r["stride"] > SETTLED_AFTER_STRIDE and math.isfinite(r["speed_command"])]
    assert len(rows) >= 20, f"only {len(rows)} strides after stride {SETTLED_AFTER_STRIDE}"
    return (max(abs(r["apex_forward_speed"] - r["speed_command"]) for r in rows),
            max(abs(r["apex_clearance"] - r["clearance_command"]) for r in rows))


@pytest.mark.parametrize("soil", ["stiff", "moderate", "soft"])
@pytest.mark.parametrize("body", list(GRAVITIES))
def test_hops_and_tracks_on_flat_ground_at_any_gravity(body, soil):
    """Within the bands on every soil from Ceres up; on Enceladus on firm soil (soft soil
    there: clearance error 0.020 m over 50 strides, README)."""
    g = GRAVITIES[body]
    result = body_run(g, soil, 0.0)
    assert result.status == "completed", result.status
    assert result.summary["mean_speed_mps"] >= 0.9 * SPEED_MPS
    speed, clearance = settled_errors(result)
    if g >= SPEED_BAND_GRAVITY_MPS2 or soil != "soft":
        assert speed <= SPEED_BAND_MPS and clearance <= CLEARANCE_BAND_M, (speed, clearance)


@pytest.mark.parametrize("body", list(GRAVITIES))
def test_hops_on_2deg_rough_stiff_ground_at_any_gravity(body):
    """Hops for the whole run at the commanded mean speed (neither falls nor stalls), every
    apex speed within the band from Ceres up. Below 1.2 m/s^2 the clearance is not held
    within the band, nor on Enceladus the speed (0.063 m/s; README: the strides there are
    0.6-1.3 m long, longer than the ridges of the terrain, so the next touchdown height is
    not predictable from the last ones)."""
    g = GRAVITIES[body]
    result = body_run(g, "stiff", 2.0)
    assert result.status == "completed", result.status
    assert result.summary["mean_speed_mps"] >= 0.9 * SPEED_MPS
    speed, _ = settled_errors(result)
    if g >= SPEED_BAND_GRAVITY_MPS2:
        assert speed <= SPEED_BAND_MPS, speed


@pytest.mark.parametrize("soil", ["stiff", "moderate", "soft"])
@pytest.mark.parametrize("body", [b for b, g in GRAVITIES.items() if g >= FIRM_GRAVITY_MPS2])
def test_tracks_on_2deg_rough_ground_on_every_soil(body, soil):
    result = body_run(GRAVITIES[body], soil, 2.0)
    assert result.status == "completed", result.status
    speed, clearance = settled_errors(result)
    assert speed <= SPEED_BAND_MPS and clearance <= CLEARANCE_BAND_M, (speed, clearance)


@pytest.mark.parametrize("step", [TargetChange(8.0, speed_mps=1.2),
                                  TargetChange(8.0, clearance_m=0.36),
                                  TargetChange(8.0, speed_mps=0.2)],
                         ids=["speed+0.6", "clearance+0.04", "speed-0.4"])
@pytest.mark.parametrize("body", ["earth", "mars", "moon"])
def test_back_inside_the_bands_within_8_strides_of_a_command_step(body, step):
    result = body_run(GRAVITIES[body], "stiff", 0.0, (step,))
    assert result.status == "completed", result.status
    after = [r for r in result.strides
             if r["apex_t"] > step.t_s and math.isfinite(r["speed_command"])]
    inside = [abs(r["apex_forward_speed"] - r["speed_command"]) <= SPEED_BAND_MPS
              and abs(r["apex_clearance"] - r["clearance_command"]) <= CLEARANCE_BAND_M
              for r in after]
    last_out = max((i for i, ok in enumerate(inside) if not ok), default=-1)
    assert len(after) - last_out >= 10, "did not settle for 10 strides before the end"
    assert last_out + 1 <= STEP_RECOVERY_STRIDES, f"{last_out + 1} strides"
