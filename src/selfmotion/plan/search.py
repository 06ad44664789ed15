"""The dynamic program over the layers of nodes: the cheapest joint path through the waypoints.

Nodes of layer w are solutions θ_{w,a} on the self-motion manifolds of waypoint w, each at a
grid point j_a of p (:mod:`.manifold`; k integer coordinates).  An edge joins θ_{w,a} and
θ_{w+1,b} when every joint moves at most its step bound (|Δθ_i| ≤ β_i: 7° revolute, 2 cm
prismatic by default).  With node costs c(θ) and edge costs λ ‖Δθ‖², the DP is

    V_0(a) = c(θ_{0,a}),   V_{w+1}(b) = c(θ_{w+1,b}) + min_a [V_w(a) + λ ‖θ_{w+1,b} − θ_{w,a}‖²],

and backtracking gives the path.  A closed path (last pose = first pose) must also end on the
node it started from: exact branch and bound over the start nodes (:func:`cheapest_path`).

**Which edges are evaluated** (``edge_evaluations`` counts the node pairs whose Δθ is
computed: step bound and cost).  The result is the exact optimum over every admissible edge;
only edges that cannot change it are left unevaluated:

1. *Cells* (banding in every coordinate).  Since |Δp_d| = |C_d Δθ| ≤ Σ_i |C_di| β_i for each
   row d of C, no edge joins nodes more than ``band_d`` = ⌈Σ_i |C_di| β_i / Δp_d⌉ grid steps
   apart in coordinate d; and |Δθ_i| ≤ β_i.  The nodes of layer w are hashed into cells of
   width 2 band_d + 1 in each grid coordinate and 2 β_i in the (up to) :data:`CELL_JOINTS`
   joints of widest spread; the interval [x − β, x + β] of a node of layer w + 1 meets at most
   two cells per coordinate (its own and the nearer neighbour), so its candidates are the
   nodes of those 2^D cells, found by sorted look-ups (no pair outside them is touched).
2. *Bounds* (lazy evaluation).  A candidate's edge cost has the lower bound
   λ (h ‖Δj‖)², h = ``grid_spacing`` = Δp / σ_max(C) (since ‖C Δθ‖ = ‖Δp‖ ≤ σ_max(C) ‖Δθ‖),
   so V_w(a) + λ (h ‖Δj‖)² bounds what a can offer b.  Per node b (and per start row of a
   closed path) candidates are evaluated in increasing bound, and the rest are skipped once
   the bound reaches the best value found — the minimum is still exact.  Evaluated edges are
   kept, so the backward pass, the forward passes of the branch and bound and the final
   backtracking never evaluate an edge twice.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._validate import FloatArray

#: Most joints used for the cells of step 1 (the widest-spread ones): 2^(k + CELL_JOINTS)
#: look-ups per node.
CELL_JOINTS = 3
#: First relative slack above the least lower bound F for the closed path's branch and bound
#: (grown ×8 until a cycle is found within it; exact at any value).
CLOSED_SLACK = 1e-3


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
    (b ascending); ``ja`` (M_a,) or (M_a, k) grid coordinates, ``band`` an int or (k,).  (The
    pairs a banded DP without cells and bounds evaluates.)"""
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


def cell_pairs(
    Xa: FloatArray,
    Xb: FloatArray,
    ja: np.ndarray,
    jb: np.ndarray,
    band: np.ndarray,
    step_bound: FloatArray,
) -> tuple[np.ndarray, np.ndarray]:
    """The candidates of step 1 of the module docstring: (a, b) index pairs that share a cell
    neighbourhood and lie within the band, a superset of the pairs with |Δθ_i| ≤ β_i and
    |Δj_d| ≤ band_d."""
    if Xa.shape[0] == 0 or Xb.shape[0] == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    n = Xa.shape[1]
    spread = (np.max(Xa, axis=0) - np.min(Xa, axis=0)) / step_bound
    joints = np.sort(np.argsort(-spread, kind="stable")[: min(n, CELL_JOINTS)])
    width_j = 2.0 * step_bound[joints] * (1.0 + 1e-6)
    width_g = (2 * band + 1).astype(np.float64)
    ua = np.concatenate([Xa[:, joints] / width_j, ja / width_g], axis=1)
    ub = np.concatenate([Xb[:, joints] / width_j, jb / width_g], axis=1)
    ca = np.floor(ua).astype(np.int64)
    cb = np.floor(ub).astype(np.int64)
    side = np.where(ub - cb < 0.5, -1, 1)
    low = np.minimum(ca.min(axis=0), cb.min(axis=0)) - 1
    radix = np.maximum(ca.max(axis=0), cb.max(axis=0)) + 2 - low
    D = ca.shape[1]
    mult = np.ones(D, dtype=np.int64)
    for d in range(D - 2, -1, -1):
        mult[d] = mult[d + 1] * radix[d + 1]
    key_a = (ca - low) @ mult
    order = np.argsort(key_a, kind="stable")
    sorted_keys = key_a[order]
    combos = ((np.arange(2**D)[:, None] >> np.arange(D)[None, :]) & 1).astype(np.int64)
    keys_b = ((cb - low)[:, None, :] + combos[None, :, :] * side[:, None, :]) @ mult  # (Mb, 2^D)
    lo = np.searchsorted(sorted_keys, keys_b, side="left").ravel()
    hi = np.searchsorted(sorted_keys, keys_b, side="right").ravel()
    counts = hi - lo
    b_idx = np.repeat(np.repeat(np.arange(Xb.shape[0]), 2**D), counts)
    offsets = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
    a_idx = order[np.repeat(lo, counts) + offsets]
    near = np.all(np.abs(ja[a_idx] - jb[b_idx]) <= band, axis=1)
    a_idx, b_idx = a_idx[near], b_idx[near]
    resort = np.lexsort((a_idx, b_idx))
    return a_idx[resort].astype(np.int64), b_idx[resort].astype(np.int64)


@dataclass(eq=False)
class _Pair:
    """The candidate edges of one layer pair (grouped by b) and what is known of them:
    ``cost`` NaN until evaluated, then λ‖Δθ‖² or inf (step bound broken, or blocked)."""

    a: np.ndarray
    b: np.ndarray
    lower: FloatArray
    cost: FloatArray
    by_a: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.by_a = np.lexsort((self.b, self.a))


@dataclass(eq=False)
class _Graph:
    layers: list[FloatArray]
    node_costs: list[FloatArray]
    pairs: list[_Pair]
    step_bound: FloatArray
    motion_weight: float
    blocked: list[np.ndarray] | None
    evaluations: int = 0

    def evaluate(self, w: int, ids: np.ndarray) -> None:
        p = self.pairs[w]
        ids = ids[np.isnan(p.cost[ids])]
        if ids.size == 0:
            return
        self.evaluations += int(ids.size)
        a, b = p.a[ids], p.b[ids]
        diff = self.layers[w + 1][b] - self.layers[w][a]
        ok = np.all(np.abs(diff) <= self.step_bound, axis=1)
        blocked = None if self.blocked is None else self.blocked[w]
        if blocked is not None and blocked.size:
            ok &= ~np.isin(a * self.layers[w + 1].shape[0] + b, blocked)
        p.cost[ids] = np.where(ok, self.motion_weight * np.einsum("pi,pi->p", diff, diff), np.inf)

    def relax(
        self, w: int, V: FloatArray, backward: bool, cap: FloatArray | None = None
    ) -> tuple[FloatArray, np.ndarray]:
        """One exact DP step with lazy evaluation (module docstring, step 2): forward V_w (S,
        M_w) → V_{w+1} (S, M_{w+1}) and the arg-min predecessors, or backward V_{w+1} → V_w
        and the arg-min successors.  With ``cap`` (M_dst,), an edge is evaluated only while
        its bound is below the cap of its destination too (values that reach the cap are not
        needed)."""
        p = self.pairs[w]
        ids = p.by_a if backward else np.arange(p.a.size)
        src = (p.b if backward else p.a)[ids]
        dst = (p.a if backward else p.b)[ids]
        M_dst = self.layers[w if backward else w + 1].shape[0]
        c_dst = self.node_costs[w if backward else w + 1]
        S = V.shape[0]
        newV = np.full((S, M_dst), np.inf)
        arg = np.zeros((S, M_dst), dtype=np.int64)
        # Only candidates whose bound is finite (and below the cap) in some row can matter.
        reach = np.min(V, axis=0)[src] + p.lower[ids]
        live = np.isfinite(reach) if cap is None else reach < cap[dst]
        ids, src, dst = ids[live], src[live], dst[live]
        if ids.size == 0:
            return newV, arg
        groups, starts = np.unique(dst, return_index=True)
        sizes = np.diff(np.append(starts, ids.size))
        Vs = V[:, src]
        bound = Vs + p.lower[ids][None, :]
        if cap is not None:
            bound = np.where(bound < cap[dst][None, :], bound, np.inf)
        while True:
            cost = p.cost[ids]
            known = ~np.isnan(cost)
            val = np.where(known[None, :], Vs + np.where(known, cost, 0.0)[None, :], np.inf)
            best = np.minimum.reduceat(val, starts, axis=1)
            open_bound = np.where(known[None, :], np.inf, bound)
            lowest = np.minimum.reduceat(open_bound, starts, axis=1)
            need = lowest < best
            if not need.any():
                break
            pick = (open_bound == np.repeat(lowest, sizes, axis=1)) & np.repeat(need, sizes, axis=1)
            self.evaluate(w, ids[np.flatnonzero(pick.any(axis=0))])
        spread = np.repeat(best, sizes, axis=1)
        first = np.where((val == spread) & np.isfinite(val), np.arange(ids.size)[None, :], ids.size)
        choice = np.minimum(np.minimum.reduceat(first, starts, axis=1), ids.size - 1)
        newV[:, groups] = best + c_dst[groups][None, :]
        arg[:, groups] = src[choice]
        return newV, arg


def _follow(ahead: list[np.ndarray], start: int) -> np.ndarray:
    """The node path from ``start`` along the backward pass's arg-min successors."""
    nodes = np.empty(len(ahead) + 1, dtype=int)
    nodes[0] = start
    for w, nxt in enumerate(ahead):
        nodes[w + 1] = nxt[nodes[w]]
    return nodes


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
    grid_spacing: float = 0.0,
) -> SearchResult | None:
    """The DP of the module docstring over ``layers`` (each (M_w, n)) with the nodes' p grid
    coordinates ``grid_index``; None if no path exists.  For ``closed`` the last layer's node
    must equal the first's (within ``close_tol`` [rad]).  ``blocked[w]`` lists edges of layer
    pair (w, w + 1) that are excluded (keys a·M_{w+1} + b, e.g. found in collision).
    ``grid_spacing`` [rad]: h of the module docstring, a lower bound on ‖Δθ‖ per grid step
    (0: no bound from the grid; the result is the same, more edges are evaluated).

    A closed path is exact branch and bound: a backward pass gives every node the cost G of
    its cheapest open path to the end, so every start node s the cost F(s) = G_0(s), a lower
    bound of its cheapest cycle.  If the cheapest open path of the start of least F ends on
    that start, it is the cheapest cycle.  Otherwise, for a limit L = min F + slack
    (:data:`CLOSED_SLACK`, grown ×8 until a cycle is found below L), the starts with F < L
    are expanded in increasing F, in chunks, and a node whose cost so far plus G (less its own
    cost) is not below min(L, best cycle found) is dropped: G bounds the rest of any cycle
    through it, so no cycle cheaper than the limit is lost and the first found is optimal.
    """
    W = len(layers)
    bound_arr = np.asarray(step_bound, dtype=np.float64)
    pairs: list[_Pair] = []
    for w in range(W - 1):
        ja = grid_index[w].reshape(layers[w].shape[0], -1)
        jb = grid_index[w + 1].reshape(layers[w + 1].shape[0], -1)
        bands = np.broadcast_to(np.asarray(band, dtype=np.int64), (ja.shape[1],))
        a, b = cell_pairs(layers[w], layers[w + 1], ja, jb, bands, bound_arr)
        dj = np.sqrt(np.sum((ja[a] - jb[b]).astype(np.float64) ** 2, axis=1))
        gap = np.maximum(grid_spacing * dj * (1.0 - 1e-9) - 1e-8, 0.0)
        lower = motion_weight * gap * gap
        pairs.append(_Pair(a, b, lower, np.full(a.size, np.nan)))
    graph = _Graph(list(layers), list(node_costs), pairs, bound_arr, motion_weight, blocked)
    M0 = layers[0].shape[0]

    def forward(
        V: FloatArray, keep: bool, G: list[FloatArray] | None = None, limit: float = np.inf
    ) -> tuple[FloatArray, list[np.ndarray]]:
        """The forward DP; with G, nodes whose cost so far plus G_w − c (a lower bound of the
        rest of any closed path through them) is not below ``limit`` are dropped."""
        back: list[np.ndarray] = []
        for w in range(W - 1):
            cap = None if G is None else limit - G[w + 1][0]
            V, arg = graph.relax(w, V, False, cap)
            if G is not None:
                V = np.where(V + G[w + 1] - node_costs[w + 1][None, :] < limit, V, np.inf)
            if keep:
                back.append(arg)
        return V, back

    if closed:
        match = np.max(np.abs(layers[-1][None, :, :] - layers[0][:, None, :]), axis=-1)
        match = match <= close_tol  # (M0, M_last): end node equals start node
        # Backward pass: G_w(a), the cheapest open path from (w, a) to the last layer, and its
        # successors; F = G_0.
        G = [node_costs[-1][None, :].copy()]
        ahead: list[np.ndarray] = []
        for w in range(W - 2, -1, -1):
            g, nxt = graph.relax(w, G[0], True)
            G.insert(0, g)
            ahead.insert(0, nxt[0])
        F = G[0][0]
        order = np.argsort(F, kind="stable")
        if not np.isfinite(F[order[0]]):
            return None
        s0 = int(order[0])
        path = _follow(ahead, s0)
        if match[s0, path[-1]]:  # the least lower bound is reached: the cheapest cycle
            return SearchResult(path, float(F[s0]), graph.evaluations)
        best, best_s = np.inf, -1
        base = float(F[s0])
        slack = CLOSED_SLACK * max(abs(base), 1e-12)
        while True:
            limit = base + slack if slack < np.inf else np.inf
            for lo in range(0, M0, 32):
                cap = min(limit, best)
                starts = order[lo : lo + 32]
                starts = starts[F[starts] < cap]
                if starts.size == 0:
                    break
                V = np.full((starts.size, M0), np.inf)
                V[np.arange(starts.size), starts] = node_costs[0][starts]
                V, _ = forward(V, False, G, cap)
                cyc = np.min(np.where(match[starts], V, np.inf), axis=1)
                i = int(np.argmin(cyc))
                if cyc[i] < best:
                    best, best_s = float(cyc[i]), int(starts[i])
            if best_s >= 0 or limit == np.inf:
                break
            slack = slack * 8.0 if slack * 8.0 < 1e6 * max(abs(base), 1.0) else np.inf
        if best_s < 0:
            return None
        V = np.full((1, M0), np.inf)
        V[0, best_s] = node_costs[0][best_s]
        V, back = forward(V, True, G, best + 1e-9 * max(abs(best), 1.0))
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
    return SearchResult(nodes, best_cost, graph.evaluations)


__all__ = [
    "CELL_JOINTS",
    "CLOSED_SLACK",
    "SearchResult",
    "band_pairs",
    "cell_pairs",
    "cheapest_path",
]
