"""Stage *law* of a step: the resolved rates of Sec. 2.4 before any limit (Eqs. 25, 59–65).

    Q  = vee(log(T^G T⁻¹))                  (Eqs. 60–64)  the task correction reached in 1 s
    q̇  = p^G − p                            (Eq. 65)
    Δθ = E Q + F q̇,  E = J⁺ (damped near singularities),  F = V = Bᵀ     (Eqs. 25, 37–38)
    θ̇  = gain · E Q + self_motion_gain · F q̇                (before speed scaling and limits)

with the goal time max_i |Δθ_i| / θ̇_max,i [s], the speed-limit factor s = max(1, max_i
|θ̇_i| / θ̇_max,i), the command mode (position when the goal time is below
``position_mode_time``) and the look-ahead h of the limits and the command.  The fast kernel's
section ``# ---- law`` computes the same (``selfmotion.fast`` lists the pairs).

For a moving setpoint with feed-forward (the goal's ``twist`` Q_ff and ``p_rate`` ṗ_ff) the rate is

    θ̇  = E (Q_ff + gain · Q) + F (ṗ_ff + self_motion_gain · q̇)

and the command stays in velocity mode (a position command toward a setpoint that moves would
lag it); the controller then skips the descent check (it judges a step against a fixed goal)
and the fast path hands the step to this reference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import FloatArray
from ..coordinates import SelfMotionTracker
from ..nullspace import NullSpace
from .options import ControllerOptions
from .records import CommandMode, has_feed_forward


@dataclass(frozen=True, eq=False)
class Law:
    """The control law of one step (units rad, m, s).

    ``task_error`` Q (m,) (Eq. 64); ``p_error`` p^G − p (k₀,) (Eq. 65); ``damped`` how many
    directions of E are damped; ``correction`` Δθ = E Q + F q̇ (n,) [rad] (Eq. 25);
    ``null_motion`` F q̇ at the command's rate (n,) [rad/s]; ``first`` the unconstrained rate
    θ̇ = gain E Q + F q̇ (n,) [rad/s]; ``goal_time`` [s]; ``scale`` max(1, s) [-]; ``mode``
    position or velocity; ``horizon`` [s] the look-ahead h (1/gain in position mode, else
    max(dt, command_hold_s)); ``task_rate`` the task rate the limits stage re-solves for,
    gain Q + Q_ff (m,); ``tracking`` whether the goal carries a nonzero feed-forward.
    """

    task_error: FloatArray
    p_error: FloatArray
    damped: int
    correction: FloatArray
    null_motion: FloatArray
    first: FloatArray
    goal_time: float
    scale: float
    mode: CommandMode
    horizon: float
    task_rate: FloatArray
    tracking: bool = False

    @property
    def near(self) -> bool:
        """Position mode: the goal time is below ``position_mode_time``."""
        return self.mode == "position"


def resolved_rate_matrix(ns: NullSpace, threshold: float) -> tuple[FloatArray, int]:
    """E (n, m): J⁺ truncated at the rank, damped below threshold · σ_max; and the number of
    damped directions (Eq. 38; :mod:`selfmotion.control.controller`, "Near singularities").

    E = Σ_i g(σ_i) v_i u_iᵀ over the r = rank singular values, with g(σ) = 1/σ for σ ≥ σ₀ and
    σ/σ₀² below σ₀ = threshold · σ_max.  With nothing damped this is ``ns.pinv`` exactly.
    Kernel pair: ``_damped_solve`` (which applies E to a vector).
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
    """Why a damped step costs the branch guarantee (:mod:`selfmotion.coordinates`)."""
    ratio = float(singular_values[-1] / singular_values[0])
    return (
        f"J near singular (σ_min / σ_max = {ratio:.3g} < {threshold:g}, damped): (x, p) fixes θ "
        "only to about the goal tolerance / ε, so the joints may return elsewhere"
    )


def control_law(
    tracker: SelfMotionTracker,
    T_goal: FloatArray,
    p_goal: FloatArray,
    options: ControllerOptions,
    speed: FloatArray,
    dt: float,
    twist: FloatArray | None = None,
    p_rate: FloatArray | None = None,
) -> Law:
    """The law at the tracker's configuration toward (T^G, p^G) (Eqs. 25, 59–65).

    ``speed`` (n,) the joint speed limits [rad/s or m/s], ``dt`` [s] the control period.
    In position mode with a self-motion gain other than the gain, q̇ is taken at the task's
    rate so that the position command θ + θ̇/gain is the linearised goal θ + E Q + F (p^G − p)
    (Eq. 25): otherwise p would step by (self_motion_gain/gain)(p^G − p) and overshoot.
    """
    opts = options
    Q = tracker.robot.task.error(T_goal, tracker.T)  # Eqs. 60–64 (rows of the task)
    dp = p_goal - tracker.p  # Eq. 65
    F = tracker.F[:, : tracker.k0]
    null_motion = F @ (opts.self_motion_gain * dp)
    E, damped = resolved_rate_matrix(tracker.null, opts.singular_threshold)
    EQ = E @ Q
    # Eq. 25, the 1-second correction Δθ at both gains 1 (the goal time and the mode switch
    # judge what is left to go, whatever the gains; p only where it is controlled).
    correction = EQ + F @ dp if opts.self_motion_gain > 0.0 else EQ
    first = opts.gain * EQ + null_motion
    goal_time = float(np.max(np.abs(correction) / speed))
    scale = max(1.0, float(np.max(np.abs(first) / speed)))
    tracking = has_feed_forward(twist, p_rate)
    near = goal_time < opts.position_mode_time and not tracking
    if near and opts.self_motion_gain > 0.0 and opts.self_motion_gain != opts.gain:
        null_motion = F @ (opts.gain * dp)
        first = opts.gain * EQ + null_motion
    task_rate = opts.gain * Q
    if twist is not None and tracking:
        task_rate = task_rate + twist
        first = first + E @ twist
    if p_rate is not None and tracking:
        null_motion = null_motion + F @ p_rate
        first = first + F @ p_rate
    if tracking:
        scale = max(1.0, float(np.max(np.abs(first) / speed)))
    horizon = 1.0 / opts.gain if near else max(float(dt), opts.command_hold_s)
    return Law(
        task_error=Q,
        p_error=dp,
        damped=damped,
        correction=correction,
        null_motion=null_motion,
        first=first,
        goal_time=goal_time,
        scale=scale,
        mode="position" if near else "velocity",
        horizon=horizon,
        task_rate=task_rate,
        tracking=tracking,
    )


__all__ = ["Law", "control_law", "damped_detail", "resolved_rate_matrix"]
