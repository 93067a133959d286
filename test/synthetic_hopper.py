"""Synthetic sensor ticks for controller tests, without the simulator.

A deliberately simple hopper: CoM ballistic in flight with the leg at rest length, stance as
the equivalent spring-mass model about a fixed contact point on a straight ground line,
foot picked up at liftoff. It produces sensor ticks at 1 kHz plus the matching "true"
estimator rows, and a stand-in estimator that replays those rows (with the contact rule on
the axial force), so the facade can be tested before and independently of the real plant
and estimator.
"""
from __future__ import annotations

import math

import numpy as np

from monopod_msgs_py.contact_rule import ContactThresholds, next_in_contact
from monopod_msgs_py.robot import RobotParams
from monopod_msgs_py.samples import COL, N_SENSOR_FIELDS

SUBSTEPS = 20


def _stance_rates(s, k, tau, mass, rest, g):
    r, rd, gam, gd = s
    rdd = r * gd * gd + k * (rest - r) / mass - g * math.cos(gam)
    gdd = (tau / (mass * r) + g * math.sin(gam)) / r - 2.0 * rd * gd / r
    return np.array([rd, rdd, gd, gdd])


class SyntheticHopper:
    """Simulates stride by stride; each call ends on the stride's liftoff tick.

    The ground is the line ``y = slope * x``; the leg reaches the commanded touchdown angle at
    once in flight (ideal servo; the foot cannot touch down before the apex) and the stance
    is lossless with stiffness ``stiffness``.
    """

    def __init__(self, robot: RobotParams, gravity: float, slope: float = 0.0,
                 h0: float = 0.32, v0: float = 0.6, rate_hz: float = 1000.0,
                 stiffness: float | None = None) -> None:
        self.robot, self.gravity, self.slope = robot, gravity, slope
        self.k = stiffness or robot.leg_stiffness_N_per_m
        self.dt = 1.0 / rate_hz
        total = robot.total_mass_kg
        self.com = np.array([0.0, h0 - robot.foot_mass_kg * robot.leg_rest_length_m / total,
                             v0, 0.0])
        self.t = 0.0
        self.touchdowns: list[np.ndarray] = []

    def stride(self, gamma: float, tau: float) -> tuple[np.ndarray, np.ndarray]:
        """Ticks and true estimator rows ``(n, 8)`` of one flight + stance + liftoff tick."""
        robot, g, dt = self.robot, self.gravity, self.dt
        big_m, small_m, rest = robot.body_mass_kg, robot.foot_mass_kg, robot.leg_rest_length_m
        total = big_m + small_m
        ticks, truth = [], []
        com = self.com
        offset = rest * np.array([math.sin(gamma), -math.cos(gamma)])
        while True:
            body_p = com[:2] - small_m / total * offset
            foot_p = com[:2] + big_m / total * offset
            if com[3] < 0.0 and foot_p[1] <= self.slope * foot_p[0]:   # descending only
                break
            row = np.zeros(N_SENSOR_FIELDS)
            row[COL["t"]], row[COL["leg_angle"]], row[COL["leg_length"]] = self.t, gamma, rest
            ticks.append(row)
            truth.append(np.concatenate((body_p, com[2:], foot_p, com[2:])))
            com = np.array([com[0] + com[2] * dt, com[1] + com[3] * dt - 0.5 * g * dt * dt,
                            com[2], com[3] - g * dt])
            self.t += dt
        self.touchdowns.append(foot_p.copy())
        v = com[2:]
        s = np.array([rest, -v[0] * math.sin(gamma) + v[1] * math.cos(gamma), gamma,
                      -(v[0] * math.cos(gamma) + v[1] * math.sin(gamma)) / rest])
        while True:
            r, rd, gam, gd = s
            force = self.k * (rest - r)
            sg, cg = math.sin(gam), math.cos(gam)
            body_p = foot_p + r * np.array([-sg, cg])
            body_v = np.array([-rd * sg - r * gd * cg, rd * cg - r * gd * sg])
            row = np.zeros(N_SENSOR_FIELDS)
            row[COL["t"]], row[COL["force_axial"]] = self.t, max(force, 0.0)
            row[COL["leg_angle"]], row[COL["leg_length"]] = gam, r
            row[COL["leg_angle_rate"]], row[COL["leg_length_rate"]] = gd, rd
            ticks.append(row)
            truth.append(np.concatenate((body_p, body_v, foot_p, [0.0, 0.0])))
            self.t += dt
            if force < 0.0 and rd > 0.0:
                break
            h = dt / SUBSTEPS
            for _ in range(SUBSTEPS):
                k1 = _stance_rates(s, self.k, tau, big_m, rest, g)
                k2 = _stance_rates(s + 0.5 * h * k1, self.k, tau, big_m, rest, g)
                k3 = _stance_rates(s + 0.5 * h * k2, self.k, tau, big_m, rest, g)
                k4 = _stance_rates(s + h * k3, self.k, tau, big_m, rest, g)
                s = s + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        # foot pick-up: the foot (at rest) shares the body's momentum
        self.com = np.concatenate(((big_m * body_p + small_m * foot_p) / total,
                                   big_m * body_v / total))
        return np.array(ticks), np.array(truth)


class ReplayEstimator:
    """Stand-in for BodyEstimator: replays true rows in order, contact rule on the force.

    ``feed`` appends the rows of newly simulated ticks before they are processed.
    """

    def __init__(self, thresholds: ContactThresholds) -> None:
        self._truth = np.empty((0, 8))
        self._next = 0
        self._thresholds = thresholds
        self._contact = False

    def feed(self, truth: np.ndarray) -> None:
        self._truth = np.vstack((self._truth, truth))

    def update(self, ticks: np.ndarray) -> np.ndarray:
        n = len(ticks)
        out = np.empty((n, 9))
        out[:, :8] = self._truth[self._next:self._next + n]
        self._next += n
        th = self._thresholds
        for i in range(n):
            self._contact = next_in_contact(self._contact, ticks[i, COL["force_axial"]],
                                            th.touchdown_N, th.liftoff_N)
            out[i, 8] = float(self._contact)
        return out
