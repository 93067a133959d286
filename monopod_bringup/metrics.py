"""Per-stride table and run summary from ground truth (eq 25 for the cost of transport).

Stride j is flight j (from liftoff j-1, or the release, to touchdown j) followed by stance j.
Its command was decided at liftoff j-1. ``apex_clearance`` is the body's apex height in
flight j above the terrain under the body at that instant. ``apex_forward_speed`` is the
forward speed of the centre of mass in flight j, which is constant in flight (all internal forces
cancel) and is what x-MP regulates; the body's own speed at the apex (``apex_body_speed``) is
lower while the flight servo still swings the leg forward (by ~0.05 m/s on Earth).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from monopod_msgs_py.robot import RobotParams
from monopod_sim import engine
from monopod_sim.terrain import Terrain

if TYPE_CHECKING:
    from monopod_bringup.runner import RunResult

TR = engine.TRUTH_COL
EV = engine.EVENT_COL
TRACKING_SETTLE_STRIDES = 10  # paper Fig 4: "after a short transient"
# Strides a command step needs to settle before its segment's tracking counts (the step rule
# of the closed-loop tests: speed steps are back in the bands within 6-7 strides).
STEP_SETTLE_STRIDES = 8
CONTROLLER_COLUMNS = ("predicted_td_x", "predicted_td_y", "slope_est", "h_des", "k_eq", "b_eq",
                      "flagged", "speed_command", "clearance_command", "speed_effective",
                      "clearance_effective")


def cost_of_transport(work_J: float, robot: RobotParams, gravity_mps2: float,
                      distance_m: float) -> float:
    """CoT = W / ((M + m) g d) (eq 25)."""
    if not distance_m > 0.0:
        raise ValueError(f"distance_m must be > 0, got {distance_m!r}")
    return work_J / (robot.total_mass_kg * gravity_mps2 * distance_m)


def actuator_work(t: np.ndarray, torque: np.ndarray,
                  leg_angle_rate: np.ndarray) -> dict[str, float]:
    """Hip actuator work [J] from sampled torque and leg angle rate (a recorded or hardware
    run, which has no integrated truth): ``abs`` = int |tau gdot| dt, ``positive`` (motoring
    only) and ``net`` (spec 4.6: log all three; eq 25 uses one of them as W)."""
    power = np.asarray(torque) * np.asarray(leg_angle_rate)
    return {"abs": float(np.trapezoid(np.abs(power), t)),
            "positive": float(np.trapezoid(np.maximum(power, 0.0), t)),
            "net": float(np.trapezoid(power, t))}


def _events(result: "RunResult", code: int) -> np.ndarray:
    return result.events[result.events[:, EV["code"]] == code]


def _padded(values: np.ndarray, n: int, fill: float = np.nan) -> np.ndarray:
    """The first ``n`` of ``values``, ``fill`` where there are fewer."""
    out = np.full(n, fill)
    m = min(n, values.shape[0])
    out[:m] = values[:m]
    return out


def stride_table(result: "RunResult", terrain: Terrain) -> list[dict]:
    """One row per touchdown (see module docstring)."""
    truth = result.truth
    t = truth[:, TR["t"]]
    td = _events(result, engine.EV_TOUCHDOWN)
    lo = _events(result, engine.EV_IMPACT_END)
    ctrl = {row["stride"]: row for row in result.controller_log}
    m_body, m_foot = result.scenario.robot.body_mass_kg, result.scenario.robot.foot_mass_kg
    # stride j+1: the flight before touchdown j starts at impact end j-1 (t = 0 for the
    # first, or when that impact never ended) and its stance ends at impact end j (NaN: none)
    n = len(td)
    if n == 0:
        return []
    t_td = td[:, EV["t"]]
    t_prev = np.zeros(n)
    t_prev[1:] = _padded(lo[:, EV["t"]], n - 1, fill=0.0)
    t_lo = _padded(lo[:, EV["t"]], n)
    a = np.searchsorted(t, t_prev)
    b = np.searchsorted(t, t_td, side="right")
    e = np.searchsorted(t, np.where(np.isfinite(t_lo), t_lo, t[-1]), side="right")
    flights = [j for j in range(n) if b[j] > a[j]]
    apex = np.array([a[j] + int(np.argmax(truth[a[j]:b[j], TR["y"]])) for j in flights],
                    dtype=np.int64)
    apex_ground = terrain.height(truth[apex, TR["x"]]) if flights else np.empty(0)
    rows = []
    for j, k, ground in zip(flights, apex, apex_ground):
        ev = td[j]
        body_y = truth[k, TR["y"]]
        rel_x, rel_y = ev[EV["x_ft"]] - ev[EV["x"]], ev[EV["y_ft"]] - ev[EV["y"]]
        cmd = result.commands[j] if j < len(result.commands) else None
        w0, w1 = truth[a[j]], truth[e[j] - 1]
        row = {
            "stride": j + 1,
            "t_touchdown": t_td[j],
            "touchdown_x_actual": ev[EV["x_g"]],
            "touchdown_y_actual": ev[EV["y_g"]],
            "slope_true_rad": ev[EV["slope"]],
            "gamma_td_commanded": cmd.touchdown_angle if cmd else np.nan,
            "gamma_td_actual": float(np.arctan2(rel_x, -rel_y)),
            "tau_s": cmd.stance_torque if cmd else np.nan,
            "apex_t": truth[k, TR["t"]],
            "apex_height": body_y,
            "apex_clearance": body_y - float(ground),
            "apex_forward_speed": (m_body * truth[k, TR["vx"]] + m_foot * truth[k, TR["vx_ft"]])
            / (m_body + m_foot),
            "apex_body_speed": truth[k, TR["vx"]],
            "stance_duration": t_lo[j] - t_td[j],
            "work_abs": w1[TR["W_abs"]] - w0[TR["W_abs"]],
            "work_pos": w1[TR["W_pos"]] - w0[TR["W_pos"]],
            "work_net": w1[TR["W_net"]] - w0[TR["W_net"]],
            "leg_damping_loss": w1[TR["E_leg_damping"]] - w0[TR["E_leg_damping"]],
            "ground_loss": -(w1[TR["W_ground_normal"]] - w0[TR["W_ground_normal"]]),
            "friction_loss": -(w1[TR["W_ground_friction"]] - w0[TR["W_ground_friction"]]),
        }
        log = ctrl.get(j + 1, {})
        for key in CONTROLLER_COLUMNS:
            row[key] = float(log[key]) if key in log else np.nan
        rows.append(row)
    mark_segments(rows)
    return rows


def _command_of(row: dict) -> tuple[float, float]:
    return (row["speed_command"], row["clearance_command"])


def mark_segments(rows: list[dict]) -> None:
    """Number the command segments of stride rows and mark their settling strides, in place.

    A segment is a run of consecutive strides under the same commanded targets
    (``speed_command``, ``clearance_command``); column ``segment`` counts them from 0. Its first
    strides are ``settling`` (1): :data:`TRACKING_SETTLE_STRIDES` at the start of the run,
    :data:`STEP_SETTLE_STRIDES` after a command change. Without a controller (NaN commands) the
    whole run is one segment.
    """
    segment, first = 0, 0
    for i, row in enumerate(rows):
        if i > 0 and not _same_command(_command_of(row), _command_of(rows[i - 1])):
            segment, first = segment + 1, i
        settle = TRACKING_SETTLE_STRIDES if segment == 0 else STEP_SETTLE_STRIDES
        row["segment"] = segment
        row["settling"] = int(i - first < settle)


def _same_command(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return all(x == y or (np.isnan(x) and np.isnan(y)) for x, y in zip(a, b))


def segment_tracking(rows: list[dict]) -> dict:
    """Tracking per command segment (see :func:`mark_segments`) after its settling strides,
    and the worst over the segments that have settled strides (``vs_commanded``,
    ``vs_effective``: the same keys as :func:`tracking_errors`)."""
    segments = []
    for index in sorted({r["segment"] for r in rows}):
        seg = [r for r in rows if r["segment"] == index]
        settled = [r for r in seg if not r["settling"]]
        entry = {"segment": index, "first_stride": seg[0]["stride"],
                 "last_stride": seg[-1]["stride"], "t_start": seg[0]["t_touchdown"],
                 "speed_command": seg[0]["speed_command"],
                 "clearance_command": seg[0]["clearance_command"],
                 "speed_effective": seg[-1]["speed_effective"],
                 "clearance_effective": seg[-1]["clearance_effective"],
                 "settle_strides": len(seg) - len(settled), "settled_strides": len(settled)}
        for kind in ("commanded", "effective"):
            entry[f"vs_{kind}"] = tracking_errors(settled, kind) if settled else None
        segments.append(entry)
    out: dict = {"after_stride": TRACKING_SETTLE_STRIDES,
                 "after_step_strides": STEP_SETTLE_STRIDES}
    for kind in ("commanded", "effective"):
        measured = [s[f"vs_{kind}"] for s in segments if s[f"vs_{kind}"] is not None]
        if measured:
            out[f"vs_{kind}"] = {key: max(m[key] for m in measured) for key in measured[0]}
    out["segments"] = segments
    return out


TRUE_FOOTPRINT_FIELDS: tuple[str, ...] = (
    "true_t", "true_t_end", "true_x", "true_y", "true_k_g", "true_soil_class", "true_mu_s",
    "true_mu_c", "true_sinkage_m", "true_slope_rad", "true_slipped")
# The foot counts as having slid when its truth tangential travel while in contact exceeds
# this [m] (the soil map's own threshold is on speed; sub-millimetre creep is not a slide).
TRUE_SLIDE_M = 2e-3


def footprint_truth(result: "RunResult", terrain: Terrain) -> list[dict]:
    """The true soil under every footprint of a run, from the located events and the terrain
    (what the simulator's ground-truth footprint topic carries): one row per touchdown that
    ended, :data:`TRUE_FOOTPRINT_FIELDS`. The sinkage is what that impact added to the cell's
    permanent depth y_e (eq 6: y_e after minus y_e before)."""
    from monopod_control.soil_map import soil_class

    td = _events(result, engine.EV_TOUCHDOWN)
    lo = _events(result, engine.EV_IMPACT_END)
    truth = result.truth
    t = truth[:, TR["t"]]
    rows = []
    for ev in td:
        t0 = ev[EV["t"]]
        after = lo[lo[:, EV["t"]] > t0]
        if after.size == 0:
            break
        end = after[0]
        cell = int(np.clip(np.floor((ev[EV["x_g"]] - terrain.x0_m) / terrain.dx_m + 0.5), 0,
                           terrain.table.shape[0] - 1))
        soil = terrain.table[cell]
        a, b = np.searchsorted(t, [t0, end[EV["t"]]])
        phi = ev[EV["slope"]]
        travel = (truth[a:b, TR["x_ft"]] * np.cos(phi) + truth[a:b, TR["y_ft"]] * np.sin(phi))
        rows.append({
            "true_t": t0, "true_t_end": end[EV["t"]], "true_x": ev[EV["x_g"]],
            "true_y": ev[EV["y_g"]],
            "true_k_g": soil[1], "true_soil_class": int(soil_class(soil[1])),
            "true_mu_s": soil[2], "true_mu_c": soil[3],
            "true_sinkage_m": end[EV["aux1"]] - ev[EV["aux2"]], "true_slope_rad": phi,
            "true_slipped": int(travel.size > 1 and np.ptp(travel) > TRUE_SLIDE_M)})
    return rows


def soil_map_table(estimated: list[dict], true: list[dict]) -> list[dict]:
    """Estimated footprints beside the true ones they belong to: the true stance (touchdown
    to impact end) that holds the estimate's touchdown tick; NaN where none. (A fixed delay
    after the true touchdown missed footprints: on soft lunar ground the force takes over
    5 ms to reach the contact rule's threshold.)"""
    t_true = np.array([r["true_t"] for r in true])
    empty = {k: np.nan for k in TRUE_FOOTPRINT_FIELDS}
    out = []
    for row in estimated:
        j = int(np.searchsorted(t_true, row["t"] + 1e-9)) - 1 if t_true.size else -1
        match = true[j] if j >= 0 and row["t"] < true[j]["true_t_end"] else empty
        out.append({**row, **match})
    return out


def soil_map_accuracy(rows: list[dict], skip: int = 3,
                      span_m: tuple[float, float] | None = None) -> dict[str, float]:
    """How well a run's soil map (:func:`soil_map_table` rows) matches the truth, after its
    first ``skip`` footprints: median and 90th percentile of |k_g error| (relative), share of
    footprints whose soil class is right, largest |sinkage error| [m], footprints whose mu
    lower bound exceeds the true mu_s; with ``span_m``, the same over the footprints whose
    true x lies in it, and the Spearman rho between estimated and true k_g there."""
    from scipy.stats import spearmanr

    def stats(part: list[dict], suffix: str) -> dict[str, float]:
        if not part:
            return {f"footprints{suffix}": 0}
        col = {k: np.array([float(r[k]) for r in part]) for k in (
            "k_g", "true_k_g", "soil_class", "true_soil_class", "sinkage_m", "true_sinkage_m",
            "mu_lower_bound", "true_mu_s")}
        err = np.abs(col["k_g"] / col["true_k_g"] - 1.0)
        return {f"footprints{suffix}": len(part),
                f"median_k_g_error{suffix}": float(np.median(err)),
                f"p90_k_g_error{suffix}": float(np.quantile(err, 0.9)),
                f"class_right{suffix}": float(np.mean(col["soil_class"]
                                                      == col["true_soil_class"])),
                f"max_sinkage_error_m{suffix}": float(np.max(np.abs(
                    col["sinkage_m"] - col["true_sinkage_m"]))),
                f"mu_bound_above_truth{suffix}": int(np.sum(col["mu_lower_bound"]
                                                            > col["true_mu_s"]))}

    kept = [r for r in rows[skip:] if np.isfinite(r["true_k_g"])]
    out = stats(kept, "")
    if span_m is not None:
        inside = [r for r in kept if span_m[0] < r["true_x"] < span_m[1]]
        out.update(stats(inside, "_in_span"))
        if len(inside) > 2:
            out["spearman_rho_in_span"] = float(spearmanr([r["k_g"] for r in inside],
                                                          [r["true_k_g"] for r in inside])[0])
    return out


def tracking_errors(rows: list[dict], kind: str) -> dict[str, float]:
    """Largest apex speed and clearance errors of stride rows against the targets of the
    command in force (``kind = "commanded"``: as asked; ``"effective"``: within the gait
    limits, see :mod:`monopod_control.feasibility`)."""
    key = {"commanded": "command", "effective": "effective"}[kind]
    speed = [r["apex_forward_speed"] - r[f"speed_{key}"] for r in rows]
    clearance = [r["apex_clearance"] - r[f"clearance_{key}"] for r in rows]
    return {"max_abs_speed_error_mps": float(np.nanmax(np.abs(speed))),
            "max_abs_clearance_error_m": float(np.nanmax(np.abs(clearance)))}


def summarize(result: "RunResult", terrain: Terrain) -> dict:
    """Totals, energy balance, CoT (eq 25), tracking and touchdown-prediction statistics."""
    sc = result.scenario
    truth = result.truth
    first, last = truth[0], truth[-1]
    g = sc.gravity_mps2
    distance = float(last[TR["x"]] - first[TR["x"]])
    losses = {
        "actuator_work_abs_J": last[TR["W_abs"]],
        "actuator_work_positive_J": last[TR["W_pos"]],
        "actuator_work_net_J": last[TR["W_net"]],
        "leg_damping_loss_J": last[TR["E_leg_damping"]],
        "ground_dissipation_J": -last[TR["W_ground_normal"]],
        "friction_loss_J": -last[TR["W_ground_friction"]],
    }
    balance = (last[TR["E_mech"]] - first[TR["E_mech"]]) - (
        losses["actuator_work_net_J"] - losses["leg_damping_loss_J"]
        - losses["ground_dissipation_J"] - losses["friction_loss_J"])
    duration = float(last[TR["t"]])
    out = {
        "scenario": sc.name,
        "status": result.status,
        "duration_s": duration,
        "distance_m": distance,
        "strides": len(result.strides),
        "mean_speed_mps": distance / duration if duration > 0 else 0.0,
        **{k: float(v) for k, v in losses.items()},
        "energy_balance_residual_J": float(balance),
        "cot_abs": float(cost_of_transport(losses["actuator_work_abs_J"], sc.robot, g, distance))
        if distance > 0 else None,
        "cot_positive": float(cost_of_transport(losses["actuator_work_positive_J"], sc.robot, g,
                                                distance))
        if distance > 0 else None,
        "wall_s": result.wall_s,
        "realtime_factor": duration / result.wall_s if result.wall_s > 0 else None,
    }
    rows = result.strides
    if rows:
        out["apexes"] = [{"t": r["apex_t"], "height": r["apex_height"],
                          "clearance": r["apex_clearance"], "speed": r["apex_forward_speed"]}
                         for r in rows]
        out["touchdowns"] = [{"t": r["t_touchdown"], "x": r["touchdown_x_actual"],
                              "y": r["touchdown_y_actual"]} for r in rows]
        out["stance_durations_s"] = [r["stance_duration"] for r in rows]
        if result.controller_log and any(not r["settling"] for r in rows):
            out["tracking"] = segment_tracking(rows)
        pred = np.array([[r["predicted_td_x"] - r["touchdown_x_actual"],
                          r["predicted_td_y"] - r["touchdown_y_actual"]] for r in rows])
        pred = pred[np.all(np.isfinite(pred), axis=1)]
        if pred.size:
            dist = np.hypot(pred[:, 0], pred[:, 1])
            out["touchdown_prediction_error_m"] = {"mean": float(dist.mean()),
                                                   "max": float(dist.max()),
                                                   "mean_x": float(pred[:, 0].mean()),
                                                   "mean_y": float(pred[:, 1].mean())}
    estimate = result.estimate
    if estimate.shape[0] == truth.shape[0] and estimate.shape[0] > 0:
        # the controller's body estimate against the truth (columns est_x, est_y first)
        ex = estimate[:, 0] - truth[:, TR["x"]]
        ey = estimate[:, 1] - truth[:, TR["y"]]
        out["estimate_error"] = {"max_abs_x_m": float(np.max(np.abs(ex))),
                                 "max_abs_height_m": float(np.max(np.abs(ey))),
                                 "rms_height_m": float(np.sqrt(np.mean(ey * ey))),
                                 "final_height_m": float(ey[-1])}
    out["infeasible"] = list(result.infeasible)
    return out
