"""An oracle, independent of the controller's priority code, for a goal that ends p_yielded.

At the final θ of such a goal the pose is reached (T ≈ T^G) and p is not.  For a 7-joint arm
with a spatial task the self-motion at a pose is 1-D (k = n − m = 1): the configurations of
that pose near θ form a curve, its tangent the null vector B of J (Eq. 37; the tracker's row,
aligned to C so that C·B ≥ the re-anchoring threshold > 0, :mod:`selfmotion.coordinates`).
Along the curve p moves only with the arc length s, dp/ds = C·B > 0: p grows along +B and
falls along −B, monotonically.  So p^G is reachable at this pose, on this curve, within the
limits, iff the arc from θ in the direction σ B, σ = sign(p^G − p), reaches p = p^G before a
joint reaches a position limit; p yields legitimately iff a limit comes first — and then the
deviation the controller reports must be |p^G − p| at that limit point.

:func:`trace_yield` decides that by continuation, on nothing of the controller but the
library's kinematics and its tracker (the p of Eq. 28 with its anchor chain, the p the
controller reports):

1. **Projection** of θ onto the goal pose T^G: Gauss–Newton steps Δθ = argmin ‖J Δθ − Q‖ +
   λ‖Δθ‖ (Q = vee(log T^G T⁻¹), Eq. 64) within the position limits (scipy's bounded least
   squares), until ‖Q‖ < :data:`POSE_TOLERANCE`.  The controller stops within 1e-4 m /
   1e-4 rad of T^G, so this moves θ by about 1e-4 / σ_min; p is 1-Lipschitz in θ, so p moves
   by at most ‖Δθ‖ (reported as ``projection``).
2. **Local test**: a joint within :data:`AT_LIMIT` of a limit whose component of σ B points
   out of the range blocks the arc at once (``blocked_at_start``).
3. **Continuation** along σ B: a predictor step of :data:`STEP` rad along the unit tangent,
   oriented by continuity, then Newton corrections Δθ = J⁺ Q back onto T^G; the tracker is
   updated at every point (its p and its B, re-anchoring where C and B part).  A step that
   leaves the limits is bisected on its length until the joint sits on its limit (to
   1e-10 rad); a step past p^G stops the trace (``reachable``), one on which p moves away
   from p^G (the trace left the tracker's branch) stops it undecided.  A singular value of J
   below :data:`SINGULAR` σ_max (the self-motion curves of nearby poses meet there and the
   continuation's branch is a choice) or an arc longer than :data:`MAX_ARC` stops it
   undecided.

**Verdict** (:func:`check_yield`).  Two traces: one at the pose the arm holds, T(θ_f) (no
projection: the curve through θ_f itself), one at T^G.  A yield is confirmed when

* at T(θ_f) a limit blocks the arc toward p^G within :data:`MATCH_TOLERANCE` (1e-3 rad, ten
  p tolerances) of θ_f — the arm rests where its own self-motion curve meets the limit — and
  the reported deviation is |p^G − p| there to :data:`MATCH_TOLERANCE` (it can differ only by
  the p of that arc: p is 1-Lipschitz in θ, |p(θ') − p(θ)| ≤ ‖θ' − θ‖);
* at T^G a limit blocks the arc too, and the reported deviation is |p^G − p(θ_L)| at that
  limit point θ_L to :data:`MATCH_TOLERANCE` + ``projection`` + ``arc`` (θ_f is at most that
  far from θ_L; the projection is about pose error / σ_min, up to 5e-3 rad in the
  issue's goals).

A box rate that keeps θ + θ̇ h inside the limits closes a joint's gap to its limit with the
time constant h (72 ms), so an arm held there for the stall window (3 s) sits on it to far
below 1e-6 rad: :data:`MATCH_TOLERANCE` is generous there, and still three times below the
smallest deviation of the issue's yields.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

import selfmotion as sm
from selfmotion.coordinates import SelfMotionTracker

#: [rad, m] ‖Q‖ below which a point is on the goal pose (the task error Q = [w; v]).
POSE_TOLERANCE = 1e-11
#: [rad] a joint this close to a limit counts as on it (the local test).
AT_LIMIT = 1e-6
#: [rad] the continuation's arc-length step in joint space.
STEP = 0.01
#: [-] σ_min / σ_max of J below which the continuation stops undecided.
SINGULAR = 1e-3
#: [rad] the longest arc traced: p's rate along it is at least the tracker's re-anchoring
#: threshold (0.2), so 20 rad of arc move p by ≥ 4 rad, more than any goal here needs.
MAX_ARC = 20.0
#: [rad] how far (along the arc, and in p) the controller may stop from the limit point.
MATCH_TOLERANCE = 1e-3


@dataclass(frozen=True)
class YieldTrace:
    """What the continuation found (units rad).

    ``outcome``: "limit" (a joint reached its limit first: the yield is forced), "reachable"
    (p reached p^G within the limits: the controller should have), "singular", "too_long" or
    "p_turned" (p moved away from p^G along the arc: undecided); "off_pose" where θ does
    not project onto the pose.  ``joint`` the 0-based joint
    on its limit ("limit"), ``p_end`` p where the trace ended, ``deviation`` |p^G − p_end|,
    ``arc`` the arc length traced [rad], ``projection`` ‖θ_projected − θ_final‖ [rad],
    ``blocked_at_start`` the local test, ``theta_end`` the configuration where the trace
    ended, ``sign`` σ.
    """

    outcome: str
    joint: int | None
    p_end: float
    deviation: float
    arc: float
    projection: float
    blocked_at_start: bool
    theta_end: np.ndarray
    sign: float


def _limits(robot: sm.Chain, margin: float) -> tuple[np.ndarray, np.ndarray]:
    lim = robot.position_limits
    return lim[:, 0] + margin, lim[:, 1] - margin


def _pose_error(robot: sm.Chain, T_goal: np.ndarray, theta: np.ndarray) -> np.ndarray:
    Q: np.ndarray = robot.task.error(T_goal, robot.fk(theta))
    return Q


def project_onto_pose(
    robot: sm.Chain, T_goal: np.ndarray, theta: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """θ moved onto T^G within [lower, upper] by bounded Gauss–Newton steps (module docstring,
    step 1).  Raises AssertionError where it does not converge (the pose is not reached)."""
    th = np.clip(theta, lower, upper)
    lam = 1e-9
    for _ in range(50):
        Q = _pose_error(robot, T_goal, th)
        if np.linalg.norm(Q) < POSE_TOLERANCE:
            return th
        J = robot.task_jacobian(th)
        A = np.vstack([J, lam * np.eye(robot.n)])
        b = np.concatenate([Q, np.zeros(robot.n)])
        lo = np.minimum(lower - th, 0.0)
        hi = np.maximum(upper - th, 0.0)
        step = lsq_linear(A, b, bounds=(lo, hi + 1e-300), method="bvls", tol=1e-14).x
        th = np.clip(th + step, lower, upper)
    raise AssertionError(f"θ does not project onto the goal pose (‖Q‖ = {np.linalg.norm(Q):.3g})")


def _correct(robot: sm.Chain, T_goal: np.ndarray, theta: np.ndarray) -> np.ndarray | None:
    """Newton steps θ += J⁺ Q onto T^G (None where 20 do not converge)."""
    th = theta.copy()
    for _ in range(20):
        Q = _pose_error(robot, T_goal, th)
        if np.linalg.norm(Q) < POSE_TOLERANCE:
            return th
        th = th + np.linalg.pinv(robot.task_jacobian(th)) @ Q
    return None


def _tangent(robot: sm.Chain, theta: np.ndarray, previous: np.ndarray) -> tuple[np.ndarray, float]:
    """The unit null vector of J at θ oriented like ``previous``, and σ_min / σ_max."""
    J = robot.task_jacobian(theta)
    _, s, Vt = np.linalg.svd(J)
    v = Vt[-1]
    if float(v @ previous) < 0.0:
        v = -v
    return v, float(s[-1] / s[0])


def trace_yield(
    robot: sm.Chain,
    tracker: SelfMotionTracker,
    T_goal: np.ndarray,
    p_goal: float,
    margin: float = 0.0,
    step: float = STEP,
) -> YieldTrace:
    """Trace the self-motion curve of T^G from the tracker's θ toward p^G (module
    docstring).  ``tracker`` is the controller's at the final step (its θ, p and anchors);
    ``margin`` [rad] shrinks the position limits as ``ControllerOptions.limit_margin`` does."""
    if robot.n - robot.m != 1:
        raise ValueError(f"the oracle needs a 1-D self-motion (n − m = 1), got {robot.n - robot.m}")
    lower, upper = _limits(robot, margin)
    theta0 = tracker.theta
    try:
        th = project_onto_pose(robot, T_goal, theta0, lower, upper)
    except AssertionError:
        p = float(tracker.p[0])
        return YieldTrace("off_pose", None, p, abs(p_goal - p), 0.0, math.inf, False, theta0, 0.0)
    projection = float(np.linalg.norm(th - theta0))
    tr = tracker.update(th)
    p = float(tr.p[0])
    sign = 1.0 if p_goal >= p else -1.0
    direction = sign * tr.B[0]
    direction = direction / np.linalg.norm(direction)
    blocked = bool(
        np.any(((upper - th) <= AT_LIMIT) & (direction > 0.0))
        or np.any(((th - lower) <= AT_LIMIT) & (direction < 0.0))
    )

    def done(outcome: str, joint: int | None, arc: float) -> YieldTrace:
        pe = float(tr.p[0])
        return YieldTrace(
            outcome, joint, pe, abs(p_goal - pe), arc, projection, blocked, tr.theta.copy(), sign
        )

    if blocked:
        out = np.flatnonzero(
            (((upper - th) <= AT_LIMIT) & (direction > 0.0))
            | (((th - lower) <= AT_LIMIT) & (direction < 0.0))
        )
        return done("limit", int(out[0]), 0.0)
    arc = 0.0
    h = step
    while arc < MAX_ARC:
        if sign * (p_goal - float(tr.p[0])) <= 0.0:
            return done("reachable", None, arc)
        v, ratio = _tangent(robot, th, direction)
        if ratio < SINGULAR:
            return done("singular", None, arc)
        nxt = _correct(robot, T_goal, th + h * v)
        if nxt is None:
            h *= 0.5
            if h < 1e-6:
                return done("singular", None, arc)
            continue
        over = np.maximum(nxt - upper, lower - nxt)
        if np.any(over > 0.0):
            # Bisect the predictor's length until the first joint out sits on its limit.
            a, b = 0.0, h
            joint = int(np.argmax(over))
            for _ in range(60):
                mid = 0.5 * (a + b)
                trial = _correct(robot, T_goal, th + mid * v)
                bad = trial is None or bool(np.any(np.maximum(trial - upper, lower - trial) > 0.0))
                if bad:
                    b = mid
                else:
                    a, good = mid, trial
                if b - a < 1e-10:
                    break
            if a == 0.0:
                return done("limit", joint, arc)
            over_b = _correct(robot, T_goal, th + b * v)
            if over_b is not None:
                joint = int(np.argmax(np.maximum(over_b - upper, lower - over_b)))
            arc += float(np.linalg.norm(good - th))
            tr = tr.update(good)
            if sign * (p_goal - float(tr.p[0])) <= 0.0:
                return done("reachable", None, arc)
            return done("limit", joint, arc)
        arc += float(np.linalg.norm(nxt - th))
        th, direction = nxt, v
        before = float(tr.p[0])
        tr = tr.update(th)
        if sign * (float(tr.p[0]) - before) < 0.0:
            # dp/ds = C·B > 0 along +B: p turning back says the trace left the tracker's
            # branch (an unwind, a fold), and the arc no longer decides.
            return done("p_turned", None, arc)
        h = step
    return done("too_long", None, arc)


@dataclass(frozen=True)
class YieldCheck:
    """The verdict on one p_yielded end: ``confirmed`` and why (``reason``), with the traces
    at the pose the arm holds (``held``) and at the goal pose (``goal``)."""

    confirmed: bool
    reason: str
    held: YieldTrace
    goal: YieldTrace


def check_yield(
    robot: sm.Chain,
    tracker: SelfMotionTracker,
    T_goal: np.ndarray,
    p_goal: float,
    reported_deviation: float,
    margin: float = 0.0,
) -> YieldCheck:
    """Whether a p_yielded end (the controller's final ``tracker``, the deviation it reported
    [rad]) is forced by the limits (module docstring, "Verdict"):

    * at the pose the arm holds, T(θ_f): the arc toward p^G meets a limit within
      :data:`MATCH_TOLERANCE` of θ_f, and the reported deviation is |p^G − p| there to
      :data:`MATCH_TOLERANCE`;
    * at the goal pose T^G: the arc from θ_f's projection meets a limit before p^G as well,
      and the reported deviation is |p^G − p| there to :data:`MATCH_TOLERANCE` + the
      projection + the arc (p is 1-Lipschitz in θ)."""
    held = trace_yield(robot, tracker, robot.fk(tracker.theta), p_goal, margin)
    goal = trace_yield(robot, tracker, T_goal, p_goal, margin)

    def verdict(ok: bool, why: str) -> YieldCheck:
        return YieldCheck(ok, why, held, goal)

    for where, t in (("held pose", held), ("goal pose", goal)):
        if t.outcome != "limit":
            return verdict(False, f"{where}: {t.outcome} after {t.arc:.3g} rad of arc")
    assert held.joint is not None
    if held.arc > MATCH_TOLERANCE:
        return verdict(
            False, f"stopped {held.arc:.3g} rad of arc short of joint {held.joint + 1}'s limit"
        )
    gap_held = abs(held.deviation - reported_deviation)
    gap_goal = abs(goal.deviation - reported_deviation)
    if gap_held > MATCH_TOLERANCE or gap_goal > MATCH_TOLERANCE + goal.projection + goal.arc:
        return verdict(
            False,
            f"deviation {reported_deviation:.4g} reported, {held.deviation:.4g} at the held "
            f"pose's limit, {goal.deviation:.4g} at the goal pose's",
        )
    return verdict(
        True,
        f"joint {held.joint + 1} on its limit; deviation off by {gap_held:.2g} (held pose), "
        f"{gap_goal:.2g} (goal pose, projection {goal.projection:.2g} rad)",
    )
