"""A small exact solver for the pose-first step's two levels: least squares under two-sided
linear bounds, by a primal active-set method (Nocedal & Wright, Numerical Optimization,
Alg. 16.3, on the least-squares form).

**Problem.**  For M (r × k) of full column rank, d (r,), G (c × k) and bounds l ≤ u (c,;
±inf allowed),

    z* = argmin ½ ‖M z − d‖²   subject to   l ≤ G z ≤ u,

strictly convex, so z* is unique.  Level 1 of :mod:`~.priority` is G = I (a box, bounded-
variable least squares), level 2 G = N (the box seen from the level-1 rate along the null
basis N of J).

**Method.**  From a feasible start z₀, with a working set 𝒲 of rows held at one of their
bounds (linearly independent by construction):

1. the step p = Z y, Z an orthonormal basis of the null space of G_𝒲 (from its SVD; for a
   box, G = I, the unit vectors of the free variables),
   y = argmin ‖M Z y − (d − M z)‖ — the least-squares solve of the equality-constrained
   subproblem, on M itself (never the normal matrix MᵀM, whose condition is squared);
2. if z + p leaves a bound, step to the first bound it meets (the smallest ratio, ties to the
   lowest row) and add that row to 𝒲 (a zero row, ‖G_i‖ ≤ :data:`ZERO_ROW_RTOL` max ‖G_j‖,
   never blocks: its value cannot move, nor a row p moves by less than :data:`STEP_RTOL`
   of ‖G_i‖ ‖p‖, parallel to a held row, nor the row that has just left 𝒲 — see below);
3. else z ← z + p, and the multipliers λ solve G_𝒲ᵀ λ = Mᵀ(M z − d) (least squares; for a
   box the gradient's held components): a row
   at its lower bound needs λ ≥ 0, at its upper bound λ ≤ 0 (KKT).  If all signs hold, z is
   z* and 𝒲 its active set; else the row of the most wrong-signed λ leaves 𝒲.

Each full step lowers the objective strictly and no working set repeats, so the method ends
after finitely many steps with the exact active set; the signs are judged to
:data:`MULTIPLIER_RTOL` of the gradient's scale (a multiplier at rounding level is zero: a
degenerate constraint).  The fast kernel's ``_bounded_lsq`` is this function line for line.

**The row that has just left.**  Where row i leaves 𝒲 for a wrong-signed λ_i, the next step
p (on 𝒲 without i) moves G_i z off its bound into the range: in exact arithmetic G_i p has
the sign of the bound's inward side (Nocedal & Wright, Theorem 16.5).  So that row does not
block that one step at the bound it left (it may at its other bound).  Without the rule, a
row parallel to a held one to rounding (angles of 1e-12 rad between rows of N at a rank-
deficient J; N's rows carry absolute errors of ε ‖N‖, so a row of norm 3e-5 has a direction
known only to ~3e-12) can see the computed G_i p with the wrong sign and zero length: it
re-enters 𝒲 at once, the near-dependent pair's multipliers (a near-singular G_𝒲ᵀ) push it
out again, and the method cycles.  The bound is broken by at most that rounding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import FloatArray
from ..errors import SelfMotionError

#: A multiplier counts as wrong-signed only beyond this share of the gradient's scale
#: ‖M‖_F (‖M‖_F ‖z‖ + ‖d‖) (below it, it is rounding on a degenerate constraint).
MULTIPLIER_RTOL = 1e-12
#: A row of G with ‖G_i‖ at most this share of the largest row's norm is a zero row: G_i z
#: cannot move (a joint the self-motion leaves fixed, as the elbow of an SRS arm), so it never
#: blocks a step — else the sign of its rounding would decide the step.
ZERO_ROW_RTOL = 1e-12
#: A row moves along a step p only where |G_i p| > STEP_RTOL ‖G_i‖ ‖p‖; else p lies in its
#: null space to rounding (a row parallel to a held one) and it does not block — else a
#: dependent row would enter 𝒲 with a zero step and the method cycle.  Rows of N at a rank-
#: deficient J come out parallel only to ~1e-12 … 1e-10 rad (a row of norm 1e-6 ‖N‖ has its
#: direction to ~1e-10), so the cut is 1e-9: a row not blocking breaks its bound by at most
#: 1e-9 ‖G_i‖ ‖Δz‖.
STEP_RTOL = 1e-9
#: Most iterations per problem, per constraint row and unknown (a guard, never reached).
MAX_ITERATIONS_PER_ROW = 4


class BoundedSolveError(SelfMotionError):
    """The active-set method did not end (a bug: the problem is strictly convex), or its
    start is not feasible."""


@dataclass(frozen=True, eq=False)
class BoundedSolution:
    """z* (k,), the active rows (0-based, with side −1 lower / +1 upper) and the iterations."""

    z: FloatArray
    active: tuple[tuple[int, int], ...]
    iterations: int


def _null_basis(G_w: FloatArray, k: int, rows: list[int], box: bool) -> FloatArray:
    """An orthonormal basis (k × (k − w)) of the null space of the w independent rows G_w:
    for a box (G = I) the unit vectors of the free variables, else from the SVD of G_w."""
    w = G_w.shape[0]
    if box:
        return np.ascontiguousarray(np.eye(k)[:, [i for i in range(k) if i not in rows]])
    if w == 0:
        return np.eye(k)
    _, _, Vt = np.linalg.svd(G_w, full_matrices=True)
    return np.ascontiguousarray(Vt[w:].T)


def bounded_lsq(
    M: FloatArray,
    d: FloatArray,
    G: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    start: FloatArray,
) -> BoundedSolution:
    """argmin ½ ‖M z − d‖² subject to lower ≤ G z ≤ upper (module docstring), from the
    feasible ``start``.  Raises :class:`BoundedSolveError` for an infeasible start."""
    M = np.ascontiguousarray(M, dtype=np.float64)
    G = np.ascontiguousarray(G, dtype=np.float64)
    k = M.shape[1]
    c = G.shape[0]
    z = np.array(start, dtype=np.float64)
    Gz = G @ z
    slack = 1e-9 * (1.0 + np.abs(Gz))
    if np.any(Gz < lower - slack) or np.any(Gz > upper + slack):
        raise BoundedSolveError("bounded_lsq: the start is not feasible")
    box = c == k and bool(np.array_equal(G, np.eye(k)))
    row_norms = np.sqrt(np.sum(G * G, axis=1))
    moving = row_norms > ZERO_ROW_RTOL * (float(np.max(row_norms)) if c else 0.0)
    rows: list[int] = []
    sides: list[int] = []
    scale_m = float(np.linalg.norm(M))
    norm_d = float(np.linalg.norm(d))
    limit = MAX_ITERATIONS_PER_ROW * (c + k) + 10
    left, left_side = -1, 0  # the row that has just left 𝒲, and its bound: not blocking
    for iteration in range(1, limit + 1):
        Z = _null_basis(G[rows], k, rows, box)
        if Z.shape[1]:
            y = np.linalg.lstsq(M @ Z, d - M @ z, rcond=-1)[0]
            p = Z @ y
        else:
            p = np.zeros(k)
        alpha = 1.0
        block = -1
        block_side = 0
        Gp = G @ p
        norm_p = float(np.linalg.norm(p))
        for i in range(c):
            if i in rows or not moving[i]:
                continue
            small = STEP_RTOL * row_norms[i] * norm_p
            if Gp[i] < -small and np.isfinite(lower[i]):
                ratio = (lower[i] - Gz[i]) / Gp[i]
                side = -1
            elif Gp[i] > small and np.isfinite(upper[i]):
                ratio = (upper[i] - Gz[i]) / Gp[i]
                side = 1
            else:
                continue
            if i == left and side == left_side:
                continue
            ratio = max(ratio, 0.0)
            if ratio < alpha:
                alpha, block, block_side = ratio, i, side
        z = z + alpha * p
        Gz = G @ z
        left, left_side = -1, 0
        if block >= 0:
            rows.append(block)
            sides.append(block_side)
            continue
        if not rows:
            return BoundedSolution(z, (), iteration)
        grad = M.T @ (M @ z - d)
        lam = (
            grad[rows]
            if box
            else np.asarray(np.linalg.lstsq(G[rows].T, grad, rcond=-1)[0], np.float64)
        )
        tol = MULTIPLIER_RTOL * scale_m * (scale_m * float(np.linalg.norm(z)) + norm_d)
        worst = -tol
        leave = -1
        for j in range(len(rows)):
            signed = lam[j] if sides[j] < 0 else -lam[j]
            if signed < worst:
                worst, leave = signed, j
        if leave < 0:
            active = tuple((rows[j], sides[j]) for j in range(len(rows)))
            return BoundedSolution(z, active, iteration)
        left, left_side = rows[leave], sides[leave]
        del rows[leave]
        del sides[leave]
    raise BoundedSolveError(f"bounded_lsq: no solution after {limit} iterations")


def pose_level(
    WJ: FloatArray,
    Wv: FloatArray,
    Vr: FloatArray,
    lam2: FloatArray,
    mu: float,
    lo: FloatArray,
    hi: FloatArray,
) -> FloatArray:
    """Level 1 of :mod:`~.priority`: argmin_{lo ≤ θ̇ ≤ hi} ‖W J θ̇ − W v‖² + Σ λ_i² (v_iᵀ θ̇)²
    + μ ‖θ̇‖² as the bounded least squares ‖M₁ θ̇ − d₁‖², M₁ = [W J; Λ V_rᵀ; √μ I] and
    d₁ = [W v; 0; 0] (``WJ`` (m, n), ``Wv`` (m,), ``Vr`` (n, r), ``lam2`` λ² (r,), the box
    (n,) [rad/s]); from the box point nearest 0, clipped to the box against rounding."""
    n = WJ.shape[1]
    M = np.vstack([WJ, np.sqrt(lam2)[:, None] * Vr.T, np.sqrt(mu) * np.eye(n)])
    d = np.concatenate([Wv, np.zeros(lam2.size + n)])
    start = np.minimum(np.maximum(0.0, lo), hi)
    z = bounded_lsq(M, d, np.eye(n), lo, hi, start).z
    return np.minimum(np.maximum(z, lo), hi)


def null_level(
    M: FloatArray,
    d: FloatArray,
    N: FloatArray,
    rate1: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
) -> FloatArray:
    """Level 2 of :mod:`~.priority`: θ̇ = θ̇₁ + N z* with z* = argmin ‖M z − d‖² subject to
    lo ≤ θ̇₁ + N z ≤ hi (``N`` (n, k) the orthonormal null basis of J, ``rate1`` θ̇₁ within
    the box, so z = 0 is feasible).  Not clipped: the caller checks the box."""
    z = bounded_lsq(M, d, N, lo - rate1, hi - rate1, np.zeros(N.shape[1])).z
    out: FloatArray = rate1 + N @ z
    return out


__all__ = [
    "MAX_ITERATIONS_PER_ROW",
    "MULTIPLIER_RTOL",
    "STEP_RTOL",
    "ZERO_ROW_RTOL",
    "BoundedSolution",
    "BoundedSolveError",
    "bounded_lsq",
    "null_level",
    "pose_level",
]
