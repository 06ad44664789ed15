"""Objectives the pose-first step (:mod:`~selfmotion.control.priority`) climbs in the null
space of J when p is free or yields: joint-range centring (Baillieul's objective, paper Sec. 1,
Eqs. 5–9) and the manipulability of J (away from singular configurations).

**Joint range.**  g(θ) = −½ Σ_i ((θ_i − c_i) / r_i)² (:class:`JointRangeObjective`), c_i and r_i
the mid-range and half-range of joint i; ∂g/∂θ_i = −(θ_i − c_i) / r_i² pulls each joint to the
middle of its range, hardest where the range is narrow.  (:mod:`selfmotion.baselines.baillieul`
uses the same class for its extended Jacobian.)

**Manipulability.**  h(θ) = ½ log det(J Jᵀ) = Σ_i log σ_i [-]; its gradient

    ∂h/∂θ_j = tr(J⁺ ∂J/∂θ_j) = Σ_i u_iᵀ (∂J/∂θ_j) v_i / σ_i

is dominated by the smallest singular values, so climbing it raises ε = σ_min first.  Computed
by central differences of J (:func:`manipulability_gradient`, step :data:`GRADIENT_STEP`): the
step is taken only where J is near singular, and the differences need nothing but J.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import FloatArray, as_finite_array
from ..errors import InvalidInputError, ModelError
from ..kinematics import Chain

#: Central-difference step [rad or m] of :func:`manipulability_gradient`.
GRADIENT_STEP = 1e-6


@dataclass(frozen=True, eq=False)
class JointRangeObjective:
    """g(θ) = −½ Σ_i ((θ_i − c_i) / r_i)²: largest (0) with every joint at mid-range.

    centre: (n,) c_i [rad or m];  half_range: (n,) r_i > 0 [rad or m].
    """

    centre: FloatArray
    half_range: FloatArray

    def __post_init__(self) -> None:
        c = as_finite_array(self.centre, "centre", (None,))
        r = as_finite_array(self.half_range, "half_range", (c.shape[0],))
        if not np.all(r > 0.0):
            raise InvalidInputError(f"half_range: every r_i must be > 0, got {r}")
        object.__setattr__(self, "centre", c)
        object.__setattr__(self, "half_range", r)

    @classmethod
    def from_limits(cls, robot: Chain) -> JointRangeObjective:
        """c_i, r_i from the chain's position limits.  An unlimited side is taken 2π from the
        other (−π..π when both are unlimited), so a continuous joint counts ±π as its range."""
        lower, upper = robot.position_limits.T
        lo = np.where(
            np.isfinite(lower), lower, np.where(np.isfinite(upper), upper - 2 * np.pi, -np.pi)
        )
        hi = np.where(np.isfinite(upper), upper, lo + 2 * np.pi)
        if not np.all(hi > lo):
            raise ModelError(f"position limits give an empty range: {np.stack([lo, hi], 1)}")
        return cls(centre=0.5 * (lo + hi), half_range=0.5 * (hi - lo))

    def value(self, theta: FloatArray) -> float:
        """g(θ) [−]."""
        z = (theta - self.centre) / self.half_range
        return float(-0.5 * z @ z)

    def gradient(self, theta: FloatArray) -> FloatArray:
        """∂g/∂θ = −(θ − c) / r² (n,)."""
        return -(theta - self.centre) / self.half_range**2

    def hessian_diagonal(self) -> FloatArray:
        """The (constant, diagonal) Hessian ∂²g/∂θ² = diag(−1 / r²)."""
        return -1.0 / self.half_range**2


def manipulability(J: FloatArray) -> float:
    """h = ½ log det(J Jᵀ) = Σ log σ_i [-] (−inf where J has lost rank)."""
    s = np.linalg.svd(J, compute_uv=False)
    with np.errstate(divide="ignore"):
        return float(np.sum(np.log(s)))


def manipulability_gradient(robot: Chain, theta: FloatArray) -> FloatArray:
    """∂h/∂θ (n,) of h = ½ log det(J Jᵀ) at θ by central differences of the task Jacobian
    (module docstring); zeros where J has lost rank at a difference point."""
    n = robot.n
    grad = np.zeros(n)
    for j in range(n):
        step = np.zeros(n)
        step[j] = GRADIENT_STEP
        hp = manipulability(robot.task_jacobian(theta + step))
        hm = manipulability(robot.task_jacobian(theta - step))
        if np.isfinite(hp) and np.isfinite(hm):
            grad[j] = (hp - hm) / (2.0 * GRADIENT_STEP)
    return grad


__all__ = [
    "GRADIENT_STEP",
    "JointRangeObjective",
    "manipulability",
    "manipulability_gradient",
]
