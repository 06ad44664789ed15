"""Stage *limits* of a step: no command leaves a speed or position limit (Sec. 2.4).

Speeds: θ̇ is scaled uniformly by max(1, s), s = max_i |θ̇_i| / θ̇_max,i.  Positions: a joint
whose motion over the look-ahead h [s] would cross its limit is stopped exactly at the limit,
and the task and the self-motion are re-solved on the remaining joints,

    θ̇_f = E_f (Q − J_l θ̇_l) + N_f N_fᵀ (F q̇)_f

(E_f the damped J_f⁺ of the free columns, N_f their null basis).  The fast kernel's section
``# ---- limits`` checks whether a limit binds and, where one does, hands θ̇ to
:func:`resolve_with_limits` itself.

Accelerations (:func:`limit_acceleration`, the step's *acceleration* stage, after the descent
check): a velocity command may differ from the last rate θ̇_prev by at most a_i dt per joint,

    θ̇ ← θ̇_prev + α (θ̇ − θ̇_prev),   α = min(1, min_i a_i dt / |θ̇_i − θ̇_prev,i|),

the uniform scaling of the speed limits applied to the change (a convex combination of two
rates within the speed limits is within them).  First, though, only the share of θ̇ beyond the
task correction gain E Q is scaled (the self-motion F q̇, and a moving setpoint's
feed-forward; the tracker's setpoint clock then runs at β): θ̇ = gain E Q + β (θ̇ − gain E Q)
with the β nearest 1 that meets every joint's acceleration, speed and position bounds
(:func:`self_motion_scale`): a time scaling along the self-motion manifold that keeps the
task correction's gain, so the hand holds its pose while the elbow speeds up or reverses.
Only where no β does (or joints were locked at a position limit) is the whole change scaled
by α; a joint that α would carry past a position bound within the look-ahead takes the
nearest rate within both its bound and its a dt, and only where none is (it cannot brake in
time) the rate within its bound nearest the last one: the position limit wins, and the
acceleration limit is broken by as little as it allows (:func:`limit_acceleration` returns
those joints).  A velocity step's position bounds are drawn in to where each joint can still
brake (:meth:`JointBounds.braking`, a viable braking curve), so a joint whose last rate kept
its last bounds always finds a rate within a dt that keeps the next ones, and that last case
needs a state that was already moving too fast (after a position command or a stop, whose
measured rate no braking bound shaped, or a given state).  The fast kernel's
``_acceleration`` computes the same.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import FloatArray
from ..errors import InvalidInputError, OptionsError
from ..kinematics import Chain
from ..nullspace import null_space_unchecked
from .law import resolved_rate_matrix


@dataclass(frozen=True, eq=False)
class JointBounds:
    """What a command must stay within: ``lower`` and ``upper`` (n,) position limits shrunk by
    the limit margin [rad or m], ``speed`` (n,) speed limits [rad/s or m/s] and
    ``acceleration`` (n,) acceleration limits [rad/s² or m/s²; inf: none]."""

    lower: FloatArray
    upper: FloatArray
    speed: FloatArray
    acceleration: FloatArray

    @classmethod
    def of(cls, robot: Chain, limit_margin: float) -> JointBounds:
        """The bounds of ``robot`` with ``limit_margin`` [rad or m] (unchecked: see
        :meth:`check`)."""
        limits = robot.position_limits
        return cls(
            lower=limits[:, 0] + limit_margin,
            upper=limits[:, 1] - limit_margin,
            speed=robot.speed_limits,
            acceleration=robot.acceleration_limits,
        )

    def braking(
        self,
        theta: FloatArray,
        horizon: float,
        dt: float,
        last_rate: FloatArray | None = None,
    ) -> JointBounds:
        """These bounds for a velocity step from θ (look-ahead ``horizon`` h [s], control
        period ``dt`` [s]) with the position limits drawn in so that every joint can still
        brake before its limit: θ_max,i ← min(θ_max,i, θ_i + h r_i) and θ_min,i ←
        max(θ_min,i, θ_i − h r'_i), with the rooms r (toward θ_max) and r' (toward θ_min).

        The rate bounds (θ_max − θ)/h of the limits stage, the pose-first box and the
        acceleration stage then read r_i: a joint approaching its limit slows along a braking
        curve its acceleration limit can follow, instead of arriving at speed and being
        stopped within one step (which broke the acceleration limit 24-fold and, with the
        other joints unable to follow, let the hand drift off its pose while only the elbow
        was to move).  Without ``last_rate`` r = v_b(d), d the distance to the limit and v_b
        :func:`braking_speed` of this h: the curve is *viable* (a joint on or below it can
        brake by a dt and be below it at the next step), so a joint whose last rate was
        within its bound always finds a rate within a dt that keeps its next bound.  A joint
        without an acceleration limit has v_b = d/h (the position limit alone).

        With ``last_rate`` θ̇_prev the whole arm must be able to stop together: a self-motion
        (or any coordinated motion) can only slow as a whole, in the uniform stop time
        T = max_j |θ̇_prev,j| / a_j (:func:`uniform_stop_time`), over which joint i travels
        about |θ̇_i| (T/2 + dt); so r_i also keeps within d_i / (T/2 + dt) — but never below
        u_i − a_i dt, u_i the last rate toward that limit (θ̇_prev,i toward θ_max, −θ̇_prev,i
        toward θ_min):

            r_i = min(v_b(d_i), max(d_i / (T/2 + dt), u_i − a_i dt))

        (a_i there, as in v_b, (1 − :data:`BRAKING_SLACK`) a_i: the bound θ + h r_i read back
        as a rate loses the last bits).

        Without it a joint braking alone on its own curve forces the others, which move faster
        for their acceleration limits, to decelerate faster than they can while keeping the
        pose.  The floor u − a dt keeps the uniform stop viable: with T fixed by joints that
        do not brake, d/(T/2 + dt) shrinks by |θ̇_i| dt / (T/2 + dt) per step, up to 2 a_i dt
        for the joint that sets T (a joint on it then needed 1.44 a dt to keep it); below
        v_b(d) a joint may always brake at its own a_i instead.
        """
        theta = np.asarray(theta, dtype=np.float64)
        up = np.maximum(self.upper - theta, 0.0)
        down = np.maximum(theta - self.lower, 0.0)
        room_up = braking_speed(up, self.acceleration, dt, horizon)
        room_down = braking_speed(down, self.acceleration, dt, horizon)
        if last_rate is not None:
            last = np.asarray(last_rate, dtype=np.float64)
            stop = uniform_stop_time(last, self.acceleration)
            budget = self.acceleration * (1.0 - BRAKING_SLACK) * dt
            room_up = np.minimum(room_up, np.maximum(up / (0.5 * stop + dt), last - budget))
            room_down = np.minimum(room_down, np.maximum(down / (0.5 * stop + dt), -last - budget))
        return JointBounds(
            lower=np.maximum(self.lower, theta - horizon * room_down),
            upper=np.minimum(self.upper, theta + horizon * room_up),
            speed=self.speed,
            acceleration=self.acceleration,
        )

    def check(self, robot: Chain, limit_margin: float) -> JointBounds:
        """These bounds, or :class:`OptionsError` where the margin leaves a joint no room or
        a joint has no speed limit (the controller needs both)."""
        tight = np.flatnonzero(self.lower >= self.upper)
        if tight.size:
            limits = robot.position_limits
            raise OptionsError(
                f"limit_margin = {limit_margin} leaves no room between the position "
                f"limits of joints {[int(i) + 1 for i in tight]} "
                f"({limits[tight].tolist()})"
            )
        unlimited = np.flatnonzero(~np.isfinite(self.speed))
        if unlimited.size:
            raise OptionsError(
                f"{robot.name!r}: joints {[int(i) + 1 for i in unlimited]} have no speed limit; "
                "the controller needs one per joint (its speed scaling, goal time and command "
                "mode rest on them): build the chain with speed_limits or use with_limits()"
            )
        return self


#: The braking curve and the uniform stop's floor are those of (1 − BRAKING_SLACK) a: a joint
#: braking along them at its full a then keeps BRAKING_SLACK · a dt to spare against rounding
#: (on the curve itself the next step's bound is met with equality, and θ + h r read back as
#: (θ_b − θ)/h is off by about ulp(θ)/h).
BRAKING_SLACK = 1e-9


def braking_speed(
    distance: FloatArray, acceleration: FloatArray, dt: float, horizon: float | None = None
) -> FloatArray:
    """v_b(d) [rad/s]: the largest rate toward a limit d [rad] away from which a joint braking
    by a dt per control period dt [s] (v_k = v − k a dt, held for dt each) keeps its look-ahead
    θ + v_k h within the limit at every step, h = ``horizon`` [s] (None: dt, the braking
    path alone).  In units of a dt and a dt² (m = v / (a dt), D = d / (a dt²), H = h / dt)
    the distance left at step k is D_k = D − k m + k(k − 1)/2, and the conditions
    f(k) = D_k − (m − k) H ≥ 0 are asked for every real k ≥ 0 (a parabola in k, least at
    k* = m + 1/2 − H):

        v_b = d / h                                      for d ≤ a h (h − dt/2)   (k* ≤ 0)
        v_b = √(2 a d − a² h (h − dt)) − a dt / 2         beyond                  (k* > 0)

    (continuous at the seam; √(2 a d − a² h²) for dt → 0; v_b ≤ d/h, so the look-ahead's
    own rate bound (θ_max − θ)/h never binds below it).  The curve is *viable*: the sequence
    from (m − 1, D − m) is that from (m, D) shifted by one step (f_{m−1,D−m}(k) =
    f_{m,D}(k + 1)) and f falls with m, so a joint at or below v_b(d) that moves v dt may
    brake to v − a dt and be at or below v_b(d − v dt).  It is the curve of (1 −
    :data:`BRAKING_SLACK`) a.  The old curve v²/(2a) + v dt = d ignored h: with
    h = 0.072 s > dt the look-ahead's d/h then fell faster than a joint may brake wherever
    v > a h (the K-1207's and iiwa14's last acceleration violations in closed p-cycles, up to
    1.8 a dt).

    0 where d ≤ 0; d/h where a is inf (no acceleration limit); inf where d is inf (no
    position limit: a continuous joint).  :class:`InvalidInputError` for a dt or h that is
    not a finite period > 0."""
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0.0):
        raise InvalidInputError(f"dt must be a finite period > 0 [s], got {dt!r}")
    h = dt if horizon is None else horizon
    if not (isinstance(h, int | float) and math.isfinite(h) and h > 0.0):
        raise InvalidInputError(f"horizon must be a finite period > 0 [s], got {horizon!r}")
    d = np.maximum(np.asarray(distance, dtype=np.float64), 0.0)
    a = np.asarray(acceleration, dtype=np.float64) * (1.0 - BRAKING_SLACK)
    limited = np.isfinite(a)
    a_safe = np.where(limited, a, 1.0)
    finite_d = np.where(np.isfinite(d), d, 0.0)
    curve = np.sqrt(np.maximum(2.0 * a_safe * finite_d - a_safe**2 * h * (h - dt), 0.0))
    curve = np.maximum(curve - 0.5 * a_safe * dt, 0.0)
    linear = finite_d / h
    v = np.where(limited & (finite_d > a_safe * h * (h - 0.5 * dt)), curve, linear)
    out: FloatArray = np.where(np.isfinite(d), v, np.inf)
    return out


def uniform_stop_time(last_rate: FloatArray, acceleration: FloatArray) -> float:
    """T = max_j |θ̇_j| / a_j [s] over the joints with an acceleration limit: the time the
    rate θ̇ needs to come to rest when every joint slows by the same factor (0: at rest)."""
    a = np.asarray(acceleration, dtype=np.float64)
    finite = np.isfinite(a)
    if not finite.any():
        return 0.0
    return float(np.max(np.abs(np.asarray(last_rate)[finite]) / a[finite]))


def resolve_with_limits(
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

    ``first`` is the unconstrained θ̇ (gain · E Q + F q̇), ``Q`` the task rate gain · Q and
    ``null_motion`` F q̇; locked joints stop at their limit and the rest re-solve the task and
    the self-motion (module docstring) with E_f the (damped, ``threshold``) J_f⁺ at rank
    tolerance ``rtol``.  Returns θ̇ and the locked joints (0-based).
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
        nsf = null_space_unchecked(Jf, rtol)
        Ef, _ = resolved_rate_matrix(nsf, threshold)
        residual = Q - J[:, locked] @ v_locked[locked]
        Nf = nsf.V
        vf = Ef @ residual + Nf @ (Nf.T @ null_motion[free])
        vf = vf / max(1.0, float(np.max(np.abs(vf) / speed[free])))
        v = v_locked.copy()
        v[free] = vf
    return v, tuple(int(i) for i in np.flatnonzero(locked))


def limit_acceleration(
    theta: FloatArray,
    theta_dot: FloatArray,
    null_part: FloatArray | None,
    last_rate: FloatArray,
    bounds: JointBounds,
    horizon: float,
    dt: float,
) -> tuple[FloatArray, float, tuple[int, ...]]:
    """θ̇ within the acceleration limits from ``last_rate`` over dt [s] (module docstring).

    ``null_part`` is the share of θ̇ beyond the task correction gain E Q — the self-motion
    F q̇ and a moving setpoint's feed-forward — (None where the limits stage re-solved for
    locked joints).  Returns the rate, the factor reported as ``acceleration_scale`` (β on
    the self-motion, or α on the whole change; 1: no limit binds) and the joints (0-based)
    whose rate breaks the acceleration limit because the scaled one would cross a position
    bound within ``horizon`` [s] and no rate within a dt of the last one keeps it.  A joint
    the scaled rate would carry past its bound takes the rate nearest the scaled one within
    its position bounds [(θ_min − θ)/h, (θ_max − θ)/h] and, where they meet, its
    acceleration budget [θ̇_prev − a dt, θ̇_prev + a dt] (a descent-shortened rate, say, that
    braked harder than a dt allows); where they do not, the bound's end nearest θ̇_prev
    (the least break of the acceleration limit the position limit allows).
    """
    budget = bounds.acceleration * dt
    change = theta_dot - last_rate
    if not float(np.max(np.abs(change) / budget)) > 1.0:
        return theta_dot, 1.0, ()
    if null_part is not None:
        beta = self_motion_scale(
            theta, theta_dot - null_part, null_part, last_rate, bounds, horizon, dt
        )
        if beta is not None:
            return theta_dot - null_part + beta * null_part, beta, ()
    alpha = 1.0 / float(np.max(np.abs(change) / budget))
    v = last_rate + alpha * change
    reach = theta + v * horizon
    over = (reach > bounds.upper) | (reach < bounds.lower)
    if not over.any():
        return v, alpha, ()
    pos_lo = (bounds.lower - theta) / horizon
    pos_hi = (bounds.upper - theta) / horizon
    lo = np.maximum(pos_lo, last_rate - budget)
    hi = np.minimum(pos_hi, last_rate + budget)
    fits = lo <= hi
    lo, hi = np.where(fits, lo, pos_lo), np.where(fits, hi, pos_hi)
    v = np.where(over, np.minimum(np.maximum(v, lo), hi), v)
    return v, alpha, tuple(int(i) for i in np.flatnonzero(over & ~fits))


def unbraked_detail(detail: str, joints: tuple[int, ...]) -> str:
    """``detail`` with the note of a step whose velocity command breaks the acceleration limit
    of ``joints`` (0-based; :func:`limit_acceleration`'s third result): the arm arrived faster
    than they can brake, and the position limit wins."""
    if not joints:
        return detail
    note = (
        f"joints {[i + 1 for i in joints]} cannot brake within their acceleration limits "
        "before their position limits (the position limit wins)"
    )
    return f"{detail}; {note}" if detail else note


def self_motion_scale(
    theta: FloatArray,
    task_part: FloatArray,
    null_part: FloatArray,
    last_rate: FloatArray,
    bounds: JointBounds,
    horizon: float,
    dt: float,
) -> float | None:
    """The β nearest 1 for which θ̇ = task_part + β null_part is within a dt of ``last_rate``,
    within the speed limits, and keeps θ + θ̇ h inside the position bounds on every joint;
    None if no β is (each condition is an interval of β per joint).

    Scaling only the self-motion is a time scaling along the self-motion manifold: the task
    correction keeps its gain (a uniform scaling of the change would also scale it and let
    the hand drift while the elbow speeds up), and β < 0 continues the last motion while it
    brakes when the self-motion reverses.
    """
    low, high = -np.inf, np.inf
    budget = bounds.acceleration * dt
    for centre, half in (
        (last_rate - task_part, budget),
        (-task_part, bounds.speed),
    ):
        lo_i, hi_i = _interval(centre - half, centre + half, null_part)
        low, high = max(low, lo_i), min(high, hi_i)
    lo_i, hi_i = _interval(
        (bounds.lower - theta) / horizon - task_part,
        (bounds.upper - theta) / horizon - task_part,
        null_part,
    )
    low, high = max(low, lo_i), min(high, hi_i)
    if not low <= high:
        return None
    return min(max(1.0, low), high)


def _interval(lo: FloatArray, hi: FloatArray, c: FloatArray) -> tuple[float, float]:
    """[min β, max β] with lo_i ≤ β c_i ≤ hi_i for every i (an empty interval: low > high)."""
    low, high = -np.inf, np.inf
    for li, hi_, ci in zip(lo, hi, c, strict=True):
        if ci > 0.0:
            low, high = max(low, li / ci), min(high, hi_ / ci)
        elif ci < 0.0:
            low, high = max(low, hi_ / ci), min(high, li / ci)
        elif not li <= 0.0 <= hi_:
            return np.inf, -np.inf
    return float(low), float(high)


def measured_rate(
    theta: FloatArray, theta_prev: FloatArray, dt: float, speed: FloatArray
) -> FloatArray:
    """(θ − θ_prev) / dt [rad/s] within ±``speed``: the rate the next velocity command's
    acceleration is counted from after a position command or a stop."""
    return np.clip((theta - theta_prev) / dt, -speed, speed)


__all__ = [
    "BRAKING_SLACK",
    "JointBounds",
    "braking_speed",
    "limit_acceleration",
    "measured_rate",
    "resolve_with_limits",
    "self_motion_scale",
    "unbraked_detail",
    "uniform_stop_time",
]
