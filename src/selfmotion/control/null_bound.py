"""Stage *null bound*: the self-motion no faster than the acceleration limits can turn it.

The null rate of Eq. (25), θ̇_N = F u with F = Bᵀ and u = self_motion_gain · (p^G − p) [rad/s],
moves the arm along its self-motion manifold.  Where the manifold bends, keeping on it takes
an acceleration even at a constant u: B's rows turn with the arc length s travelled,

    d θ̇_N / dt = (dBᵀ/ds) u · ds/dt,   ds/dt = ‖θ̇_N‖ = ‖u‖   (B has orthonormal rows)

— for k₀ = 1 the centripetal κ v² of the curve, v = |u|.  The acceleration stage caps the
change of a velocity command at a_i dt per joint
(:func:`~selfmotion.control.limits.limit_acceleration`); where the turn needs more, the arm
keeps going straight, off the manifold, and the hand leaves its pose.  Near a singularity,
where the manifold bends hardest, that transient re-anchors p off the curve the arm comes
back on (issue 11 §2: the K-1207's start 149, the hand 1.9 cm off, the way back missed the
crease and ended 0.19 rad from θ₀; :mod:`selfmotion.coordinates`, "A crease missed").  This
stage prevents the transient: it takes the manifold slower where it turns fast.

The turn is measured from the last step (the tracker's aligned rows at θ_{j−1} and θ_j):

    G   = (B_j − B_{j−1}) / ‖θ_j − θ_{j−1}‖          (k₀ × n) [1/rad]
    a_i = |(Gᵀ u)_i| · ‖u‖                          [rad/s²], the acceleration joint i needs
    c   = min(1, min_i √(share · a_max,i / a_i))    (c² a_i ≤ share · a_max,i)

and the null rate becomes c θ̇_N: a time scaling along the manifold (the path is the same,
p converges more slowly), the task correction E Q untouched.  ``share``
(``ControllerOptions.null_acceleration_share``) is the part of each joint's acceleration
limit the turn may use; the rest is left for speeding up and braking.  0 turns the stage off
(the paper's law).  It applies to velocity commands toward a fixed goal only: a position
command is left to the servo's profile, and a moving setpoint's feed-forward
(:mod:`selfmotion.tracking`) has its own clock.  Below ``MIN_STEP`` [rad] of travel the
last step does not measure a turn (c = 1).  The fast kernel's section ``# ---- null bound``
computes the same.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .._validate import FloatArray
from .law import Law

#: The least joint travel [rad] over the last step from which a turn of B is measured: below
#: it, rounding in B (1e-16) would read as curvature.
MIN_STEP = 1e-9


def null_speed_factor(
    B_prev: FloatArray,
    theta_prev: FloatArray,
    B: FloatArray,
    theta: FloatArray,
    u: FloatArray,
    acceleration: FloatArray,
    share: float,
) -> float:
    """c in (0, 1] (module docstring): the factor on the null rate Bᵀ u [rad/s] so that the
    turn of B measured from (θ_{j−1}, B_prev) to (θ_j, B) (aligned rows, k₀ × n) needs at most
    ``share`` of each joint's ``acceleration`` limit a_max,i [rad/s²]."""
    if share <= 0.0 or not u.size:
        return 1.0
    ds = float(np.linalg.norm(theta - theta_prev))
    if not ds > MIN_STEP:
        return 1.0
    speed = float(np.linalg.norm(u))
    need = np.abs((B - B_prev).T @ u) * (speed / ds)
    worst = float(np.max(need / (share * acceleration)))
    if not worst > 1.0:
        return 1.0
    return 1.0 / math.sqrt(worst)


def bounded_null_law(law: Law, factor: float, speed: FloatArray) -> Law:
    """``law`` with its null rate scaled by ``factor`` (:func:`null_speed_factor`) in velocity
    mode toward a fixed goal: the unconstrained rate and the speed-limit factor follow; the
    goal time and the mode (from the 1-second correction, Eq. 25) do not change."""
    if factor >= 1.0 or law.near or law.tracking:
        return law
    null_motion = factor * law.null_motion
    first = (law.first - law.null_motion) + null_motion
    scale = max(1.0, float(np.max(np.abs(first) / speed)))
    return replace(law, null_motion=null_motion, first=first, scale=scale)


__all__ = ["MIN_STEP", "bounded_null_law", "null_speed_factor"]
