"""Baillieul (1985): the extended Jacobian (paper Sec. 1, Eqs. 5–9).

Baillieul maximises an objective g(θ) subject to x = f(θ) (Eq. 1).  A necessary condition for
a constrained local maximum is (Theorem, Eqs. 5–6)

    G(θ) = ∂g/∂θ · N(θ) = 0,                                                       (5, 6)

for a basis N of the null space of J.  Differentiating G along the path gives the constraint
Jacobian and the extended Jacobian

    J_c = ∂G/∂θ,    J_e = [J; J_c],    J_e θ̇ = [ẋ; 0].                          (7, 8, 9)

We solve J_e θ̇ = [ẋ; −κ G]: Ġ = J_c θ̇ = −κ G pulls the arm onto G = 0 at the rate κ [1/s]
(κ = 0 is exactly Eq. 9 and keeps G at its initial value).  Joint paths are repeatable
wherever J_e is nonsingular: θ is then locally a function of x on each level set of G.

**Objective.**  Joint-range centring, g(θ) = −½ Σ ((θ_i − c_i)/r_i)², c_i and r_i the mid-range
and half-range of joint i's position limits (see :class:`JointRangeObjective`).

**Null basis.**  Here k = n − m = 1 and N is the unit generalized cross product of J's rows
(:func:`cofactor_null_vector`): a smooth function of θ wherever J has full rank, with
det [J; Nᵀ] > 0.  (An SVD null vector would do for Eq. 5 but its sign is arbitrary per call,
so G and J_c would jump.)

**J_c, analytically.**  From J N = 0 and Nᵀ N = 1, ∂N/∂θ_j = −J⁺ (∂J/∂θ_j) N
(:func:`~selfmotion.baselines.derivatives.task_jacobian_derivative` gives ∂J/∂θ_j exactly), so

    (J_c)_j = (∇²g N)_j + ∇gᵀ ∂N/∂θ_j = −N_j / r_j² − ∇gᵀ J⁺ (∂J/∂θ_j) N.

The tests hold it equal to central differences of G.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import FloatArray, as_finite_array
from ..control.objectives import JointRangeObjective as JointRangeObjective
from ..errors import InvalidInputError, OptionsError
from ..kinematics import Chain
from ..nullspace import null_space
from .derivatives import task_jacobian_derivative
from .linalg import (
    RateSolution,
    _one_configuration,
    cofactor_null_vector,
    extended_jacobian_condition,
    solve_extended,
)


@dataclass(frozen=True)
class BaillieulOptions:
    """gain: κ [1/s] ≥ 0 in J_c θ̇ = −κ G (0 is exactly Eq. 9; G then keeps its initial value)."""

    gain: float = 1.0

    def __post_init__(self) -> None:
        g = self.gain
        if not (isinstance(g, int | float) and math.isfinite(g) and g >= 0.0):
            raise OptionsError(f"gain must be a finite number >= 0 [1/s], got {g!r}")


@dataclass(frozen=True, eq=False)
class BaillieulConstraint:
    """G(θ) (1,) of Eq. 5, J_c = ∂G/∂θ (1, n) of Eq. 7, and the unit null vector N (n,) used."""

    G: FloatArray
    J_c: FloatArray
    N: FloatArray


def baillieul_constraint(
    robot: Chain, theta: Any, objective: JointRangeObjective
) -> BaillieulConstraint:
    """G = ∂g/∂θ · N and its analytic Jacobian J_c (Eqs. 5, 7); needs k = n − m = 1."""
    th = _one_configuration(robot, theta)
    if robot.n - robot.m != 1:
        raise InvalidInputError(
            f"Baillieul's method here needs one redundant joint (k = n − m = 1), "
            f"got n = {robot.n}, m = {robot.m}"
        )
    if objective.centre.shape != (robot.n,):
        raise InvalidInputError(
            f"objective: expected {robot.n} joints, got {objective.centre.shape[0]}"
        )
    J = robot.task_jacobian(th)
    N = cofactor_null_vector(J)
    grad = objective.gradient(th)
    dJN = task_jacobian_derivative(robot, th) @ N  # [j] = (∂J/∂θ_j) N, (n, m)
    dN = -null_space(J).pinv @ dJN.T  # column j = ∂N/∂θ_j, (n, n)
    J_c = objective.hessian_diagonal() * N + grad @ dN
    return BaillieulConstraint(G=np.array([grad @ N]), J_c=J_c[None, :], N=N)


def baillieul_rates(
    robot: Chain,
    theta: Any,
    x_dot: Any,
    objective: JointRangeObjective | None = None,
    options: BaillieulOptions | None = None,
) -> RateSolution:
    """θ̇ = J_e⁻¹ [ẋ; −κ G] (Eqs. 8–9 with the stabilising gain κ), g joint-range centring
    from the chain's limits unless ``objective`` is given.  ẋ in task units / s."""
    opts = options or BaillieulOptions()
    th = _one_configuration(robot, theta)
    xd = as_finite_array(x_dot, "x_dot", (robot.m,))
    obj = objective or JointRangeObjective.from_limits(robot)
    con = baillieul_constraint(robot, th, obj)
    J_e = np.vstack([robot.task_jacobian(th), con.J_c])
    rhs = np.concatenate([xd, -opts.gain * con.G])
    return RateSolution(
        theta_dot=solve_extended(J_e, rhs),
        matrix=J_e,
        condition=extended_jacobian_condition(J_e),
        constraint=con.G,
        constraint_jacobian=con.J_c,
    )
