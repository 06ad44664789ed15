"""Collision checks of the edges: the straight joint interpolation between two nodes.

An edge θ_a → θ_b is sampled at θ(s) = θ_a + s (θ_b − θ_a) for s on a uniform grid fine enough
that between consecutive samples no capsule point moves more than min(its capsule's radius,
``max_move``).  With a body that has ``sweep_bound`` (:class:`~selfmotion.collision.body.
RobotBody`: a bound b_c ≥ the largest motion of any point of capsule c over the whole edge,
from configuration-independent levers), s = ⌈max_c b_c / r_c⌉ intervals per edge: a rigorous
bound.  Otherwise the grid is refined (doubled) until every capsule's axis end points move at
most that much from sample to sample (a point at parameter t of the axis moves
(1 − t) Δp₀ + t Δp₁, at most max(|Δp₀|, |Δp₁|), between two samples).  The edge is free when
every sample's smallest distance exceeds the safety margin.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validate import FloatArray
from .costs import CollisionBody, clearance

#: Most samples per edge (beyond this the edge is refused as unverifiable).
MAX_SAMPLES = 1024


def edge_samples(body: CollisionBody, Xa: FloatArray, Xb: FloatArray, max_move: float) -> int:
    """The number of intervals s (same for all E edges Xa → Xb, (E, n)) of the module
    docstring."""
    radius = np.minimum(np.maximum(body.radius, 1e-4), max_move)
    sweep = getattr(body, "sweep_bound", None)
    if sweep is not None:
        bound = np.asarray(sweep(Xa, Xb))  # (E, C) [m]
        return max(1, int(np.ceil(float(np.max(bound / radius[None, :])))))
    s = 1
    while s <= MAX_SAMPLES:
        t = np.linspace(0.0, 1.0, s + 1)
        X = Xa[:, None, :] + t[None, :, None] * (Xb - Xa)[:, None, :]
        p0, p1 = body.capsule_axes(X.reshape(-1, Xa.shape[1]))
        E, C = Xa.shape[0], radius.size
        p0 = p0.reshape(E, s + 1, C, 3)
        p1 = p1.reshape(E, s + 1, C, 3)
        move = np.maximum(
            np.linalg.norm(np.diff(p0, axis=1), axis=-1),
            np.linalg.norm(np.diff(p1, axis=1), axis=-1),
        )
        if np.all(move <= radius):
            return s
        s *= 2
    return s


def edges_free(
    body: CollisionBody,
    scene: Any,
    Xa: FloatArray,
    Xb: FloatArray,
    margin: float,
    max_move: float,
) -> np.ndarray:
    """(E,) True where the edge Xa[e] → Xb[e] is collision-free (module docstring)."""
    if Xa.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    s = edge_samples(body, Xa, Xb, max_move)
    if s > MAX_SAMPLES:
        return np.zeros(Xa.shape[0], dtype=bool)
    t = np.linspace(0.0, 1.0, s + 1)[1:-1]  # the end points are nodes, checked already
    if t.size == 0:
        return np.ones(Xa.shape[0], dtype=bool)
    X = Xa[:, None, :] + t[None, :, None] * (Xb - Xa)[:, None, :]
    d = clearance(body, scene, X.reshape(-1, Xa.shape[1])).reshape(Xa.shape[0], t.size)
    return np.asarray(np.all(d > margin, axis=1))


__all__ = ["MAX_SAMPLES", "edge_samples", "edges_free"]
