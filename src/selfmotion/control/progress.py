"""Stage *progress* of a step: how far the goal is, and whether the arm still gets closer.

The goal error is the largest of the translation, rotation and p errors, each in units of its
tolerance (≤ 1: reached); the stall rule counts the steps without a 1 % improvement of the
best error toward the same goal (``stall_steps`` of them: unreachable).  Neither depends on
the commanded θ̇.  The fast kernel's section ``# ---- progress`` computes the same
(``_pose_errors``, ``_goal_error``, ``_track_progress``).
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import FloatArray
from ..kinematics import TaskSpace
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


def goal_key(T_goal: FloatArray, p_goal: FloatArray) -> bytes:
    """The goal's identity for the stall rule: T^G and p^G bit for bit."""
    return T_goal.tobytes() + p_goal.tobytes()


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


__all__ = ["PROGRESS_FACTOR", "goal_error", "goal_key", "pose_errors", "track_progress"]
