"""Stage *priority* of a step: the pose first, p second, as a bounded prioritised solve.

The paper's step solves x and p together, Δθ = E Q + F q̇ with K = [J; B] square (Eq. 25).  When
that system is infeasible or ill-conditioned on the way — a joint limit in the way, a p^G the
limits forbid at that pose, a singular J — the step's line search cuts it to nothing and the arm
stalls.  Real controllers rank their tasks instead; so does this stage, which the controller
runs in place of the paper's step when the paper's step stalls or a limit is in the way
(:func:`needs_priority`), and from then on toward that goal (``ControllerState.pose_first``).

**Box.**  Every rate stays within the speed limits and keeps the joints within their position
limits over the look-ahead h [s]:

    lo_i = max(−θ̇_max,i, (θ_min,i − θ_i) / h),   hi_i = min(θ̇_max,i, (θ_max,i − θ_i) / h)

(:func:`rate_box`; intersected with an optional per-joint box [rad/s] from the limits stage,
e.g. the rates an acceleration limit allows — the hook for ``robot.acceleration_limits``).

**Level 1, the pose.**  With v = gain · Q / s the task rate (s the paper's speed scale),

    θ̇₁ = argmin_{lo ≤ θ̇ ≤ hi}  ‖W (J θ̇ − v)‖² + Σ_i λ_i² (v_iᵀ θ̇)² + μ ‖θ̇‖²

— W (:func:`pose_weight`) measures the rate as the descent check's merit does (the hand
point's velocity and the rotation rate in units of their tolerances), so a level-1 step
descends that merit; damped least squares on the row space of J as in the paper's E near
singularities (λ_i² = σ₀² − σ_i² below σ₀ = ``singular_threshold`` · σ_max, so each damped
direction gets the gain σ_i / σ₀² of :func:`~.law.resolved_rate_matrix`), μ =
:data:`REGULARISATION` · σ_max² only to make the minimiser unique.  The objective depends on
θ̇ only through its row-space part, so the set of level-1 minimisers is {θ̇₁ + N z} ∩ box,
N (n × k) the null basis of J.

**Level 2, the null space.**  θ̇ = argmin ‖B θ̇ − ṗ‖² subject to lo ≤ θ̇ ≤ hi and
V_rᵀ θ̇ = V_rᵀ θ̇₁ (the level-1 minimisers), with ṗ = self_motion_gain · (p^G − p) / s (Eq. 65):
p as close to its rate as the limits allow, never at the cost of the pose.  Where p is free
(``self_motion_gain`` = 0) or yields, the target is an objective's ascent rate θ̇_o instead,
θ̇ = argmin ‖θ̇ − θ̇₁ − θ̇_o‖² on the same set.  p yields only where the pose is stuck — no
progress for a :data:`STALL_SHARE`-th of ``stall_steps``, for at most one such share per goal
(:func:`may_escape`) — so an arm that still gets closer keeps its p:

* **to the limits** when the pose is far (error > :data:`FAR_POSE` tolerances) and level 1 has
  joints at their bounds with the task rate short by more than :data:`SHORTFALL`, or joints
  within :data:`LIMIT_ZONE` of a limit: θ̇_o climbs the joint-range objective g of
  :class:`~.objectives.JointRangeObjective` (Baillieul's), which moves the blocking joints
  back into their range and frees the pose task;
* **to a singular J** when the pose is not reached, J is damped (σ_min < σ₀) and p's own null
  motion lowers the manipulability h = ½ log det(J Jᵀ) (a constant p^G along a path through a
  singularity; not a goal beyond the workspace boundary, where climbing h would only fold the
  arm away from its closest point): θ̇_o climbs h (:func:`~.objectives.manipulability_gradient`)
  and g, raising ε so the damped pose directions come back;
* **p free**: θ̇_o climbs g (h where J is damped).

Objectives move the hand at second order, so their rates fade out linearly below
:data:`FAR_POSE` (else they would hold the hand off its pose by about that drift / gain).
The rates θ̇_o are :data:`NULL_GAIN` · ∇g [rad/s] and a step of :data:`ESCAPE_SPEED` · min θ̇_max
along ∇h.  Where level 2 keeps the p task but the box cuts its rate by more than
:data:`SHORTFALL`, p yields to the limits as well (the joints are reported).  Both levels are
solved in least-squares form by the exact active-set method of :mod:`~.bounded_ls` (level 1
on M₁ = [W J; Λ V_rᵀ; √μ I], never the normal matrix, whose condition μ squares; level 2 over
θ̇ = θ̇₁ + N z, so the level-1 row-space part holds exactly); the result is checked against the
box to :data:`BOX_TOLERANCE` and clipped only against the solver's last bits.  The fast
kernel's ``_pose_first_rates`` runs the same (``_pose_level``, ``_null_level``,
``_bounded_lsq``); it returns ``PRIORITY`` (the reference runs the step) where the null space
climbs the manipulability (its central differences of J agree only to ~1e-9 between the two
paths; ``benchmarks/bench_step.py`` prints how often).

Where this stage is stuck short of the pose (a local minimum held by the limits, the goal on
another IK branch) the controller's next stage, :mod:`~.recovery`, moves the arm to an IK
solution of the goal in joint space; this stage's rules are the same before and after.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import FloatArray
from ..errors import SelfMotionError
from ..kinematics import Chain
from ..nullspace import NullSpace
from .bounded_ls import null_level, pose_level
from .objectives import JointRangeObjective, manipulability_gradient

#: μ / σ_max² of level 1 and 2's regularisation (uniqueness only).
REGULARISATION = 1e-10
#: Fraction of the wanted rate (task or p) the box may cut before a task counts as held back.
SHORTFALL = 0.05
#: [1/s] rate on the joint-range gradient ∇g [1/rad] (so θ̇_o [rad/s] = NULL_GAIN · ∇g · rad²).
NULL_GAIN = 1.0
#: Pose error [tolerance units] above which the pose counts as far: there p yields to the
#: objectives where limits or a singular J hold the pose back; the objectives' rates fade out
#: linearly below it.
FAR_POSE = 100.0
#: Share of a joint's half-range next to each limit where, on the way to the pose, the null
#: space moves the joint back into its range rather than serve p.
LIMIT_ZONE = 0.1
#: Fraction of the smallest speed limit at which the null space climbs the manipulability.
ESCAPE_SPEED = 0.1
#: Largest violation of the box [rad/s] accepted from the solver (clipped below it).
BOX_TOLERANCE = 1e-6
#: The paper's step hands over to this stage once it has made no progress for this fraction of
#: ``stall_steps`` (or at once when its line search cuts it).
STALL_SHARE = 3


class PrioritySolveError(SelfMotionError):
    """The bounded solve failed (a bug, never a goal: every level is feasible by
    construction)."""


@dataclass(frozen=True, eq=False)
class PriorityStep:
    """The pose-first rate of one step (units rad, s).

    ``theta_dot`` (n,) [rad/s] within the box; ``null_task`` what the null space did: "p",
    "joint_range", "manipulability" or "" (no null space); ``p_yield`` why p yields ("" when
    it does not); ``bound_joints`` the joints (0-based) at a bound of the box; ``pose_rate``
    θ̇₁ (n,) [rad/s] level 1's rate (``theta_dot`` − ``pose_rate`` is the null space's share,
    which the descent check cuts first: :func:`~.descent.pose_first_fractions`).
    """

    theta_dot: FloatArray
    null_task: str
    p_yield: str
    bound_joints: tuple[int, ...]
    pose_rate: FloatArray


def limit_zone(theta: FloatArray, lower: FloatArray, upper: FloatArray) -> FloatArray:
    """(n,) the sign (±1) of the limit a joint is within :data:`LIMIT_ZONE` of its half-range
    from, else 0."""
    finite = np.isfinite(lower) & np.isfinite(upper)
    lo = np.where(finite, lower, -1.0)
    hi = np.where(finite, upper, 1.0)
    z = (theta - 0.5 * (lo + hi)) / (0.5 * (hi - lo))
    return np.where(finite & (np.abs(z) > 1.0 - LIMIT_ZONE), np.sign(z), 0.0)


def entering_limit_zone(
    theta: FloatArray,
    theta_dot: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
) -> bool:
    """True when a joint within :data:`LIMIT_ZONE` of its half-range from a limit moves
    further toward it (the paper's step would drive it into the limit)."""
    return bool(np.any(theta_dot * limit_zone(theta, lower, upper) > 0.0))


def needs_priority(
    fraction: float,
    steps_without_progress: int,
    stall_steps: int,
    limited: tuple[int, ...],
    pose_err: float = 0.0,
    entering_zone: bool = False,
    damped: int = 0,
) -> bool:
    """True when the paper's step stalls or a limit is in the way: its line search cut it
    (fraction < 1), it has made no progress for ``stall_steps`` // :data:`STALL_SHARE` steps
    (at least one), the limits stage stopped joints at a position limit (``limited``), or far
    from the pose (``pose_err`` > :data:`FAR_POSE`) it drives a joint into its limit zone
    (``entering_zone``, :func:`entering_limit_zone`).  A stall with J damped (``damped``
    directions) and no limit in the way stays with the paper's step: there the pose itself
    runs into the workspace boundary (an unreachable goal), and a pose-first step would slide
    the arm along the boundary's level set, p drifting, rather than rest where it came
    closest."""
    if limited or (pose_err > FAR_POSE and entering_zone):
        return True
    stalled = fraction < 1.0 or steps_without_progress >= max(1, stall_steps // STALL_SHARE)
    return stalled


def may_escape(steps_without_progress: int, stall_steps: int, escape_steps: int = 0) -> bool:
    """p may yield the null space to an objective (joint range, manipulability) once the pose
    has made no progress for a :data:`STALL_SHARE`-th of ``stall_steps``, for at most one
    such share of steps per goal (``escape_steps`` so far), and not in the last share of the
    stall window: the arm of an unreachable goal then settles at its closest point before the
    stall rule stops it, and does not wander along its self-motion.  While the pose still
    progresses p keeps the null space."""
    share = max(1, stall_steps // STALL_SHARE)
    return escape_steps < share and share <= steps_without_progress < 2 * share


def rate_box(
    theta: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    speed: FloatArray,
    horizon: float,
    box: tuple[FloatArray, FloatArray] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """(lo, hi) (n,) [rad/s]: the rates within the speed limits whose motion over ``horizon``
    [s] stays within [lower, upper] (module docstring), intersected with ``box`` where given.

    A joint beyond its limit must move back: its box is the inward rate (at most the speed
    limit).  Where ``box`` would leave a joint no rate, the position and speed box stands.
    """
    lo = np.maximum(-speed, (lower - theta) / horizon)
    hi = np.minimum(speed, (upper - theta) / horizon)
    lo = np.minimum(lo, speed)
    hi = np.maximum(hi, -speed)
    beyond = lo > hi
    lo = np.where(beyond, hi, lo)
    if box is not None:
        blo = np.maximum(lo, box[0])
        bhi = np.minimum(hi, box[1])
        ok = blo <= bhi
        lo = np.where(ok, blo, lo)
        hi = np.where(ok, bhi, hi)
    return lo, hi


def pose_weight(
    kind: str, T: FloatArray, position_tolerance: float, orientation_tolerance: float
) -> FloatArray | None:
    """W (6, 6) for a spatial task, else None (the task rows as they are): level 1 then
    measures the pose rate as the descent check's merit does — the rotation rate w and the
    velocity of the hand point d, v + w × d = v − hat(d) w (Q's v is that of the point at the
    base origin, Eq. 44) — each in units of its tolerance (scaled by tol_d):

        W = diag((tol_d / tol_φ) I₃, I₃) · [[I₃, 0], [−hat(d), I₃]]
    """
    if kind != "spatial":
        return None
    d = T[:3, 3]
    hat = np.array([[0.0, -d[2], d[1]], [d[2], 0.0, -d[0]], [-d[1], d[0], 0.0]])
    W = np.eye(6)
    W[3:, :3] = -hat
    W[:3] *= position_tolerance / orientation_tolerance
    return W


def _p_lowers(
    robot: Chain, theta: FloatArray, N: FloatArray, B: FloatArray, p_rate: FloatArray
) -> bool:
    """p's null motion N Nᵀ Bᵀ ṗ lowers the manipulability h (∇h · that < 0): p holds the arm
    in the singularity (a constant p^G along a path through it), not the pose (a goal beyond
    the workspace boundary, where climbing h would only fold the arm away from its closest
    point)."""
    motion = N @ (N.T @ (B.T @ p_rate))
    return float(manipulability_gradient(robot, theta) @ motion) < 0.0


def _bound_joints(rate: FloatArray, lo: FloatArray, hi: FloatArray) -> tuple[int, ...]:
    tol = 1e-9 * np.maximum(1.0, np.abs(hi) + np.abs(lo))
    at = (rate >= hi - tol) | (rate <= lo + tol)
    return tuple(int(i) for i in np.flatnonzero(at))


def pose_first_rates(
    robot: Chain,
    theta: FloatArray,
    J: FloatArray,
    ns: NullSpace,
    B: FloatArray,
    task_rate: FloatArray,
    p_rate: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    singular_threshold: float,
    p_controlled: bool,
    pose_err: float,
    objective_scale: float = 1.0,
    escape: bool = True,
    weight: FloatArray | None = None,
) -> PriorityStep:
    """The two levels of the module docstring at θ: ``J`` (m, n) with its SVD ``ns``, ``B``
    (k₀, n) the self-motion rows aligned to C, ``task_rate`` v (m,), ``p_rate`` ṗ (k₀,), the
    box ``lo``, ``hi`` (n,) [rad/s], ``pose_err`` the pose error in tolerance units
    (:func:`~.progress.pose_error`).  ``objective_scale`` [-] multiplies the objectives' rates
    θ̇_o: a position command covers the look-ahead h = 1/gain at once, so there the controller
    passes (the velocity look-ahead) / h and an objective moves the joints no further per
    command than in velocity mode.  ``weight`` (m, m) W measures level 1's task residual as
    ‖W (J θ̇ − v)‖ (:func:`pose_weight`: the descent check's metric); ``escape`` false keeps
    p in the null space (:func:`may_escape`)."""
    s = ns.singular_values
    r = ns.rank
    s_max = float(s[0]) if s.size and s[0] > 0.0 else 1.0
    mu = REGULARISATION * s_max * s_max
    s0 = singular_threshold * s_max
    Vr = ns.row_basis[:, :r]
    lam2 = np.maximum(0.0, s0 * s0 - s[:r] ** 2)
    damped = bool(np.any(lam2 > 0.0))
    # ---- level 1: the pose
    WJ = J if weight is None else weight @ J
    Wv = task_rate if weight is None else weight @ task_rate
    if weight is not None:
        # Damp in the metric level 1 measures (the row space is J's, the singular values
        # those of W J).
        _, sw, Vwt = np.linalg.svd(WJ, full_matrices=False)
        Vr = Vwt[:r].T
        lam2 = np.maximum(0.0, (singular_threshold * sw[0]) ** 2 - sw[:r] ** 2)
    rate1 = pose_level(WJ, Wv, Vr, lam2, mu, lo, hi)
    N = ns.V
    k = N.shape[1]
    if k == 0:
        return PriorityStep(rate1, "", "", _bound_joints(rate1, lo, hi), rate1)
    v_norm = float(np.linalg.norm(task_rate))
    short = float(np.linalg.norm(J @ rate1 - task_rate)) > SHORTFALL * v_norm
    held = _bound_joints(rate1, lo, hi)
    jr = JointRangeObjective.from_limits(robot)
    limits = robot.position_limits
    zone = limit_zone(theta, limits[:, 0], limits[:, 1])
    near_limit = tuple(int(i) for i in np.flatnonzero(zone))
    null_task, p_yield = "p", ""
    far = pose_err > FAR_POSE
    if not p_controlled:
        null_task = "manipulability" if damped else "joint_range"
    elif pose_err > 1.0 and damped and escape and _p_lowers(robot, theta, N, B, p_rate):
        null_task = "manipulability"
        p_yield = (
            f"J near singular (ε = {float(ns.epsilon):.3g}) and p's motion lowers it: the null "
            "space raises ε"
        )
    elif far and escape and ((short and held) or near_limit):
        null_task = "joint_range"
        which = held if (short and held) else near_limit
        p_yield = (
            f"joints {[i + 1 for i in which]} at or near their limits on the way to the pose: "
            "the null space moves them into their range"
        )
    # An objective's null motion moves the hand at second order: it fades out on the
    # approach (else it would hold the hand off its pose by about that drift / gain).
    objective_scale *= min(1.0, max(0.0, pose_err - 1.0) / FAR_POSE)
    # ---- level 2: the null space, within the box left by level 1, over θ̇ = θ̇₁ + N z (the
    # level-1 row-space part V_rᵀ θ̇₁ held exactly).
    if null_task == "p":
        # ‖B θ̇ − ṗ‖² + μ ‖θ̇ − θ̇₁‖² (μ only for uniqueness).
        M2 = np.vstack([B @ N, np.sqrt(mu) * np.eye(k)])
        d2 = np.concatenate([p_rate - B @ rate1, np.zeros(k)])
    else:
        if null_task == "joint_range":
            target = NULL_GAIN * jr.gradient(theta)
        else:
            grad = manipulability_gradient(robot, theta)
            peak = float(np.max(np.abs(grad)))
            speed = ESCAPE_SPEED * float(np.min(robot.speed_limits))
            # Up the manipulability, and away from the limits as in joint_range (else the
            # climb can end with joints on their limits).
            target = grad * (speed / peak if peak else 0.0) + NULL_GAIN * jr.gradient(theta)
        # ‖θ̇ − θ̇₁ − θ̇_o‖² = ‖N z − θ̇_o‖² on the affine set.
        M2 = N
        d2 = objective_scale * target
    rate = null_level(M2, d2, N, rate1, lo, hi)
    over = float(np.max(np.maximum(rate - hi, lo - rate)))
    if over > BOX_TOLERANCE:
        raise PrioritySolveError(f"the bounded solve left the box by {over:.3g} rad/s")
    rate = np.clip(rate, lo, hi)
    bound = _bound_joints(rate, lo, hi)
    if null_task == "p" and p_rate.size:
        want = float(np.linalg.norm(p_rate))
        got = float(np.linalg.norm(B @ rate - p_rate))
        if want > 0.0 and got > SHORTFALL * want and bound:
            p_yield = f"limits on joints {[i + 1 for i in bound]} hold p back"
    return PriorityStep(rate, null_task, p_yield, bound, rate1)


__all__ = [
    "BOX_TOLERANCE",
    "ESCAPE_SPEED",
    "FAR_POSE",
    "LIMIT_ZONE",
    "NULL_GAIN",
    "REGULARISATION",
    "SHORTFALL",
    "STALL_SHARE",
    "PrioritySolveError",
    "PriorityStep",
    "entering_limit_zone",
    "limit_zone",
    "may_escape",
    "needs_priority",
    "pose_first_rates",
    "pose_weight",
    "rate_box",
]
