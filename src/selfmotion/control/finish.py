"""Stages *status* and *command* of a step, and the step without a goal (*idle*).

Status: ``reached`` (every tolerance met), ``unreachable`` (no progress for ``stall_steps``
steps), ``joint_limit`` (a position limit binds), ``singular`` (J has lost rank or is
damped), else ``moving``.  Command: "stop" once unreachable (the arm rests where it came
closest rather than hunt around the closest point), a joint position θ + θ̇ h near the goal,
else the joint velocity θ̇.  The fast kernel's ``_status`` and ``_command`` (in ``_finish``)
and its section ``# ---- idle`` compute the same.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .._validate import FloatArray
from ..coordinates import SelfMotionTracker
from .codes import StatusName
from .limits import JointBounds
from .options import ControllerOptions
from .records import CommandMode, JointCommand
from .state import ControllerState, StepInfo, tracker_facts


def step_status(
    error: float,
    steps_without_progress: int,
    limited: tuple[int, ...],
    damped: int,
    tracker: SelfMotionTracker,
    options: ControllerOptions,
) -> tuple[StatusName, str]:
    """The status of a step and its detail, from the goal error [-] (≤ 1: reached), the stall
    count, the joints stopped at a limit (0-based), the number of damped directions of E and
    the tracker (rank r of J, ε)."""
    if error <= 1.0:
        return "reached", "all tolerances met"
    m, n = tracker.J.shape
    reasons = []
    if limited:
        reasons.append(f"position limits bind on joints {[i + 1 for i in limited]}")
    singular = ""
    if tracker.rank < min(m, n):
        singular = f"J has lost rank (r = {tracker.rank} < m = {m}, ε = {tracker.epsilon:.3g})"
    elif damped:
        singular = (
            f"J is near singular ({damped} direction(s) below "
            f"{options.singular_threshold:g} σ_max damped, ε = {tracker.epsilon:.3g})"
        )
    if singular:
        reasons.append(singular)
    if steps_without_progress >= options.stall_steps:
        why = "; ".join(reasons) if reasons else "the goal may be outside the workspace"
        return "unreachable", f"no progress for {steps_without_progress} steps: {why}"
    if limited:
        return "joint_limit", reasons[0]
    if singular:
        return "singular", singular
    return "moving", ""


def joint_command(
    status: StatusName,
    mode: CommandMode,
    theta: FloatArray,
    theta_dot: FloatArray,
    fraction: float,
    horizon: float,
    bounds: JointBounds,
) -> tuple[JointCommand, CommandMode, FloatArray, float]:
    """The command of a step: (command, mode, θ̇ and step fraction as reported).

    Unreachable: stop (θ̇ and the fraction reported as 0).  Position mode: θ + θ̇ h [rad],
    clipped only against the one-ulp rounding past a limit a locked joint was stopped at.
    Velocity mode: θ̇ [rad/s].
    """
    if status == "unreachable":
        n = theta.size
        return JointCommand.stop(n), "stop", np.zeros(n), 0.0
    if mode == "position":
        target = np.clip(theta + theta_dot * horizon, bounds.lower, bounds.upper)
        return JointCommand(mode, target), mode, theta_dot, fraction
    return JointCommand(mode, theta_dot), mode, theta_dot, fraction


def idle_step(
    state: ControllerState, tracker: SelfMotionTracker
) -> tuple[JointCommand, ControllerState, StepInfo]:
    """The step without a goal: a stop, zero errors, and the progress record forgotten (so a
    goal given again starts afresh)."""
    m, n = tracker.J.shape
    info = StepInfo(
        **tracker_facts(tracker),
        task_error=np.zeros(m),
        p_error=np.zeros(tracker.k0),
        translation_error=0.0,
        orientation_error=0.0,
        joint_correction=np.zeros(n),
        theta_dot=np.zeros(n),
        goal_time=0.0,
        scale=1.0,
        mode="stop",
        status="idle",
        detail="no goal",
        limited_joints=(),
    )
    idle = replace(
        state,
        tracker=tracker,
        steps=state.steps + 1,
        goal_key=b"",
        best_error=math.inf,
        steps_without_progress=0,
    )
    return JointCommand.stop(n), idle, info


__all__ = ["idle_step", "joint_command", "step_status"]
