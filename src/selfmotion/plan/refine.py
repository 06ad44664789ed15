"""Continuous refinement of a planned path on the self-motion manifolds.

The dynamic program (:mod:`.search`) picks one grid node per waypoint; the optimum of the
continuous problem lies between grid values.  The refinement optimises the coordinates p_w
(N, k) themselves, with the joints a function of them, θ_w = θ_w(p_w): the solution of the
waypoint's pose and C (θ − θ_ref) = p_w near the current θ_w (Newton on K = [J; C], Eq. 20 —
the step the controller takes at a fixed p, iterated to 1e-11; it is the last local refiner,
so every refined node is exactly on its pose).  The objective is the DP's, now continuous:

    f(p) = λ Σ_w ‖θ_{w+1}(p_{w+1}) − θ_w(p_w)‖² + Σ_w c(θ_w(p_w)),

(for a closed path the pairs run cyclically and the last waypoint is the first).  The tangent
dθ_w/dp_w = T_w (n × k) solves K_w T_w = [0; I_k] (Eq. 20's columns for p).  A damped
Gauss–Newton (Levenberg–Marquardt) step on f:

    (Aᵀ A λ + H_c + μ I) Δp = −(λ Aᵀ r + g_c),

A the block-bidiagonal Jacobian of the residuals r_w = θ_{w+1} − θ_w (blocks T_{w+1}, −T_w),
g_c and H_c (diagonal, clipped at 0) the gradient and curvature of the node costs along the
manifold by central differences of c(θ(p ± h e_d)).  A step is taken only if f decreases, every
node projects (Newton converged, limits held), every joint step stays within its bound and
the caller's ``accept`` (e.g. collision-free edges) holds; otherwise μ grows.  So that steps
can slide along active step bounds |Δθ_i| ≤ β_i, the first iterations add the barrier
−κ Σ log(1 − Δθ_i² / β_i²) (its gradient and curvature enter like the motion term's), with κ
decaying ×0.1 each time an iteration gains less than 10⁻⁶ of f, from 10⁻³ λ min β² to
10⁻¹⁰ λ min β² (there it stays, so a Gauss–Newton step never pushes an active bound outwards;
it moves f by < 10⁻⁹ relative).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse import linalg as sparse_linalg

from .._validate import FloatArray
from ..kinematics import Chain
from .manifold import newton_on_manifold

#: The step-bound barrier's first weight κ / (λ β²) and its decay per iteration.
BARRIER_START = 1e-3
BARRIER_DECAY = 0.1
#: Relative decrease of f below which an iteration counts as converged for the current κ.
BARRIER_SETTLED = 1e-6
#: Its last weight κ / (λ β²), kept so that steps at a bound never push through it.
BARRIER_END = 1e-10
#: Central-difference step [rad of p] for the node costs' derivatives along the manifold.
DIFFERENCE_STEP = 1e-4


@dataclass(frozen=True, eq=False)
class Refinement:
    """The refined joints (N, n), p (N, k), the objective before and after, the Gauss–Newton
    iterations and the steps tried (each one projection of all nodes)."""

    theta: FloatArray
    p: FloatArray
    cost_before: float
    cost_after: float
    iterations: int
    trials: int


def _tangents(robot: Chain, theta: FloatArray, C: FloatArray) -> FloatArray:
    """T (N, n, k) with K T = [0; I_k], K = [J; C] at each row of θ."""
    T, J6 = robot._fk_and_jacobian(theta)
    J = robot.task.jacobian(J6, T)
    k = C.shape[0]
    K = np.concatenate([J, np.broadcast_to(C, (theta.shape[0], *C.shape))], axis=1)
    rhs = np.zeros((theta.shape[0], robot.n, k))
    rhs[:, robot.m :, :] = np.eye(k)
    return np.asarray(np.linalg.solve(K, rhs))


def refine_path(
    robot: Chain,
    poses: FloatArray,
    theta: FloatArray,
    C: FloatArray,
    theta_ref: FloatArray,
    node_cost: Callable[[FloatArray], FloatArray],
    motion_weight: float,
    step_bound: FloatArray,
    *,
    closed: bool = False,
    fixed_start: bool = False,
    accept: Callable[[FloatArray], bool] | None = None,
    iterations: int = 40,
    rtol: float = 1e-8,
) -> Refinement:
    """The refinement of the module docstring from the joints ``theta`` (N, n) solving
    ``poses`` (N, 4, 4); ``node_cost`` maps (M, n) joints to (M,) costs."""
    N = theta.shape[0]
    k = C.shape[0]
    M = N - 1 if closed else N  # free waypoints (a closed path's last is its first)
    goals = poses[:M]
    lam = motion_weight

    def residuals(th: FloatArray) -> FloatArray:
        nxt = np.roll(th, -1, axis=0) if closed else th[1:]
        return nxt - th if closed else nxt - th[:-1]

    beta2 = np.asarray(step_bound, dtype=np.float64) ** 2

    def objective(th: FloatArray, kappa: float = 0.0) -> float:
        r = residuals(th)
        value = float(lam * np.sum(r * r) + np.sum(node_cost(th)))
        if kappa > 0.0:
            u = 1.0 - r * r / beta2
            if np.any(u <= 0.0):
                return math.inf
            value -= kappa * float(np.sum(np.log(u)))
        return value

    def within(th: FloatArray) -> bool:
        return bool(np.all(np.abs(residuals(th)) <= step_bound + 1e-12))

    th = np.array(theta[:M], dtype=np.float64)
    p = (th - theta_ref) @ C.T
    f0 = objective(th)
    kappa = BARRIER_START * lam * float(np.min(beta2)) if lam > 0 else 0.0
    kappa_end = kappa * BARRIER_END / BARRIER_START
    f = objective(th, kappa)
    mu = 1e-6
    free = np.ones(M, dtype=bool)
    if fixed_start:
        free[0] = False
    done = 0
    tries = 0
    for it in range(1, iterations + 1):
        done = it
        Tg = _tangents(robot, th, C)  # (M, n, k)
        r = residuals(th)  # (R, n)
        rows = np.arange(r.shape[0])
        nxt = (rows + 1) % M
        # A: residual w depends on p_{w+1} through T_{w+1} and on p_w through −T_w.
        Tn, Tw = Tg[nxt], Tg[rows]
        # Half the gradient and curvature of λ r² − κ log(1 − r²/β²) per residual element.
        slack = beta2 - r * r
        q = lam * r + kappa * r / slack
        wgt = lam + kappa * (beta2 + r * r) / slack**2
        g = np.zeros((M, k))
        np.add.at(g, nxt, np.einsum("rnk,rn->rk", Tn, q))
        np.add.at(g, rows, -np.einsum("rnk,rn->rk", Tw, q))
        H4 = np.zeros((M, k, M, k))
        H4[nxt, :, nxt, :] += np.einsum("rnk,rn,rnl->rkl", Tn, wgt, Tn)
        H4[rows, :, rows, :] += np.einsum("rnk,rn,rnl->rkl", Tw, wgt, Tw)
        cross = -np.einsum("rnk,rn,rnl->rkl", Tw, wgt, Tn)
        H4[rows, :, nxt, :] += cross
        H4[nxt, :, rows, :] += np.transpose(cross, (0, 2, 1))
        g = g.reshape(-1)
        H = H4.reshape(M * k, M * k)
        # Node costs along the manifold: central differences in each coordinate of p.
        c0 = node_cost(th)
        for d in range(k):
            e = np.zeros(k)
            e[d] = DIFFERENCE_STEP
            plus = newton_on_manifold(robot, goals, C, theta_ref, p + e, th)
            minus = newton_on_manifold(robot, goals, C, theta_ref, p - e, th)
            ok = ~np.isnan(plus[:, 0]) & ~np.isnan(minus[:, 0])
            cp = np.where(ok, node_cost(np.where(ok[:, None], plus, th)), c0)
            cm = np.where(ok, node_cost(np.where(ok[:, None], minus, th)), c0)
            diag = np.arange(M) * k + d
            g[diag] += (cp - cm) / (2 * DIFFERENCE_STEP)
            H[diag, diag] += np.maximum((cp - 2 * c0 + cm) / DIFFERENCE_STEP**2, 0.0)
        fixed = np.repeat(~free, k)
        g[fixed] = 0.0
        H[fixed, :] = 0.0
        H[:, fixed] = 0.0
        H[fixed, fixed] = 1.0
        scale = np.maximum(np.diag(H), 1e-12)
        improved = False
        rel = 0.0
        while mu < 1e8:
            system = sparse.csc_matrix(H + mu * np.diag(scale))
            step = np.asarray(sparse_linalg.spsolve(system, -g)).reshape(M, k)
            tries += 1
            cand = newton_on_manifold(robot, goals, C, theta_ref, p + step, th)
            if (
                not np.isnan(cand).any()
                and within(cand)
                and (fc := objective(cand, kappa)) < f
                and (accept is None or accept(_full(cand, closed)))
            ):
                improved = True
                rel = (f - fc) / max(abs(f), 1e-300)
                th, p = cand, p + step
                mu = max(mu / 3.0, 1e-9)
                break
            mu *= 4.0
        settled = not improved or rel < BARRIER_SETTLED
        if kappa > kappa_end and settled:  # converged for this κ: the barrier fades
            kappa = max(kappa * BARRIER_DECAY, kappa_end)
            mu = max(mu, 1e-6)
        elif kappa <= kappa_end and (not improved or rel < rtol):
            break
        f = objective(th, kappa)
    return Refinement(_full(th, closed), _full(p, closed), f0, f, done, tries)


def _full(x: FloatArray, closed: bool) -> FloatArray:
    """The free waypoints' rows, with a closed path's first row repeated at its end."""
    return np.vstack([x, x[:1]]) if closed else x


__all__ = [
    "BARRIER_DECAY",
    "BARRIER_END",
    "BARRIER_START",
    "DIFFERENCE_STEP",
    "Refinement",
    "refine_path",
]
