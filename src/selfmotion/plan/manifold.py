"""Points of the self-motion manifolds along a path, on a grid of the coordinate p.

For a waypoint pose T_i and a grid value p_j (k values), a node is a solution θ of

    F(θ) = [ e(T_i, T(θ)) ; C (θ − θ_ref) − p_j ] = 0,

C (k × n) one constant anchor for the whole path, so that p = C (θ − θ_ref) is a single
coordinate along it (Eq. 28 with one anchor), and e the task error as a spatial twist
[w; v] with w = vee(log(R_i Rᵀ)) and v = (d_i − d) − w × d (v is the velocity of the point at
the base origin that moves d straight to d_i, so J θ̇ = e is the first-order correction and
e = 0 exactly at the pose).  Newton's method on K = [J; C] (the paper's square matrix, Eq. 20),
K Δθ = [e; p_j − C (θ − θ_ref)], converges quadratically; it is run for every grid value and
branch of a waypoint at once (one batched solve).  Nodes come by continuation: along p at the
first waypoint from each seed, then from each node of waypoint i to waypoint i + 1 at the same
p (started at the linear prediction 2θ_i − θ_{i−1}), and along p again (from a grid
neighbour, ±1 in one coordinate of p) where the reachable p region widens.  Each seed's
traced set is a *branch*; seeds that land on the same solutions share one.

The grid is a product of k axes (a line for k = 1, a rectangle for k = 2), stored flat:
``p_grid`` (P, k) and its integer coordinates ``grid_index`` (P, k).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import FloatArray
from ..kinematics import Chain
from .newton_step import newton_step

#: |e|_∞ [m or rad] and |Δp| [rad] at which Newton has converged.
NEWTON_TOLERANCE = 1e-11
#: The same for the grid's nodes (the refinement projects the chosen ones to NEWTON_TOLERANCE).
NODE_TOLERANCE = 1e-9
#: Newton iterations before a node is given up.
NEWTON_ITERATIONS = 12
#: Largest joint change [rad or m] of one Newton iteration (continuation never jumps far).
NEWTON_MAX_STEP = 0.3
#: Hadamard ratio |det K| / Π_i ‖K_i‖ (K_i the rows of K) below which a Newton step is refused:
#: the node is near a singularity of K (J singular, or C tangent to the level set — a fold of p
#: on the manifold).  The ratio is 1 for orthogonal rows and 0 for a singular K.
NEWTON_MIN_RATIO = 1e-10


@dataclass(frozen=True, eq=False)
class Layers:
    """Nodes on a p grid: ``theta`` (W, P, B, n) with NaN where no node exists (waypoint w,
    grid point j, branch b), ``p_grid`` (P, k) the grid's values [rad], ``grid_index`` (P, k)
    its integer coordinates, ``C`` (k, n), ``theta_ref`` (n,)."""

    theta: FloatArray
    p_grid: FloatArray
    grid_index: np.ndarray
    C: FloatArray
    theta_ref: FloatArray

    @property
    def valid(self) -> np.ndarray:
        """(W, P, B) True where a node exists."""
        return np.asarray(~np.isnan(self.theta[..., 0]))


def product_grid(axes: list[FloatArray]) -> tuple[FloatArray, np.ndarray]:
    """The flat product grid of k axes: values (P, k) and integer coordinates (P, k)."""
    idx = np.stack(
        [g.ravel() for g in np.meshgrid(*[np.arange(a.size) for a in axes], indexing="ij")],
        axis=1,
    )
    values = np.stack([axes[i][idx[:, i]] for i in range(len(axes))], axis=1)
    return values.astype(np.float64), idx


def task_residual(robot: Chain, T_goal: FloatArray, T: FloatArray) -> FloatArray:
    """e (N, m) of the module docstring for poses T (N, 4, 4) against one goal pose
    (or against goals T_goal (N, 4, 4), one per row)."""
    R = T[:, :3, :3]
    d = T[:, :3, 3]
    task = robot.task
    Tg = np.broadcast_to(T_goal, T.shape)
    dg = Tg[:, :3, 3]
    if task.kind == "point":
        return np.asarray((dg - d)[:, list(task.components)], dtype=np.float64)
    Rc = Tg[:, :3, :3] @ np.transpose(R, (0, 2, 1))
    s = 0.5 * np.stack(
        [Rc[:, 2, 1] - Rc[:, 1, 2], Rc[:, 0, 2] - Rc[:, 2, 0], Rc[:, 1, 0] - Rc[:, 0, 1]], axis=1
    )
    sin_th = np.sqrt(np.einsum("ij,ij->i", s, s))
    cos_th = 0.5 * (Rc[:, 0, 0] + Rc[:, 1, 1] + Rc[:, 2, 2] - 1.0)
    th = np.arctan2(sin_th, cos_th)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(sin_th > 1e-12, th / sin_th, 1.0 + th * th / 6.0)
    w = s * scale[:, None]
    u = dg - d
    wxd = np.stack(
        [
            w[:, 1] * d[:, 2] - w[:, 2] * d[:, 1],
            w[:, 2] * d[:, 0] - w[:, 0] * d[:, 2],
            w[:, 0] * d[:, 1] - w[:, 1] * d[:, 0],
        ],
        axis=1,
    )
    e = np.concatenate([w, u - wxd], axis=1)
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
    iterations: int = NEWTON_ITERATIONS,
    tolerance: float = NEWTON_TOLERANCE,
) -> FloatArray:
    """Solutions (N, n) of F = 0 (module docstring) for the values p (N, k) from the starts
    θ (N, n), batched; ``T_goal`` (4, 4) one pose for all rows or (N, 4, 4) one per row.  Rows
    that did not converge, or converged outside the position limits, are NaN.  Rows whose
    start is NaN stay NaN.  A row whose residual grows after its third iteration is given up
    (it is not converging to a nearby solution)."""
    lower = robot.position_limits[:, 0]
    upper = robot.position_limits[:, 1]
    th = np.array(theta, dtype=np.float64)
    goals = np.asarray(T_goal, dtype=np.float64)
    per_row = goals.ndim == 3
    active = ~np.isnan(th[:, 0])
    done = np.zeros(th.shape[0], dtype=bool)
    last = np.full(th.shape[0], np.inf)
    for it in range(iterations):
        idx = np.flatnonzero(active & ~done)
        if idx.size == 0:
            break
        x = th[idx]
        err, step, ok = newton_step(
            robot, goals[idx] if per_row else goals, C, theta_ref, p[idx], x,
            NEWTON_MAX_STEP, NEWTON_MIN_RATIO, task_residual,
        )  # fmt: skip
        conv = err < tolerance
        done[idx[conv]] = True
        if it >= 3:
            growing = err > last[idx]
            active[idx[growing & ~conv]] = False
        last[idx] = err
        go = ~conv & active[idx]
        if not go.any():
            continue
        step, ok = step[go], ok[go]
        rows = idx[go]
        th[rows[ok]] += step[ok]
        active[rows[~ok]] = False
    inside = np.all((th >= lower) & (th <= upper), axis=1)
    return np.where((done & inside)[:, None], th, np.nan)


def grid_neighbours(grid_index: np.ndarray) -> np.ndarray:
    """(P, 2k) flat indices of each grid point's neighbours (±1 in one coordinate), −1 where
    the grid ends."""
    P, k = grid_index.shape
    shape = tuple(int(s) for s in grid_index.max(axis=0) + 1)
    flat = np.full(shape, -1, dtype=int)
    flat[tuple(grid_index.T)] = np.arange(P)
    out = np.full((P, 2 * k), -1, dtype=int)
    for d in range(k):
        for s, sign in enumerate((-1, 1)):
            nb = grid_index.copy()
            nb[:, d] += sign
            inside = (nb[:, d] >= 0) & (nb[:, d] < shape[d])
            out[inside, 2 * d + s] = flat[tuple(nb[inside].T)]
    return out


def fill_along_p(
    robot: Chain,
    pose: FloatArray,
    C: FloatArray,
    theta_ref: FloatArray,
    p_grid: FloatArray,
    neighbours: np.ndarray,
    nodes: FloatArray,
) -> None:
    """Grow the nodes of one waypoint (``nodes`` (P, B, n), NaN = missing, changed in place)
    by continuation along p: in rounds, every missing node with a node at a grid neighbour is
    tried once by Newton from it (all branches and grid points of a round in one batch)."""
    P, B = nodes.shape[:2]
    tried = ~np.isnan(nodes[..., 0])
    while True:
        have = ~np.isnan(nodes[..., 0])
        source = np.full((P, B), -1, dtype=int)
        for c in range(neighbours.shape[1]):
            nb = neighbours[:, c]
            ok = (nb >= 0)[:, None] & np.where(nb[:, None] >= 0, have[np.maximum(nb, 0)], False)
            source = np.where((source < 0) & ok, nb[:, None], source)
        want = (source >= 0) & ~tried
        if not want.any():
            return
        j, b = np.nonzero(want)
        tried[j, b] = True
        nodes[j, b] = newton_on_manifold(
            robot, pose, C, theta_ref, p_grid[j], nodes[source[j, b], b], tolerance=NODE_TOLERANCE
        )


def _overlap(a: FloatArray, b: FloatArray, tol: float) -> bool:
    """True if two sets (P, n) of nodes share a node (same grid point, same θ within tol)."""
    both = ~np.isnan(a[:, 0]) & ~np.isnan(b[:, 0])
    return bool(both.any() and np.min(np.max(np.abs(a[both] - b[both]), axis=1)) < tol)


def trace_layers(
    robot: Chain,
    poses: FloatArray,
    seeds: FloatArray,
    p_grid: FloatArray,
    C: FloatArray,
    theta_ref: FloatArray,
    grid_index: np.ndarray | None = None,
    duplicate_tol: float = 1e-6,
) -> Layers:
    """Nodes for every waypoint and grid point, one branch per distinct seed (module
    docstring).

    ``seeds`` (S, n) solve (or nearly solve) the first pose; each is pulled onto the nearest
    grid point, then continued along the grid and along the path.  ``p_grid`` is (P, k), or
    (P,) for k = 1; ``grid_index`` (P, k) its integer coordinates (default: the row number,
    k = 1 only).
    """
    grid = np.asarray(p_grid, dtype=np.float64)
    if grid.ndim == 1:
        grid = grid[:, None]
    if grid_index is None:
        grid_index = np.arange(grid.shape[0])[:, None]
    W, P, n = poses.shape[0], grid.shape[0], robot.n
    neighbours = grid_neighbours(grid_index)
    # Seeds onto their nearest grid points (scaled by the grid's spacing per coordinate).
    spacing = np.array(
        [np.min(np.diff(np.unique(grid[:, d]))) if P > 1 else 1.0 for d in range(grid.shape[1])]
    )
    p_seed = (seeds - theta_ref) @ C.T
    j0 = np.argmin(np.sum(((p_seed[:, None, :] - grid[None]) / spacing) ** 2, axis=2), axis=1)
    starts = newton_on_manifold(robot, poses[0], C, theta_ref, grid[j0], seeds)
    first = np.full((P, starts.shape[0], n), np.nan)
    first[j0, np.arange(starts.shape[0])] = starts
    fill_along_p(robot, poses[0], C, theta_ref, grid, neighbours, first)
    keep: list[int] = []
    for s in range(starts.shape[0]):
        if np.isnan(starts[s, 0]):
            continue
        if any(_overlap(first[:, t], first[:, s], duplicate_tol) for t in keep):
            continue  # the seed fell on a branch already traced
        keep.append(s)
    theta = np.full((W, P, len(keep), n), np.nan)
    theta[0] = first[:, keep]
    for w in range(1, W):
        start = theta[w - 1]
        if w >= 2:  # linear prediction along the path where both previous nodes exist
            predicted = 2.0 * theta[w - 1] - theta[w - 2]
            start = np.where(np.isnan(predicted[..., :1]), start, predicted)
        flat = newton_on_manifold(
            robot,
            poses[w],
            C,
            theta_ref,
            np.repeat(grid, len(keep), axis=0),
            start.reshape(-1, n),
            tolerance=NODE_TOLERANCE,
        )
        theta[w] = flat.reshape(P, len(keep), n)
        fill_along_p(robot, poses[w], C, theta_ref, grid, neighbours, theta[w])
    return Layers(theta, grid.copy(), np.array(grid_index), C.copy(), theta_ref.copy())


__all__ = [
    "NEWTON_TOLERANCE",
    "NODE_TOLERANCE",
    "Layers",
    "fill_along_p",
    "grid_neighbours",
    "newton_on_manifold",
    "product_grid",
    "task_residual",
    "trace_layers",
]
