"""Stage *progress* of a step: how far the goal is, and whether the arm still gets closer.

The goal error is the largest of the translation, rotation and p errors, each in units of its
tolerance (≤ 1: reached); the stall rule counts the steps without a 1 % improvement of the
best error toward the same goal (``stall_steps`` of them: unreachable).  Neither depends on
the commanded θ̇.  The fast kernel's section ``# ---- progress`` computes the same
(``_pose_errors``, ``_goal_error``, ``_track_progress``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._validate import FloatArray
from ..kinematics import TaskSpace
from .codes import StatusName
from .options import ControllerOptions

#: The stall rule's improvement factor: the error must fall below this times the best error.
PROGRESS_FACTOR = 0.99


def pose_errors(
    T_goal: FloatArray, T: FloatArray, Q: FloatArray, task: TaskSpace
) -> tuple[float, float]:
    """(translation error [m], rotation angle error [rad]) on the task's components.

    The angle is |w| of Q = vee(log T^C) (Eqs. 61–64; |φ_z| for a planar task): accurate at
    small angles.  A point task has no rotation: its error is |Q| [m].
    """
    if task.kind == "point":
        return float(np.linalg.norm(Q)), 0.0
    trans = T_goal[:3, 3] - T[:3, 3]
    if task.kind == "planar":
        return float(np.linalg.norm(trans[:2])), abs(float(Q[0]))
    return float(np.linalg.norm(trans)), float(np.linalg.norm(Q[:3]))


def goal_error(
    translation_error: float,
    orientation_error: float,
    p_error: FloatArray,
    options: ControllerOptions,
) -> float:
    """max(|Δd| / position_tolerance, |Δφ| / orientation_tolerance, max|p^G − p| / p_tolerance)
    [-]; the p term only when p is controlled (self_motion_gain > 0)."""
    opts = options
    dp = p_error
    p_err = float(np.max(np.abs(dp))) if dp.size and opts.self_motion_gain > 0.0 else 0.0
    return max(
        translation_error / opts.position_tolerance,
        orientation_error / opts.orientation_tolerance,
        p_err / opts.p_tolerance,
    )


def pose_error(
    translation_error: float, orientation_error: float, options: ControllerOptions
) -> float:
    """max(|Δd| / position_tolerance, |Δφ| / orientation_tolerance) [-]: the pose part of
    :func:`goal_error` (≤ 1: the hand is at its goal pose)."""
    return max(
        translation_error / options.position_tolerance,
        orientation_error / options.orientation_tolerance,
    )


def yield_status(
    status: StatusName, detail: str, pose_err: float, p_error: FloatArray, p_yield: str
) -> tuple[StatusName, str]:
    """Pose first: ``p_yielded`` where the hand is at its pose (``pose_err`` ≤ 1) but p is
    not, and p either yields in this step (``p_yield`` says why, :mod:`~.priority`) or made no
    progress for ``stall_steps`` steps (the status rule's ``unreachable``); else the status as
    it was.  The detail gives the p deviation max|p^G − p| [rad] and the reason."""
    if status == "reached" or pose_err > 1.0 or not (p_yield or status == "unreachable"):
        return status, detail
    dev = float(np.max(np.abs(p_error))) if p_error.size else 0.0
    why = p_yield or detail
    return "p_yielded", f"pose reached, p deviates by {dev:.3g} rad: {why}"


def p_deviation(status: StatusName, p_error: FloatArray, prio: Any) -> float:
    """max|p^G − p| [rad] where p yields (status ``p_yielded`` or a priority step whose p
    yields), else 0."""
    yields = status == "p_yielded" or (prio is not None and bool(prio.p_yield))
    if not yields or not p_error.size:
        return 0.0
    return float(np.max(np.abs(p_error)))


def joint_jump(
    theta_prev: FloatArray,
    theta: FloatArray,
    speed: FloatArray,
    dt: float,
    options: ControllerOptions,
) -> str:
    """Why θ's change since the last step is not explained by any command ("" when it is):
    no command moves joint i by more than θ̇_max,i · h over a step, h = max(dt,
    ``command_hold_s``, 1/gain) the longest look-ahead a command covers (a position command
    reaches θ + θ̇/gain).  A larger change — a collision, a servo fault, a measurement glitch —
    can leave the self-motion manifold's branch (``branch_kept`` false from then on,
    :mod:`selfmotion.coordinates`)."""
    h = max(dt, options.command_hold_s, 1.0 / options.gain)
    moved = np.abs(theta - theta_prev)
    over = np.flatnonzero(moved > speed * h * (1.0 + 1e-9) + 1e-12)
    if not over.size:
        return ""
    return (
        f"joints {[int(i) + 1 for i in over]} moved by up to {float(np.max(moved[over])):.3g} "
        f"rad in one step, more than any command allows (speed limit × {h:.3g} s): the arm "
        "may have jumped to another branch"
    )


def goal_key(T_goal: FloatArray, p_goal: FloatArray, pose_phase: bool = False) -> bytes:
    """The goal's identity for the stall rule: T^G and p^G bit for bit, and the phase (true in
    the pose-first mode while the pose is not reached: progress is then counted on the pose
    error alone, :func:`progress_error`, so the record starts afresh when the phase
    changes)."""
    return T_goal.tobytes() + p_goal.tobytes() + np.float64(1.0 if pose_phase else 0.0).tobytes()


def same_goal(key: bytes, last_key: bytes) -> bool:
    """The two keys of :func:`goal_key` name the same goal (whatever their phase)."""
    return len(key) == len(last_key) and key[:-8] == last_key[:-8]


def progress_error(
    error: float,
    translation_error: float,
    orientation_error: float,
    options: ControllerOptions,
    pose_first: bool,
) -> float:
    """The error the stall rule follows [-]: the goal error, except in the pose-first mode
    (:mod:`~.priority`) while the pose is not reached — p yields there — where it is the root
    of the pose merit √((|Δd|/tol_d)² + (|Δφ|/tol_φ)²), the quantity that mode's descent check
    lowers (:func:`~.descent.merit`)."""
    if not pose_first or pose_error(translation_error, orientation_error, options) <= 1.0:
        return error
    a = translation_error / options.position_tolerance
    b = orientation_error / options.orientation_tolerance
    return math.sqrt(a * a + b * b)


def track_progress(
    key: bytes, error: float, last_key: bytes, best_error: float, steps_without_progress: int
) -> tuple[float, int]:
    """The stall rule: (best error, steps without progress) after a step of goal error
    ``error`` toward the goal ``key``, given the last step's record.  A new goal starts
    afresh; an error below :data:`PROGRESS_FACTOR` times the best resets the count."""
    if key == last_key:
        best, stale = best_error, steps_without_progress
    else:
        best, stale = math.inf, 0
    if error < PROGRESS_FACTOR * best:
        return error, 0
    return best, stale + 1


__all__ = [
    "PROGRESS_FACTOR",
    "goal_error",
    "goal_key",
    "joint_jump",
    "p_deviation",
    "pose_error",
    "pose_errors",
    "progress_error",
    "same_goal",
    "track_progress",
    "yield_status",
]
