"""A simulated arm host interface after the paper's Robotics Research controller (Sec. 3).

The real controller has a host interface loop of 36 ms (28 Hz) that accepts joint velocity or
joint position commands, and joint servo loops at 512–10,240 Hz.  The simulation keeps that
structure, deterministic given its options:

* host loop (``host_rate_hz``, 28 Hz): at each host tick the latest command sent is latched;
  commands sent between ticks wait for the next one (the real interface's latency).
* servo loop (``servo_rate_hz``, 512 Hz): the joint velocity follows its target with a first
  order response, θ̈ = (θ̇_target − θ̇) / τ (``velocity_time_constant_s``), integrated exactly
  over each servo step; a position command's target velocity is
  clip(``position_gain`` · (θ_cmd − θ), ±θ̇_max).
* limits, enforced as hardware does and counted (never silently): a velocity command beyond a
  speed limit is saturated at the limit (``speed_saturations`` counts the servo steps in which
  that happened; a position command's target velocity is clipped by design and not counted); a
  joint reaching a position limit stops there, its velocity set to 0 (``limit_stops`` counts
  the servo steps in which a joint was stopped); a position command beyond a limit is rejected
  with :class:`JointLimitError` when it is sent.  :class:`SimulatedArm` also saturates a
  velocity command that changes faster than the acceleration limits allow
  (``Chain.acceleration_limits``; none where inf) when it is latched: where |v − v_prev| >
  a (t_sent − t_sent,prev + one servo period, the arm's clock resolution) on some joint,
  against the velocity command latched before it (or, after a position command or a stop,
  where |v − θ̇_servo| > a · host period), the change is scaled by one factor to the tightest
  joint's limit (its direction kept) and counted in ``acceleration_saturations`` (a position
  command's servo profile is its own design, as for speed: not limited or counted).
* measurements: θ and θ̇ at the last servo tick at or before the read, θ with optional
  independent Gaussian noise per joint and read (``noise_std_rad``, drawn from ``seed``).
* command validity, as industrial host interfaces have it (a streaming interface that stops the
  arm when its commands stop coming): a command sent with its time stamp,
  ``send(command, sent_s=t)``, is executed only until t + ``command_validity_s`` on the arm's
  own clock.  From the first servo tick at or after that deadline the servo loop executes stop
  (target velocity 0, so the arm comes to rest with the time constant τ) until a newer command
  is latched; ``command_expiries`` counts the commands that expired.  A command sent without a
  time stamp is held until it is replaced (the lock-step runner's: its one simulated clock
  drives controller and arm together, so no command can age).  The validity must exceed the
  host period plus the sender's period (a command can be that old when it is latched): with
  the 36 ms host loop and a 60 Hz sender that is 53 ms, so the default is 0.1 s.  A joint
  moving at v when the commands stop travels at most v·(command_validity_s + τ) before it
  rests: 0.055 rad at 0.5 rad/s, 0.13 rad at the K-1207's 1.2 rad/s limit.
* :meth:`SimulatedArm.halt`: the stop input a supervisor has on a real controller — stop from
  the next servo tick, without waiting for the host loop, and hold until a newer command is
  sent and latched.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validate import FloatArray, check_integer, check_number, is_number
from .control.records import JointCommand
from .errors import InvalidInputError, JointLimitError, OptionsError
from .kinematics import Chain

#: Stated bounds of :class:`ArmOptions` (the experiment-file limits): a host loop of at most
#: 10 kHz, a servo loop of at most 100 kHz (real joint servos run 1–20 kHz; a simulated second
#: costs one step per servo tick) and measurement noise of at most 0.1 rad.
MAX_HOST_RATE_HZ = 10_000.0
MAX_SERVO_RATE_HZ = 100_000.0
MAX_NOISE_STD_RAD = 0.1


@dataclass(frozen=True)
class ArmOptions:
    """Options of :class:`SimulatedArm` (units in the names).

    host_rate_hz: host interface loop (28 Hz: a 36 ms loop, Sec. 3); servo_rate_hz: the joint
    servo loop, at least the host rate (512 Hz, the paper's position loop);
    velocity_time_constant_s: τ of the first-order velocity response; position_gain_per_s: the
    position loop's gain; noise_std_rad: standard deviation of the measurement noise on θ;
    seed: seed (an integer >= 0) of the noise generator; command_validity_s: how long a
    time-stamped command is executed after its time stamp (0.1 s by default; at most 1 s; see
    the module docstring).
    """

    host_rate_hz: float = 1.0 / 0.036
    servo_rate_hz: float = 512.0
    velocity_time_constant_s: float = 0.01
    position_gain_per_s: float = 20.0
    noise_std_rad: float = 0.0
    seed: int = 0
    command_validity_s: float = 0.1

    #: Upper bound of ``command_validity_s`` [s]: a longer hold is no guard.
    MAX_COMMAND_VALIDITY_S = 1.0

    def __post_init__(self) -> None:
        for name in ("velocity_time_constant_s", "position_gain_per_s"):
            check_number(getattr(self, name), name, low=0.0, low_open=True)
        check_number(
            self.host_rate_hz, "host_rate_hz", low=0.0, low_open=True, high=MAX_HOST_RATE_HZ
        )
        check_number(
            self.servo_rate_hz, "servo_rate_hz", low=0.0, low_open=True, high=MAX_SERVO_RATE_HZ
        )
        check_number(self.noise_std_rad, "noise_std_rad", low=0.0, high=MAX_NOISE_STD_RAD)
        check_integer(self.seed, "seed", low=0)
        check_number(
            self.command_validity_s,
            "command_validity_s",
            low=0.0,
            low_open=True,
            high=self.MAX_COMMAND_VALIDITY_S,
        )
        if self.servo_rate_hz < self.host_rate_hz:
            raise OptionsError("servo_rate_hz must not be below host_rate_hz")


@dataclass(frozen=True, eq=False)
class ArmReading:
    """One measurement: ``time_s`` [s], joints ``theta`` [rad], velocities ``theta_dot`` [rad/s];
    ``torque`` [N·m or N] the joint torques last applied, for an arm that has them (MuJoCo),
    else None."""

    time_s: float
    theta: FloatArray
    theta_dot: FloatArray
    torque: FloatArray | None = None


class HostInterface(ABC):
    """An arm's host interface (module docstring): :meth:`send` a command, :meth:`advance`
    time, :meth:`read` the joints.  The host loop — latching, command validity, :meth:`halt`,
    the target velocity of a latched command — is here; a subclass is the plant behind it
    (:meth:`_servo`, one servo step, and :meth:`read`): :class:`SimulatedArm` the kinematic
    first-order servo, :class:`selfmotion.mujoco_arm.MujocoArm` rigid-body physics.

    Counters: ``commands_latched`` (host ticks so far), ``speed_saturations`` and
    ``limit_stops`` (servo steps), ``acceleration_saturations`` (latched commands),
    ``command_expiries`` (commands that outlived their validity) and ``halts`` (see the
    module docstring).
    """

    def __init__(self, robot: Chain, theta0: Any, options: ArmOptions | None = None) -> None:
        if not isinstance(robot, Chain):
            raise InvalidInputError(f"robot: expected a Chain, got {type(robot).__name__}")
        self.robot = robot
        self.options = options or ArmOptions()
        th = robot.check_joints(theta0, "theta0")
        if th.ndim != 1:
            raise InvalidInputError(f"theta0: expected shape ({robot.n},), got {th.shape}")
        lim = robot.position_limits
        if np.any(th < lim[:, 0]) or np.any(th > lim[:, 1]):
            raise JointLimitError(f"theta0 is outside the position limits: {th}")
        self._lower, self._upper = lim[:, 0], lim[:, 1]
        self._speed = robot.speed_limits
        self._acceleration = robot.acceleration_limits
        self._theta0 = th.copy()
        self._time = 0.0
        self._servo_step = 0
        self._host_period = 1.0 / self.options.host_rate_hz
        self._servo_period = 1.0 / self.options.servo_rate_hz
        self._next_host = 0.0
        self._stop = JointCommand.stop(robot.n)
        self._pending: JointCommand = self._stop
        self._active: JointCommand = self._pending
        self._pending_expires = math.inf
        self._active_expires = math.inf
        self._expired = False
        self._sent = 0  # commands sent so far; the latched one is number self._latched
        self._latched = 0
        self._rng = np.random.default_rng(self.options.seed)
        self._pending_sent_at = self._active_sent_at = 0.0
        self.speed_saturations = 0
        self.acceleration_saturations = 0
        self.limit_stops = 0
        self.commands_latched = 0
        self.command_expiries = 0
        self.halts = 0

    @property
    def time_s(self) -> float:
        """Simulated time [s]."""
        return self._time

    @property
    def active_command(self) -> JointCommand:
        """The command the servo loop is executing: the one latched at the last host tick, or
        stop once that one has expired (or after :meth:`halt`)."""
        return self._stop if self._expired else self._active

    @property
    def expired(self) -> bool:
        """True while the latched command has outlived its validity (the arm is stopping or
        stopped by itself)."""
        return self._expired

    def send(self, command: JointCommand, sent_s: float | None = None) -> None:
        """Queue a command; it takes effect at the next host tick (the first at or after now).

        ``sent_s``: the command's time stamp [s, on the arm's clock]; it is then executed only
        until ``sent_s + command_validity_s`` (module docstring).  None: held until replaced.
        A position command beyond a position limit raises :class:`JointLimitError`.
        """
        if sent_s is not None and not (is_number(sent_s) and math.isfinite(sent_s)):
            raise InvalidInputError(f"sent_s: expected a finite time [s] or None, got {sent_s!r}")
        if not isinstance(command, JointCommand):
            raise InvalidInputError(
                f"command: expected a JointCommand, got {type(command).__name__}"
            )
        if command.values.shape != (self.robot.n,):
            raise InvalidInputError(
                f"command: expected {self.robot.n} joint values, got {command.values.shape}"
            )
        if command.mode == "position":
            bad = (command.values < self._lower) | (command.values > self._upper)
            if bad.any():
                joints = [int(i) + 1 for i in np.flatnonzero(bad)]
                raise JointLimitError(f"position command beyond the limits on joints {joints}")
        self._pending = command
        self._sent += 1
        self._pending_expires = (
            math.inf if sent_s is None else float(sent_s) + self.options.command_validity_s
        )
        self._pending_sent_at = self._time

    def halt(self) -> None:
        """Stop from the next servo tick, bypassing the host loop, until a newer command is
        sent and latched (the stop input of a supervisor; counted in ``halts``)."""
        self._pending = self._active = self._stop
        self._pending_expires = self._active_expires = math.inf
        self._expired = False
        self.halts += 1

    def advance(self, until_s: float) -> None:
        """Run host and servo loops up to simulated time ``until_s`` [s] (the last servo tick
        at or before it); a host tick falls on the first servo tick at or after its time."""
        if not (is_number(until_s) and math.isfinite(until_s)):
            raise InvalidInputError(f"advance: expected a finite time [s], got {until_s!r}")
        if until_s < self._time - 1e-12:
            raise InvalidInputError(f"advance: time goes backwards ({until_s} < {self._time})")
        while True:
            t_next = (self._servo_step + 1) * self._servo_period
            if t_next > until_s + 1e-12:
                break
            if self._time + 1e-12 >= self._next_host:
                if self._latched != self._sent:  # a newer command: its own validity
                    self._active = self._limit_acceleration(self._pending)
                    self._active_sent_at = self._pending_sent_at
                    self._active_expires = self._pending_expires
                    self._expired = False
                    self._latched = self._sent
                self.commands_latched += 1
                self._next_host += self._host_period
            if not self._expired and self._time + 1e-12 >= self._active_expires:
                self._expired = True
                self.command_expiries += 1
            self._servo(t_next - self._time)
            self._servo_step += 1
            self._time = t_next

    def _limit_acceleration(self, command: JointCommand) -> JointCommand:
        """``command`` as the host loop latches it (unchanged here; :class:`SimulatedArm`
        saturates velocity commands to the acceleration limits)."""
        return command

    def _target_velocity(self, theta: FloatArray) -> FloatArray:
        """θ̇* of the executed command at θ: the velocity command; for a position command
        clip(k_p (θ_cmd − θ), ±θ̇_max); 0 for stop.  A velocity command beyond a speed limit is
        saturated at the limit and counted in ``speed_saturations`` (module docstring)."""
        cmd = self.active_command
        if cmd.mode == "velocity":
            target = cmd.values
        elif cmd.mode == "position":
            target = self.options.position_gain_per_s * (cmd.values - theta)
            target = np.clip(target, -self._speed, self._speed)
        else:
            target = np.zeros(self.robot.n)
        over = np.abs(target) > self._speed
        if over.any():
            self.speed_saturations += 1
            target = np.clip(target, -self._speed, self._speed)
        return np.asarray(target, dtype=np.float64)

    @abstractmethod
    def _servo(self, h: float) -> None:
        """Advance the plant by one servo step of h [s] under :attr:`active_command`."""

    @abstractmethod
    def read(self) -> ArmReading:
        """Measured joints and velocities at the current time."""


class SimulatedArm(HostInterface):
    """The simulated (kinematic) arm: the first-order velocity servo of the module docstring
    behind :class:`HostInterface`."""

    def __init__(self, robot: Chain, theta0: Any, options: ArmOptions | None = None) -> None:
        super().__init__(robot, theta0, options)
        self._theta = self._theta0.copy()
        self._theta_dot = np.zeros(robot.n)

    def _limit_acceleration(self, command: JointCommand) -> JointCommand:
        """``command`` as latched: a velocity command saturated to the acceleration limits
        against the last velocity command (or the servo's θ̇) over the time between their
        sends, and counted (module docstring); any other command unchanged."""
        if command.mode != "velocity":
            return command
        last = self._active
        if last.mode == "velocity" and not self._expired:
            prev = last.values
            # The arm's clock runs in servo ticks: a send time is known to one servo period.
            elapsed = self._pending_sent_at - self._active_sent_at + self._servo_period
        else:
            # From a position command or a stop: the servo's θ̇, over the host period the
            # command will be held for.
            prev, elapsed = self._theta_dot, self._host_period
        change = command.values - prev
        need = float(np.max(np.abs(change) / (self._acceleration * elapsed)))
        if not need > 1.0 + 1e-9:
            return command
        self.acceleration_saturations += 1
        return JointCommand("velocity", prev + change / need)

    def _servo(self, h: float) -> None:
        target = self._target_velocity(self._theta)
        a = math.exp(-h / self.options.velocity_time_constant_s)
        tau = self.options.velocity_time_constant_s
        # Exact integral of the first-order response over the step.
        v0 = self._theta_dot
        theta = self._theta + target * h + (v0 - target) * tau * (1.0 - a)
        v = target + (v0 - target) * a
        # The drives' acceleration limit: where the response would change θ̇ by more than
        # a h, θ̇ ramps at ±a instead (θ advances by the ramp's mean velocity).
        hit = (theta > self._upper) | (theta < self._lower)
        if hit.any():
            self.limit_stops += 1
            theta = np.clip(theta, self._lower, self._upper)
            v = np.where(hit, 0.0, v)
        self._theta, self._theta_dot = theta, v

    def read(self) -> ArmReading:
        """Measured joints (with noise if configured) at the current time."""
        theta = self._theta
        if self.options.noise_std_rad > 0:
            theta = theta + self._rng.normal(0.0, self.options.noise_std_rad, theta.shape)
        return ArmReading(self._time, theta.copy(), self._theta_dot.copy())
