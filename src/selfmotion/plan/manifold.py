"""Points of the self-motion manifolds along a path, on a grid of the coordinate p.

For a waypoint pose T_i and a value p_j, a node is a solution θ of

    F(θ) = [ e(T_i, T(θ)) ; C (θ − θ_ref) − p_j ] = 0,

C (k × n) one constant anchor for the whole path, so that p = C (θ − θ_ref) is a single
coordinate along it (Eq. 28 with one anchor), and e the task error as a spatial twist
[w; v] with w = vee(log(R_i Rᵀ)) and v = (d_i − d) − w × d (v is the velocity of the point at
the base origin that moves d straight to d_i, so J θ̇ = e is the first-order correction and
e = 0 exactly at the pose).  Newton's method on K = [J; C] (the paper's square matrix, Eq. 20),
K Δθ = [e; p_j − C (θ − θ_ref)], converges quadratically; it is run for all grid values of a
waypoint and branch at once (batched).  Nodes come by continuation: along p at the first
waypoint from each seed, then from each node of waypoint i to waypoint i + 1 at the same p,
and along p again where the reachable p interval widens.  Each seed's traced set is a
*branch*; seeds that land on the same solutions share one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import FloatArray
from ..kinematics import Chain

#: |e|_∞ [m or rad] and |Δp| [rad] at which Newton has converged.
NEWTON_TOLERANCE = 1e-11
#: Newton iterations before a node is given up.
NEWTON_ITERATIONS = 12
#: Largest joint change [rad or m] of one Newton iteration (continuation never jumps far).
NEWTON_MAX_STEP = 0.3
#: σ_min / σ_max of K below which a Newton step is refused (the node is near a singularity of
#: K: J singular, or C tangent to the level set — a fold of p on the manifold).
NEWTON_MIN_RATIO = 1e-9


@dataclass(frozen=True, eq=False)
class Layers:
    """Nodes on a p grid: ``theta`` (W, P, B, n) with NaN where no node exists (waypoint w,
    grid value p_j, branch b), ``p_grid`` (P,) (k = 1), ``C`` (k, n), ``theta_ref`` (n,)."""

    theta: FloatArray
    p_grid: FloatArray
    C: FloatArray
    theta_ref: FloatArray

    @property
    def valid(self) -> np.ndarray:
        """(W, P, B) True where a node exists."""
        return np.asarray(~np.isnan(self.theta[..., 0]))


def task_residual(robot: Chain, T_goal: FloatArray, T: FloatArray) -> FloatArray:
    """e (N, m) of the module docstring for poses T (N, 4, 4) against one goal pose."""
    R = T[:, :3, :3]
    d = T[:, :3, 3]
    task = robot.task
    if task.kind == "point":
        return np.asarray((T_goal[:3, 3] - d)[:, list(task.components)], dtype=np.float64)
    Rc = T_goal[:3, :3] @ np.transpose(R, (0, 2, 1))
    s = 0.5 * np.stack(
        [Rc[:, 2, 1] - Rc[:, 1, 2], Rc[:, 0, 2] - Rc[:, 2, 0], Rc[:, 1, 0] - Rc[:, 0, 1]], axis=1
    )
    sin_th = np.linalg.norm(s, axis=1)
    cos_th = 0.5 * (np.trace(Rc, axis1=1, axis2=2) - 1.0)
    th = np.arctan2(sin_th, cos_th)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(sin_th > 1e-12, th / sin_th, 1.0 + th * th / 6.0)
    w = s * scale[:, None]
    v = (T_goal[:3, 3] - d) - np.cross(w, d)
    e = np.concatenate([w, v], axis=1)
    if task.kind == "planar":
        return np.asarray(e[:, [2, 3, 4]], dtype=np.float64)
    return np.asarray(e, dtype=np.float64)


def newton_on_manifold(
    robot: Chain,
    T_goal: FloatArray,
    C: FloatArray,
    theta_ref: FloatArray,
    p: FloatArray,
    theta: FloatArray,
) -> FloatArray:
    """Solutions (N, n) of F = 0 (module docstring) for the values p (N, k) from the starts
    θ (N, n), batched; rows that did not converge, or converged outside the position limits,
    are NaN.  Rows whose start is NaN stay NaN."""
    lower = robot.position_limits[:, 0]
    upper = robot.position_limits[:, 1]
    th = np.array(theta, dtype=np.float64)
    active = ~np.isnan(th[:, 0])
    done = np.zeros(th.shape[0], dtype=bool)
    for _ in range(NEWTON_ITERATIONS):
        idx = np.flatnonzero(active & ~done)
        if idx.size == 0:
            break
        x = th[idx]
        T, J6 = robot.fk_and_jacobian(x)
        J = robot.task.jacobian(J6, T)
        e = task_residual(robot, T_goal, T)
        dp = p[idx] - (x - theta_ref) @ C.T
        err = np.maximum(np.max(np.abs(e), axis=1), np.max(np.abs(dp), axis=1, initial=0.0))
        conv = err < NEWTON_TOLERANCE
        done[idx[conv]] = True
        go = ~conv
        if not go.any():
            continue
        K = np.concatenate([J[go], np.broadcast_to(C, (int(go.sum()), *C.shape))], axis=1)
        rhs = np.concatenate([e[go], dp[go]], axis=1)
        U, sv, Vt = np.linalg.svd(K)
        ok = sv[:, -1] > NEWTON_MIN_RATIO * sv[:, 0]
        step = np.einsum("pji,pj->pi", Vt, np.einsum("pji,pj->pi", U, rhs) / sv)
        big = np.max(np.abs(step), axis=1)
        step *= np.minimum(1.0, NEWTON_MAX_STEP / np.maximum(big, 1e-300))[:, None]
        rows = idx[go]
        th[rows[ok]] += step[ok]
        active[rows[~ok]] = False
    inside = np.all((th >= lower) & (th <= upper), axis=1)
    return np.where((done & inside)[:, None], th, np.nan)


def _fill_along_p(
    robot: Chain,
    pose: FloatArray,
    C: FloatArray,
    theta_ref: FloatArray,
    p_grid: FloatArray,
    row: FloatArray,
) -> None:
    """Grow the nodes of one waypoint and branch (``row`` (P, n), NaN = missing, changed in
    place) by continuation along p from their neighbours, where the p interval widened."""
    P = p_grid.size
    for direction in (1, -1):
        j = 0 if direction == 1 else P - 1
        while 0 <= j < P:
            k = j + direction
            if 0 <= k < P and not np.isnan(row[j, 0]) and np.isnan(row[k, 0]):
                node = newton_on_manifold(
                    robot, pose, C, theta_ref, p_grid[k : k + 1, None], row[j : j + 1]
                )
                if np.isnan(node[0, 0]):
                    j = k
                    continue
                row[k] = node[0]
            j = k


def _overlap(a: FloatArray, b: FloatArray, tol: float) -> bool:
    """True if two rows (P, n) of nodes share a node (same grid value, same θ within tol)."""
    both = ~np.isnan(a[:, 0]) & ~np.isnan(b[:, 0])
    return bool(both.any() and np.min(np.max(np.abs(a[both] - b[both]), axis=1)) < tol)


def trace_layers(
    robot: Chain,
    poses: FloatArray,
    seeds: FloatArray,
    p_grid: FloatArray,
    C: FloatArray,
    theta_ref: FloatArray,
    duplicate_tol: float = 1e-6,
) -> Layers:
    """Nodes for every waypoint and grid value, one branch per distinct seed (module docstring).

    ``seeds`` (S, n) solve (or nearly solve) the first pose; each is pulled onto the nearest
    grid value, then continued along the grid and along the path.
    """
    W, P, n = poses.shape[0], p_grid.size, robot.n
    grid = p_grid[:, None]
    branches: list[FloatArray] = []
    for seed in seeds:
        p_seed = float((C @ (seed - theta_ref))[0])
        j0 = int(np.argmin(np.abs(p_grid - p_seed)))
        start = newton_on_manifold(robot, poses[0], C, theta_ref, grid[j0 : j0 + 1], seed[None])[0]
        if np.isnan(start[0]):
            continue
        if any(
            not np.isnan(b[0, j0, 0]) and float(np.max(np.abs(b[0, j0] - start))) < duplicate_tol
            for b in branches
        ):
            continue
        theta = np.full((W, P, n), np.nan)
        theta[0, j0] = start
        _fill_along_p(robot, poses[0], C, theta_ref, p_grid, theta[0])
        if any(_overlap(b[0], theta[0], duplicate_tol) for b in branches):
            continue  # the seed fell on a branch already traced
        for w in range(1, W):
            theta[w] = newton_on_manifold(robot, poses[w], C, theta_ref, grid, theta[w - 1])
            _fill_along_p(robot, poses[w], C, theta_ref, p_grid, theta[w])
        branches.append(theta)
    stacked = np.stack(branches, axis=2) if branches else np.full((W, P, 0, n), np.nan)
    return Layers(stacked, p_grid.copy(), C.copy(), theta_ref.copy())


__all__ = ["NEWTON_TOLERANCE", "Layers", "newton_on_manifold", "task_residual", "trace_layers"]
