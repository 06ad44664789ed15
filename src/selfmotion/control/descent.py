"""Stage *descent* of a step: the line search that keeps each step lowering the goal error.

**Merit.**  Each error in units of its tolerance (dimensionless, so metres and radians weigh
alike and a user's tolerances say what matters):

    Φ = (|Δd| / tol_d)² + (|Δφ| / tol_φ)² + (|p^G − p| / tol_p)²

with |Δd| [m] and |Δφ| [rad] the pose errors of :func:`~.progress.pose_errors` (the hand's
translation and the rotation angle |w| of Q, Eqs. 61–64) and the p term only when p is
controlled (``self_motion_gain`` > 0).  Φ ≤ 3 wherever the goal error of
:func:`~.progress.goal_error` is ≤ 1.  The pose-first step of :mod:`~.control.priority` judges
its steps by the pose terms alone (p may yield), and cuts its null space's share of the step
before its pose share (:func:`pose_first_fractions`).

**Line search.**  E Q + F q̇ is a descent direction of Φ to first order where dQ ≈ −J dθ and
C ≈ B (J E ⪰ 0, B F = I).  Where the linearisation fails (a fold of the workspace boundary, a
joint limit) the step θ + θ̇ h is halved until Φ does not rise, at most :data:`MAX_HALVINGS`
times, else dropped.  "Does not rise" is relative: Φ₁ ≤ Φ₀ (1 + :data:`DESCENT_RTOL`), so a
step that leaves Φ where it is (a p held at a limit, a pose already as close as rounding
allows) is not cut by the last bits of forward kinematics.  The fast kernel's section
``# ---- descent`` (``_merit``, ``_descent_fraction``) computes the same.
"""

from __future__ import annotations

import math

from .._validate import FloatArray
from ..coordinates import SelfMotionTracker
from .options import ControllerOptions
from .progress import pose_errors

#: Halvings of a step that would not lower the goal error Φ before the step is dropped.
MAX_HALVINGS = 10

#: The pose merit Φ_x (pose terms of Φ) below which the pose-first step's null share may raise
#: it (up to this): the hand within half its tolerances, (½)² + (½)² (:func:`pose_first_fractions`).
POSE_BALL = 0.5

#: Relative tolerance of "Φ does not rise": far above the rounding of Φ (~1e-15 relative),
#: far below any progress the stall rule counts (1 % per step).
DESCENT_RTOL = 1e-9


def merit(
    translation_error: float,
    orientation_error: float,
    p_error: FloatArray,
    options: ControllerOptions,
    with_p: bool = True,
) -> float:
    """Φ [-] (module docstring): the squared errors in units of their tolerances; the p term
    only when ``with_p`` and p is controlled (self_motion_gain > 0)."""
    opts = options
    phi = (translation_error / opts.position_tolerance) ** 2 + (
        orientation_error / opts.orientation_tolerance
    ) ** 2
    if with_p and opts.self_motion_gain > 0.0:
        phi += float(p_error @ p_error) / (opts.p_tolerance * opts.p_tolerance)
    return phi


def descent_fraction(
    theta: FloatArray,
    step: FloatArray,
    T_goal: FloatArray,
    p_goal: FloatArray,
    tracker: SelfMotionTracker,
    Q: FloatArray,
    dp: FloatArray,
    options: ControllerOptions,
    with_p: bool = True,
    floor: float = 0.0,
) -> float:
    """The largest 2⁻ʲ (j ≤ :data:`MAX_HALVINGS`) for which θ + 2⁻ʲ ``step`` keeps
    Φ ≤ Φ₀ (1 + :data:`DESCENT_RTOL`), Φ₀ its value at θ (``Q``, ``dp``); else 0.

    p(θ') = p + C (θ' − θ) exactly (Eq. 28 between anchors); T(θ') by forward kinematics
    (Eq. 54) on the tracker's robot.  ``with_p`` False judges the pose alone (pose first).

    ``floor`` > 0: no fraction below it can be commanded (a velocity step whose rate must stay
    within a dt of the last one: below ``floor`` it leaves that box, and the acceleration stage
    would turn it back into the last rate, braked — the arm's momentum, not the pose rate).
    The search then stops at ``floor``, and where no fraction ≥ ``floor`` keeps Φ from rising,
    it returns the one with the least Φ: the smallest rise the acceleration limits allow.
    """
    robot = tracker.robot
    task = robot.task
    phi0 = merit(*pose_errors(T_goal, tracker.T, Q, task), dp, options, with_p)
    bound = phi0 * (1.0 + DESCENT_RTOL)
    fraction = 1.0
    best, best_phi = 0.0, math.inf
    for _ in range(MAX_HALVINGS + 1):
        if fraction < floor:
            break
        trial = theta + fraction * step
        T1 = robot.partial_products(trial)[-1] @ robot.tool
        Q1 = task.error(T_goal, T1)
        dp1 = p_goal - (tracker.p + tracker.C @ (trial - theta))
        phi = merit(*pose_errors(T_goal, T1, Q1, task), dp1, options, with_p)
        if phi <= bound:
            return fraction
        if phi < best_phi:
            best, best_phi = fraction, phi
        fraction *= 0.5
    return best if floor > 0.0 else 0.0


def box_floor(step: FloatArray, lower: FloatArray, upper: FloatArray) -> float:
    """The least f ∈ [0, 1] with lower ≤ f ``step`` ≤ upper on every joint, for a ``step``
    within [lower, upper] (0 where the box holds 0; 1 where only the whole step fits)."""
    low = 0.0
    for s, lo, hi in zip(step, lower, upper, strict=True):
        if s > 0.0:
            low = max(low, lo / s)
        elif s < 0.0:
            low = max(low, hi / s)
    return min(1.0, low)


def pose_first_fractions(
    theta: FloatArray,
    pose_step: FloatArray,
    null_step: FloatArray,
    T_goal: FloatArray,
    p_goal: FloatArray,
    tracker: SelfMotionTracker,
    Q: FloatArray,
    dp: FloatArray,
    options: ControllerOptions,
    floor: float = 0.0,
) -> tuple[float, float]:
    """The pose-first step's line search (:mod:`~.priority`): (f, g) for the step
    θ + f (``pose_step`` + g ``null_step``), the pose step θ̇₁ h of level 1 and the null
    space's share (θ̇ − θ̇₁) h.  The null share moves the hand at second order only, so it is
    cut first: g the largest 2⁻ʲ (j ≤ :data:`MAX_HALVINGS`) with f = 1 for which the pose merit
    Φ_x (Φ without p) stays ≤ max(Φ_x,0, :data:`POSE_BALL`) (1 + :data:`DESCENT_RTOL`) — it does
    not rise, or stays within half the tolerances, where p may trade the last bits of the pose
    for its own progress; else g = 0 and f = :func:`descent_fraction` of the pose step alone
    (``floor``: its least commandable fraction, :func:`box_floor` of the step's rate box).  The
    fast kernel runs only g = 1 (f = 1) itself."""
    robot = tracker.robot
    task = robot.task
    phi0 = merit(*pose_errors(T_goal, tracker.T, Q, task), dp, options, False)
    bound = max(phi0, POSE_BALL) * (1.0 + DESCENT_RTOL)
    g = 1.0
    for _ in range(MAX_HALVINGS + 1):
        trial = theta + pose_step + g * null_step
        T1 = robot.partial_products(trial)[-1] @ robot.tool
        Q1 = task.error(T_goal, T1)
        if merit(*pose_errors(T_goal, T1, Q1, task), dp, options, False) <= bound:
            return 1.0, g
        g *= 0.5
    f = descent_fraction(theta, pose_step, T_goal, p_goal, tracker, Q, dp, options, False, floor)
    return f, 0.0


__all__ = [
    "DESCENT_RTOL",
    "MAX_HALVINGS",
    "POSE_BALL",
    "box_floor",
    "descent_fraction",
    "merit",
    "pose_first_fractions",
]
