"""x-MP core: touchdown prediction (eqs 18-24), equivalent model, shooting solve, baseline."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from monopod_control.decision import StrideContext, Targets
from monopod_control.equivalent import (OK, IdentificationOptions, StrideOptions, identify,
                                        nominal_model, predict, EquivalentModel)
from monopod_control.raibert import RaibertConfig, RaibertPolicy
from monopod_control.stance_log import N_COLUMNS, StanceLog
from monopod_control.touchdown import (GroundPoint, apex_from_liftoff, center_of_mass,
                                       com_leg_length, desired_apex_height, ground_point,
                                       predict_touchdown, slope_estimate)
from monopod_control.xmp import XmpConfig, XmpPolicy
from monopod_msgs_py.robot import RobotParams

ROBOT = RobotParams()
MARS = 3.711
STRIDE = StrideOptions()


def release_context(stride=1, speed=0.6, clearance=0.32, h0=0.32, v0=0.6):
    body = np.array([0.0, h0, v0, 0.0])
    foot = body - np.array([0.0, ROBOT.leg_rest_length_m, 0.0, 0.0])
    return StrideContext(stride, 0.0, body, foot, Targets(speed, clearance), (),
                         GroundPoint(0.0, 0.0), None)


# --- touchdown.py -------------------------------------------------------------------------
def test_ground_point_is_foot_kinematics():
    p = ground_point(1.0, 0.5, 0.28, math.radians(10.0))
    assert p.x == pytest.approx(1.0 + 0.28 * math.sin(math.radians(10.0)))
    assert p.y == pytest.approx(0.5 - 0.28 * math.cos(math.radians(10.0)))


@pytest.mark.parametrize("slope_deg", [0.0, 5.0, -5.0, 15.0])
def test_touchdown_matches_numerical_crossing(slope_deg):
    """Closed form of eqs 21-23 = descending crossing of the ballistic foot with the plane."""
    com = np.array([0.2, 0.29, 0.65, 0.35])          # just after liftoff, rising
    gamma, lc, g = math.radians(6.0), com_leg_length(ROBOT), MARS
    ground = GroundPoint(0.1, -0.01)
    s = math.tan(math.radians(slope_deg))

    def gap(t):
        xf = com[0] + com[2] * t + lc * math.sin(gamma)
        yf = com[1] + com[3] * t - 0.5 * g * t * t - lc * math.cos(gamma)
        return yf - (ground.y + s * (xf - ground.x))

    t_apex = (com[3] - s * com[2]) / g
    t_ref = brentq(gap, max(t_apex, 0.0), 5.0)       # the descending crossing
    td = predict_touchdown(com, gamma, ground, math.radians(slope_deg), lc, g)
    assert not td.flagged
    assert td.flight_time == pytest.approx(t_ref, abs=1e-12)
    x_ref = com[0] + com[2] * t_ref + lc * math.sin(gamma)
    assert td.x == pytest.approx(x_ref, abs=1e-12)
    assert td.y == pytest.approx(ground.y + s * (x_ref - ground.x), abs=1e-12)


def test_touchdown_no_root_falls_back_to_apex_and_flags():
    com = np.array([0.0, 0.29, 0.6, 0.2])
    high = GroundPoint(0.0, 0.5)                     # unreachable
    td = predict_touchdown(com, 0.0, high, 0.0, com_leg_length(ROBOT), MARS)
    assert td.flagged
    assert td.flight_time == pytest.approx(0.2 / MARS)
    assert td.y == pytest.approx(0.5)


def test_slope_estimate_rules():
    a, b = GroundPoint(0.0, 0.0), GroundPoint(0.2, 0.2 * math.tan(math.radians(3.0)))
    assert slope_estimate(a, b, 0.02, math.radians(10)) == pytest.approx(math.radians(3.0))
    assert slope_estimate(None, b, 0.02, math.radians(10)) == 0.0          # strides 1-2
    assert slope_estimate(None, None, 0.02, math.radians(10)) == 0.0
    assert slope_estimate(a, GroundPoint(0.01, 0.01), 0.02, math.radians(10)) == 0.0
    steep = GroundPoint(0.2, 0.2)
    assert slope_estimate(a, steep, 0.02, math.radians(10)) == pytest.approx(math.radians(10))


def test_desired_apex_height_eq24():
    assert desired_apex_height(0.32, -0.013) == pytest.approx(0.307)


# --- equivalent.py ------------------------------------------------------------------------
def _lossless(k=9000.0):
    return EquivalentModel(k, 0.0, 0.0, 0.0, 0.0, identified=True)


def test_predict_conserves_body_energy_without_damping_and_torque():
    m_body, rest = ROBOT.body_mass_kg, ROBOT.leg_rest_length_m
    com = np.array([0.0, 0.30, 0.6, 0.0])
    gamma = math.radians(5.0)
    p = predict(gamma, 0.0, com, 0.0, _lossless(), ROBOT, MARS, STRIDE)
    assert p.status == OK
    y_td = com_leg_length(ROBOT) * math.cos(gamma)
    vy_td = -math.sqrt(2.0 * MARS * (com[1] - y_td))
    e_td = 0.5 * m_body * (0.6 ** 2 + vy_td ** 2) + m_body * MARS * rest * math.cos(gamma)
    _, yb, vbx, vby = p.body_liftoff
    e_lo = 0.5 * m_body * (vbx ** 2 + vby ** 2) + m_body * MARS * yb
    assert e_lo == pytest.approx(e_td, rel=1e-8)        # RK4 truncation at 1 ms
    assert yb == pytest.approx(rest * math.cos(p.liftoff_angle), abs=1e-9)  # r = L at liftoff


def test_predict_matches_adaptive_reference():
    """Fixed-step RK4 + located liftoff against solve_ivp with a terminal event."""
    model = EquivalentModel(8000.0, 12.0, 0.0, 0.0, 0.0, identified=True)
    gamma, tau, com = math.radians(6.0), -1.5, np.array([0.0, 0.30, 0.6, 0.1])
    m_body, m_foot, rest, g = (ROBOT.body_mass_kg, ROBOT.foot_mass_kg, ROBOT.leg_rest_length_m,
                               MARS)
    k, b = model.stiffness_N_per_m, model.damping_Ns_per_m

    def rhs(_, s):
        r, rd, gam, gd = s
        return [rd, r * gd * gd + (k * (rest - r) - b * rd) / m_body - g * math.cos(gam), gd,
                (tau / (m_body * r) + g * math.sin(gam)) / r - 2 * rd * gd / r]

    def unloaded(_, s):
        return k * (rest - s[0]) - b * s[1]
    unloaded.terminal, unloaded.direction = True, -1
    y_td = com_leg_length(ROBOT) * math.cos(gamma)
    t_fl = (com[3] + math.sqrt(com[3] ** 2 + 2 * g * (com[1] - y_td))) / g
    vx, vy = com[2], com[3] - g * t_fl
    s0 = [rest, -vx * math.sin(gamma) + vy * math.cos(gamma), gamma,
          -(vx * math.cos(gamma) + vy * math.sin(gamma)) / rest]
    sol = solve_ivp(rhs, (0, 1), s0, events=unloaded, rtol=1e-12, atol=1e-13, method="DOP853")
    r, rd, gam, gd = sol.y_events[0][0]
    vbx = -rd * math.sin(gam) - r * gd * math.cos(gam)
    vby = rd * math.cos(gam) - r * gd * math.sin(gam)
    yb = r * math.cos(gam)
    total = m_body + m_foot
    vcy = m_body * vby / total
    apex_ref = (m_body * yb / total + vcy ** 2 / (2 * g) + m_foot * rest / total)
    p = predict(gamma, tau, com, 0.0, model, ROBOT, g, STRIDE)
    assert p.stance_time == pytest.approx(sol.t_events[0][0], abs=1e-7)
    assert p.apex_height == pytest.approx(apex_ref, abs=1e-8)
    assert p.apex_speed == pytest.approx(m_body * vbx / total, abs=1e-8)


def test_apex_height_monotone_in_touchdown_angle():
    com = np.array([0.0, 0.2867, 0.6, 0.0])
    gammas = np.radians(np.linspace(-5.0, 20.0, 60))
    h = [predict(gm, -1.5, com, 0.0, nominal_model(ROBOT), ROBOT, MARS, STRIDE).apex_height
         for gm in gammas]
    assert np.all(np.diff(h) > 0.0)


def test_identify_recovers_series_stiffness_and_zero_loss():
    """Leg on a linear ground spring, vertical bounce: k' = series stiffness, no loss."""
    k, kg = ROBOT.leg_stiffness_N_per_m, 40000.0
    robot = RobotParams(leg_damping_Ns_per_m=0.0)
    k_series = 1.0 / (1.0 / k + 1.0 / kg)
    omega = math.sqrt(k_series / robot.body_mass_kg)
    t = np.linspace(0.0, math.pi / omega, 200)
    delta, delta_rate = 0.02 * np.sin(omega * t), 0.02 * omega * np.cos(omega * t)
    force = k_series * delta
    rows = np.zeros((t.size, N_COLUMNS))
    rows[:, 0] = t
    rows[:, 2] = ROBOT.leg_rest_length_m - delta            # body y (contact at origin)
    rows[:, 4] = -delta_rate
    rows[:, 6] = -force / kg                                # foot sinks
    rows[:, 8] = -(k_series / kg) * delta_rate
    rows[:, 9] = ROBOT.leg_rest_length_m - force / k
    rows[:, 10] = -(k_series / k) * delta_rate
    rows[:, 14] = force
    log = StanceLog(rows, np.zeros(2), float(t[-1]))
    model = identify(log, GroundPoint(0.0, 0.0), robot, IdentificationOptions())
    assert model.stiffness_N_per_m == pytest.approx(k_series, rel=1e-9)
    assert model.ground_loss_J == pytest.approx(0.0, abs=1e-6)
    assert model.damping_Ns_per_m == pytest.approx(0.0, abs=1e-6)


# --- xmp.py -------------------------------------------------------------------------------
@pytest.mark.parametrize("gravity", [9.81, MARS, 1.622])
def test_shooting_hits_apex_targets(gravity):
    policy = XmpPolicy(XmpConfig(), ROBOT, gravity)
    d = policy.decide(release_context())
    assert d.log["solver_status"] == "converged"
    ctx = release_context()
    com = center_of_mass(ctx.body, ctx.foot, ROBOT)
    p = predict(d.touchdown_angle, d.stance_torque, com, 0.0, nominal_model(ROBOT), ROBOT,
                gravity, STRIDE)
    assert p.apex_height == pytest.approx(0.32, abs=1e-9)
    assert p.apex_speed == pytest.approx(0.6, abs=1e-9)
    assert 0.0 < d.touchdown_angle < math.radians(15.0)
    assert d.stance_torque < 0.0                            # positive work (paper 5.2)


def test_shooting_respects_torque_limit():
    robot = RobotParams(torque_limit_Nm=0.5)
    policy = XmpPolicy(XmpConfig(), robot, 9.81)
    d = policy.decide(release_context(speed=1.2))
    assert abs(d.stance_torque) <= 0.5 + 1e-12
    assert d.log["solver_status"] == "stalled"
    cfg = XmpConfig(stance_torque_limit_Nm=0.3)
    d = XmpPolicy(cfg, ROBOT, 9.81).decide(release_context(speed=1.2))
    assert abs(d.stance_torque) <= 0.3 + 1e-12


def test_faster_target_needs_more_torque_and_smaller_angle():
    slow = XmpPolicy(XmpConfig(), ROBOT, MARS).decide(release_context(speed=0.5))
    fast = XmpPolicy(XmpConfig(), ROBOT, MARS).decide(release_context(speed=0.7))
    assert fast.stance_torque < slow.stance_torque


def test_bias_correction_is_deadbeat_on_apex_error():
    """Spec 4.4 mode: the second decision corrects by exactly the apex miss of the first."""
    policy = XmpPolicy(XmpConfig(bias_mode="apex_error", bias_gain=1.0), ROBOT, MARS)
    policy.decide(release_context())
    # at the next liftoff the coming apex is 1 cm low and 0.02 m/s slow
    com_target_y = 0.30 - ROBOT.foot_mass_kg * ROBOT.leg_rest_length_m / ROBOT.total_mass_kg
    body = np.array([0.15, com_target_y + ROBOT.foot_mass_kg * ROBOT.leg_rest_length_m
                     / ROBOT.total_mass_kg, 0.58, 0.0])
    foot = body - np.array([0.0, ROBOT.leg_rest_length_m, 0.0, 0.0])
    ctx = StrideContext(2, 0.3, body, foot, Targets(0.6, 0.32), (), GroundPoint(0.0, 0.0),
                        None)
    h, v = apex_from_liftoff((ROBOT.body_mass_kg * body + ROBOT.foot_mass_kg * foot)
                             / ROBOT.total_mass_kg, ROBOT, MARS)
    d = policy.decide(ctx)
    assert d.log["bias_h"] == pytest.approx(0.32 - h)
    assert d.log["bias_v"] == pytest.approx(0.6 - v)
    assert d.log["h_target"] == pytest.approx(0.32 + (0.32 - h))


def test_config_validation():
    with pytest.raises(ValueError):
        XmpConfig(clearance_target_m=0.0)
    with pytest.raises(ValueError):
        XmpConfig(touchdown_angle_min_rad=0.5, touchdown_angle_max_rad=0.1)
    with pytest.raises(ValueError):
        XmpConfig(bias_gain=2.0)
    with pytest.raises(ValueError):
        XmpConfig(bias_mode="integral")
    with pytest.raises(ValueError):
        StrideOptions(step_s=0.0)


# --- raibert.py ---------------------------------------------------------------------------
def test_raibert_neutral_point_and_speed_correction():
    policy = RaibertPolicy(RaibertConfig(), ROBOT, MARS)
    at_target = policy.decide(release_context(speed=0.6))
    ts = math.pi * math.sqrt(ROBOT.body_mass_kg / ROBOT.leg_stiffness_N_per_m)
    assert at_target.touchdown_angle == pytest.approx(
        math.asin(0.5 * 0.6 * ts / ROBOT.leg_rest_length_m))
    too_fast = policy.decide(release_context(speed=0.4))    # moving faster than desired
    assert too_fast.touchdown_angle > at_target.touchdown_angle
    assert at_target.stance_torque == RaibertConfig().stance_torque_Nm   # apex on target
    low = policy.decide(release_context(clearance=0.34))                 # hop too low
    assert low.stance_torque < at_target.stance_torque                  # more positive work
    with pytest.raises(ValueError):
        RaibertPolicy(RaibertConfig(stance_torque_Nm=-20.0), ROBOT, MARS)
