"""The dynamic program over the layers of nodes: the cheapest joint path through the waypoints.

Nodes of layer w are solutions θ_{w,a} on the self-motion manifolds of waypoint w, each at a
grid point j_a of p (:mod:`.manifold`; k integer coordinates).  An edge joins θ_{w,a} and
θ_{w+1,b} when every joint moves at most its step bound (|Δθ_i| ≤ β_i: 7° revolute, 2 cm
prismatic by default).  Since
|Δp_d| = |C_d Δθ| ≤ Σ_i |C_di| β_i for each row d of C, no edge joins nodes more than
``band_d`` = ⌈Σ_i |C_di| β_i / Δp_d⌉ grid steps apart in coordinate d, so only those pairs are
evaluated (a banded graph; nothing is lost).  With
node costs c(θ) and edge costs λ ‖Δθ‖², the DP is

    V_0(a) = c(θ_{0,a}),   V_{w+1}(b) = c(θ_{w+1,b}) + min_a [V_w(a) + λ ‖θ_{w+1,b} − θ_{w,a}‖²],

and backtracking gives the path.  A closed path (last pose = first pose) must also end on the
node it started from: the DP is run from every start node at once, V (starts × nodes).
``edge_evaluations`` counts the node pairs whose edge was evaluated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import FloatArray


@dataclass(frozen=True, eq=False)
class SearchResult:
    """The cheapest path: node index per layer, its ``cost`` and the ``edge_evaluations``."""

    nodes: np.ndarray
    cost: float
    edge_evaluations: int


def band_pairs(
    ja: np.ndarray, jb: np.ndarray, band: int | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """All (a, b) with |ja[a, d] − jb[b, d]| ≤ band[d] in every grid coordinate d, grouped by b
    (b ascending); ``ja`` (M_a,) or (M_a, k) grid coordinates, ``band`` an int or (k,)."""
    A = ja.reshape(ja.shape[0], -1)
    Bj = jb.reshape(jb.shape[0], -1)
    bands = np.broadcast_to(np.asarray(band, dtype=int), (A.shape[1],))
    order = np.argsort(A[:, 0], kind="stable")
    sorted_j = A[order, 0]
    lo = np.searchsorted(sorted_j, Bj[:, 0] - bands[0], side="left")
    hi = np.searchsorted(sorted_j, Bj[:, 0] + bands[0], side="right")
    counts = hi - lo
    b_idx = np.repeat(np.arange(Bj.shape[0]), counts)
    offsets = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
    a_idx = order[np.repeat(lo, counts) + offsets]
    if A.shape[1] > 1:
        near = np.all(np.abs(A[a_idx, 1:] - Bj[b_idx, 1:]) <= bands[1:], axis=1)
        a_idx, b_idx = a_idx[near], b_idx[near]
    return a_idx, b_idx


def cheapest_path(
    layers: list[FloatArray],
    grid_index: list[np.ndarray],
    node_costs: list[FloatArray],
    step_bound: FloatArray,
    band: int | np.ndarray,
    motion_weight: float = 1.0,
    closed: bool = False,
    close_tol: float = 1e-6,
) -> SearchResult | None:
    """The DP of the module docstring over ``layers`` (each (M_w, n)) with the nodes' p grid
    indices ``grid_index``; None if no path exists.  For ``closed`` the last layer's node must
    equal the first's (within ``close_tol`` [rad])."""
    W = len(layers)
    evaluations = 0
    M0 = layers[0].shape[0]
    if closed:
        V = np.full((M0, M0), np.inf)
        V[np.arange(M0), np.arange(M0)] = node_costs[0]
    else:
        V = node_costs[0][None, :].copy()
    back: list[np.ndarray] = []
    for w in range(W - 1):
        Xa, Xb = layers[w], layers[w + 1]
        a_idx, b_idx = band_pairs(grid_index[w], grid_index[w + 1], band)
        evaluations += a_idx.size
        diff = Xb[b_idx] - Xa[a_idx]
        ok = np.all(np.abs(diff) <= step_bound, axis=1)
        a_idx, b_idx, diff = a_idx[ok], b_idx[ok], diff[ok]
        Mb = Xb.shape[0]
        newV = np.full((V.shape[0], Mb), np.inf)
        arg = np.zeros((V.shape[0], Mb), dtype=int)
        if a_idx.size:
            vals = V[:, a_idx] + motion_weight * np.einsum("pi,pi->p", diff, diff)[None, :]
            groups, starts = np.unique(b_idx, return_index=True)
            best = np.minimum.reduceat(vals, starts, axis=1)
            spread = np.repeat(best, np.diff(np.append(starts, b_idx.size)), axis=1)
            first = np.where(vals == spread, np.arange(b_idx.size)[None, :], b_idx.size)
            pick = np.minimum.reduceat(first, starts, axis=1)
            pick = np.minimum(pick, b_idx.size - 1)
            newV[:, groups] = best + node_costs[w + 1][groups][None, :]
            arg[:, groups] = a_idx[pick]
        V = newV
        back.append(arg)
    if closed:
        dist = np.max(np.abs(layers[-1][None, :, :] - layers[0][:, None, :]), axis=-1)
        V = np.where(dist <= close_tol, V, np.inf)
    flat = int(np.argmin(V))
    s, end = np.unravel_index(flat, V.shape)
    best_cost = float(V[s, end])
    if not np.isfinite(best_cost):
        return None
    nodes = np.empty(W, dtype=int)
    nodes[-1] = end
    for w in range(W - 2, -1, -1):
        nodes[w] = back[w][s, nodes[w + 1]]
    return SearchResult(nodes, best_cost, evaluations)


__all__ = ["SearchResult", "band_pairs", "cheapest_path"]
