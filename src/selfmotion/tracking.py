"""Tracking mode: stream a trajectory's setpoints to the controller at its rate (Sec. 3's remedy).

The paper says it plainly (Sec. 3): "we are not tracking a path … We could reduce the errors by
giving the system high level goals at a higher frequency".  :func:`track` does that in lock
step with an arm host interface (the kinematic :class:`~selfmotion.arm.SimulatedArm` by default,
or :class:`~selfmotion.mujoco_arm.MujocoArm`): every controller period it reads the joints,
gives the controller the setpoint at the trajectory's clock τ with its feed-forward (twist and
ṗ, :meth:`selfmotion.paths.Setpoint.goal`), sends the command and advances the arm.

**Latency.**  With ``ControllerOptions.prediction_s`` > 0 the controller evaluates its law at
the configuration the arm will have while it executes the command; the setpoint given is the
one at τ + prediction_s, so both look the same time ahead (:func:`tracking_options` gives the
values for a host's rate).

**Time scaling.**  When the speed limits bind, the controller scales θ̇ uniformly by 1/s
(``StepInfo.scale`` = s ≥ 1) so the path is kept; the setpoint's clock then runs slower by
the same factor, τ += dt / s, instead of running ahead of the arm.  ``TrackingResult.tau``
records it.  After the trajectory's end the last setpoint (at rest) is held for ``settle_s``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ._validate import FloatArray, check_number
from .arm import ArmOptions, ArmReading, SimulatedArm
from .control import Controller, ControllerOptions, JointCommand, StepInfo
from .errors import InvalidInputError
from .kinematics import Chain
from .paths import Trajectory


class HostInterface(Protocol):
    """What :func:`track` needs of an arm: SimulatedArm's and MujocoArm's interface."""

    def send(self, command: JointCommand) -> None: ...

    def advance(self, until_s: float) -> None: ...

    def read(self) -> ArmReading: ...


@dataclass(frozen=True, eq=False)
class TrackingResult:
    """A tracking run, one row per controller step: ``time`` [s], the setpoint clock ``tau``
    [s], measured ``theta`` (N, n), the measured hand pose ``hand`` (N, 4, 4) and the setpoint
    at τ ``setpoint`` (N, 4, 4; the controller is given the one at τ + prediction_s), ``p`` and
    ``p_setpoint`` (N, k), the speed ``scale`` (N,), and the
    last step's ``info``."""

    time: FloatArray
    tau: FloatArray
    theta: FloatArray
    hand: FloatArray
    setpoint: FloatArray
    p: FloatArray
    p_setpoint: FloatArray
    scale: FloatArray
    info: StepInfo

    def position_error(self) -> FloatArray:
        """|d_hand − d_setpoint| [m] per row (the lag behind the setpoint, not the path)."""
        return np.asarray(
            np.linalg.norm(self.hand[:, :3, 3] - self.setpoint[:, :3, 3], axis=1), dtype=np.float64
        )


#: Prediction of :func:`tracking_options` in host periods.  A command waits on average half a
#: period for its latch and then runs for one, so its middle is about one period ahead; the
#: joint velocity estimate from two readings lags by part of a period, and 0.86 periods gave
#: the smallest hand excursion of the self-motion ramp on the iiwa14, Panda and K-1207 in a
#: sweep of 0.75–1.1 periods at gains 5 and 8 (tests/test_tracking.py checks the result).
PREDICTION_PERIODS = 0.86


def tracking_options(
    host_rate_hz: float = 1.0 / 0.036, gain: float = 8.0, **overrides: Any
) -> ControllerOptions:
    """Controller options for tracking through a host interface latching at ``host_rate_hz``:
    gains of ``gain`` [1/s] on the pose and p errors and a prediction of
    :data:`PREDICTION_PERIODS` host periods (0.031 s at the paper's 28 Hz).  ``overrides`` are
    further ControllerOptions fields."""
    period = 1.0 / check_number(
        host_rate_hz, "host_rate_hz", low=0.1, high=1e5, error=InvalidInputError
    )
    fields: dict[str, Any] = {
        "gain": gain,
        "self_motion_gain": gain,
        "prediction_s": min(1.0, PREDICTION_PERIODS * period),
    }
    fields.update(overrides)
    return ControllerOptions(**fields)


def track(
    robot: Chain,
    theta0: FloatArray,
    trajectory: Trajectory,
    *,
    controller_options: ControllerOptions | None = None,
    arm_options: ArmOptions | None = None,
    arm: HostInterface | None = None,
    controller_rate_hz: float = 60.0,
    settle_s: float = 1.0,
    max_steps: int = 1_000_000,
) -> TrackingResult:
    """Run ``trajectory`` on ``arm`` (a new SimulatedArm at θ₀ by default) at
    ``controller_rate_hz`` (module docstring).  ``settle_s`` [s] of the final setpoint follow
    the trajectory's end; more than ``max_steps`` steps raise :class:`InvalidInputError`."""
    if not isinstance(trajectory, Trajectory):
        raise InvalidInputError(
            f"trajectory: expected a Trajectory, got {type(trajectory).__name__}"
        )
    rate = check_number(
        controller_rate_hz, "controller_rate_hz", low=1.0, high=10_000.0, error=InvalidInputError
    )
    settle = check_number(settle_s, "settle_s", low=0.0, high=3600.0, error=InvalidInputError)
    ctrl = Controller(robot, controller_options)
    state = ctrl.start(theta0)
    host = arm if arm is not None else SimulatedArm(robot, state.theta, arm_options)
    dt = 1.0 / rate
    lead = ctrl.options.prediction_s
    expected = (trajectory.duration + settle) * rate
    if expected > max_steps:
        raise InvalidInputError(
            f"the run needs about {expected:.0f} steps (> max_steps = {max_steps}): shorten it"
        )
    rows: dict[str, list[FloatArray | float]] = {
        k: [] for k in ("time", "tau", "theta", "hand", "setpoint", "p", "p_setpoint", "scale")
    }
    tau = 0.0
    t = 0.0
    end = trajectory.duration
    settle_until: float | None = None
    info: StepInfo | None = None
    for step in range(max_steps):
        reading = host.read()
        sp = trajectory.sample(min(tau, end))
        ahead = trajectory.sample(min(tau + lead, end)) if lead > 0.0 else sp
        goal = ahead.goal(robot.task)
        command, state, info = ctrl.step(state, goal, reading.theta, dt)
        rows["time"].append(t)
        rows["tau"].append(tau)
        rows["theta"].append(reading.theta)
        rows["hand"].append(robot.fk(reading.theta))
        rows["setpoint"].append(sp.pose)
        rows["p"].append(state.p.copy())
        rows["p_setpoint"].append(sp.p)
        rows["scale"].append(info.scale)
        host.send(command)
        t = (step + 1) * dt
        host.advance(t)
        # The speed scale and the acceleration stage's time scaling (selfmotion.control).
        tau += dt * max(0.0, info.acceleration_scale) / max(1.0, info.scale)
        if tau >= end and settle_until is None:
            settle_until = t + settle
        if settle_until is not None and t >= settle_until - 1e-12:
            break
    assert info is not None
    return TrackingResult(
        time=np.asarray(rows["time"], dtype=np.float64),
        tau=np.asarray(rows["tau"], dtype=np.float64),
        theta=np.asarray(rows["theta"], dtype=np.float64),
        hand=np.asarray(rows["hand"], dtype=np.float64),
        setpoint=np.asarray(rows["setpoint"], dtype=np.float64),
        p=np.asarray(rows["p"], dtype=np.float64),
        p_setpoint=np.asarray(rows["p_setpoint"], dtype=np.float64),
        scale=np.asarray(rows["scale"], dtype=np.float64),
        info=info,
    )


__all__ = ["PREDICTION_PERIODS", "HostInterface", "TrackingResult", "track", "tracking_options"]
