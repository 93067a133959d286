"""The x-MP stride decision (paper section 4; spec 4.3 A, 4.4).

At the liftoff of stride j-1: identify the equivalent model from the stance just ended
(:func:`monopod_control.equivalent.identify`), predict the touchdown ground point
(:mod:`monopod_control.touchdown`, eqs 18-23), set h_des by eq 24, update the bias
correction (the apex the coming flight is already bound to reach against what the model
says the completed stride should have produced), and solve
``predict(gamma_td, tau_s) = (h*, xdot*)`` by bounded 2-D shooting warm-started from the
previous stride. The shooting solver is a numba-compiled projected Levenberg-Marquardt
iteration around :func:`monopod_control.equivalent.stride`, so a decision costs a few tens of
microseconds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numba import njit

from monopod_control.decision import StrideContext, StrideDecision
from monopod_control.equivalent import (EquivalentModel, IdentificationOptions, StrideOptions,
                                        identify, nominal_model, stride)
from monopod_control.touchdown import (apex_from_liftoff, center_of_mass, com_leg_length,
                                       desired_apex_height, predict_touchdown, slope_estimate)
from monopod_msgs_py.ranges import bounded, check, one_of
from monopod_msgs_py.robot import RobotParams

# Exit codes of the shooting solver.
CONVERGED = 0
MAX_ITERATIONS = 1
STALLED = 2        # no descent possible: a bound is active or the target is unreachable
SOLVER_STATUS = {CONVERGED: "converged", MAX_ITERATIONS: "max_iterations", STALLED: "stalled"}
BIAS_MODES = ("hindcast", "apex_error")
# Weight of the newest chord in the running chord statistics (about ten strides' memory).
CHORD_LEARNING_RATE = 0.1


@dataclass(frozen=True)
class ShootingOptions:
    """Settings of the 2-D shooting solve (spec 4.3 A).

    Attributes
    ----------
    max_iterations : int
        Levenberg-Marquardt iterations (each costs three equivalent strides).
    tolerance : float
        Converged when the scaled residual norm is below this.
    height_scale_m, speed_scale_mps : float
        Residual scales: a height error of ``height_scale_m`` weighs as much as a speed
        error of ``speed_scale_mps`` when the target is out of reach.
    fd_step_angle_rad, fd_step_torque_Nm : float
        Forward-difference steps of the Jacobian. The stride is smooth to ~1e-13 (liftoff
        located to machine precision), so small steps are accurate.
    initial_damping : float
        Starting Marquardt parameter (small: start as Gauss-Newton).
    max_damping_increases : int
        Rejected trial steps per iteration before the solver reports STALLED.
    """

    max_iterations: int = bounded(30, 1, 10_000)
    tolerance: float = bounded(1e-9, 0.0, lo_open=True)
    height_scale_m: float = bounded(0.01, 0.0, lo_open=True, unit="m")
    speed_scale_mps: float = bounded(0.01, 0.0, lo_open=True, unit="m/s")
    fd_step_angle_rad: float = bounded(1e-7, 0.0, 0.1, lo_open=True, unit="rad")
    fd_step_torque_Nm: float = bounded(1e-6, 0.0, 1.0, lo_open=True, unit="N m")
    initial_damping: float = bounded(1e-6, 0.0, lo_open=True)
    max_damping_increases: int = bounded(12, 1, 1000)

    def __post_init__(self) -> None:
        check(self)


@dataclass(frozen=True)
class XmpConfig:
    """x-MP parameters. The defaults are meant for every soil and gravity (no per-scenario tuning).

    Attributes
    ----------
    speed_target_mps : float
        xdot_des [m/s] (paper section 5: 0.6).
    clearance_target_m : float
        dh_cl,des [m] (eq 24; paper: 0.32).
    touchdown_angle_min_rad, touchdown_angle_max_rad : float
        Bounds of gamma_td (spec 4.3: -10 deg, 30 deg).
    stance_torque_limit_Nm : float or None
        Bound on |tau_s|; None uses the robot's actuator limit.
    bias_mode : str
        How the apex bias correction (spec 4.4) measures the model error:
        ``"hindcast"`` (default): re-predict the stride just completed with the model
        identified from its own stance, its measured touchdown height and its actual
        commands, and take the realised apex minus that prediction; ``"apex_error"``: the
        spec's integrator on (h_des, xdot_des) minus the realised apex. The spec's form counts
        a change of the ground losses twice (once through k', b', once through the
        integrator) and feeds touchdown-prediction errors into the bias; on the soft crater
        centre that doubling drives a period-2 oscillation.
    bias_gain : float
        Gain of the bias update (1 = deadbeat on a constant model bias; 0 disables it). In
        hindcast mode the correction is a first-order filter of the measured bias with this
        gain; in apex_error mode it is the integrator gain. 0.5: the hindcast bias is a
        structural model error that changes slowly (soil transitions), and halving the
        per-stride reaction keeps one disturbed stride (a graze, a footprint rim) from
        throwing the next command; 1.0 let the Earth and Moon crater runs oscillate.
    bias_limit_height_m, bias_limit_speed_mps : float
        Clamp of the accumulated corrections (anti-windup while a torque bound is active).
    com_refinement : bool
        Predict the touchdown point from the CoM with L_c (spec 3) rather than from the
        body with L (the paper's literal eqs 21-22).
    slope_min_dx_m : float
        Touchdown points closer than this give no slope estimate (eq 20 ill-conditioned).
    slope_limit_rad : float
        Clip of the slope estimate.
    slope_filter : bool
        Estimate the slope with a scalar Kalman filter over the touchdown points instead of
        eq 20's two-point ratio. The two-point ratio divides the height noise of two ground
        points (footprint depth and estimator drift: ~3 mm per point on soft ground on
        Earth, ~1 cm on the Moon) by one stride length, so on soft ground single strides
        showed +5..+10 deg on a -4 deg downhill; the planned touchdown then lay ~5 cm above
        the ground. The filter weighs each two-point measurement by its variance
        ``2 sigma_y^2 / dx^2`` against the previous estimate, whose variance grows with the
        distance travelled (``slope_rate_var_per_m``), and limits an innovation to
        ``slope_gate_sigma`` standard deviations (outlier rejection). ``sigma_y`` is learnt
        online from the ground-height innovations (no per-soil value), starting at
        ``ground_height_sigma_m``.
    slope_rate_var_per_m : float
        Random-walk variance of the terrain slope per metre travelled [rad^2/m] (used when
        ``slope_correlation_m`` is None).
    slope_persistence : bool
        Predict the coming chord's slope from the current one with a first-order
        autoregression learnt online from the measured chords: ``s_next = mu + rho (s -
        mu)``, with the terrain's mean slope ``mu``, the chords' variance about it and the
        correlation ``rho`` of successive chords (each a running mean over about ten
        strides, starting at ``rho = 1``: the plain filter). A constant incline keeps
        ``rho`` at 1 around its ``mu``; rough ground whose ridges are shorter than a stride
        (the metre-long strides of low gravity: 1.3 m on Enceladus) drives ``rho`` toward 0,
        where extrapolating the last chord's slope put the planned touchdown 4.5 cm under
        the ground. False: the plain random-walk filter.
    ground_height_sigma_m : float
        Initial and minimum standard deviation of a touchdown point's height.
    slope_gate_sigma : float
        Innovation gate of the slope filter [standard deviations].
    model_max_ratio_step : float or None
        Largest relative change of the equivalent stiffness k' between strides, and k' is
        held at or below the leg's own k (a leg in series with the ground cannot be stiffer
        than the leg). k' is fitted against the equivalent-leg compression measured from
        the touchdown ground point, so a ground point off by a centimetre (estimator height
        error at the touchdown tick on soft ground) gave k' = 675 N/m in one stride of a
        run whose neighbours read 4300-5000 N/m; with it the hindcast bias jumped by 5 cm
        and 0.13 m/s and the robot tripped. The soil changes over metres, not within one
        stride, so the model is allowed to move by this ratio per stride (1 + this, or
        1 / (1 + this)); b' is limited likewise, with the leg's b as the absolute floor of
        its step. None disables the limit.
    max_apex_drop_m : float
        Largest drop of the body apex asked of one stride: the apex target is held at or
        above (apex of the flight under way) - this. On long low-g strides down a 5 deg
        slope this lets the clearance grow (by up to 6 cm on the Moon); following the
        estimated downhill instead (tried) lowered the apex ahead of uphill turns and cost
        1.5 % of the soft and moderate Moon runs of the robustness campaign. Losing height and keeping the speed in a
        single stance takes a vaulting command (gamma_td < 0 with a forward-pushing tau_s)
        far from the gait the equivalent model was identified around; on a downhill with a
        lagging slope estimate that command lost ~0.1 m/s per stride and the robot fell. A
        higher apex than needed only widens the foot clearance, so rises are not limited.
        None disables the limit.
    clearance_over_apex_ground : bool
        Aim the clearance at the ground under the coming apex rather than at the touchdown
        point (eq 24 literally). The apex after stance j lies about as far beyond touchdown j
        as the apex of the flight under way lies before it (a symmetric gait), so its ground
        is ``y_td + tan(phi) (x_td - x_apex)`` on the estimated slope. On a 5 deg slope with
        the Moon's 0.24 m strides eq 24's point is 1.3 cm off the ground under the apex,
        which is what the clearance is measured against.
    solver, stride, identification : options dataclasses
        See :class:`ShootingOptions`, :class:`~monopod_control.equivalent.StrideOptions`,
        :class:`~monopod_control.equivalent.IdentificationOptions`.
    """

    # Only finite: what the robot can reach on a body is the gait-feasibility check's
    # business (monopod_control.feasibility), which names the limit.
    speed_target_mps: float = bounded(0.6, unit="m/s")
    clearance_target_m: float = bounded(0.32, 0.0, lo_open=True, unit="m")
    touchdown_angle_min_rad: float = bounded(math.radians(-10.0), -0.5 * math.pi, 0.5 * math.pi,
                                             lo_open=True, hi_open=True, unit="rad")
    touchdown_angle_max_rad: float = bounded(math.radians(30.0), -0.5 * math.pi, 0.5 * math.pi,
                                             lo_open=True, hi_open=True, unit="rad")
    stance_torque_limit_Nm: float | None = bounded(None, 0.0, 1e5, lo_open=True, unit="N m")
    bias_mode: str = one_of("hindcast", BIAS_MODES)
    bias_gain: float = bounded(0.5, 0.0, 1.0)
    bias_limit_height_m: float = bounded(0.1, 0.0, 10.0, unit="m")
    bias_limit_speed_mps: float = bounded(0.3, 0.0, 10.0, unit="m/s")
    com_refinement: bool = True
    slope_min_dx_m: float = bounded(0.02, 0.0, 10.0, unit="m")
    slope_limit_rad: float = bounded(math.radians(10.0), 0.0, 0.5 * math.pi, hi_open=True,
                                     unit="rad")
    max_apex_drop_m: float | None = bounded(0.01, 0.0, 10.0, unit="m")
    model_max_ratio_step: float | None = bounded(0.15, 0.0, 100.0)
    slope_filter: bool = True
    slope_rate_var_per_m: float = bounded(0.02, 0.0, 100.0, unit="rad^2/m")
    slope_persistence: bool = True
    ground_height_sigma_m: float = bounded(0.002, 0.0, 1.0, lo_open=True, unit="m")
    slope_gate_sigma: float = bounded(2.5, 0.0, lo_open=True)
    clearance_over_apex_ground: bool = True
    solver: ShootingOptions = field(default_factory=ShootingOptions)
    stride: StrideOptions = field(default_factory=StrideOptions)
    identification: IdentificationOptions = field(default_factory=IdentificationOptions)

    def __post_init__(self) -> None:
        check(self)
        if not self.touchdown_angle_min_rad < self.touchdown_angle_max_rad:
            raise ValueError("need touchdown_angle_min_rad < touchdown_angle_max_rad, got "
                             f"{self.touchdown_angle_min_rad!r}, {self.touchdown_angle_max_rad!r}")

    def torque_limit(self, robot: RobotParams) -> float:
        """Bound on |tau_s| [N*m]: the configured one, never above the actuator's."""
        if self.stance_torque_limit_Nm is None:
            return robot.torque_limit_Nm
        return min(self.stance_torque_limit_Nm, robot.torque_limit_Nm)


@njit(cache=True)
def _residual(gamma, tau, h_target, v_target, h_scale, v_scale, par, liftoff_iterations):
    apex, speed, _, _, _, _, _, _, status = stride(
        gamma, tau, par[0], par[1], par[2], par[3], par[4], par[5], par[6], par[7], par[8],
        par[9], par[10], par[11], par[12], liftoff_iterations)
    return (apex - h_target) / h_scale, (speed - v_target) / v_scale


@njit(cache=True)
def solve_shooting(gamma0, tau0, gamma_min, gamma_max, tau_max, h_target, v_target, h_scale,
                   v_scale, par, liftoff_iterations, max_iterations, tolerance, fd_gamma,
                   fd_tau, initial_damping, max_damping_increases):
    """Projected Levenberg-Marquardt on the scaled apex residual (spec 4.3 A).

    ``par`` packs the stride kernel's arguments after ``(gamma, tau)``:
    ``[com_y, com_vx, com_vy, ground_y, k', b', M, m, L, g, step, max_stance, min_leg]``.
    Returns ``(gamma, tau, residual_norm, iterations, exit_code)``.
    """
    g = min(max(gamma0, gamma_min), gamma_max)
    t = min(max(tau0, -tau_max), tau_max)
    r1, r2 = _residual(g, t, h_target, v_target, h_scale, v_scale, par, liftoff_iterations)
    cost = r1 * r1 + r2 * r2
    lam = initial_damping
    it = 0
    code = MAX_ITERATIONS
    while it < max_iterations:
        if math.sqrt(cost) < tolerance:
            code = CONVERGED
            break
        it += 1
        a1, a2 = _residual(g + fd_gamma, t, h_target, v_target, h_scale, v_scale, par,
                           liftoff_iterations)
        b1, b2 = _residual(g, t + fd_tau, h_target, v_target, h_scale, v_scale, par,
                           liftoff_iterations)
        j11, j21 = (a1 - r1) / fd_gamma, (a2 - r2) / fd_gamma
        j12, j22 = (b1 - r1) / fd_tau, (b2 - r2) / fd_tau
        # normal equations (J^T J + lam diag(J^T J)) d = -J^T r, Marquardt scaling
        n11 = j11 * j11 + j21 * j21
        n22 = j12 * j12 + j22 * j22
        n12 = j11 * j12 + j21 * j22
        q1 = -(j11 * r1 + j21 * r2)
        q2 = -(j12 * r1 + j22 * r2)
        accepted = False
        for _ in range(max_damping_increases):
            m11, m22 = n11 * (1.0 + lam), n22 * (1.0 + lam)
            det = m11 * m22 - n12 * n12
            if det > 0.0:
                gn = min(max(g + (m22 * q1 - n12 * q2) / det, gamma_min), gamma_max)
                tn = min(max(t + (m11 * q2 - n12 * q1) / det, -tau_max), tau_max)
                s1, s2 = _residual(gn, tn, h_target, v_target, h_scale, v_scale, par,
                                   liftoff_iterations)
                cost_new = s1 * s1 + s2 * s2
                if cost_new < cost:
                    g, t, r1, r2, cost = gn, tn, s1, s2, cost_new
                    lam = max(0.1 * lam, initial_damping)
                    accepted = True
                    break
            lam *= 10.0
        if not accepted:
            code = STALLED
            break
    if code == MAX_ITERATIONS and math.sqrt(cost) < tolerance:
        code = CONVERGED
    return g, t, math.sqrt(cost), it, code


@dataclass(frozen=True)
class _Decision:
    """What the next decision needs to know about this one."""

    gamma: float
    tau: float
    com: np.ndarray        # CoM state the stride was predicted from
    h_des: float           # eq 24 target (without bias)
    v_des: float


class XmpPolicy:
    """x-MP stride decisions for one run (keeps the warm start and the bias correction).

    Parameters
    ----------
    config : XmpConfig
        Parameters.
    robot : RobotParams
        The controller's estimate of the robot.
    gravity_mps2 : float
        g.
    """

    def __init__(self, config: XmpConfig, robot: RobotParams, gravity_mps2: float) -> None:
        self.config = config
        self.robot = robot
        self.gravity = gravity_mps2
        self._bias_h = 0.0
        self._bias_v = 0.0
        self._previous: _Decision | None = None
        self._model: EquivalentModel | None = None   # rate-limited equivalent model
        self._slope = 0.0                          # slope filter: estimate [rad],
        self._slope_var = config.slope_limit_rad ** 2   # its variance,
        self._height_var = config.ground_height_sigma_m ** 2   # ground-point height variance
        # chord statistics of this terrain (slope_persistence): mean, variance, lag-1
        # covariance, and the previous chord
        self._chord_mean = 0.0
        self._chord_var = (0.5 * config.slope_limit_rad) ** 2
        self._chord_cov = self._chord_var
        self._chord_last: float | None = None

    def _filtered_slope(self, ctx: StrideContext) -> float:
        """Slope filter (see :class:`XmpConfig`), updated with the newest touchdown point."""
        cfg, points = self.config, ctx.ground_points
        if ctx.stance is None or ctx.grazes or len(points) < 2:
            return self._slope
        previous, last = points[-2], points[-1]
        dx = last.x - previous.x
        if abs(dx) < cfg.slope_min_dx_m:
            return self._slope
        meas = math.atan((last.y - previous.y) / dx)
        meas_var = 2.0 * self._height_var / (dx * dx)
        prior_var = self._slope_var + cfg.slope_rate_var_per_m * abs(dx)
        prior = self._slope
        if cfg.slope_persistence:
            rho = self._chord_rho()
            prior = self.predicted_chord_slope()
            prior_var = rho * rho * self._slope_var + (1.0 - rho * rho) * self._chord_var \
                + cfg.slope_rate_var_per_m * abs(dx)
            self._learn_chords(_clip(meas, cfg.slope_limit_rad), meas_var)
        innov_var = prior_var + meas_var
        innov = meas - prior
        gate = cfg.slope_gate_sigma * math.sqrt(innov_var)
        # adapt the point-height variance to the height innovations (robustly clipped)
        height_innov = min(abs(innov), gate) * abs(dx)
        self._height_var = max(0.9 * self._height_var + 0.1 * 0.5 * height_innov ** 2,
                               cfg.ground_height_sigma_m ** 2)
        gain = prior_var / innov_var
        self._slope = _clip(prior + gain * _clip(innov, gate), cfg.slope_limit_rad)
        self._slope_var = (1.0 - gain) * prior_var
        return self._slope

    def _learn_chords(self, chord: float, noise_var: float) -> None:
        """Running statistics of the measured chord slopes (see ``slope_persistence``)."""
        rate = CHORD_LEARNING_RATE
        self._chord_mean += rate * (chord - self._chord_mean)
        dev = chord - self._chord_mean
        floor = self.config.ground_height_sigma_m ** 2
        self._chord_var = max((1.0 - rate) * self._chord_var + rate * (dev * dev - noise_var),
                              floor)
        if self._chord_last is not None:
            self._chord_cov = ((1.0 - rate) * self._chord_cov
                               + rate * dev * (self._chord_last - self._chord_mean))
        self._chord_last = chord

    def predicted_chord_slope(self) -> float:
        """Slope of the coming chord from the current estimate [rad]."""
        if not self.config.slope_persistence:
            return self._slope
        return self._chord_mean + self._chord_rho() * (self._slope - self._chord_mean)

    def _chord_rho(self) -> float:
        """Learnt correlation of successive chord slopes, in [0, 1]."""
        return min(max(self._chord_cov / self._chord_var, 0.0), 1.0)

    def _neutral_angle(self, model: EquivalentModel, speed_mps: float) -> float:
        """Touchdown angle of a symmetric spring-mass stance at this speed [rad]: the leg
        sweeps ``v T_s`` in the half period ``T_s = pi sqrt(M / k')``, half of it ahead."""
        half_period = math.pi * math.sqrt(self.robot.body_mass_kg / model.stiffness_N_per_m)
        reach = 0.5 * speed_mps * half_period / self.robot.leg_rest_length_m
        return math.asin(min(max(reach, -0.5), 0.5))

    def _limited_model(self, model: EquivalentModel, ctx: StrideContext) -> EquivalentModel:
        """The identified model with k', b' rate-limited (see ``model_max_ratio_step``)."""
        step, robot = self.config.model_max_ratio_step, self.robot
        if step is None:
            return model
        k_max = robot.leg_stiffness_N_per_m
        k_new = min(model.stiffness_N_per_m, k_max)
        b_new = model.damping_Ns_per_m
        prev = self._model
        if prev is not None:
            k0, b0 = prev.stiffness_N_per_m, prev.damping_Ns_per_m
            k_new = min(max(k_new, k0 / (1.0 + step)), k0 * (1.0 + step))
            db = step * b0 + robot.leg_damping_Ns_per_m
            b_new = min(max(b_new, b0 - db), b0 + db)
        if ctx.grazes and prev is not None:
            k_new, b_new = prev.stiffness_N_per_m, prev.damping_Ns_per_m
        self._model = replace(model, stiffness_N_per_m=k_new, damping_Ns_per_m=max(b_new, 0.0))
        return self._model

    def _params(self, com: np.ndarray, ground_y: float, model: EquivalentModel) -> np.ndarray:
        """Argument pack of the stride kernel after (gamma, tau), see :func:`solve_shooting`."""
        robot, st = self.robot, self.config.stride
        return np.array([com[1], com[2], com[3], ground_y, model.stiffness_N_per_m,
                         model.damping_Ns_per_m, robot.body_mass_kg, robot.foot_mass_kg,
                         robot.leg_rest_length_m, self.gravity, st.step_s, st.max_stance_s,
                         st.min_leg_fraction])

    def _update_bias(self, ctx: StrideContext, com: np.ndarray, model: EquivalentModel,
                     apex_h: float, apex_v: float) -> None:
        """Bias correction (spec 4.4): the coming apex is the outcome of the previous command."""
        cfg, prev = self.config, self._previous
        if prev is None:
            return
        if cfg.bias_mode == "hindcast":
            if ctx.stance is None or ctx.grazes:
                return
            out = stride(prev.gamma, prev.tau,
                         *self._params(prev.com, ctx.ground_points[-1].y, model),
                         cfg.stride.liftoff_iterations)
            step_h = (out[0] - apex_h) - self._bias_h
            step_v = (out[1] - apex_v) - self._bias_v
        else:
            step_h, step_v = prev.h_des - apex_h, prev.v_des - apex_v
        self._bias_h = _clip(self._bias_h + cfg.bias_gain * step_h, cfg.bias_limit_height_m)
        self._bias_v = _clip(self._bias_v + cfg.bias_gain * step_v, cfg.bias_limit_speed_mps)

    def decide(self, ctx: StrideContext) -> StrideDecision:
        """gamma_td^j and tau_s^j for stride ``ctx.stride`` (spec 4.6)."""
        cfg, robot, g = self.config, self.robot, self.gravity
        # equivalent model of the stance just ended (spec 4.1)
        points = ctx.ground_points
        if ctx.stance is None:
            model = nominal_model(robot)
        else:
            model = self._limited_model(
                identify(ctx.stance, points[-1], robot, cfg.identification), ctx)
        # next touchdown point (eqs 20-23)
        last = points[-1] if points else ctx.initial_ground
        if cfg.slope_filter:
            slope = self._filtered_slope(ctx)
        else:
            slope = slope_estimate(points[-2] if len(points) > 1 else None,
                                   points[-1] if points else None,
                                   cfg.slope_min_dx_m, cfg.slope_limit_rad)
        com = center_of_mass(ctx.body, ctx.foot, robot)
        gamma_prev = self._previous.gamma if self._previous is not None else 0.0
        point, leg = ((com, com_leg_length(robot)) if cfg.com_refinement else
                      (np.asarray(ctx.body, dtype=np.float64), robot.leg_rest_length_m))
        if cfg.slope_filter:
            slope = self.predicted_chord_slope()
        td = predict_touchdown(point, gamma_prev, last, slope, leg, g)
        apex_h, apex_v = apex_from_liftoff(com, robot, g)
        ground_y = td.y
        if cfg.clearance_over_apex_ground:
            x_apex = float(com[0]) + float(com[2]) * max(float(com[3]), 0.0) / g
            ground_y += math.tan(slope) * (td.x - x_apex)
        h_des = desired_apex_height(ctx.targets.clearance_m, ground_y)      # eq 24
        self._update_bias(ctx, com, model, apex_h, apex_v)
        h_aim = h_des
        if cfg.max_apex_drop_m is not None:
            h_aim = max(h_des, apex_h - cfg.max_apex_drop_m)
        h_target = h_aim + self._bias_h
        v_target = ctx.targets.speed_mps + self._bias_v
        # 2-D shooting (spec 4.3 A), warm-started from the previous stride
        prev = self._previous
        starts = [(prev.gamma, prev.tau)] if prev is not None else []
        # a warm start pinned at a bound after a disturbed stride can trap the solver in a
        # vault (gamma at its lower bound) for many strides: a start at the spring-mass
        # gait's neutral angle, no torque, is tried whenever the warm start does not converge
        starts.append((self._neutral_angle(model, com[2]), 0.0))
        so, st = cfg.solver, cfg.stride
        par = self._params(com, td.y, model)
        best = None
        for gamma0, tau0 in starts:
            out = solve_shooting(
                gamma0, tau0, cfg.touchdown_angle_min_rad, cfg.touchdown_angle_max_rad,
                cfg.torque_limit(robot), h_target, v_target, so.height_scale_m,
                so.speed_scale_mps, par, st.liftoff_iterations, so.max_iterations,
                so.tolerance, so.fd_step_angle_rad, so.fd_step_torque_Nm, so.initial_damping,
                so.max_damping_increases)
            if best is None or out[2] < best[2]:
                best = out
            if out[4] == CONVERGED:
                break
        gamma, tau, res, iters, code = best
        self._previous = _Decision(gamma, tau, com, h_des, ctx.targets.speed_mps)
        return StrideDecision(gamma, tau, {
            "predicted_td_x": td.x, "predicted_td_y": td.y,
            "predicted_flight_time": td.flight_time, "flagged": td.flagged,
            "slope_est": slope, "h_des": h_des, "h_aim": h_aim, "h_target": h_target, "v_target": v_target,
            "bias_h": self._bias_h, "bias_v": self._bias_v,
            "apex_h_est": apex_h, "apex_vx_est": apex_v,
            "k_eq": model.stiffness_N_per_m, "b_eq": model.damping_Ns_per_m,
            "E_leg_damping": model.leg_damping_loss_J, "E_ground": model.ground_loss_J,
            "E_foot_arrest": model.foot_arrest_loss_J, "model_identified": model.identified,
            "solver_residual": res, "solver_iterations": iters,
            "solver_status": SOLVER_STATUS[code],
        })


def _clip(value: float, limit: float) -> float:
    return min(max(value, -limit), limit)

