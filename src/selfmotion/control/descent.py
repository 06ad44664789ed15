"""Stage *descent* of a step: the line search that keeps each step lowering the goal error.

With Φ = |Q|² + |p^G − p|² (the p term only when p is controlled), E Q + F q̇ is a descent
direction of Φ to first order where dQ ≈ −J dθ and C ≈ B (J E ⪰ 0, B F = I).  Where the
linearisation fails (a fold of the workspace boundary, a joint limit) the step θ + θ̇ h is
halved until Φ does not rise, at most :data:`MAX_HALVINGS` times, else dropped.  The fast
kernel's section ``# ---- descent`` (``_merit``, ``_descent_fraction``) computes the same.
"""

from __future__ import annotations

from .._validate import FloatArray
from ..coordinates import SelfMotionTracker

#: Halvings of a step that would not lower the goal error Φ before the step is dropped.
MAX_HALVINGS = 10


def merit(Q: FloatArray, dp: FloatArray, self_motion_gain: float) -> float:
    """Φ = |Q|² + |p^G − p|² [rad² or m²] (the p term only when self_motion_gain > 0)."""
    phi = float(Q @ Q)
    if self_motion_gain > 0.0:
        phi += float(dp @ dp)
    return phi


def descent_fraction(
    theta: FloatArray,
    step: FloatArray,
    T_goal: FloatArray,
    p_goal: FloatArray,
    tracker: SelfMotionTracker,
    Q: FloatArray,
    dp: FloatArray,
    self_motion_gain: float,
) -> float:
    """The largest 2⁻ʲ (j ≤ :data:`MAX_HALVINGS`) for which θ + 2⁻ʲ ``step`` does not raise
    Φ above its value at θ (``Q``, ``dp``); else 0.

    p(θ') = p + C (θ' − θ) exactly (Eq. 28 between anchors); T(θ') by forward kinematics
    (Eq. 54) on the tracker's robot.
    """
    robot = tracker.robot
    task = robot.task
    phi0 = merit(Q, dp, self_motion_gain)
    fraction = 1.0
    for _ in range(MAX_HALVINGS + 1):
        trial = theta + fraction * step
        T1 = robot.partial_products(trial)[-1] @ robot.tool
        Q1 = task.error(T_goal, T1)
        dp1 = p_goal - (tracker.p + tracker.C @ (trial - theta))
        if merit(Q1, dp1, self_motion_gain) <= phi0:
            return fraction
        fraction *= 0.5
    return 0.0


__all__ = ["MAX_HALVINGS", "descent_fraction", "merit"]
