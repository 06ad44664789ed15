"""Stage *recovery* of a step: where the pose-first step is stuck, move to an IK solution of the
goal pose in joint space, then resume.

The pose-first step (:mod:`~.priority`) descends the pose error locally.  From a start on one
side of a joint limit a goal can lie on another IK branch: the descent then ends in a local
minimum held by the limits (joints at their bounds, the pose error no longer falling), and no
local rule gets the hand there.  This stage is the global step a user expects instead of
"unreachable":

**When.**  In the pose-first mode, the pose not reached (error > 1 tolerance unit), no progress
of the pose merit for :data:`STUCK_SHARE` · ``stall_steps`` // :data:`~.priority.STALL_SHARE`
steps (after the null space's escape window of :func:`~.priority.may_escape` had its chance,
before the stall rule gives up at ``stall_steps``), at most :data:`MAX_ATTEMPTS` times per goal
(:func:`should_recover`).  Where the paper's step or the pose-first step still progresses this
stage never runs: the paper's experiments and the fast kernel's steps are unchanged.

**The IK solution θ*.**  Damped least squares on the pose (Levenberg–Marquardt), each iteration
the bounded problem

    Δθ = argmin_{lo ≤ Δθ ≤ hi} ‖W (J Δθ − Q)‖² + λ² ‖Δθ‖²,
    lo = max(θ_min − θ, −Δ_max),  hi = min(θ_max − θ, Δ_max)

(W the pose metric of :func:`~.priority.pose_weight`, Q = vee(log T^G T⁻¹) Eq. 64, the same
bounded QP as the pose-first step's level 1), from up to :data:`SEEDS` seeds (until
:data:`ENOUGH` of them met p as well): the measured θ, the middle of the range and fixed
pseudo-random configurations inside the limits (seeded, so a run is reproducible).  Each seed
first solves pose and p together, K = [J; C] (Eq. 17) with the row p^G − p̂(θ), p̂(θ) = p +
C (θ − θ_now) the active anchor's map (Eq. 28), in units of p's tolerance; where that does not
converge (p^G beyond the limits on that branch) the pose alone, from where that ended and then
from the seed.  A seed counts when its pose error is within :data:`IK_TOLERANCE` tolerance
units; θ* is, among those that meet p, the one nearest to the measured θ in the speed-limit
metric max_i |θ*_i − θ_i| / θ̇_max,i (the least time to get there), else the one of least p
deviation.  p̂ is exact only while the tracker keeps its anchor: a re-anchoring on a long move
(:mod:`selfmotion.coordinates`) moves p off that map, and the resumed pose-first step then
moves p toward p^G in the null space as far as the limits allow (else ``p_yielded`` with the
deviation and the reason).

**The move.**  A straight line in joint space from θ to θ* (inside the box of the limits, which
is convex), as a velocity command θ̇ = c (θ* − θ) with

    c = min(RECOVERY_GAIN, 1/h, min_i θ̇_max,i / |θ*_i − θ_i|, min_i √(a_i / |θ*_i − θ_i|))

(h the look-ahead: θ + θ̇ h stays on the segment; √(a/d) keeps the rate within the braking
distance of an acceleration limit a, half the time-optimal √(2 a / d)), then the acceleration
stage as for every velocity command.  Once max_i |θ*_i − θ_i| ≤ :data:`ARRIVAL` the
pose-first step resumes with a fresh progress record.  Every step of the move reports
``StepInfo.recovery`` (what and why) and status ``moving``; the branch is reported lost (the
arm changes IK branch on purpose) and the tracker's anchor chain restarts on every step of the
move (:meth:`~selfmotion.coordinates.SelfMotionTracker.with_chain_restarted`: a move that
follows no self-motion leaves no crease behind).

The fast kernel has no such stage: it hands the step to the reference where this stage could
start (``_may_recover``: the pose not reached, no progress for the trigger count) and
``FastController`` every step with a recovery recorded (``ControllerState.recovery``,
``StepArrays.recovery``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import FloatArray
from ..kinematics import Chain
from .bounded_ls import BoundedSolveError, bounded_lsq
from .options import ControllerOptions
from .priority import STALL_SHARE, pose_weight
from .progress import pose_error, pose_errors

#: The stage runs after this many shares (``stall_steps`` // STALL_SHARE) without progress:
#: one past the escape window of :func:`~.priority.may_escape`, one before ``stall_steps``.
STUCK_SHARE = 2
#: Recoveries per goal (a second one where the first solution's branch is stuck as well).
MAX_ATTEMPTS = 2
#: Seeds of the IK search: the measured θ, mid-range, and SEEDS − 2 pseudo-random ones.
SEEDS = 24
#: The search stops once this many seeds converged.
ENOUGH = 4
#: Seed of the pseudo-random IK seeds (reproducible runs).
SEED = 20261221
#: Iterations per IK seed.
IK_ITERATIONS = 40
#: A seed's pose error [tolerance units] within which it counts as a solution.
IK_TOLERANCE = 1e-2
#: An IK seed stops after three iterations in a row that lower its error by less than this
#: share (Levenberg–Marquardt converges quadratically near a solution).
IK_GAIN = 0.01
#: Largest joint change of one IK iteration [rad].
IK_STEP = 0.5
#: Pseudo-random seeds keep this share of each joint's range from its limits.
SEED_MARGIN = 0.05
#: [1/s] the move's rate on θ* − θ near θ* (an exponential approach of 1/RECOVERY_GAIN s).
RECOVERY_GAIN = 5.0
#: The move ends once every joint is within this of θ* [rad].
ARRIVAL = 1e-3
#: A move that takes more than this factor times its least time (θ̇_max and a) is dropped.
MOVE_SLACK = 10.0


@dataclass(frozen=True, eq=False)
class Recovery:
    """The recovery toward the current goal (units rad, s).

    ``target`` θ* (n,) the IK solution moved to (None: no move under way); ``attempts`` the
    searches made toward this goal; ``steps`` the steps of the move so far, ``max_steps`` the
    most it may take; ``detail`` what the last search did and why.
    """

    target: FloatArray | None
    attempts: int
    steps: int = 0
    max_steps: int = 0
    detail: str = ""


def should_recover(
    pose_err: float,
    steps_without_progress: int,
    stall_steps: int,
    recovery: Recovery | None,
) -> bool:
    """True when the pose-first step is stuck short of the pose (module docstring, "When")
    and no move is under way: ``pose_err`` [tolerance units] > 1, no progress for
    :data:`STUCK_SHARE` shares of ``stall_steps``, fewer than :data:`MAX_ATTEMPTS` searches
    toward this goal."""
    if recovery is not None and (recovery.target is not None or recovery.attempts >= MAX_ATTEMPTS):
        return False
    share = max(1, stall_steps // STALL_SHARE)
    return pose_err > 1.0 and steps_without_progress >= STUCK_SHARE * share


def _seeds(robot: Chain, theta: FloatArray, lower: FloatArray, upper: FloatArray) -> FloatArray:
    lo = np.where(np.isfinite(lower), lower, -math.pi)
    hi = np.where(np.isfinite(upper), upper, math.pi)
    pad = SEED_MARGIN * (hi - lo)
    rng = np.random.default_rng(SEED)
    rand = rng.uniform(lo + pad, hi - pad, size=(SEEDS - 2, robot.n))
    return np.vstack([theta, 0.5 * (lo + hi), rand])


@dataclass(frozen=True, eq=False)
class SelfMotionRow:
    """p as a function of θ near the measured θ₀: p̂(θ) = p₀ + C (θ − θ₀) (Eq. 28, exact while
    the active anchor stays), with its goal p^G and tolerance [rad]."""

    C: FloatArray
    theta0: FloatArray
    p0: FloatArray
    p_goal: FloatArray
    tolerance: float

    def error(self, theta: FloatArray) -> FloatArray:
        """p^G − p̂(θ) (k₀,) [rad]."""
        result: FloatArray = self.p_goal - self.p0 - self.C @ (theta - self.theta0)
        return result


def solve_ik(
    robot: Chain,
    T_goal: FloatArray,
    seed: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    options: ControllerOptions,
    p_row: SelfMotionRow | None = None,
) -> tuple[FloatArray, float]:
    """(θ, error [tolerance units]) of the bounded Levenberg–Marquardt iteration of the module
    docstring from ``seed``, within [lower, upper]: on the pose, or with ``p_row`` on the pose
    and p together (K = [J; C], Eq. 17; the residual p^G − p̂(θ) in units of its tolerance,
    weighted like the pose's)."""
    theta = np.clip(seed, lower, upper)
    pos_tol, rot_tol = options.position_tolerance, options.orientation_tolerance
    n = robot.n
    lam2 = 1e-4

    def evaluate(th: FloatArray) -> tuple[FloatArray, float, FloatArray]:
        T = robot.fk(th)
        Q = robot.task.error(T_goal, T)
        err = pose_error(*pose_errors(T_goal, T, Q, robot.task), options)
        W = pose_weight(robot.task.kind, T, pos_tol, rot_tol)
        r = Q if W is None else W @ Q
        if p_row is not None:
            dp = p_row.error(th)
            err = max(err, float(np.max(np.abs(dp))) / p_row.tolerance)
            r = np.concatenate([r, dp * (pos_tol / p_row.tolerance)])
        return r, err, np.eye(Q.size) if W is None else W

    r, err, W = evaluate(theta)
    slow = 0
    for _ in range(IK_ITERATIONS):
        if err <= IK_TOLERANCE or slow >= 3:
            break
        K = W @ robot.task_jacobian(theta)
        if p_row is not None:
            K = np.vstack([K, p_row.C * (pos_tol / p_row.tolerance)])
        scale = float(np.sum(K * K)) / n or 1.0
        lo = np.maximum(lower - theta, -IK_STEP)
        hi = np.minimum(upper - theta, IK_STEP)
        start = np.minimum(np.maximum(0.0, lo), hi)
        d = np.concatenate([r, np.zeros(n)])
        improved = False
        for _ in range(8):
            # argmin_{lo ≤ Δθ ≤ hi} ‖K Δθ − r‖² + λ² s ‖Δθ‖² (bounded_ls: exact active set).
            M = np.vstack([K, math.sqrt(lam2 * scale) * np.eye(n)])
            try:
                step = bounded_lsq(M, d, np.eye(n), lo, hi, start).z
            except BoundedSolveError:
                break
            trial = np.clip(theta + step, lower, upper)
            r2, err2, W2 = evaluate(trial)
            if err2 < err:
                # Three iterations in a row that gain less than IK_GAIN: a closest point short
                # of the goal (an unreachable pose, or p beyond the limits), not a solution.
                slow = slow + 1 if err2 > (1.0 - IK_GAIN) * err else 0
                theta, r, err, W = trial, r2, err2, W2
                lam2 = max(1e-8, lam2 / 10.0)
                improved = True
                break
            lam2 *= 10.0
        if not improved:
            break
    return theta, err


def find_target(
    robot: Chain,
    T_goal: FloatArray,
    theta: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    speed: FloatArray,
    options: ControllerOptions,
    p_row: SelfMotionRow | None = None,
) -> tuple[FloatArray | None, int, float]:
    """θ* of the module docstring, how many of the :data:`SEEDS` seeds converged on the pose
    and the estimated p deviation max|p^G − p̂(θ*)| [rad] there (0 without ``p_row``); None
    where no seed converged.  Each seed solves pose and p (``p_row``) first, then the pose alone
    from where that ends; θ* is the solution nearest in time among those that meet p, else the
    one of least p deviation.  Where pose and p together do not converge, the pose alone is
    solved from where that ended, then from the seed itself."""
    best: FloatArray | None = None
    best_key = (math.inf, math.inf)
    found = met = 0
    for seed in _seeds(robot, theta, lower, upper):
        sol, err = seed, math.inf
        if p_row is not None:
            sol, err = solve_ik(robot, T_goal, seed, lower, upper, options, p_row)
        starts = [sol] if p_row is None else [sol, seed]
        while err > IK_TOLERANCE and starts:
            sol, err = solve_ik(robot, T_goal, starts.pop(0), lower, upper, options)
        if err > IK_TOLERANCE:
            continue
        found += 1
        dev = float(np.max(np.abs(p_row.error(sol)))) if p_row is not None else 0.0
        reaches_p = p_row is None or dev <= IK_TOLERANCE * p_row.tolerance
        met += reaches_p
        time = float(np.max(np.abs(sol - theta) / speed))
        key = (0.0, time) if reaches_p else (dev, time)
        if key < best_key:
            best, best_key = sol, key
        if met >= ENOUGH:
            break
    return best, found, best_key[0] if best is not None else math.inf


def move_steps(
    theta: FloatArray, target: FloatArray, speed: FloatArray, acceleration: FloatArray, dt: float
) -> int:
    """The most steps of period dt [s] a move from θ to θ* may take: :data:`MOVE_SLACK` times
    the least time at the speed limits with a trapezoid at the acceleration limits (at least
    one second)."""
    d = np.abs(target - theta)
    accel = np.where(np.isfinite(acceleration), acceleration, np.inf)
    least = float(np.max(d / speed + speed / accel))
    return math.ceil(MOVE_SLACK * max(1.0, least) / dt)


def move_rate(
    theta: FloatArray,
    target: FloatArray,
    speed: FloatArray,
    acceleration: FloatArray,
    horizon: float,
) -> FloatArray:
    """θ̇ = c (θ* − θ) [rad/s] of the module docstring ("The move")."""
    d = target - theta
    a = np.abs(d)
    moving = a > 0.0
    if not moving.any():
        return np.zeros_like(theta)
    c = min(RECOVERY_GAIN, 1.0 / horizon, float(np.min(speed[moving] / a[moving])))
    accel = acceleration[moving]
    if np.isfinite(accel).any():
        c = min(c, float(np.min(np.sqrt(accel / a[moving]))))
    return c * d


def arrived(theta: FloatArray, target: FloatArray) -> bool:
    """Every joint within :data:`ARRIVAL` [rad] of θ*."""
    return bool(np.max(np.abs(target - theta)) <= ARRIVAL)


__all__ = [
    "ARRIVAL",
    "ENOUGH",
    "IK_GAIN",
    "IK_ITERATIONS",
    "IK_STEP",
    "IK_TOLERANCE",
    "MAX_ATTEMPTS",
    "MOVE_SLACK",
    "RECOVERY_GAIN",
    "SEED",
    "SEEDS",
    "SEED_MARGIN",
    "STUCK_SHARE",
    "Recovery",
    "SelfMotionRow",
    "arrived",
    "find_target",
    "move_rate",
    "move_steps",
    "should_recover",
    "solve_ik",
]
