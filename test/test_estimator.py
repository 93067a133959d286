"""Tests of monopod_control.estimator.

Synthetic cases are exact by construction: body and foot trajectories are prescribed
analytically and every sensor is derived from them by the momentum balance
``F_ground = M a_b + m a_f - (M + m) g_vec`` (true whatever the internal leg forces are) and
the leg kinematics, then quantised / corrupted like the simulator's sensors. A closed-loop run
on the real plant (monopod_sim) checks the accuracy target against its ground truth.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from monopod_control.estimator import BodyEstimator, EstimatorConfig
from monopod_msgs_py.contact_rule import ContactThresholds
from monopod_msgs_py.robot import RobotParams
from monopod_msgs_py.samples import COL, N_SENSOR_FIELDS, StateEstimate

ROBOT = RobotParams()
G = 9.81
M, MF = ROBOT.body_mass_kg, ROBOT.foot_mass_kg
RB = MF / (M + MF)                    # body = CoM - RB * leg vector
L0 = ROBOT.leg_rest_length_m
RATE_HZ = 1000.0
CFG = EstimatorConfig()


def _leg(gam, gd, gdd, l, ld, ldd):
    """Leg vector r = l (sin g, -cos g) and its first two derivatives, each (n, 2)."""
    u = np.column_stack((np.sin(gam), -np.cos(gam)))
    nrm = np.column_stack((np.cos(gam), np.sin(gam)))
    r = l[:, None] * u
    rd = ld[:, None] * u + (l * gd)[:, None] * nrm
    rdd = ((ldd - l * gd ** 2)[:, None] * u + (2 * ld * gd + l * gdd)[:, None] * nrm)
    return r, rd, rdd


def _sensors(t, gam, gd, l, ld, a_body, a_foot, rng, bias=(0.0, 0.0)):
    """Sensor ticks of the simulator's noise model from exact kinematics."""
    f_world = M * a_body + MF * a_foot + (M + MF) * np.array([0.0, G])
    s, c = np.sin(gam), np.cos(gam)
    n = t.size
    ticks = np.empty((n, N_SENSOR_FIELDS))
    ticks[:, COL["t"]] = t
    ticks[:, COL["force_axial"]] = (-f_world[:, 0] * s + f_world[:, 1] * c
                                    + CFG.force_std_N * rng.standard_normal(n))
    ticks[:, COL["force_lateral"]] = (f_world[:, 0] * c + f_world[:, 1] * s
                                      + CFG.force_std_N * rng.standard_normal(n))
    qa, ql = CFG.leg_angle_resolution_rad, CFG.leg_length_resolution_m
    ticks[:, COL["leg_angle"]] = qa * np.floor(gam / qa + 0.5)
    ticks[:, COL["leg_length"]] = ql * np.floor(l / ql + 0.5)
    ticks[:, COL["leg_angle_rate"]] = gd + CFG.leg_angle_rate_std_radps * rng.standard_normal(n)
    ticks[:, COL["leg_length_rate"]] = ld + CFG.leg_length_rate_std_mps * rng.standard_normal(n)
    ticks[:, COL["accel_x"]] = (a_body[:, 0] + bias[0]
                                + CFG.accel_std_mps2 * rng.standard_normal(n))
    ticks[:, COL["accel_z"]] = (a_body[:, 1] + G + bias[1]
                                + CFG.accel_std_mps2 * rng.standard_normal(n))
    ticks[:, COL["gyro_y"]] = 0.005 * rng.standard_normal(n)
    return ticks


def flight_case(seed: int = 1, duration_s: float = 0.3):
    """Ballistic CoM with the leg swinging (servo-like) and the spring ringing at 26 Hz.

    Returns ticks, true body (n, 4) [x, y, vx, vy], true foot (n, 2), release estimate.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s, 1.0 / RATE_HZ)
    c0, w0 = np.array([0.0, 0.40]), np.array([0.6, 0.9])
    com = c0 + w0 * t[:, None] + 0.5 * np.array([0.0, -G]) * t[:, None] ** 2
    om_s, om_r = 2 * math.pi * 3.0, 2 * math.pi * 26.0
    amp_g, amp_l = 0.15, 0.004
    gam = -0.06 + amp_g * np.sin(om_s * t)
    gd = amp_g * om_s * np.cos(om_s * t)
    gdd = -amp_g * om_s ** 2 * np.sin(om_s * t)
    l = L0 - amp_l * np.sin(om_r * t)
    ld = -amp_l * om_r * np.cos(om_r * t)
    ldd = amp_l * om_r ** 2 * np.sin(om_r * t)
    r, rd, rdd = _leg(gam, gd, gdd, l, ld, ldd)
    a_com = np.tile([0.0, -G], (t.size, 1))
    body = np.column_stack((com - RB * r, w0 + np.array([0.0, -G]) * t[:, None] - RB * rd))
    a_body = a_com - RB * rdd
    a_foot = a_com + (1 - RB) * rdd
    ticks = _sensors(t, gam, gd, l, ld, a_body, a_foot, rng)
    initial = StateEstimate(0.0, *body[0], False)
    return ticks, body, com + (1 - RB) * r, initial


def stance_case(seed: int = 2, duration_s: float = 0.09):
    """Foot pinned at the origin, body vaulting over it with a compressing leg."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s, 1.0 / RATE_HZ)
    om = math.pi / duration_s
    g_td, g_rate, depth = 0.09, 2.0, 0.02
    gam = g_td - g_rate * t
    gd = np.full_like(t, -g_rate)
    gdd = np.zeros_like(t)
    l = L0 - depth * np.sin(om * t)
    ld = -depth * om * np.cos(om * t)
    ldd = depth * om ** 2 * np.sin(om * t)
    r, rd, rdd = _leg(gam, gd, gdd, l, ld, ldd)
    body = np.column_stack((-r, -rd))
    ticks = _sensors(t, gam, gd, l, ld, -rdd, np.zeros_like(rdd), rng)
    initial = StateEstimate(0.0, *body[0], True)
    return ticks, body, initial


def make(initial: StateEstimate, config: EstimatorConfig | None = None) -> BodyEstimator:
    return BodyEstimator(ROBOT, G, ContactThresholds(), initial, config)


def test_flight_tracks_ballistic_com_not_ballistic_body():
    ticks, body, foot, initial = flight_case()
    out = make(initial).update(ticks)
    assert np.all(out[:, 8] == 0.0)
    err = np.abs(out[:, 0:2] - body[:, 0:2]).max()
    assert err < 2e-4
    assert np.abs(out[:, 2:4] - body[:, 2:4]).max() < 5e-3
    assert np.abs(out[:, 4:6] - foot).max() < 3e-4
    # the case is meaningful: a ballistic *body* would be off by millimetres
    t = ticks[:, COL["t"]][:, None]
    body_ballistic = (body[0, 0:2] + body[0, 2:4] * t + 0.5 * np.array([0.0, -G]) * t ** 2)
    assert np.abs(body_ballistic - body[:, 0:2]).max() > 10 * err


def test_stance_body_from_contact_point():
    ticks, body, initial = stance_case()
    out = make(initial).update(ticks)
    assert np.all(out[:, 8] == 1.0)
    assert np.abs(out[:, 0] - body[:, 0]).max() < 3e-4
    assert np.abs(out[:, 2] - body[:, 2]).max() < 0.02
    # the foot stays on its pin and (horizontally) at rest
    assert np.abs(out[:, 4]).max() < 3e-4
    assert np.abs(out[10:, 6]).max() < 0.02


def test_touchdown_freezes_contact_point_and_corrects_velocity():
    """Flight with a 5 cm/s velocity error in the release state, then a pinned stance: the
    stance must reveal the CoM velocity (the flight error itself is unobservable)."""
    fticks, fbody, ffoot, initial = flight_case(duration_s=0.2)
    sticks, sbody, _ = stance_case()
    # place the stance where the flight's foot ends, shift its clock after the flight
    offset = ffoot[-1]
    sticks = sticks.copy()
    sticks[:, COL["t"]] += fticks[-1, COL["t"]] + 1.0 / RATE_HZ
    sbody = sbody.copy()
    sbody[:, 0:2] += offset
    ticks = np.vstack((fticks, sticks))
    wrong = StateEstimate(initial.t, initial.x, initial.y, initial.vx + 0.05, initial.vy, False)
    out = make(wrong).update(ticks)
    n_f = fticks.shape[0]
    assert out[n_f - 1, 8] == 0.0 and out[n_f, 8] == 1.0
    # body velocity in stance corrected to the kinematic one
    assert abs(out[-1, 2] - sbody[-1, 2]) < 0.01
    assert abs(out[-1, 2] - sbody[-1, 2]) < 0.2 * 0.05


def test_batch_equals_single_ticks_bitwise():
    fticks, _, _, initial = flight_case(duration_s=0.15)
    sticks, _, _ = stance_case()
    sticks = sticks.copy()
    sticks[:, COL["t"]] += fticks[-1, COL["t"]] + 1.0 / RATE_HZ
    later = fticks.copy()
    later[:, COL["t"]] += sticks[-1, COL["t"]] + 1.0 / RATE_HZ
    ticks = np.vstack((fticks, sticks, later))          # flight, touchdown, liftoff, flight
    batch = make(initial).update(ticks)
    single_est = make(initial)
    single = np.vstack([single_est.update(ticks[i:i + 1]) for i in range(ticks.shape[0])])
    assert np.array_equal(batch, single)
    # uneven chunks too
    chunk_est = make(initial)
    cuts = [0, 7, 8, 150, 151, 200, ticks.shape[0]]
    chunks = np.vstack([chunk_est.update(ticks[a:b]) for a, b in zip(cuts[:-1], cuts[1:])])
    assert np.array_equal(batch, chunks)
    last = single_est.state
    assert last.x == batch[-1, 0] and last.vy == batch[-1, 3]
    assert last.in_contact == bool(batch[-1, 8])


def test_state_copy_restore():
    ticks, _, _, initial = flight_case()
    est = make(initial)
    est.update(ticks[:100])
    saved = est.get_state()
    a = est.update(ticks[100:])
    est.set_state(saved)
    b = est.update(ticks[100:])
    assert np.array_equal(a, b)
    with pytest.raises(ValueError):
        est.set_state(saved[:-1])


def test_initial_state_before_first_tick():
    ticks, _, _, initial = flight_case()
    est = make(initial)
    assert est.state == initial
    assert est.update(np.empty((0, N_SENSOR_FIELDS))).shape == (0, 9)


def test_config_validation():
    with pytest.raises(ValueError):
        EstimatorConfig(force_std_N=-1.0)
    with pytest.raises(ValueError):
        EstimatorConfig(foot_speed_std_mps=0.0)
    with pytest.raises(ValueError):
        make(StateEstimate(0, 0, 0.3, 0, 0, False)).update(np.zeros((3, 4)))


# Closed-loop runs on the real plant (monopod_sim via monopod_bringup.runner), default sensor
# noise, ~20 m of hopping. Bounds on the body position error over the first 20 m [m]: the
# target, 2 cm in x and y, everywhere (the craters' soils change from stiff rims to a very
# deformable centre within 2 m).
PLANT_CASES = {
    # preset: (max |x err|, max |y err|, |mean vertical drift per stride|)
    "flat-stiff": (0.02, 0.02, 1e-4),
    "flat-soft": (0.02, 0.02, 1e-4),
    "fig4-mars-rough": (0.02, 0.02, 1e-4),
    "crater-earth": (0.02, 0.02, 1e-3),
    "crater-mars": (0.02, 0.02, 1e-3),
    "crater-moon": (0.02, 0.02, 1e-3),
}
RUN_DISTANCE_M = 20.0
RUN_DURATION_S = 36.0           # ~20.5 m at the 0.6 m/s target (0.58 m/s reached)


@pytest.fixture(scope="module")
def plant_runs():
    pytest.importorskip("monopod_sim.plant")
    return {}


def _plant_run(cache: dict, preset: str):
    """Closed-loop RunResult of a preset shortened to ~20 m (cached per module)."""
    if preset not in cache:
        import dataclasses

        from monopod_sim import scenario
        from monopod_bringup.runner import run

        sc = dataclasses.replace(scenario.load(preset), duration_s=RUN_DURATION_S)
        cache[preset] = run(sc)
    return cache[preset]


def plant_errors(result, distance_m: float = RUN_DISTANCE_M):
    """Replays the run's ticks through a fresh estimator (the same one the controller ran:
    bit-identical) and compares with the truth up to ``distance_m``."""
    from monopod_sim.engine import TRUTH_FIELDS

    col = {name: i for i, name in enumerate(TRUTH_FIELDS)}
    truth, ticks = result.truth, result.sensors
    sc = result.scenario
    initial = StateEstimate(0.0, truth[0, col["x"]], truth[0, col["y"]], truth[0, col["vx"]],
                            truth[0, col["vy"]], False)
    out = BodyEstimator(sc.robot, sc.gravity_mps2, sc.contact_thresholds, initial).update(ticks)
    assert truth[-1, col["x"]] > distance_m, "run too short"
    n = int(np.argmax(truth[:, col["x"]] > distance_m))
    err_x = out[:n, 0] - truth[:n, col["x"]]
    err_y = out[:n, 1] - truth[:n, col["y"]]
    contact = out[:n, 8]
    liftoff = np.flatnonzero((contact[:-1] == 1.0) & (contact[1:] == 0.0)) + 1
    drift = np.diff(err_y[liftoff])
    return {"x": np.abs(err_x).max(), "y": np.abs(err_y).max(), "drift_mean": drift.mean(),
            "drift_std": drift.std(), "strides": liftoff.size,
            "vx_rms": np.sqrt(np.mean((out[:n, 2] - truth[:n, col["vx"]]) ** 2)),
            "stance_foot_x": np.abs(out[:n, 4] - truth[:n, col["x_ft"]])[contact == 1.0].max()}


@pytest.mark.parametrize("preset", list(PLANT_CASES))
def test_plant_20m_accuracy_against_ground_truth(plant_runs, preset):
    """Accuracy target on the real simulator, default sensor noise, 20 m of hopping, on
    unknown soil (the estimator is given no soil parameter)."""
    result = _plant_run(plant_runs, preset)
    assert result.status == "completed", result.status
    bound_x, bound_y, bound_drift = PLANT_CASES[preset]
    e = plant_errors(result)
    print(f"{preset}: x {e['x'] * 1e3:.2f} mm, y {e['y'] * 1e3:.2f} mm, vertical drift per "
          f"stride {e['drift_mean'] * 1e6:.1f} +- {e['drift_std'] * 1e6:.1f} um over "
          f"{e['strides']} strides")
    assert e["strides"] > 50
    assert e["x"] < bound_x
    assert e["y"] < bound_y
    assert abs(e["drift_mean"]) < bound_drift
    assert e["vx_rms"] < 0.005
    assert e["stance_foot_x"] < 0.02


def test_run_outputs_hold_the_controllers_estimate(plant_runs, tmp_path):
    """trajectory.npz carries the estimate the controller ran on, beside the truth, so a
    user compares them without a bag; it is the estimator's own output (bit for bit)."""
    from monopod_bringup.runner import ESTIMATE_FIELDS

    result = _plant_run(plant_runs, "flat-stiff")
    sc, truth = result.scenario, result.truth
    initial = StateEstimate(0.0, truth[0, 1], truth[0, 2], truth[0, 5], truth[0, 6], False)
    replay = BodyEstimator(sc.robot, sc.gravity_mps2, sc.contact_thresholds,
                           initial).update(result.sensors)
    assert np.array_equal(result.estimate, replay)
    result.write(tmp_path / "run")
    data = np.load(tmp_path / "run" / "trajectory.npz")
    fields = list(data["estimate_fields"])
    assert fields == list(ESTIMATE_FIELDS) and data["estimate"].shape == (truth.shape[0], 9)
    truth_fields = list(data["truth_fields"])
    err = data["estimate"][:, fields.index("est_y")] - data["truth"][:, truth_fields.index("y")]
    assert np.abs(err).max() < 0.02
    # summary.json and every sweep row carry the run's worst estimate error
    assert result.summary["estimate_error"]["max_abs_height_m"] == pytest.approx(
        np.abs(err).max(), rel=1e-12)
    result.write(tmp_path / "csv", trajectory_format="csv")
    header = (tmp_path / "csv" / "trajectory.csv").read_text().split("\n", 1)[0].split(",")
    assert header[-9:] == list(ESTIMATE_FIELDS)


@pytest.mark.parametrize("body", ["earth", "mars", "moon"])
def test_plant_soft_rough_5deg_height_within_2cm(body):
    """Soft ±5° ground (the campaign's hardest cell), 20 m: the body height within 2 cm on
    every body (the target of issue 21)."""
    import dataclasses

    from monopod_bringup.runner import run
    from monopod_sim import scenario

    base = scenario.load("fig4-mars-rough")
    sc = base.replace(gravity=body, duration_s=RUN_DURATION_S, terrain=dataclasses.replace(
        base.terrain, soil="soft", seed=0, max_inclination_deg=5.0))
    result = run(sc)
    assert result.status == "completed", result.status
    e = plant_errors(result)
    print(f"soft rough {body}: x {e['x'] * 1e3:.2f} mm, y {e['y'] * 1e3:.2f} mm")
    assert e["y"] < 0.02
    assert e["x"] < 0.02
