"""Stage *limits* of a step: no command leaves a speed or position limit (Sec. 2.4).

Speeds: θ̇ is scaled uniformly by max(1, s), s = max_i |θ̇_i| / θ̇_max,i.  Positions: a joint
whose motion over the look-ahead h [s] would cross its limit is stopped exactly at the limit,
and the task and the self-motion are re-solved on the remaining joints,

    θ̇_f = E_f (Q − J_l θ̇_l) + N_f N_fᵀ (F q̇)_f

(E_f the damped J_f⁺ of the free columns, N_f their null basis).  The fast kernel's section
``# ---- limits`` checks whether a limit binds and, where one does, hands θ̇ to
:func:`resolve_with_limits` itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import FloatArray
from ..errors import OptionsError
from ..kinematics import Chain
from ..nullspace import null_space_unchecked
from .law import resolved_rate_matrix


@dataclass(frozen=True, eq=False)
class JointBounds:
    """What a command must stay within: ``lower`` and ``upper`` (n,) position limits shrunk by
    the limit margin [rad or m] and ``speed`` (n,) speed limits [rad/s or m/s]."""

    lower: FloatArray
    upper: FloatArray
    speed: FloatArray

    @classmethod
    def of(cls, robot: Chain, limit_margin: float) -> JointBounds:
        """The bounds of ``robot`` with ``limit_margin`` [rad or m] (unchecked: see
        :meth:`check`)."""
        limits = robot.position_limits
        return cls(
            lower=limits[:, 0] + limit_margin,
            upper=limits[:, 1] - limit_margin,
            speed=robot.speed_limits,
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


__all__ = ["JointBounds", "resolve_with_limits"]
