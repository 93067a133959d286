"""The robot's embedded motor driver law: what a hardware driver must do with each sensor tick.

The simulator's engine (:mod:`monopod_sim.engine`) compiles these same functions with numba,
so the simulated robot and a hardware driver that calls them run one law. Per sensor tick k
(docs/architecture.md, zero-order hold until tick k+1):

1. **Contact rule.** ``in_contact = next_in_contact(in_contact, force_axial, touchdown_N,
   liftoff_N)`` on the *published* (noisy) axial foot force
   (:mod:`monopod_msgs_py.contact_rule`); the controller applies the same rule to the same
   samples, so both agree on every stance.
2. **Hip torque.** :func:`hip_torque`: in flight a PD servo on the measured leg angle toward
   the stride command's touchdown angle, in stance the command's constant stance torque;
   either saturated at the actuator's torque limit (paper assumption iii).
   The torque decided at tick k is held over the interval [t_k, t_k+1); the
   ``joint_states`` effort of tick k reports the torque held over the interval that *ends*
   at tick k (decided at tick k-1), as a current sensor would read it.
3. **Command matching** (:class:`CommandSelector`). A command is in force from its arrival
   until a newer one arrives: newer = larger stride index, or the same index with a later
   stamp (a graze re-sends the pending stride). Older or duplicate commands are ignored;
   the stride index :data:`SAFE_STRIDE` (0) is the controller's safe command, applied at once.
4. **Safe hold.** Without a new command within :data:`COMMAND_TIMEOUT_S` of a decision tick
   (a liftoff tick by the contact rule) the driver holds :data:`SAFE_COMMAND`: leg to
   neutral, no stance torque, until a newer command arrives (which then applies at once).

:class:`DriverLoop` puts 1-4 together for a driver node (:mod:`monopod_hardware`). The law
functions are plain Python on floats (no numpy, no ROS), callable as they are from a driver
node and compilable by numba.
"""
from __future__ import annotations

from dataclasses import dataclass

from monopod_msgs_py.contact_rule import ContactThresholds, next_in_contact
from monopod_msgs_py.ranges import bounded, check

__all__ = ["COMMAND_TIMEOUT_S", "SAFE_COMMAND", "SAFE_STRIDE", "CommandSelector", "ContactThresholds",
           "DriverLoop", "DriverParams", "hip_torque", "next_in_contact"]

SAFE_COMMAND: tuple[float, float] = (0.0, 0.0)
"""(touchdown angle [rad], stance torque [N*m]) held when stride commands stop coming."""
SAFE_STRIDE = 0
"""Stride index of the controller's safe command (sent when its time base or its estimate
broke): the driver applies it at once and holds it."""
COMMAND_TIMEOUT_S = 0.05
"""Default time after a decision tick without a new command before the driver holds
:data:`SAFE_COMMAND` [s]: a flight lasts 0.2-0.5 s, so a command this late still steers the
touchdown, while a dead controller is caught within a few centimetres of travel."""


@dataclass(frozen=True)
class DriverParams:
    """The robot's embedded motor driver: flight PD servo, run at the sensor rate.

    Defaults: critically damped at 60 rad/s for the swing inertia mu*L^2 ~ 0.040 kg m^2
    (design note 4.5).

    Attributes
    ----------
    kp_Nm_per_rad : float
        Proportional gain of the flight servo [N*m/rad].
    kd_Nms_per_rad : float
        Derivative gain on the measured leg angle rate [N*m*s/rad].
    """

    kp_Nm_per_rad: float = bounded(144.0, 0.0, 1e5, unit="N m/rad")
    kd_Nms_per_rad: float = bounded(4.8, 0.0, 1e4, unit="N m s/rad")

    def __post_init__(self) -> None:
        check(self)


def hip_torque(in_contact: bool, touchdown_angle: float, stance_torque: float,
               leg_angle: float, leg_angle_rate: float, kp: float, kd: float,
               torque_limit: float) -> float:
    """Hip torque [N*m] the driver holds from this tick to the next (design note 4.5).

    Parameters
    ----------
    in_contact : bool
        Contact state after this tick's force sample (the contact rule).
    touchdown_angle, stance_torque : float
        The stride command in force: gamma_td [rad] and tau_s [N*m].
    leg_angle, leg_angle_rate : float
        This tick's measured leg angle [rad] and rate [rad/s].
    kp, kd : float
        Flight servo gains (:class:`DriverParams`).
    torque_limit : float
        Actuator limit |tau| <= torque_limit [N*m].

    Returns
    -------
    float
        Flight: ``kp (gamma_td - gamma) - kd gamma_dot``; stance: ``tau_s``; both saturated.
    """
    if in_contact:
        tau = stance_torque
    else:
        tau = kp * (touchdown_angle - leg_angle) - kd * leg_angle_rate
    return min(torque_limit, max(-torque_limit, tau))


class CommandSelector:
    """The stride command in force, by contract v2's matching rule (module docstring, 3).

    Attributes
    ----------
    command : (float, float)
        (gamma_td [rad], tau_s [N*m]) in force; :data:`SAFE_COMMAND` before the first.
    stride, stamp_ns : int or None
        Stride index and stamp of the newest command applied (None before the first).
    safe : bool
        Whether the safe command is in force (none yet, timeout, or the controller's).
    ignored, skipped : int
        Commands ignored as older than the one in force; stride indices never received.
    """

    def __init__(self) -> None:
        self.command: tuple[float, float] = SAFE_COMMAND
        self.stride: int | None = None
        self.stamp_ns: int | None = None
        self.safe = True
        self.ignored = 0
        self.skipped = 0

    def offer(self, stride: int, stamp_ns: int, touchdown_angle: float,
              stance_torque: float) -> bool:
        """Apply a received command if it is newer than the one in force; whether it was."""
        if stride == SAFE_STRIDE:
            self.hold_safe()
            return True
        if self.stride is not None and (stride, stamp_ns) <= (self.stride, self.stamp_ns):
            self.ignored += 1
            return False
        if self.stride is not None and stride > self.stride + 1:
            self.skipped += stride - self.stride - 1
        self.stride, self.stamp_ns = stride, stamp_ns
        self.command = (float(touchdown_angle), float(stance_torque))
        self.safe = False
        return True

    def hold_safe(self) -> None:
        """Hold :data:`SAFE_COMMAND` until a newer command arrives."""
        self.command = SAFE_COMMAND
        self.safe = True


class DriverLoop:
    """The whole per-tick driver law of contract v2 for a driver node, on integer stamps.

    Call :meth:`on_command` from the command subscription and :meth:`step` once per tick
    with the values the driver publishes for that tick; :meth:`step` returns the torque to
    hold until the next tick.

    Parameters
    ----------
    params : DriverParams
        Flight servo gains.
    thresholds : ContactThresholds
        The contact rule (``ContactThresholds.for_robot`` of the robot's weight and noise).
    torque_limit_Nm : float
        Actuator limit.
    command_timeout_s : float
        Safe hold after a decision tick without a new command.

    Attributes
    ----------
    in_contact : bool
        Contact state after the last tick.
    decisions, timeouts, late_commands, unanswered : int
        Liftoff ticks seen; safe holds by timeout; commands that came after the timeout;
        decision ticks that got no command before the next one.
    latency_ns : list of int
        Per answered decision tick: command arrival minus the driver's liftoff tick stamp.
    """

    def __init__(self, params: DriverParams, thresholds: ContactThresholds,
                 torque_limit_Nm: float, command_timeout_s: float = COMMAND_TIMEOUT_S) -> None:
        if not command_timeout_s > 0.0:
            raise ValueError(f"command_timeout_s must be > 0, got {command_timeout_s!r}")
        self.params = params
        self.thresholds = thresholds
        self.torque_limit_Nm = torque_limit_Nm
        self.timeout_ns = round(command_timeout_s * 1e9)
        self.selector = CommandSelector()
        self.in_contact = False
        self.awaiting_ns: int | None = None
        self.decisions = self.timeouts = self.late_commands = self.unanswered = 0
        self.latency_ns: list[int] = []

    def on_command(self, stride: int, stamp_ns: int, touchdown_angle: float,
                   stance_torque: float, now_ns: int) -> bool:
        """A command arrived at ``now_ns`` (the driver's clock); whether it applies."""
        applied = self.selector.offer(stride, stamp_ns, touchdown_angle, stance_torque)
        if applied and stride != SAFE_STRIDE and self.awaiting_ns is not None:
            latency = now_ns - self.awaiting_ns
            self.latency_ns.append(latency)
            if latency > self.timeout_ns:
                self.late_commands += 1
            self.awaiting_ns = None
        return applied

    def step(self, stamp_ns: int, force_axial_N: float, leg_angle: float,
             leg_angle_rate: float) -> float:
        """Contact rule, decision tick, timeout and hip torque for the tick ``stamp_ns``."""
        was = self.in_contact
        self.in_contact = next_in_contact(was, force_axial_N, self.thresholds.touchdown_N,
                                          self.thresholds.liftoff_N)
        if was and not self.in_contact:          # liftoff: the controller decides now
            self.decision(stamp_ns)
        else:
            self.expire(stamp_ns)
        gamma_td, tau_s = self.selector.command
        return hip_torque(self.in_contact, gamma_td, tau_s, leg_angle, leg_angle_rate,
                          self.params.kp_Nm_per_rad, self.params.kd_Nms_per_rad,
                          self.torque_limit_Nm)

    def decision(self, stamp_ns: int) -> None:
        """The tick ``stamp_ns`` is a decision (liftoff) tick: wait for its command.

        :meth:`step` calls it; a driver whose contact rule runs elsewhere (the simulator's
        compiled engine) calls it for each liftoff tick instead.
        """
        self.decisions += 1
        if self.awaiting_ns is not None:
            self.unanswered += 1
        self.awaiting_ns = stamp_ns

    def expire(self, stamp_ns: int) -> bool:
        """Safe hold if the tick ``stamp_ns`` is more than the timeout after a decision tick
        still without its command; whether the hold began now. :meth:`step` calls it on every
        tick that is not a decision tick; a driver whose torque is computed elsewhere calls
        it before that tick's torque."""
        if (self.awaiting_ns is not None and not self.selector.safe
                and stamp_ns - self.awaiting_ns > self.timeout_ns):
            self.selector.hold_safe()
            self.timeouts += 1
            return True
        return False
