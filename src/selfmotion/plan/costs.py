"""The terms of the planner's objective, per node θ (joints (M, n)).

With weights from :class:`~selfmotion.plan.PlanOptions`:

* limit:    w_limit Σ_i u_i⁸,  u_i = 2 (θ_i − mid_i) / range_i   (0 mid-range, 1 at a limit; a
  smooth barrier of the kind Baillieul's objective uses; joints without finite limits add 0);
* singular: w_singular / max(ε, ε_floor),  ε = σ_min(J) (Eq. 30);
* clearance: w_clearance exp(−d / ℓ),  d = min(d_env, d_self) [m] the body's smallest signed
  distance to the scene and to itself, ℓ the clearance length [m] (1 at contact, e⁻¹ at ℓ).

The path adds the motion term λ Σ_w ‖θ_{w+1} − θ_w‖² (joint path "energy", [rad²]).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from .._validate import FloatArray
from ..kinematics import Chain


class CollisionBody(Protocol):
    """What the planner uses of :class:`selfmotion.collision.body.RobotBody`."""

    @property
    def radius(self) -> FloatArray: ...

    def capsule_axes(self, theta: Any) -> tuple[FloatArray, FloatArray]: ...

    def distances(self, theta: Any, scene: Any = None) -> Any: ...


def clearance(body: CollisionBody | None, scene: Any, X: FloatArray) -> FloatArray:
    """d (M,) [m]: the smallest of the environment and self-collision distances (+inf
    without a body)."""
    if body is None or X.shape[0] == 0:
        return np.full(X.shape[0], np.inf)
    out = np.empty(X.shape[0])
    for lo in range(0, X.shape[0], 4096):  # bounded memory for large layers
        d = body.distances(X[lo : lo + 4096], scene)
        out[lo : lo + 4096] = np.minimum(d.environment, d.self_collision)
    return out


def node_terms(
    robot: Chain,
    X: FloatArray,
    *,
    limit_weight: float,
    singular_weight: float,
    epsilon_floor: float,
    clearance_weight: float,
    clearance_length: float,
    body: CollisionBody | None,
    scene: Any,
    distance: FloatArray | None = None,
) -> dict[str, FloatArray]:
    """The weighted node terms of the module docstring, each (M,); ``distance`` (M,) the
    clearance if already known."""
    M = X.shape[0]
    terms: dict[str, FloatArray] = {}
    if limit_weight > 0.0:
        lim = robot.position_limits
        finite = np.asarray(np.isfinite(lim).all(axis=1))
        safe = np.where(finite[:, None], lim, 0.0)
        mid = safe.mean(axis=1)
        half = np.where(finite, (safe[:, 1] - safe[:, 0]) / 2, 1.0)
        u = np.where(finite, (X - mid) / half, 0.0)
        terms["limit"] = limit_weight * np.sum(u**8, axis=1)
    if singular_weight > 0.0:
        T, J6 = robot._fk_and_jacobian(X)
        J = robot.task.jacobian(J6, T)
        eps = np.linalg.svd(J, compute_uv=False)[:, -1]
        terms["singular"] = singular_weight / np.maximum(eps, epsilon_floor)
    if clearance_weight > 0.0 and body is not None:
        d = clearance(body, scene, X) if distance is None else distance
        terms["clearance"] = clearance_weight * np.exp(-d / clearance_length)
    if not terms:
        terms["none"] = np.zeros(M)
    return terms


__all__ = ["CollisionBody", "clearance", "node_terms"]
