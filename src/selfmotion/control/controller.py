"""The motion controller of Sec. 2.4: one pure step from (state, goal, θ, dt) to a joint command.

    T^C = T^G T⁻¹                                  (Eq. 60)
    Q   = vee(log T^C)                             (Eqs. 61–64)  — the correction reached in 1 s
    q̇   = p^G − p                                  (Eq. 65)
    Δθ  = E Q + F q̇,  E = J⁺, F = V = Bᵀ           (Eqs. 25, 37–38)
    θ̇   = gain · E Q + self_motion_gain · F q̇, scaled uniformly by s = max_i |θ̇_i| / θ̇_max,i
          when s > 1 (at the paper's gains of 1, θ̇ = Δθ / max(1, s))

**Goal time.**  ``goal_time = max_i |Δθ_i| / θ̇_max,i`` [s]: the least time in which the
remaining correction Δθ can be covered without exceeding any speed limit — the quantity the
paper plots in Fig. 10 (it jumps up when a goal changes and falls toward 0 on the approach;
a linearisation, so it can rise a little for a few steps).  ``scale`` = max(1, s) is the
factor the velocities were divided by (= max(1, goal_time) at gain 1); unscaled, the
commanded rate covers the correction in 1/gain s.

**Command mode.**  Joint-velocity commands far from the goal and joint-position commands
near it, as in the paper's experiments (Sec. 3): position mode when goal_time [s] is below
``position_mode_time`` [s]; the position command is θ + θ̇ / gain (θ + Δθ at gain 1).

**Limits.**  No command leaves a limit.  Speeds: the uniform scaling above.  Positions: a
joint whose commanded motion would cross its limit within the look-ahead (in velocity mode
max(dt, ``command_hold_s``): an arm's host interface latches a velocity command at its next
tick and holds it for a whole host period, so one controller period is too short; 1/gain in
position mode) is stopped exactly at the limit and the task and self-motion
are re-solved on the remaining joints (θ̇_f = J_f⁺ (Q − J_l θ̇_l) + N_f N_fᵀ (F q̇)_f); those
joints are reported in ``limited_joints`` (0-based) and the status says so.  Nothing is
clamped silently (a position command is clipped only against one-ulp rounding at a limit).

**Near singularities.**  Where J is well conditioned E is exactly J⁺ (Eq. 38).  A singular
value σ_i below σ₀ = ``singular_threshold`` · σ_max would make J⁺ Q explode like 1/σ_i, and at
the edge of the workspace — where an unreachable goal draws the arm — the scaled step then
jumps back and forth across the fold at full speed.  There E uses the damped gain
σ_i / σ₀² instead of 1/σ_i (damped least squares with λ_i² = σ₀² − σ_i², continuous at σ₀ and
0 at σ_i = 0); exactly dropped directions (σ_i ≤ ``rank_rtol`` · σ_max) are those of the
truncated J⁺.

**Descent check.**  With Φ = |Q|² + |p^G − p|² (the p term only when ``self_motion_gain`` > 0),
E Q + F q̇ is a descent direction of Φ to first order where dQ ≈ −J dθ and C ≈ B (J E ⪰ 0,
B F = I), so on the way to a reachable goal the step θ + θ̇ h (h the look-ahead) lowers Φ.
Where the linearisation fails (a fold of the workspace boundary, a joint limit) the step is
halved until it does, at most ``_MAX_HALVINGS`` times, else dropped; ``step_fraction``
reports the factor (1 on every approach to the tests' reachable goals).  Skipped once the
goal is reached.

**Status.**  ``reached`` (all tolerances met), ``moving``, ``joint_limit``, ``singular`` (J has
lost rank or is damped: the task directions it cannot produce are dropped or slowed) and
``unreachable`` (no 1 % improvement of the goal error for ``stall_steps`` steps; ``detail``
says why).  Once a goal is unreachable the command is "stop": the arm rests where it came
closest rather than hunt around the closest point (with the host interface's latency it
would).  With ``self_motion_gain = 0`` (Whitney's J⁺) p is not controlled and its error does
not enter the status.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .._validate import FloatArray, check_integer, check_number, is_number
from ..coordinates import SelfMotionTracker, TrackerOptions
from ..errors import InvalidGoalError, InvalidInputError, OptionsError
from ..kinematics import Chain
from ..nullspace import NullSpace, _null_space
from .codes import StatusName
from .records import ArmGoal, CommandMode, JointCommand

#: Halvings of a step that would not lower the goal error Φ before the step is dropped.
_MAX_HALVINGS = 10

Status = StatusName


@dataclass(frozen=True)
class ControllerOptions:
    """Validated options of :class:`Controller` (units in brackets).

    gain: [1/s] rate on the task correction Q (1 = the paper's "reach T^C in one second").
    self_motion_gain: [1/s] rate on p^G − p (Eq. 65; 1 in the paper, 0 gives Whitney's J⁺).
    position_mode_time: [s] send position commands when the goal time is below this.
    position_tolerance: [m] translation error below which the hand is at the goal.
    orientation_tolerance: [rad] rotation error below which the hand is at the goal.
    p_tolerance: [rad] |p^G − p| below which the self-motion is at the goal.
    limit_margin: [rad or m] commanded positions stay this far inside the position limits.
    singular_threshold: [-] σ_i / σ_max of J below which E damps direction i (module docstring;
        0 gives the plain truncated J⁺ everywhere).
    stall_steps: [steps] no 1 % improvement of the goal error for this many steps → unreachable.
    command_hold_s: [s] how long the arm may keep executing a velocity command (the look-ahead
        of the position-limit check); default two host periods of the paper's 28 Hz interface.
    tracker: options of the self-motion tracker (re-anchoring threshold, rank tolerance).
    """

    gain: float = 1.0
    self_motion_gain: float = 1.0
    position_mode_time: float = 0.1
    position_tolerance: float = 1e-4
    orientation_tolerance: float = 1e-4
    p_tolerance: float = 1e-4
    limit_margin: float = 0.0
    singular_threshold: float = 0.01
    stall_steps: int = 180
    command_hold_s: float = 0.072
    tracker: TrackerOptions = field(default_factory=TrackerOptions)

    def __post_init__(self) -> None:
        positive = ("gain", "position_tolerance", "orientation_tolerance", "p_tolerance")
        for name in positive:
            check_number(getattr(self, name), name, low=0.0, low_open=True)
        for name in ("self_motion_gain", "position_mode_time", "limit_margin", "command_hold_s"):
            check_number(getattr(self, name), name, low=0.0)
        check_number(
            self.singular_threshold, "singular_threshold", low=0.0, high=1.0, high_open=True
        )
        check_integer(self.stall_steps, "stall_steps", low=1)
        if not isinstance(self.tracker, TrackerOptions):
            raise OptionsError(f"tracker must be TrackerOptions, got {type(self.tracker).__name__}")


@dataclass(frozen=True, eq=False)
class ControllerState:
    """What the controller carries between steps (the paper's aState, with the tracker)."""

    tracker: SelfMotionTracker
    steps: int = 0
    goal_key: bytes = b""
    best_error: float = math.inf
    steps_without_progress: int = 0

    @property
    def p(self) -> FloatArray:
        """Self-motion coordinates p (Eq. 28)."""
        return self.tracker.p

    @property
    def q(self) -> FloatArray:
        """Self-motion parameters q (Eq. 26)."""
        return self.tracker.q

    @property
    def theta(self) -> FloatArray:
        """The joints of the last step."""
        return self.tracker.theta


@dataclass(frozen=True, eq=False)
class StepInfo:
    """Diagnostics of one step (units: rad, m, s; module docstring for the terms).

    ``task_error`` Q (Eq. 64), ``p_error`` p^G − p (Eq. 65), ``joint_correction`` Δθ = E Q + F q̇
    (Eq. 25), ``theta_dot`` the commanded rate after scaling, limits and the descent check,
    ``goal_time`` [s], ``scale`` the speed-limit factor, ``limited_joints`` 0-based indices of
    joints stopped at a position limit, ``step_fraction`` the descent check's factor,
    ``anchor_depth`` how many anchors lie below the active one (0: p is the start's
    C₀(θ − θ₀)), ``branch_kept`` false once p could not be kept a single-valued coordinate
    (then ``branch_detail`` says why; :mod:`selfmotion.coordinates`, "The anchor chain").
    """

    x: FloatArray
    p: FloatArray
    q: FloatArray
    cos_mu: float
    mu: float
    epsilon: float
    rank: int
    k: int
    anchors: int
    task_error: FloatArray
    p_error: FloatArray
    translation_error: float
    orientation_error: float
    joint_correction: FloatArray
    theta_dot: FloatArray
    goal_time: float
    scale: float
    mode: CommandMode
    status: Status
    detail: str
    limited_joints: tuple[int, ...]
    step_fraction: float = 1.0
    anchor_depth: int = 0
    branch_kept: bool = True
    branch_detail: str = ""


def _resolved_rate_matrix(ns: NullSpace, threshold: float) -> tuple[FloatArray, int]:
    """E (n, m): J⁺ truncated at the rank, damped below threshold · σ_max; and the number of
    damped directions (module docstring, "Near singularities").  Reuses the tracker's SVD.

    E = Σ_i g(σ_i) v_i u_iᵀ over the r = rank singular values, with g(σ) = 1/σ for σ ≥ σ₀ and
    σ/σ₀² below σ₀ = threshold · σ_max.  With nothing damped this is ``ns.pinv`` exactly.
    """
    s = ns.singular_values
    r = ns.rank
    if r == 0:
        return ns.pinv, 0
    s0 = threshold * s[0]
    sr = s[:r]
    damped = sr < s0
    if not damped.any():
        return ns.pinv, 0
    g = np.where(damped, sr / (s0 * s0), 1.0 / sr)
    return (ns.row_basis * g) @ ns.left[:, :r].T, int(np.count_nonzero(damped))


def damped_detail(singular_values: FloatArray, threshold: float) -> str:
    """Why a damped step costs the branch guarantee (coordinates module docstring)."""
    ratio = float(singular_values[-1] / singular_values[0])
    return (
        f"J near singular (σ_min / σ_max = {ratio:.3g} < {threshold:g}, damped): (x, p) fixes θ "
        "only to about the goal tolerance / ε, so the joints may return elsewhere"
    )


def _tracker_facts(tracker: SelfMotionTracker) -> dict[str, Any]:
    """The StepInfo fields that come straight from the tracker (the paper's aState)."""
    return {
        "x": tracker.x,
        "p": tracker.p,
        "q": tracker.q,
        "cos_mu": tracker.cos_mu,
        "mu": tracker.mu,
        "epsilon": tracker.epsilon,
        "rank": tracker.rank,
        "k": tracker.k,
        "anchors": tracker.anchors,
        "anchor_depth": tracker.chain.depth,
        "branch_kept": tracker.chain.branch_kept,
        "branch_detail": tracker.chain.detail,
    }


def _goal_key(T_goal: FloatArray, p_goal: FloatArray) -> bytes:
    return T_goal.tobytes() + p_goal.tobytes()


def _resolve_with_limits(
    theta: FloatArray,
    J: FloatArray,
    Q: FloatArray,
    null_motion: FloatArray,
    first: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    speed: FloatArray,
    horizon: float,
    rtol: float,
    threshold: float = 0.0,
) -> tuple[FloatArray, tuple[int, ...]]:
    """θ̇ within speed limits whose motion over ``horizon`` [s] stays inside [lower, upper].

    ``first`` is the unconstrained θ̇ (gain · E Q + F q̇); locked joints stop at their limit and
    the rest re-solve the task and the self-motion (module docstring):
    θ̇_f = E_f (Q − J_l θ̇_l) + N_f N_fᵀ (F q̇)_f with E_f the (damped, ``threshold``) J_f⁺.
    Returns θ̇ and the locked joints (0-based).
    """
    n = theta.size
    v = first / max(1.0, float(np.max(np.abs(first) / speed)))
    locked = np.zeros(n, dtype=bool)
    v_locked = np.zeros(n)
    for _ in range(n):
        reach = theta + v * horizon
        over = (~locked) & ((reach > upper) | (reach < lower))
        if not over.any():
            break
        bound = np.where(reach > upper, upper, lower)
        v_locked = np.where(over, np.clip((bound - theta) / horizon, -speed, speed), v_locked)
        locked |= over
        free = ~locked
        if not free.any():
            v = v_locked
            break
        Jf = J[:, free]
        nsf = _null_space(Jf, rtol)
        Ef, _ = _resolved_rate_matrix(nsf, threshold)
        residual = Q - J[:, locked] @ v_locked[locked]
        Nf = nsf.V
        vf = Ef @ residual + Nf @ (Nf.T @ null_motion[free])
        vf = vf / max(1.0, float(np.max(np.abs(vf) / speed[free])))
        v = v_locked.copy()
        v[free] = vf
    return v, tuple(int(i) for i in np.flatnonzero(locked))


class Controller:
    """Reister's controller (Sec. 2.4) for one robot; :meth:`step` is a pure function.

    Example::

        >>> import numpy as np, selfmotion as sm
        >>> robot = sm.models.rrc_k1207()
        >>> ctrl = sm.Controller(robot)
        >>> theta0 = np.array([0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3])
        >>> state = ctrl.start(theta0)
        >>> goal = sm.ArmGoal(pose=robot.fk(theta0), p=[0.0])
        >>> command, state, info = ctrl.step(state, goal, theta0, 1 / 60)
        >>> command.mode, info.status
        ('position', 'reached')
    """

    def __init__(self, robot: Chain, options: ControllerOptions | None = None) -> None:
        self.robot = robot
        self.options = options or ControllerOptions()
        limits = robot.position_limits
        self._lower = limits[:, 0] + self.options.limit_margin
        self._upper = limits[:, 1] - self.options.limit_margin
        self._speed = robot.speed_limits
        tight = np.flatnonzero(self._lower >= self._upper)
        if tight.size:
            raise OptionsError(
                f"limit_margin = {self.options.limit_margin} leaves no room between the position "
                f"limits of joints {[int(i) + 1 for i in tight]} "
                f"({limits[tight].tolist()})"
            )
        unlimited = np.flatnonzero(~np.isfinite(self._speed))
        if unlimited.size:
            raise OptionsError(
                f"{robot.name!r}: joints {[int(i) + 1 for i in unlimited]} have no speed limit; "
                "the controller needs one per joint (its speed scaling, goal time and command "
                "mode rest on them): build the chain with speed_limits or use with_limits()"
            )

    def start(self, theta0: Any, C: Any | None = None) -> ControllerState:
        """The state at θ₀: C = B(0), p = q = 0 (Eqs. 26–28), or the given anchor C."""
        return ControllerState(SelfMotionTracker.start(self.robot, theta0, self.options.tracker, C))

    def step(
        self, state: ControllerState, goal: ArmGoal | None, theta: Any, dt: float
    ) -> tuple[JointCommand, ControllerState, StepInfo]:
        """One control step at measured joints θ with period dt [s] (see the module docstring).

        ``goal=None`` commands a stop.  Bad goals raise :class:`InvalidGoalError`; an
        unreachable goal does not raise: the status says so.
        """
        if not (is_number(dt) and math.isfinite(dt) and dt > 0.0):
            raise InvalidInputError(f"dt must be a finite period > 0 [s], got {dt!r}")
        robot = self.robot
        th = robot.check_joints(theta)
        if th.ndim != 1:
            raise InvalidInputError(f"theta: expected shape ({robot.n},), got {th.shape}")
        tracker = state.tracker._update(th)
        if goal is None:
            return self._idle(state, tracker)
        if not isinstance(goal, ArmGoal):
            raise InvalidGoalError(f"goal must be an ArmGoal, got {type(goal).__name__}")
        goal.check_for(robot)
        opts = self.options
        T_goal = goal.target_pose(robot)
        T = tracker.T
        Q = robot.task.error(T_goal, T)  # Eqs. 60–64 (rows of the task)
        dp = goal.p - tracker.p  # Eq. 65
        null_motion = tracker.F[:, : tracker.k0] @ (opts.self_motion_gain * dp)
        E, damped = _resolved_rate_matrix(tracker.null, opts.singular_threshold)
        if damped:
            tracker = tracker.with_branch_lost(
                damped_detail(tracker.null.singular_values, opts.singular_threshold)
            )
        EQ = E @ Q
        correction = EQ + null_motion  # Eq. 25, the 1-second correction Δθ (gain 1)
        first = opts.gain * EQ + null_motion
        goal_time = float(np.max(np.abs(correction) / self._speed))
        scale = max(1.0, float(np.max(np.abs(first) / self._speed)))
        near = goal_time < opts.position_mode_time
        if near and opts.self_motion_gain > 0.0 and opts.self_motion_gain != opts.gain:
            # A position command is θ + θ̇/gain: take q̇ at the task's rate so that it is the
            # linearised goal θ + E Q + F (p^G − p) (Eq. 25) whatever the two gains are —
            # otherwise p would step by (self_motion_gain/gain)(p^G − p) and overshoot.
            null_motion = tracker.F[:, : tracker.k0] @ (opts.gain * dp)
            first = opts.gain * EQ + null_motion
        horizon = 1.0 / opts.gain if near else max(float(dt), opts.command_hold_s)
        theta_dot, limited = _resolve_with_limits(
            th,
            tracker.J,
            opts.gain * Q,
            null_motion,
            first,
            self._lower,
            self._upper,
            self._speed,
            horizon,
            opts.tracker.rank_rtol,
            opts.singular_threshold,
        )
        trans_err, rot_err = _pose_errors(T_goal, T, Q, robot)
        p_err = float(np.max(np.abs(dp))) if dp.size and opts.self_motion_gain > 0.0 else 0.0
        err = max(
            trans_err / opts.position_tolerance,
            rot_err / opts.orientation_tolerance,
            p_err / opts.p_tolerance,
        )
        key = _goal_key(T_goal, goal.p)
        if key == state.goal_key:
            best, stale = state.best_error, state.steps_without_progress
        else:
            best, stale = math.inf, 0
        if err < 0.99 * best:
            best, stale = err, 0
        else:
            stale += 1
        status, detail = self._status(err, stale, limited, damped, tracker)

        fraction = 1.0
        if status not in ("reached", "unreachable"):
            fraction = self._descent_fraction(
                th, theta_dot * horizon, T_goal, goal.p, tracker, Q, dp
            )
            theta_dot = fraction * theta_dot
        mode: CommandMode = "position" if near else "velocity"
        if status == "unreachable":
            # Given up: hold where the arm came to rather than hunt around the closest point.
            mode, theta_dot, fraction = "stop", np.zeros(robot.n), 0.0
            command = JointCommand.stop(robot.n)
        elif near:
            # θ + θ̇·h can round one ulp past a limit a locked joint was stopped at.
            command = JointCommand(
                mode, np.clip(th + theta_dot * horizon, self._lower, self._upper)
            )
        else:
            command = JointCommand(mode, theta_dot)
        new_state = replace(
            state,
            tracker=tracker,
            steps=state.steps + 1,
            goal_key=key,
            best_error=best,
            steps_without_progress=stale,
        )
        info = StepInfo(
            **_tracker_facts(tracker),
            task_error=Q,
            p_error=dp,
            translation_error=trans_err,
            orientation_error=rot_err,
            joint_correction=correction,
            theta_dot=theta_dot,
            goal_time=goal_time,
            scale=scale,
            mode=mode,
            status=status,
            detail=detail,
            limited_joints=limited,
            step_fraction=fraction,
        )
        return command, new_state, info

    def _merit(self, Q: FloatArray, dp: FloatArray) -> float:
        """Φ = |Q|² + |p^G − p|² (the p term only when p is controlled)."""
        phi = float(Q @ Q)
        if self.options.self_motion_gain > 0.0:
            phi += float(dp @ dp)
        return phi

    def _descent_fraction(
        self,
        th: FloatArray,
        step: FloatArray,
        T_goal: FloatArray,
        p_goal: FloatArray,
        tracker: SelfMotionTracker,
        Q: FloatArray,
        dp: FloatArray,
    ) -> float:
        """The largest 2⁻ʲ (j ≤ ``_MAX_HALVINGS``) for which θ + 2⁻ʲ step lowers Φ; else 0.

        p(θ') = p + C (θ' − θ) exactly (Eq. 28 between anchors); T(θ') by forward kinematics.
        """
        robot = self.robot
        phi0 = self._merit(Q, dp)
        fraction = 1.0
        for _ in range(_MAX_HALVINGS + 1):
            trial = th + fraction * step
            T1 = robot._partial_products(trial[None])[0, -1] @ robot.tool
            Q1 = robot.task.error(T_goal, T1)
            dp1 = p_goal - (tracker.p + tracker.C @ (trial - th))
            if self._merit(Q1, dp1) <= phi0:
                return fraction
            fraction *= 0.5
        return 0.0

    def _status(
        self,
        err: float,
        stale: int,
        limited: tuple[int, ...],
        damped: int,
        tracker: SelfMotionTracker,
    ) -> tuple[Status, str]:
        robot = self.robot
        if err <= 1.0:
            return "reached", "all tolerances met"
        reasons = []
        if limited:
            reasons.append(f"position limits bind on joints {[i + 1 for i in limited]}")
        singular = ""
        if tracker.rank < min(robot.m, robot.n):
            singular = (
                f"J has lost rank (r = {tracker.rank} < m = {robot.m}, ε = {tracker.epsilon:.3g})"
            )
        elif damped:
            singular = (
                f"J is near singular ({damped} direction(s) below "
                f"{self.options.singular_threshold:g} σ_max damped, ε = {tracker.epsilon:.3g})"
            )
        if singular:
            reasons.append(singular)
        if stale >= self.options.stall_steps:
            why = "; ".join(reasons) if reasons else "the goal may be outside the workspace"
            return "unreachable", f"no progress for {stale} steps: {why}"
        if limited:
            return "joint_limit", reasons[0]
        if singular:
            return "singular", singular
        return "moving", ""

    def _idle(
        self, state: ControllerState, tracker: SelfMotionTracker
    ) -> tuple[JointCommand, ControllerState, StepInfo]:
        n = self.robot.n
        zeros_k = np.zeros(tracker.k0)
        info = StepInfo(
            **_tracker_facts(tracker),
            task_error=np.zeros(self.robot.m),
            p_error=zeros_k,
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
        # No goal: forget the last goal's progress record, so a goal given again starts afresh.
        idle = replace(
            state,
            tracker=tracker,
            steps=state.steps + 1,
            goal_key=b"",
            best_error=math.inf,
            steps_without_progress=0,
        )
        return JointCommand.stop(n), idle, info


def _pose_errors(
    T_goal: FloatArray, T: FloatArray, Q: FloatArray, robot: Chain
) -> tuple[float, float]:
    """(translation error [m], rotation angle error [rad]) on the task's components.

    The angle is |w| of Q = vee(log T^C) (|φ_z| for a planar task): accurate at small angles.
    """
    task = robot.task
    if task.kind == "point":
        return float(np.linalg.norm(Q)), 0.0
    trans = T_goal[:3, 3] - T[:3, 3]
    if task.kind == "planar":
        return float(np.linalg.norm(trans[:2])), abs(float(Q[0]))
    return float(np.linalg.norm(trans)), float(np.linalg.norm(Q[:3]))


__all__ = ["Controller", "ControllerOptions", "ControllerState", "StepInfo"]
