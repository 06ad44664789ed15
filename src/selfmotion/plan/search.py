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
node it started from: exact branch and bound over the start nodes (:func:`cheapest_path`).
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


@dataclass(frozen=True, eq=False)
class _Edges:
    """The admissible edges of one layer pair: node indices and costs λ‖Δθ‖², grouped by b."""

    a: np.ndarray
    b: np.ndarray
    cost: FloatArray
    groups: np.ndarray
    starts: np.ndarray


def _layer_edges(
    Xa: FloatArray,
    Xb: FloatArray,
    ja: np.ndarray,
    jb: np.ndarray,
    band: int | np.ndarray,
    step_bound: FloatArray,
    motion_weight: float,
    blocked: np.ndarray | None,
) -> tuple[_Edges, int]:
    a_idx, b_idx = band_pairs(ja, jb, band)
    evaluated = int(a_idx.size)
    diff = Xb[b_idx] - Xa[a_idx]
    ok = np.all(np.abs(diff) <= step_bound, axis=1)
    if blocked is not None and blocked.size:
        ok &= ~np.isin(a_idx.astype(np.int64) * Xb.shape[0] + b_idx, blocked)
    a_idx, b_idx, diff = a_idx[ok], b_idx[ok], diff[ok]
    groups, starts = np.unique(b_idx, return_index=True)
    cost = motion_weight * np.einsum("pi,pi->p", diff, diff)
    return _Edges(a_idx, b_idx, cost, groups, starts), evaluated


def _relax(V: FloatArray, e: _Edges, Mb: int, cb: FloatArray) -> tuple[FloatArray, np.ndarray]:
    """One DP step: V (S, M_a) → (S, M_b) and the arg-min predecessors (S, M_b)."""
    newV = np.full((V.shape[0], Mb), np.inf)
    arg = np.zeros((V.shape[0], Mb), dtype=np.int64)
    if e.a.size:
        vals = V[:, e.a] + e.cost[None, :]
        best = np.minimum.reduceat(vals, e.starts, axis=1)
        spread = np.repeat(best, np.diff(np.append(e.starts, e.b.size)), axis=1)
        first = np.where(vals == spread, np.arange(e.b.size)[None, :], e.b.size)
        pick = np.minimum(np.minimum.reduceat(first, e.starts, axis=1), e.b.size - 1)
        newV[:, e.groups] = best + cb[e.groups][None, :]
        arg[:, e.groups] = e.a[pick]
    return newV, arg


def cheapest_path(
    layers: list[FloatArray],
    grid_index: list[np.ndarray],
    node_costs: list[FloatArray],
    step_bound: FloatArray,
    band: int | np.ndarray,
    motion_weight: float = 1.0,
    closed: bool = False,
    close_tol: float = 1e-6,
    blocked: list[np.ndarray] | None = None,
) -> SearchResult | None:
    """The DP of the module docstring over ``layers`` (each (M_w, n)) with the nodes' p grid
    coordinates ``grid_index``; None if no path exists.  For ``closed`` the last layer's node
    must equal the first's (within ``close_tol`` [rad]).  ``blocked[w]`` lists edges of layer
    pair (w, w + 1) that are excluded (keys a·M_{w+1} + b, e.g. found in collision).

    A closed path is exact branch and bound: a backward pass gives every start node s the
    cost F(s) of its cheapest open path, a lower bound of its cheapest cycle; starts are
    expanded in increasing F, in chunks, until F(s) ≥ the best cycle found.
    """
    W = len(layers)
    evaluations = 0
    edges: list[_Edges] = []
    for w in range(W - 1):
        e, count = _layer_edges(
            layers[w],
            layers[w + 1],
            grid_index[w],
            grid_index[w + 1],
            band,
            step_bound,
            motion_weight,
            None if blocked is None else blocked[w],
        )
        edges.append(e)
        evaluations += count
    M0 = layers[0].shape[0]

    def forward(V: FloatArray, keep: bool) -> tuple[FloatArray, list[np.ndarray]]:
        back: list[np.ndarray] = []
        for w in range(W - 1):
            V, arg = _relax(V, edges[w], layers[w + 1].shape[0], node_costs[w + 1])
            if keep:
                back.append(arg)
        return V, back

    if closed:
        match = np.max(np.abs(layers[-1][None, :, :] - layers[0][:, None, :]), axis=-1)
        match = match <= close_tol  # (M0, M_last): end node equals start node
        G = node_costs[-1].copy()
        for w in range(W - 2, -1, -1):
            e = edges[w]
            Ga = np.full(layers[w].shape[0], np.inf)
            np.minimum.at(Ga, e.a, e.cost + G[e.b])
            G = Ga + node_costs[w]
        order = np.argsort(G, kind="stable")
        best, best_s = np.inf, -1
        chunk = 32
        for lo in range(0, M0, chunk):
            starts = order[lo : lo + chunk]
            starts = starts[G[starts] < best]
            if starts.size == 0:
                break
            V = np.full((starts.size, M0), np.inf)
            V[np.arange(starts.size), starts] = node_costs[0][starts]
            V, _ = forward(V, False)
            cyc = np.min(np.where(match[starts], V, np.inf), axis=1)
            i = int(np.argmin(cyc))
            if cyc[i] < best:
                best, best_s = float(cyc[i]), int(starts[i])
        if best_s < 0:
            return None
        V = np.full((1, M0), np.inf)
        V[0, best_s] = node_costs[0][best_s]
        V, back = forward(V, True)
        V = np.where(match[best_s][None, :], V, np.inf)
    else:
        V, back = forward(node_costs[0][None, :].copy(), True)
    end = int(np.argmin(V[0]))
    best_cost = float(V[0, end])
    if not np.isfinite(best_cost):
        return None
    nodes = np.empty(W, dtype=int)
    nodes[-1] = end
    for w in range(W - 2, -1, -1):
        nodes[w] = back[w][0, nodes[w + 1]]
    return SearchResult(nodes, best_cost, evaluations)


__all__ = ["SearchResult", "band_pairs", "cheapest_path"]
