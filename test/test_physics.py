"""Physics engine verification: energy, contact closed forms (eqs 1-7), slope friction,
convergence to the solve_ivp reference, terrain presets, scenarios and the ``monopod`` CLI."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

from monopod_msgs_py.contact_rule import ContactThresholds
from monopod_msgs_py.robot import RobotParams
from monopod_msgs_py.sensors import SensorNoise
from monopod_sim import contact, engine, reference, scenario, terrain
from monopod_sim.params import (ContactModel, IntegratorParams, PlantParams, Soil,
                                SOIL_PRESETS)
from monopod_sim.plant import InitialState, Plant

TR = {name: i for i, name in enumerate(engine.TRUTH_FIELDS)}
G = 9.81
M, MF = RobotParams().body_mass_kg, RobotParams().foot_mass_kg
# The driver never sees contact: the flight PD servo holds the leg angle throughout.
SERVO_ALWAYS = ContactThresholds(touchdown_N=1e9, liftoff_N=1e9)
LONG_STANCE = IntegratorParams(max_stance_s=1e3)


def _plant(ter: terrain.Terrain, initial: InitialState, command: tuple[float, float],
           **params) -> Plant:
    params.setdefault("gravity_mps2", G)
    params.setdefault("sensors", SensorNoise.noiseless())
    plant = Plant(PlantParams(**params), ter, initial)
    plant.set_command(*command)
    return plant


def _run(plant: Plant, n_ticks: int):
    seg = plant.advance(n_ticks, stop_on_decision=False)
    assert seg.status == "done", seg.status
    return seg


def _touchdowns(events: np.ndarray) -> np.ndarray:
    return events[events[:, 0] == engine.EV_TOUCHDOWN]


def _depth(ev: np.ndarray) -> float:
    """Penetration y_g of an event-log row in its contact frame (eqs 14-15)."""
    phi = ev[12]
    return -(-math.sin(phi) * (ev[4] - ev[10]) + math.cos(phi) * (ev[5] - ev[11]))


# --- energy -------------------------------------------------------------------------------
def _first_ticks_after(truth: np.ndarray, events: np.ndarray, n_hops: int) -> int:
    return int(np.searchsorted(truth[:, TR["t"]], _touchdowns(events)[n_hops, 1]))


def test_energy_conserved_without_losses():
    # b = 0, c_a = 0, a = 0 (lambda = 1), frictionless foot; the impact ends at ~0 force so
    # the ground keeps no elastic energy.
    plant = _plant(terrain.flat(Soil(k_g=4e5, mu_s=0.0, mu_c=0.0, a=0.0)),
                   InitialState(height_m=0.40, speed_mps=0.3), (0.05, -0.5),
                   robot=RobotParams(leg_damping_Ns_per_m=0.0),
                   contact=ContactModel(c_a=0.0, impact_end_force_N=1e-6))
    seg = _run(plant, 2000)
    n = _first_ticks_after(seg.truth, seg.events, 10)
    tr = seg.truth[:n]
    e, w = tr[:, TR["E_mech"]], tr[:, TR["W_net"]]
    flight = tr[:, TR["phase"]] == 0
    assert abs(w[-1]) > 0.1  # the torque did work that must be accounted for
    assert np.max(np.abs(e - e[0] - w)[flight]) < 1e-6 * e[0]
    assert np.all(tr[:, TR["W_ground_friction"]] == 0.0)
    assert np.all(tr[:, TR["E_leg_damping"]] == 0.0)


def test_energy_balance_closes_with_losses():
    plant = _plant(terrain.flat(SOIL_PRESETS["soft"]), InitialState(height_m=0.34, speed_mps=0.5),
                   (0.1, -1.5))
    seg = plant.advance(1400, stop_on_decision=False)
    tr = seg.truth
    e = tr[:, TR["E_mech"]]
    rhs = (tr[:, TR["W_net"]] - tr[:, TR["E_leg_damping"]] + tr[:, TR["W_ground_normal"]]
           + tr[:, TR["W_ground_friction"]])
    assert len(_touchdowns(seg.events)) >= 5
    assert tr[-1, TR["E_leg_damping"]] > 0.05 and tr[-1, TR["W_ground_normal"]] < -0.5
    assert tr[-1, TR["W_ground_friction"]] < -0.01
    assert np.max(np.abs(e - e[0] - rhs)) < 1e-6 * e[0]


# --- contact ------------------------------------------------------------------------------
def test_standing_settles_at_hertz_depth():
    k_g = 8e4
    plant = _plant(terrain.flat(Soil(k_g=k_g, mu_s=0.5, mu_c=0.4, a=0.0)),
                   InitialState(height_m=0.301, speed_mps=0.0), (0.0, 0.0),
                   robot=RobotParams(leg_damping_Ns_per_m=30.0), integrator=LONG_STANCE)
    seg = _run(plant, 8000)
    tail = seg.truth[-2000:]
    depth = -tail[:, TR["y_ft"]].mean()
    assert np.all(tail[:, TR["phase"]] == 1)
    assert depth == pytest.approx(((M + MF) * G / k_g) ** (2 / 3), rel=2e-3)


def test_final_depth_is_the_end_of_impact_depth():
    # eq 6: with (almost) no damping and an end force ~0, restitution ends where F_r = 0,
    # i.e. at y_e.
    soil = Soil(k_g=8e4, mu_s=0.5, mu_c=0.4, a=1.5, beta=0.8)
    plant = _plant(terrain.flat(soil), InitialState(height_m=0.45, speed_mps=0.3), (0.05, -0.8),
                   contact=ContactModel(c_a=0.005, impact_end_force_N=1e-6))
    seg = _run(plant, 1200)
    ends = seg.events[seg.events[:, 0] == engine.EV_IMPACT_END]
    assert len(ends) >= 2
    for ev in ends:
        assert _depth(ev) == pytest.approx(ev[13], abs=2e-7)
        assert ev[13] > 1e-4  # a real permanent deformation


def test_repeated_impacts_follow_eqs_4_and_6():
    a, beta, n = 1.0, 0.7, ContactModel().n
    ter = terrain.flat(Soil(k_g=8e4, mu_s=0.5, mu_c=0.4, a=a, beta=beta))
    plant = _plant(ter, InitialState(height_m=0.6, speed_mps=0.0), (0.0, 0.0),
                   integrator=LONG_STANCE)
    seg = _run(plant, 3000)
    ev = seg.events
    ends = ev[ev[:, 0] == engine.EV_IMPACT_END]
    k = len(ends)
    assert k >= 5
    # eq 6 holds at the impact's deepest compression: a re-loaded soil (EV_RELOAD, beyond
    # the first maximum) follows its virgin law again to a deeper maximum
    impact = np.searchsorted(ends[:, 1], ev[:, 1])
    y_cmax = []
    for i in range(k):
        peaks = ev[(impact == i) & (ev[:, 0] == engine.EV_MAX_COMPRESSION), 13]
        reloads = ev[(impact == i) & (ev[:, 0] == engine.EV_RELOAD)]
        assert len(peaks) == len(reloads) + 1
        assert np.all(np.diff(peaks) > 0)          # each re-loading goes deeper
        y_cmax.append(peaks[-1])
    y_e, lam_prev, depths, lams = 0.0, 1.0, [], []
    for i in range(1, k + 1):
        lam_r = 1.0 + a * (1.0 - math.exp(-i * beta))
        lam_c = 1.0 if i == 1 else lam_prev
        q = (lam_c / lam_r) ** (1.0 / n)
        y_e = y_cmax[i - 1] * (1.0 - q) + y_e * q
        depths.append(y_e)
        lams.append(lam_r)
        lam_prev = lam_r
    np.testing.assert_allclose(ends[:, 13], depths, rtol=1e-12, atol=0)
    np.testing.assert_allclose(ends[:, 14], lams, rtol=1e-12)
    assert np.all(np.diff(np.diff(np.concatenate(([0.0], depths)))) < 0)  # increments shrink
    assert np.all(np.diff(lams) > 0)
    touched = ter.memory[ter.memory[:, terrain.MEM_I] > 0]
    assert touched.shape[0] == 1  # hopping in place: one cell
    assert touched[0, terrain.MEM_I] == k
    assert touched[0, terrain.MEM_LAM] == pytest.approx(lams[-1], rel=1e-12)
    assert touched[0, terrain.MEM_YE] == pytest.approx(depths[-1], rel=1e-12)


# --- friction on a slope (eq 7) -----------------------------------------------------------
def _standing_on_slope(slope_deg: float, mu_s: float, mu_c: float, n_ticks: int):
    ter = terrain.flat(Soil(k_g=4e5, mu_s=mu_s, mu_c=mu_c, a=0.0), slope_deg=slope_deg)
    plant = _plant(ter, InitialState(height_m=0.301, speed_mps=0.0), (0.0, 0.0),
                   robot=RobotParams(leg_damping_Ns_per_m=30.0), thresholds=SERVO_ALWAYS,
                   integrator=LONG_STANCE)
    return plant.advance(n_ticks, stop_on_decision=False)


def test_foot_sticks_below_the_friction_angle():
    mu_s = 0.2
    slope = math.degrees(math.atan(0.7 * mu_s))
    seg = _standing_on_slope(slope, mu_s, 0.15, 2000)
    assert seg.status == "done"
    tr = seg.truth[1000:]
    assert np.all(tr[:, TR["stick"]] == 1)
    phi = math.radians(slope)
    along = tr[:, TR["x_ft"]] * math.cos(phi) + tr[:, TR["y_ft"]] * math.sin(phi)
    assert np.ptp(along) < 1e-9  # the foot only moves along the normal (soil compliance)


def test_foot_slides_with_coulomb_deceleration_above_it():
    mu_s, mu_c = 0.2, 0.15
    phi = math.atan(1.5 * mu_s)
    seg = _standing_on_slope(math.degrees(phi), mu_s, mu_c, 1400)
    tr = seg.truth[500:]
    assert np.all(tr[:, TR["stick"]] == 0) and np.all(tr[:, TR["phase"]] == 1)
    x_cm = (M * tr[:, TR["x"]] + MF * tr[:, TR["x_ft"]]) / (M + MF)
    y_cm = (M * tr[:, TR["y"]] + MF * tr[:, TR["y_ft"]]) / (M + MF)
    along = x_cm * math.cos(phi) + y_cm * math.sin(phi)  # uphill positive
    accel = 2.0 * np.polyfit(tr[:, TR["t"]], along, 2)[0]
    assert accel == pytest.approx(-G * (math.sin(phi) - mu_c * math.cos(phi)), rel=1e-3)


# --- convergence to the solve_ivp reference -----------------------------------------------
@pytest.mark.parametrize("kind", ["flat", "crater"])
def test_engine_converges_to_radau_reference(kind):
    if kind == "flat":
        ter = terrain.flat(SOIL_PRESETS["stiff"])
    else:  # the soft centre is reached within the 5 hops
        ter = terrain.crater(SOIL_PRESETS["stiff"], Soil(k_g=8e4, mu_s=0.5, mu_c=0.4, a=2.0),
                             width_m=2.0, centre_x_m=1.0)
    initial, command, n_ticks = InitialState(height_m=0.34, speed_mps=0.6), (0.08, -0.8), 1600
    ref = reference.simulate(_plant(ter.copy(), initial, command), n_ticks)
    seg = _run(_plant(ter.copy(), initial, command), n_ticks)
    assert len(_touchdowns(seg.events)) >= 5
    assert len(_touchdowns(ref.events)) == len(_touchdowns(seg.events))
    cols = [TR["x"], TR["y"]]
    assert np.max(np.abs(seg.truth[:, cols] - ref.truth[:, cols])) < 1e-4


# --- contact.py closed forms --------------------------------------------------------------
def test_contact_functions_match_closed_forms():
    assert contact.damping_coefficient(8e4, 0.2) == pytest.approx(1.5 * 0.2 * 8e4)
    assert contact.lambda_r(3, 2.0, 0.5) == pytest.approx(1 + 2.0 * (1 - math.exp(-1.5)))
    assert contact.lambda_r(1, 0.0, 0.5) == 1.0
    assert contact.lambda_c(1, 1.7) == 1.0 and contact.lambda_c(4, 1.7) == 1.7
    lam_r, n = 1.6, 1.5
    assert contact.final_depth(0.01, 0.0, 1.0, lam_r, n) == pytest.approx(
        0.01 * (1 - lam_r ** (-1 / n)))
    q = (1.3 / 1.6) ** (1 / n)
    assert contact.final_depth(0.02, 0.005, 1.3, 1.6, n) == pytest.approx(
        0.02 * (1 - q) + 0.005 * q)
    # Force continuity at y_c,max (eq 5) is what eq 6 encodes.
    y_e = contact.final_depth(0.02, 0.005, 1.3, 1.6, n)
    assert contact.normal_force(0.02, 0.0, y_e, 1.6, 8e4, 0.0, n) == pytest.approx(
        contact.normal_force(0.02, 0.0, 0.005, 1.3, 8e4, 0.0, n))
    assert contact.normal_force(0.004, 0.3, 0.001, 1.2, 8e4, 2.4e4, n) == pytest.approx(
        (1.2 * 8e4 + 2.4e4 * 0.3) * 0.003 ** n)
    assert contact.normal_force(0.001, 0.3, 0.002, 1.0, 8e4, 2.4e4, n) == 0.0  # above y_ref
    assert contact.normal_force(0.004, -10.0, 0.0, 1.0, 8e4, 2.4e4, n) == 0.0  # no adhesion
    assert contact.friction_force(True, 3.0, 50.0, 0.0, 1.0, 0.4, 1e-4) == -3.0
    assert contact.friction_force(False, 3.0, 50.0, 0.2, -1.0, 0.4, 1e-4) == -20.0
    assert contact.friction_force(False, 3.0, 50.0, -0.2, 1.0, 0.4, 1e-4) == 20.0
    assert contact.friction_force(False, 3.0, 50.0, 1e-6, -1.0, 0.4, 1e-4) == 20.0


# --- terrain presets ----------------------------------------------------------------------
def test_rough_terrain_respects_the_slope_bound():
    ter = terrain.random_rough(SOIL_PRESETS["stiff"], 2.0, seed=3)
    slopes = np.degrees(ter.slope_rad(ter.x_m[:-1] + 0.5 * ter.dx_m))  # segment midpoints
    assert np.max(np.abs(slopes)) == pytest.approx(2.0, rel=1e-9)
    assert np.max(np.abs(slopes)) <= 2.0 + 1e-9
    assert np.ptp(ter.height(np.linspace(-2.0, -1.0, 50))) == 0.0  # flat first metre


def test_crater_shape_and_soil_blend():
    rim, centre = SOIL_PRESETS["stiff"], Soil(k_g=8e4, mu_s=0.5, mu_c=0.4, a=2.0, beta=1.0)
    ter = terrain.crater(rim, centre, width_m=4.0, depth_m=0.08, centre_x_m=4.0)
    x = ter.x_m
    at = {v: int(np.argmin(np.abs(x - v))) for v in (0.0, 2.0, 3.0, 4.0, 6.0, 8.0)}
    assert ter.table[at[4.0], terrain.T_Y] == pytest.approx(-0.08)
    assert ter.table[at[3.0], terrain.T_Y] == pytest.approx(-0.06)  # w = 3/4
    for v in (0.0, 2.0, 6.0, 8.0):
        assert ter.table[at[v], terrain.T_Y] == pytest.approx(0.0, abs=1e-12)
        assert ter.table[at[v], terrain.T_KG] == pytest.approx(rim.k_g)
    assert ter.table[at[4.0], terrain.T_KG] == pytest.approx(centre.k_g)
    assert ter.table[at[4.0], terrain.T_A] == pytest.approx(centre.a)
    assert ter.table[at[3.0], terrain.T_MUS] == pytest.approx(0.25 * rim.mu_s + 0.75 * centre.mu_s)
    assert np.max(np.abs(ter.slope_rad(x[:-1]))) == pytest.approx(math.atan(4 * 0.08 / 4.0),
                                                                 rel=0.01)


def test_csv_round_trip(tmp_path):
    ter = terrain.crater(SOIL_PRESETS["stiff"], SOIL_PRESETS["soft"], length_m=10.0)
    path = tmp_path / "t.csv"
    cols = np.column_stack([ter.x_m, ter.table])
    np.savetxt(path, cols, delimiter=",", header="x,y,k_g,mu_s,mu_c,a,beta", comments="",
               fmt="%.17g")
    back = terrain.from_csv(path, SOIL_PRESETS["moderate"])
    assert back.x0_m == pytest.approx(ter.x0_m) and back.dx_m == pytest.approx(ter.dx_m)
    np.testing.assert_allclose(back.table, ter.table, rtol=1e-12, atol=1e-12)
    np.savetxt(path, cols[:, :2], delimiter=",", header="x,y", comments="", fmt="%.17g")
    only_y = terrain.from_csv(path, SOIL_PRESETS["moderate"])
    assert np.all(only_y.table[:, terrain.T_KG] == SOIL_PRESETS["moderate"].k_g)


@pytest.mark.parametrize("text, match", [
    ("a,b\n0,0\n1,1\n", "columns x and y"),
    ("x,y\n0,0\n0,1\n", "increase strictly"),
])
def test_bad_csv_raises_a_clear_error(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        terrain.from_csv(path, SOIL_PRESETS["stiff"])
    with pytest.raises(ValueError, match="cannot read"):
        terrain.from_csv(tmp_path / "missing.csv", SOIL_PRESETS["stiff"])


# --- scenarios ----------------------------------------------------------------------------
@pytest.mark.parametrize("data, key", [
    ({"terrain": {"soil": {"k_g": -1.0, "mu_s": 0.5, "mu_c": 0.4}}}, "terrain.soil"),
    ({"robot": {"mass": 3.0}}, "robot.mass"),
    ({"initial": {"height_m": "high"}}, "initial.height_m"),
    ({"gravity": "vulcan"}, "gravity"),
    ({"duration_s": -1.0}, "duration_s"),
    ({"terrain": {"kind": "moon"}}, "terrain.kind"),
    ({"sensors": {"rate_hz": 0.0}}, "sensors"),
])
def test_scenario_errors_name_the_key(data, key):
    with pytest.raises(scenario.ScenarioError, match=rf"^{key}"):
        scenario.from_dict(data)


def test_scenario_yaml_round_trip_gives_an_identical_run():
    from monopod_bringup.runner import run
    sc = scenario.load("crater-mars").replace(duration_s=1.5)
    back = scenario.from_dict(yaml.safe_load(sc.to_yaml()))
    assert back == sc
    a, b = run(sc, open_loop=(0.08, -1.0)), run(back, open_loop=(0.08, -1.0))
    np.testing.assert_array_equal(a.truth, b.truth)
    np.testing.assert_array_equal(a.sensors, b.sensors)


# --- the monopod CLI ----------------------------------------------------------------------
def _monopod(*args: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "monopod_tools.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_cli_bad_scenario_exits_2_with_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: {body_mass_kg: -4}\n")
    out = _monopod("simulate", str(bad), "--open-loop", "0.1,-1", cwd=tmp_path)
    assert out.returncode == 2
    assert len(out.stderr.strip().splitlines()) == 1 and "robot" in out.stderr
    assert "Traceback" not in out.stderr


def test_cli_simulate_open_loop_writes_trajectory_and_summary(tmp_path):
    out = _monopod("simulate", "flat-stiff", "--open-loop", "0.08,-1.0", "--duration", "2",
                   "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert out.returncode in (0, 1), out.stderr
    traj = np.load(tmp_path / "o" / "trajectory.npz")
    assert list(traj["truth_fields"]) == list(engine.TRUTH_FIELDS)
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    for key in ("apexes", "touchdowns", "stance_durations_s", "actuator_work_abs_J",
                "leg_damping_loss_J", "ground_dissipation_J", "friction_loss_J"):
        assert key in summary
    assert len(summary["touchdowns"]) == len(summary["stance_durations_s"]) >= 3
    assert abs(summary["energy_balance_residual_J"]) < 1e-5
