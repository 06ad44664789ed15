"""The lock-step runner: controller and simulated arm in one process on a simulated clock.

At every controller tick t_j = j / controller_rate_hz: the goal scheduled for t_j is taken,
the arm is read, :meth:`Controller.step` runs, its command is sent, and the arm advances to
t_{j+1} (its host loop latches the command at its next 28 Hz tick).  Samples are recorded at
``record_rate_hz`` (20 Hz, like the paper's Capture module) or at every tick.  Deterministic.

Step goals (:class:`GoalEvent`) and streamed segments (:class:`SegmentEvent`) go through the
sequencer's logic, :class:`~selfmotion.setpoints.SetpointStream`: a segment gives the controller
a new setpoint with feed-forward at every tick (the one at τ + ``prediction_s``), its clock
slowed by the last step's speed scale; the samples hold the setpoint at τ and the tracking
error against it, and for a MuJoCo arm the joint torques.

Each recorded row can also be handed to a ``sink`` as it is recorded (the run folder streams
them to samples.csv, so an interrupted run keeps its rows), and ``progress(t, duration_s)`` is
called after every controller tick.  The work of one run is bounded: at most
:data:`MAX_CONTROLLER_TICKS` controller steps and :data:`MAX_SERVO_STEPS` servo steps of the
simulated arm (about 10 minutes of wall time each on a 2-core machine), or
:class:`~selfmotion.errors.InvalidInputError` before anything runs.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ._validate import FloatArray, is_number
from .arm import ArmOptions, HostInterface, SimulatedArm
from .control import ArmGoal, Controller, ControllerOptions, ControllerState, StepInfo
from .errors import InvalidInputError
from .kinematics import Chain
from .recording import Samples, sample_columns, sample_row
from .setpoints import GoalEvent as GoalEvent
from .setpoints import SegmentEvent, SetpointStream, tracking_errors

#: The most controller steps (duration_s × controller_rate_hz) one lock-step run may take.
MAX_CONTROLLER_TICKS = 1_000_000
#: The most servo steps of the simulated arm (duration_s × servo_rate_hz) one run may take.
MAX_SERVO_STEPS = 20_000_000


@dataclass(frozen=True, eq=False)
class LockstepResult:
    """What a lock-step run leaves: recorded ``samples``, the final controller state and info,
    the final measured joints, and the arm's limit counters."""

    samples: Samples
    state: ControllerState
    info: StepInfo
    theta: FloatArray
    arm: HostInterface


def goal_at(schedule: Sequence[GoalEvent], time_s: float) -> ArmGoal | None:
    """The latest goal whose time is at or before ``time_s`` (None before the first)."""
    current = None
    for event in schedule:
        if event.time_s <= time_s + 1e-9:
            current = event.goal
    return current


def make_arm(
    backend: str, robot: Chain, theta0: FloatArray, options: ArmOptions | None
) -> HostInterface:
    """The arm host interface ``backend`` ("simulated": :class:`SimulatedArm`; "mujoco":
    :class:`~selfmotion.mujoco_arm.MujocoArm`, the extra ``mujoco``) at θ₀."""
    if backend == "simulated":
        return SimulatedArm(robot, theta0, options)
    if backend == "mujoco":
        from .mujoco_arm import MujocoArm

        return MujocoArm(robot, theta0, options)
    raise InvalidInputError(f"arm_backend: expected 'simulated' or 'mujoco', got {backend!r}")


def run_lockstep(
    robot: Chain,
    theta0: FloatArray,
    schedule: Sequence[GoalEvent],
    duration_s: float,
    controller_options: ControllerOptions | None = None,
    arm_options: ArmOptions | None = None,
    controller_rate_hz: float = 60.0,
    record_rate_hz: float | None = 20.0,
    sink: Callable[[Sequence[float]], None] | None = None,
    progress: Callable[[float, float], None] | None = None,
    arm_backend: str = "simulated",
    segments: Sequence[SegmentEvent] = (),
) -> LockstepResult:
    """Run the schedule of step goals and ``segments`` for ``duration_s`` seconds (see the
    module docstring).

    The controller steps at t_j = j / ``controller_rate_hz`` for j = 0 … round(duration_s ·
    rate); ``record_rate_hz=None`` records every step.  Samples hold the measured θ the step
    used, the step's diagnostics, the goal or setpoint in force (NaN before the first) and the
    tracking error; with ``arm_backend="mujoco"`` the joint torques.  ``sink(row)`` receives
    each row (in :func:`~selfmotion.recording.sample_columns` order) as it is recorded;
    ``progress(t_s, duration_s)`` is called after each tick.
    """
    if not (is_number(duration_s) and math.isfinite(duration_s) and duration_s > 0):
        raise InvalidInputError(f"duration_s must be > 0, got {duration_s}")
    if not (
        is_number(controller_rate_hz)
        and math.isfinite(controller_rate_hz)
        and controller_rate_hz > 0
    ):
        raise InvalidInputError(f"controller_rate_hz must be > 0, got {controller_rate_hz}")
    if record_rate_hz is not None and not (
        is_number(record_rate_hz) and math.isfinite(record_rate_hz) and record_rate_hz > 0
    ):
        raise InvalidInputError(f"record_rate_hz must be > 0 or None, got {record_rate_hz}")
    servo_rate_hz = (arm_options or ArmOptions()).servo_rate_hz
    for what, count, limit in (
        (
            "controller steps (duration_s × controller_rate_hz)",
            duration_s * controller_rate_hz,
            MAX_CONTROLLER_TICKS,
        ),
        ("servo steps (duration_s × servo_rate_hz)", duration_s * servo_rate_hz, MAX_SERVO_STEPS),
    ):
        if count > limit:
            raise InvalidInputError(f"{count:.3g} {what}: more than the {limit:.0e} a run may take")
    bad = [e for e in schedule if not isinstance(e, GoalEvent)]
    if bad:
        raise InvalidInputError(
            f"schedule: expected GoalEvent entries, got {type(bad[0]).__name__}"
        )
    times = [e.time_s for e in schedule]
    if times != sorted(times):
        raise InvalidInputError(f"goal times must be non-decreasing, got {times}")
    for event in schedule:
        event.goal.check_for(robot)
    ctrl = Controller(robot, controller_options)
    stream = SetpointStream(robot, schedule, segments, ctrl.options.prediction_s)
    arm = make_arm(arm_backend, robot, theta0, arm_options)
    state = ctrl.start(arm.read().theta)
    dt = 1.0 / controller_rate_hz
    k0 = max(robot.n - robot.m, 0)
    columns = sample_columns(robot.n, robot.m, k0, torques=arm_backend == "mujoco")
    rows = []
    steps = round(duration_s * controller_rate_hz)
    next_record = 0.0
    info: StepInfo | None = None
    for j in range(steps + 1):
        t = j * dt
        point = stream.at(t, 1.0 if info is None else info.scale)
        goal = None if point is None else point.goal
        reading = arm.read()
        command, state, info = ctrl.step(state, goal, reading.theta, dt)
        if record_rate_hz is None or t + 1e-9 >= next_record:
            errors = None
            if point is not None:
                sp = point.setpoint
                goal_x, goal_p = robot.task.coordinates(sp.pose), sp.p
                feed = sp.goal(robot.task)
                goal_twist, goal_p_rate = feed.twist, feed.p_rate
                errors = tracking_errors(robot, reading.theta, info.p, sp.pose, sp.p)
            else:
                goal_x, goal_p = np.full(robot.m, np.nan), np.full(k0, np.nan)
                goal_twist, goal_p_rate = None, None
            row = sample_row(
                t,
                reading.theta,
                info.x,
                goal_x,
                info.p,
                info.q,
                goal_p,
                info.theta_dot,
                reading.theta_dot,
                info.cos_mu,
                info.mu,
                info.epsilon,
                info.rank,
                info.anchors,
                info.goal_time,
                info.scale,
                info.mode,
                info.status,
                goal_twist,
                goal_p_rate,
                errors,
                reading.torque if arm_backend == "mujoco" else None,
            )
            rows.append(row)
            if sink is not None:
                sink(row)
            if record_rate_hz is not None:
                next_record += 1.0 / record_rate_hz
        if j == steps:
            break
        arm.send(command)
        arm.advance((j + 1) * dt)
        if progress is not None:
            progress((j + 1) * dt, duration_s)
    assert info is not None
    return LockstepResult(Samples.from_rows(columns, rows), state, info, arm.read().theta, arm)
