"""Stages *status* and *command* of a step, and the step without a goal (*idle*).

Status: ``reached`` (every tolerance met), ``unreachable`` (no progress for ``stall_steps``
steps), ``joint_limit`` (a position limit binds), ``singular`` (J has lost rank or is
damped), else ``moving``.  Command: "stop" once unreachable (the arm rests where it came
closest rather than hunt around the closest point), a joint position θ + θ̇ h near the goal,
else the joint velocity θ̇.  The fast kernel's ``_status``, ``_command`` and
``_position_target`` (in ``_finish``) and its section ``# ---- idle`` compute the same.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .._validate import FloatArray
from ..coordinates import SelfMotionTracker
from ..kinematics import Chain
from ..nullspace import NullSpace
from .codes import StatusName
from .law import resolved_rate_matrix
from .limits import JointBounds, measured_rate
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
    chord: PositionChord | None = None,
) -> tuple[JointCommand, CommandMode, FloatArray, float, float]:
    """The command of a step: (command, mode, θ̇ and step fraction as reported, chord fraction).

    Unreachable: stop (θ̇ and the fraction reported as 0).  Position mode: the target of
    :func:`position_target` when ``chord`` is given (θ̇ reported as (target − θ) / h where it
    cut the step), else
    θ + θ̇ h [rad]; clipped only against the one-ulp rounding past a limit a locked joint was
    stopped at.  Velocity mode: θ̇ [rad/s].  The chord fraction s is 1 unless the position step
    was shortened.
    """
    if status == "unreachable":
        n = theta.size
        return JointCommand.stop(n), "stop", np.zeros(n), 0.0, 1.0
    if mode == "position":
        step = theta_dot * horizon
        s = 1.0
        if chord is not None:
            step, s = position_target(theta, step, chord, bounds.speed * horizon)
        target = np.clip(theta + step, bounds.lower, bounds.upper)
        if s < 1.0:
            theta_dot = (target - theta) / horizon
        return JointCommand(mode, target), mode, theta_dot, fraction, s
    return JointCommand(mode, theta_dot), mode, theta_dot, fraction, 1.0


#: The share of a position step's own hand motion its chord may leave the linearised path by
#: (on top of the tolerances; :func:`position_target`): a pure self-motion (no hand motion)
#: is held to the tolerances, a hand move may bow by this share of its length.
CHORD_SHARE = 0.1


@dataclass(frozen=True, eq=False)
class PositionChord:
    """What :func:`position_target` needs at the measured θ: the ``robot``, J (m×n), its null
    space ``null`` (for E, Eq. 38) and the ``singular_threshold`` E is damped below
    (:func:`~.law.resolved_rate_matrix`), the goal pose ``T_goal`` (4×4), the task error ``Q``
    (Eq. 64), and the translation and orientation tolerances [m, rad] the chord's second-order
    error must stay within."""

    robot: Chain
    J: FloatArray
    null: NullSpace
    singular_threshold: float
    T_goal: FloatArray
    Q: FloatArray
    position_tolerance: float
    orientation_tolerance: float

    @classmethod
    def of(
        cls,
        tracker: SelfMotionTracker,
        T_goal: FloatArray,
        Q: FloatArray,
        options: ControllerOptions,
    ) -> PositionChord:
        """The chord of a step at the tracker's θ toward T_goal."""
        return cls(
            tracker.robot,
            tracker.J,
            tracker.null,
            options.singular_threshold,
            T_goal,
            Q,
            options.position_tolerance,
            options.orientation_tolerance,
        )


def second_order_error(
    theta: FloatArray, step: FloatArray, chord: PositionChord
) -> tuple[FloatArray, FloatArray]:
    """The pose at θ + Δθ beyond its linear prediction: r = Q(θ + Δθ) − (Q − J Δθ) (the task's
    rows; the second-order term ½ Δθᵀ ∇²x Δθ + …), and T(θ + Δθ) (Eq. 54)."""
    robot = chord.robot
    T1 = robot.partial_products(theta + step)[-1] @ robot.tool
    r = robot.task.error(chord.T_goal, T1) - (chord.Q - chord.J @ step)
    return r, T1


def hand_error_sizes(kind: str, r: FloatArray, d: FloatArray) -> tuple[float, float]:
    """(translation [m], rotation [rad]) of a small task-space error r at the hand point d: for
    a spatial or planar task r is a twist [w; v] (v of the point at the base origin), so the
    hand moves by v + w × d; a point task's r is the hand's translation itself."""
    if kind == "point":
        return float(np.linalg.norm(r)), 0.0
    if kind == "planar":
        w = float(r[0])
        return float(np.hypot(r[1] - w * d[1], r[2] + w * d[0])), abs(w)
    return float(np.linalg.norm(r[3:] + np.cross(r[:3], d))), float(np.linalg.norm(r[:3]))


def position_target(
    theta: FloatArray, step: FloatArray, chord: PositionChord, max_step: FloatArray
) -> tuple[FloatArray, float]:
    """A position step Δθ' whose straight joint-space chord keeps the hand within the
    tolerances of its linearised path, and the fraction s it kept of ``step`` (Sec. 3: the
    servo of a joint-position command moves straight in joint space).

    Along θ + σ Δθ (σ ∈ [0, 1]) the task error is Q − σ J Δθ + σ² r + O(Δθ³), r the second-order
    error of :func:`second_order_error`: on a curved self-motion manifold the chord leaves it by
    σ² r.  Where |r| ≤ 4 τ per task part (translation, rotation; τ its tolerance) the step is
    kept (s = 1).  Else it is cut to s Δθ with s = min √(4 τ / |r|), so the error at the end
    is about 4 τ and at the chord's middle about τ, and one Newton step on K = [J; C]
    (Eqs. 17, 25; E of Eq. 38) puts the end on the linearised path: Δθ' = s Δθ + E r_s, r_s the
    second-order error at θ + s Δθ (C E ≈ 0, so p(θ + Δθ') = p + s C Δθ to second order), and
    the chord's middle within about τ / 4 of it.  Where that Newton step would take a joint
    beyond ``max_step`` (n,) [rad] (its speed limit × the look-ahead h), Δθ' is scaled by one
    factor, direction kept, so a position command never asks for more than the speed limits.
    Kernel pair: ``_position_target`` (tests/test_fast_chord.py).
    """
    kind = chord.robot.task.kind
    r, T1 = second_order_error(theta, step, chord)
    d = T1[:3, 3]
    translation, rotation = hand_error_sizes(kind, r, d)
    moved_t, moved_r = hand_error_sizes(kind, chord.J @ step, d)
    s = 1.0
    for size, tol in (
        (translation, chord.position_tolerance + CHORD_SHARE * moved_t),
        (rotation, chord.orientation_tolerance + CHORD_SHARE * moved_r),
    ):
        if size > 4.0 * tol:
            s = min(s, math.sqrt(4.0 * tol / size))
    if s == 1.0:
        return step, s
    step = s * step
    r, _ = second_order_error(theta, step, chord)
    E, _ = resolved_rate_matrix(chord.null, chord.singular_threshold)
    step = step + E @ r
    over = float(np.max(np.abs(step) / max_step))
    if over > 1.0:
        step = step / over
    return step, s


def idle_step(
    state: ControllerState, tracker: SelfMotionTracker, dt: float | None = None
) -> tuple[JointCommand, ControllerState, StepInfo]:
    """The step without a goal: a stop, zero errors, and the progress record forgotten (so a
    goal given again starts afresh); the last rate is the measured one over dt [s] (None: at
    rest)."""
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
        last_rate=None
        if dt is None
        else measured_rate(tracker.theta, state.tracker.theta, dt, tracker.robot.speed_limits),
    )
    return JointCommand.stop(n), idle, info


__all__ = [
    "PositionChord",
    "hand_error_sizes",
    "idle_step",
    "joint_command",
    "position_target",
    "second_order_error",
    "step_status",
]
