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

**Accelerations.**  A velocity command differs from the last rate (the last velocity command,
or the measured rate after a position command or a stop) by at most a_i dt per joint
(``Chain.acceleration_limits``): the change is scaled uniformly like the speeds
(:func:`~selfmotion.control.limits.limit_acceleration`; ``acceleration_scale`` reports the
factor).  Position commands are left to the servo's own profile; for a moving setpoint the
tracker's setpoint clock runs at that factor too (:mod:`selfmotion.tracking`).

**Mode switch on a curved manifold.**  A position command's servo moves straight in joint
space, off the curved self-motion manifold: the step θ + θ̇ h is cut so its second-order error
stays within the tolerances and projected back by one Newton step
(:func:`~selfmotion.control.finish.position_target`; ``chord_fraction`` reports the share
kept).  Issue 10 §1: experiment 3's hand moved 13.7 mm and 26 mrad without it.

**Near singularities.**  Where J is well conditioned E is exactly J⁺ (Eq. 38).  A singular
value σ_i below σ₀ = ``singular_threshold`` · σ_max would make J⁺ Q explode like 1/σ_i, and at
the edge of the workspace — where an unreachable goal draws the arm — the scaled step then
jumps back and forth across the fold at full speed.  There E uses the damped gain
σ_i / σ₀² instead of 1/σ_i (damped least squares with λ_i² = σ₀² − σ_i², continuous at σ₀ and
0 at σ_i = 0); exactly dropped directions (σ_i ≤ ``rank_rtol`` · σ_max) are those of the
truncated J⁺.

**Descent check.**  With Φ = (|Δd|/tol_d)² + (|Δφ|/tol_φ)² + |p^G − p|²/tol_p² (the errors in
units of their tolerances, the p term only when ``self_motion_gain`` > 0;
:mod:`~selfmotion.control.descent`),
E Q + F q̇ is a descent direction of Φ to first order where dQ ≈ −J dθ and C ≈ B (J E ⪰ 0,
B F = I), so on the way to a reachable goal the step θ + θ̇ h (h the look-ahead) lowers Φ.
Where the linearisation fails (a fold of the workspace boundary, a joint limit) the step is
halved until it does, at most ``MAX_HALVINGS`` (10) times, else dropped; ``step_fraction``
reports the factor (1 on every approach to the tests' reachable goals).  Skipped once the
goal is reached.

**Tracking.**  A goal with feed-forward (``ArmGoal.twist``, ``p_rate``: a moving setpoint of
:mod:`selfmotion.paths`, streamed by :mod:`selfmotion.tracking`) gets the law
θ̇ = E (Q_ff + gain Q) + F (ṗ_ff + self_motion_gain (p^G − p)) in velocity mode, without the
descent check (:mod:`selfmotion.control.law`).  With ``prediction_s`` > 0 the law is evaluated
at θ̂ = θ + θ̇ · prediction_s (clipped to the limits): where the arm will be while the host
interface executes the command, which a 28 Hz interface latches late and holds for a period.
For a moving setpoint θ̇ is measured (from this and the last step's joints); for a step goal
(goal mode) it is the last rate, the velocity command the host is still executing (the
measured rate after a position command or a stop), and only velocity commands are predicted:
a position command is a target, taken from the measured θ (one taken from θ̂ leads the arm
on, and the lead grows with the speed it causes).  The tracker, the errors and the status
stay those of the measured θ.

**Status.** ``reached`` (all tolerances met), ``moving``, ``joint_limit``, ``singular`` (J has
lost rank or is damped: the task directions it cannot produce are dropped or slowed),
``p_yielded`` (the pose reached, p as close as the limits allow) and ``unreachable`` (no 1 %
improvement of the goal error for ``stall_steps`` steps; ``detail`` says why). Once a goal is
unreachable the command is "stop": the arm rests where it came closest rather than hunt around
the closest point (with the host interface's latency it would). With ``self_motion_gain = 0``
(Whitney's J⁺) p is not controlled and its error does not enter the status.

**Stages.**  :meth:`Controller.step` runs these pure functions in order, each a module of its
own; the fast kernel (``selfmotion.fast``) has a section of the same name for each, in the
same order, so a difference between the two points at a stage:

==========  ==============================================  ===================================
stage       function                                        computes
==========  ==============================================  ===================================
tracker     ``SelfMotionTracker.update``                    T, J, V, B aligned to C, p, q
idle        :func:`~selfmotion.control.finish.idle_step`    the step without a goal (stop)
law         :func:`~selfmotion.control.law.control_law`     Q, p^G − p, E, Δθ, θ̇, goal time,
                                                            scale, mode, look-ahead
null bound  :func:`~.null_bound.bounded_null_law`           the null rate slowed where the
                                                            manifold turns faster than the
                                                            accelerations allow
limits      :func:`~.limits.resolve_with_limits`            θ̇ within speed and position limits
progress    :func:`~.progress.pose_errors`,                 errors, the stall rule
            :func:`~.progress.goal_error`,
            :func:`~.progress.track_progress`
status      :func:`~selfmotion.control.finish.step_status`  reached, moving, ..., unreachable
descent     :func:`~.descent.descent_fraction`              the line search on Φ
priority    :func:`~.priority.needs_priority`,              where the paper's step stalls or a
            :func:`~.priority.pose_first_rates`             limit is in the way: the pose
                                                            first, p yields (a bounded QP),
                                                            status and descent again
recovery    :func:`~.recovery.should_recover`,              where the pose-first step is stuck
            :func:`~.recovery.find_target`,                 short of the pose: an IK solution
            :func:`~.recovery.move_rate`                    of the goal and a joint-space move
                                                            there (reference only: the kernel
                                                            hands these steps over)
accel.      :func:`~.limits.limit_acceleration`             |θ̇ − θ̇_prev| ≤ a dt (velocity mode)
command     :func:`~.finish.joint_command`                  the joint command (position steps
                                                            bounded by their chord)
==========  ==============================================  ===================================

**Null bound.**  Following the self-motion manifold takes an acceleration where it bends
(B turns with the arc length: κ v² for k₀ = 1).  Where the last step's turn of B says the null
rate would need more than ``null_acceleration_share`` of a joint's acceleration limit, the
null rate of a velocity step is slowed to that (:mod:`~selfmotion.control.null_bound`,
``StepInfo.null_speed_factor``): otherwise the acceleration stage lets the arm run straight
off the manifold, the hand leaves its pose, and p re-anchors off the curve the arm comes back
on (issue 11 §2).  An anchor pushed in the pose-first mode reports ``branch_kept`` false while
it is in the chain (its side is not set by a self-motion there; :mod:`selfmotion.coordinates`).

**Pose first.**  Where the paper's step stalls (its line search cuts it, or no progress for a
third of ``stall_steps``) or a limit is in the way (a joint stopped at a position limit, or,
far from the pose, driven into the last tenth of its range), the step becomes pose-first for
the rest of that goal (:mod:`selfmotion.control.priority`): the pose by a bounded least squares
within the speed and position limits, p (or, where the pose is stuck, the joint range or the
manipulability) in its null space; the descent check then judges the pose alone (cutting the
null space's share of the step first, :func:`~.descent.pose_first_fractions`) and the stall
rule follows the pose error until the pose is reached.  ``p_yielded``: the pose is reached, p
is as close as the limits allow (``StepInfo.p_yield``, ``p_deviation``).

**Recovery.**  Where the pose-first step itself is stuck short of the pose (no progress for
two thirds of ``stall_steps``: a local minimum held by the joint limits, the goal on another
IK branch), the step searches an IK solution θ* of the goal pose (p at p^G where the limits
allow) and moves there in joint space — a straight line within the position, speed and
acceleration limits, velocity commands, status ``moving``, ``StepInfo.recovery`` saying what
and why, ``branch_kept`` false, the anchor chain restarted on every step of the move — then
resumes the pose-first step
(:mod:`selfmotion.control.recovery`).  At most two searches per goal; where none converges
the stall rule decides as before (its detail names the search).  A θ change no
command explains (more than the speed limit × max(dt, ``command_hold_s``, 1/gain)) is reported
as a possible branch jump (``branch_kept`` false, :func:`~.progress.joint_jump`).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from .._validate import FloatArray, as_finite_array, is_number
from ..coordinates import SelfMotionTracker
from ..errors import InvalidGoalError, InvalidInputError, OptionsError
from ..kinematics import Chain
from .codes import StatusName
from .descent import box_floor, descent_fraction, pose_first_fractions
from .finish import PositionChord, idle_step, joint_command, step_status
from .law import Law, control_law, damped_detail
from .limits import (
    JointBounds,
    limit_acceleration,
    measured_rate,
    resolve_with_limits,
    unbraked_detail,
)
from .null_bound import bounded_null_law, null_speed_factor
from .options import ControllerOptions
from .priority import (
    PriorityStep,
    entering_limit_zone,
    may_escape,
    needs_priority,
    pose_first_rates,
    pose_weight,
    rate_box,
)
from .progress import (
    goal_error,
    goal_key,
    joint_jump,
    p_deviation,
    pose_error,
    pose_errors,
    progress_error,
    same_goal,
    track_progress,
    yield_status,
)
from .records import ArmGoal, JointCommand
from .recovery import (
    MAX_ATTEMPTS,
    SEEDS,
    Recovery,
    SelfMotionRow,
    arrived,
    find_target,
    move_rate,
    move_steps,
    should_recover,
)
from .state import ControllerState, StepInfo, check_state, tracker_facts

Status = StatusName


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
        if not isinstance(robot, Chain):
            raise InvalidInputError(f"robot must be a Chain, got {type(robot).__name__}")
        if options is not None and not isinstance(options, ControllerOptions):
            raise OptionsError(f"options must be ControllerOptions, got {type(options).__name__}")
        self.robot = robot
        self.options = options or ControllerOptions()
        #: The position limits (shrunk by the limit margin) and speed limits every command
        #: stays within (also the fast path's).
        margin = self.options.limit_margin
        self.bounds = JointBounds.of(robot, margin).check(robot, margin)

    def start(self, theta0: Any, C: Any | None = None) -> ControllerState:
        """The state at θ₀: C = B(0), p = q = 0 (Eqs. 26–28), or the given anchor C."""
        if C is not None:
            C = as_finite_array(C, "C", error=OptionsError)
        tracker = SelfMotionTracker.start(self.robot, theta0, self.options.tracker, C)
        return ControllerState(tracker, self.options)

    def check_state(self, state: Any) -> ControllerState:
        """``state`` if it is a state of this controller's robot and options, else
        :class:`~selfmotion.errors.InvalidStateError` (:func:`~.state.check_state`)."""
        return check_state(state, self.robot, self.options)

    def step(
        self, state: ControllerState, goal: ArmGoal | None, theta: Any, dt: float
    ) -> tuple[JointCommand, ControllerState, StepInfo]:
        """One control step at measured joints θ with period dt [s] (see the module docstring).

        ``goal=None`` commands a stop.  Bad goals raise :class:`InvalidGoalError`, a state of
        another robot or other options :class:`InvalidStateError`; an unreachable goal does
        not raise: the status says so.
        """
        if not (is_number(dt) and math.isfinite(dt) and dt > 0.0):
            raise InvalidInputError(f"dt must be a finite period > 0 [s], got {dt!r}")
        robot = self.robot
        opts = self.options
        bounds = self.bounds
        check_state(state, robot, opts)
        th = robot.check_joints(theta)
        if th.ndim != 1:
            raise InvalidInputError(f"theta: expected shape ({robot.n},), got {th.shape}")
        # ---- tracker: T, J, null space, B aligned to C, q, p, re-anchoring (Eqs. 26–30, 37)
        tracker = state.tracker.update(th)
        jump = joint_jump(state.tracker.theta, th, bounds.speed, dt, opts)
        if jump and tracker.chain.branch_kept:
            tracker = tracker.with_branch_lost(jump)
        if state.pose_first and tracker.anchors > state.tracker.anchors:
            # The side of a new anchor is the one the self-motion moves into (coordinates);
            # in the pose-first mode p yields to the pose or a limit, and no self-motion says.
            tracker = tracker.with_anchor_doubted(
                "re-anchored in the pose-first mode (p yields to the pose or a limit): the new "
                "anchor's side follows no self-motion, so the way back need not unwind it"
            )
        # ---- idle: no goal
        if goal is None:
            return idle_step(state, tracker, dt)
        if not isinstance(goal, ArmGoal):
            raise InvalidGoalError(f"goal must be an ArmGoal, got {type(goal).__name__}")
        goal.check_for(robot)
        T_goal = goal.target_pose(robot)
        # ---- law: Q, q̇ = p^G − p, Δθ = E Q + F q̇, goal time, scale, mode (Eqs. 25, 59–65)
        at = tracker
        if opts.prediction_s > 0.0:
            # The law at where the arm will be while it executes this command, θ̂ = θ + θ̇ ·
            # prediction_s (module docstring, "Tracking"): θ̇ measured for a moving setpoint,
            # the last rate (the command the host still executes) for a step goal.
            rate = (th - state.tracker.theta) / dt if goal.moving else state.rate
            at = tracker.update(np.clip(th + rate * opts.prediction_s, bounds.lower, bounds.upper))
        law = control_law(at, T_goal, goal.p, opts, bounds.speed, dt, goal.twist, goal.p_rate)
        if law.near and at is not tracker:
            # A position command is a target, not a rate the host holds: from the measured θ
            # (one from θ̂ would lead the arm on, and the lead grows with the speed it causes).
            at = tracker
            law = control_law(at, T_goal, goal.p, opts, bounds.speed, dt)
        # ---- null bound: the self-motion no faster than the accelerations can turn it
        k0 = tracker.k0
        null_factor = null_speed_factor(
            state.tracker.B[:k0],
            state.tracker.theta,
            tracker.B[:k0],
            th,
            opts.self_motion_gain * law.p_error,
            bounds.acceleration,
            opts.null_acceleration_share,
        )
        law = bounded_null_law(law, null_factor, bounds.speed)
        if law.damped:
            # A damped E: (x, p) no longer fixes θ to the branch (coordinates, anchor chain).
            tracker = tracker.with_branch_lost(
                damped_detail(tracker.null.singular_values, opts.singular_threshold)
            )
        Q, dp, horizon = law.task_error, law.p_error, law.horizon
        base, at_base, Q_base, dp_base = th, tracker, Q, dp
        if at is not tracker:
            Q, dp = robot.task.error(T_goal, tracker.T), goal.p - tracker.p
            Q_base, dp_base = Q, dp
        # ---- limits: speed scaling, joints stopped at a position limit, re-solve; a velocity
        # step's limits drawn in to where each joint can still brake (JointBounds.braking)
        step_bounds = (
            bounds.braking(base, horizon, dt, state.rate) if law.mode == "velocity" else bounds
        )
        theta_dot, limited = resolve_with_limits(
            base,
            at.J,
            law.task_rate,
            law.null_motion,
            law.first,
            step_bounds.lower,
            step_bounds.upper,
            bounds.speed,
            horizon,
            opts.tracker.rank_rtol,
            opts.singular_threshold,
        )
        # ---- progress: pose and p errors, the stall rule (independent of θ̇)
        trans_err, rot_err = pose_errors(T_goal, tracker.T, Q, robot.task)
        err = goal_error(trans_err, rot_err, dp, opts)
        pose_err = pose_error(trans_err, rot_err, opts)
        was_pose_first = state.pose_first and same_goal(goal_key(T_goal, goal.p), state.goal_key)
        key = goal_key(T_goal, goal.p, was_pose_first and pose_err > 1.0)
        best, stale = track_progress(
            key,
            progress_error(err, trans_err, rot_err, opts, was_pose_first),
            state.goal_key,
            state.best_error,
            state.steps_without_progress,
        )
        # ---- status: reached, unreachable, joint_limit, singular or moving
        status, detail = step_status(err, stale, limited, law.damped, tracker, opts)
        status, detail = yield_status(status, detail, pose_err, dp, "")
        # ---- descent: halve θ̇ until Φ does not rise (skipped once reached or given up)
        fraction = 1.0
        prio = None
        recovery = state.recovery if was_pose_first else None
        mode_now = law.mode
        pose_first = was_pose_first
        escape_steps = state.escape_steps if pose_first else 0
        if status not in ("reached", "unreachable") and not law.tracking:
            if not pose_first and status != "p_yielded":
                fraction = descent_fraction(
                    base, theta_dot * horizon, T_goal, goal.p, at_base, Q_base, dp_base, opts
                )
            entering = entering_limit_zone(th, theta_dot, bounds.lower, bounds.upper)
            if pose_first or needs_priority(
                fraction, stale, opts.stall_steps, limited, pose_err, entering, law.damped
            ):
                pose_first = True
                # ---- recovery: the pose-first step is stuck; move to an IK solution (recovery.py)
                recovery = self._recovery(
                    recovery,
                    th,
                    tracker,
                    T_goal,
                    goal.p,
                    pose_err,
                    stale,
                    dt,
                )
                if recovery is not None and recovery.target is not None:
                    # A joint-space move, not a self-motion: no crease on it (coordinates).
                    tracker = tracker.with_chain_restarted(recovery.detail)
                    horizon = max(dt, opts.command_hold_s)
                    mode_now = "velocity"
                    theta_dot = move_rate(
                        th, recovery.target, bounds.speed, bounds.acceleration, horizon
                    )
                    recovery = replace(recovery, steps=recovery.steps + 1)
                    best, stale, limited = math.inf, 0, ()
                    status, detail = "moving", recovery.detail
                else:
                    # ---- priority: the paper's step stalls; the pose first, p yields
                    escape = may_escape(stale, opts.stall_steps, escape_steps)
                    prio, limited, box = self._pose_first(
                        th, tracker, law, pose_err, dt, escape, state.rate, step_bounds
                    )
                    escape_steps += prio.null_task not in ("p", "")
                    theta_dot = prio.theta_dot
                    status, detail = step_status(err, stale, limited, law.damped, tracker, opts)
                    status, detail = yield_status(status, detail, pose_err, dp, prio.p_yield)
                    null_rate = theta_dot - prio.pose_rate
                    fraction, null_share = pose_first_fractions(
                        th,
                        prio.pose_rate * horizon,
                        null_rate * horizon,
                        T_goal,
                        goal.p,
                        tracker,
                        Q,
                        dp,
                        opts,
                        box_floor(prio.pose_rate, *box) if law.mode == "velocity" else 0.0,
                    )
                    theta_dot = prio.pose_rate + null_share * null_rate
            theta_dot = fraction * theta_dot
        if recovery is not None and status == "unreachable":
            detail = f"{detail}; {recovery.detail}"
        # ---- acceleration: a velocity command changes by at most a dt per joint
        accel = 1.0
        unbraked: tuple[int, ...] = ()
        if mode_now == "velocity" and status != "unreachable":
            null_part = None
            if not limited and prio is None and mode_now == law.mode:
                # The share time-scaled: all but the task correction gain E Q (the self-motion,
                # and a moving setpoint's feed-forward).
                speed_scale = max(1.0, float(np.max(np.abs(law.first) / bounds.speed)))
                EQ = law.correction
                if opts.self_motion_gain > 0.0:
                    EQ = EQ - at.F[:, : at.k0] @ law.p_error
                null_part = (fraction / speed_scale) * (law.first - opts.gain * EQ)
            braked = (
                step_bounds if mode_now == law.mode else bounds.braking(th, horizon, dt, state.rate)
            )
            theta_dot, accel, unbraked = limit_acceleration(
                th, theta_dot, null_part, state.rate, braked, horizon, dt
            )
            detail = unbraked_detail(detail, unbraked)
        # ---- command: stop, position θ + θ̇ h or velocity θ̇
        chord = PositionChord.of(at_base, T_goal, Q_base, opts)
        command, mode, theta_dot, fraction, chord_fraction = joint_command(
            status, mode_now, base, theta_dot, fraction, horizon, bounds, chord
        )
        new_state = replace(
            state,
            tracker=tracker,
            steps=state.steps + 1,
            goal_key=key,
            best_error=best,
            steps_without_progress=stale,
            last_rate=(
                theta_dot
                if mode == "velocity"
                else measured_rate(th, state.tracker.theta, dt, bounds.speed)
            ),
            pose_first=pose_first,
            escape_steps=escape_steps,
            recovery=recovery,
        )
        info = StepInfo(
            **tracker_facts(tracker),
            task_error=Q,
            p_error=dp,
            translation_error=trans_err,
            orientation_error=rot_err,
            joint_correction=law.correction,
            theta_dot=theta_dot,
            goal_time=law.goal_time,
            scale=law.scale,
            mode=mode,
            status=status,
            detail=detail,
            limited_joints=limited,
            step_fraction=fraction,
            chord_fraction=chord_fraction,
            acceleration_scale=accel,
            unbraked_joints=unbraked,
            null_task=prio.null_task if prio is not None else "",
            p_yield=prio.p_yield if prio is not None else "",
            p_deviation=p_deviation(status, dp, prio),
            null_speed_factor=null_factor if law.mode == "velocity" and not law.tracking else 1.0,
            recovery=recovery.detail if recovery is not None else "",
        )
        return command, new_state, info

    def _recovery(
        self,
        recovery: Recovery | None,
        theta: FloatArray,
        tracker: SelfMotionTracker,
        T_goal: FloatArray,
        p_goal: FloatArray,
        pose_err: float,
        stale: int,
        dt: float,
    ) -> Recovery | None:
        """The recovery toward this goal after this step's search (:mod:`~.recovery`): a move
        under way ends on arrival at θ* or past its step budget; a stuck pose-first step starts
        a search (θ* nearest in time, or none found)."""
        bounds = self.bounds
        if recovery is not None and recovery.target is not None:
            if arrived(theta, recovery.target):
                return replace(recovery, target=None, detail=f"{recovery.detail} (arrived)")
            if recovery.steps >= recovery.max_steps:
                return replace(
                    recovery,
                    target=None,
                    detail=f"{recovery.detail} (dropped after {recovery.steps} steps)",
                )
            return recovery
        if not should_recover(pose_err, stale, self.options.stall_steps, recovery):
            return recovery
        attempts = (recovery.attempts if recovery is not None else 0) + 1
        p_row = None
        if self.options.self_motion_gain > 0.0 and tracker.k0:
            p_row = SelfMotionRow(tracker.C, theta, tracker.p, p_goal, self.options.p_tolerance)
        target, found, p_dev = find_target(
            self.robot, T_goal, theta, bounds.lower, bounds.upper, bounds.speed, self.options, p_row
        )
        why = (
            f"the pose-first step made no progress for {stale} steps ({pose_err:.3g} "
            "tolerances off)"
        )
        if target is None:
            # The search is deterministic but for the seed θ: it is not repeated.
            return Recovery(
                None, MAX_ATTEMPTS, detail=f"recovery: {why}; no IK solution from {SEEDS} seeds"
            )
        far = float(np.max(np.abs(target - theta)))
        return Recovery(
            target,
            attempts,
            max_steps=move_steps(theta, target, bounds.speed, bounds.acceleration, dt),
            detail=(
                f"recovery {attempts}: {why}; moving in joint space to an IK solution of the goal "
                f"pose ({found} seeds converged; this one up to {far:.3g} rad away, p there by "
                "the active anchor's map "
                f"{'at p^G' if p_dev == 0.0 else f'{p_dev:.3g} rad from p^G'}; a re-anchoring on "
                "the way moves p off that map)"
            ),
        )

    def _pose_first(
        self,
        theta: FloatArray,
        tracker: SelfMotionTracker,
        law: Law,
        pose_err: float,
        dt: float,
        escape: bool,
        last_rate: FloatArray,
        step_bounds: JointBounds,
    ) -> tuple[PriorityStep, tuple[int, ...], tuple[FloatArray, FloatArray]]:
        """The priority stage's rate (:func:`~.priority.pose_first_rates`) and the joints held
        at a position limit by its box; a velocity step's box also keeps
        |θ̇ − θ̇_prev| ≤ a dt (the acceleration stage's bound, ``last_rate`` θ̇_prev [rad/s])
        and its position bounds are ``step_bounds``' (drawn in for braking,
        :meth:`~.limits.JointBounds.braking`).  Also returns that box (lo, hi) [rad/s]."""
        opts = self.options
        bounds = self.bounds
        h = law.horizon
        box = None
        if law.mode == "velocity":
            budget = bounds.acceleration * dt
            box = (last_rate - budget, last_rate + budget)
        lo, hi = rate_box(theta, step_bounds.lower, step_bounds.upper, bounds.speed, h, box)
        B = tracker.F[:, : tracker.k0].T
        prio = pose_first_rates(
            self.robot,
            theta,
            tracker.J,
            tracker.null,
            B,
            law.task_rate / law.scale,
            B @ law.null_motion / law.scale,
            lo,
            hi,
            opts.singular_threshold,
            opts.self_motion_gain > 0.0,
            pose_err,
            min(1.0, max(dt, opts.command_hold_s) / h),
            escape,
            pose_weight(
                self.robot.task.kind,
                tracker.T,
                opts.position_tolerance,
                opts.orientation_tolerance,
            ),
        )
        reach = theta + prio.theta_dot * h
        at_limit = (reach >= bounds.upper - 1e-9) | (reach <= bounds.lower + 1e-9)
        limited = tuple(i for i in prio.bound_joints if at_limit[i])
        return prio, limited, (lo, hi)


__all__ = ["Controller", "ControllerOptions", "ControllerState", "Status", "StepInfo"]
