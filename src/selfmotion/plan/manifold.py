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
traced set is a *branch*; seeds that land on the same solutions share one, and a node found
by two branches is kept in the lower one only (so a change of branch along a path is real).

Branches end where K is singular: at a fold of p on the manifold (C tangent to it: p stops
being a coordinate, the two sheets meeting there are two branches) or where J is singular
(self-motion manifolds touch), and where they leave the position limits.  Where a branch
ends along the path (or the layer loses a large share of its nodes), new branches are
seeded at that waypoint (:class:`Reseeding`): IK (p free, :func:`ik_solve`) from random
starts within the limits and from the lost nodes of the previous waypoint (their
neighbours), each pulled onto the grid and filled along p; they are traced back along the
path until they end or meet an existing branch, and on along it with the others.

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
    its integer coordinates, ``C`` (k, n), ``theta_ref`` (n,), and the waypoints where new
    branches were seeded (``reseeded``)."""

    theta: FloatArray
    p_grid: FloatArray
    grid_index: np.ndarray
    C: FloatArray
    theta_ref: FloatArray
    reseeded: tuple[int, ...] = ()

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


def ik_solve(robot: Chain, T: FloatArray, starts: FloatArray) -> FloatArray:
    """The distinct IK solutions (M, n) of pose T within the limits reached from ``starts``
    (S, n), in the order of the starts: damped Gauss–Newton on the task error e (module
    docstring), minimum-norm steps Δθ = J⁺ e of at most NEWTON_MAX_STEP, all starts batched;
    p is free (a start slides along its self-motion manifold to the nearest solution)."""
    th = np.array(starts, dtype=np.float64)
    lower, upper = robot.position_limits[:, 0], robot.position_limits[:, 1]
    converged = np.zeros(th.shape[0], dtype=bool)
    for _ in range(60):
        Tc, J6 = robot._fk_and_jacobian(th)
        Q = task_residual(robot, T, Tc)
        converged = np.max(np.abs(Q), axis=1) < 1e-12
        if converged.all():
            break
        J = robot.task.jacobian(J6, Tc)
        step = np.einsum("sij,sj->si", np.linalg.pinv(J, rcond=1e-9), Q)
        big = np.max(np.abs(step), axis=1)
        step *= np.minimum(1.0, NEWTON_MAX_STEP / np.maximum(big, 1e-300))[:, None]
        th = th + np.where(converged[:, None], 0.0, step)
    found: list[FloatArray] = []
    inside = np.all((th >= lower) & (th <= upper), axis=1)
    for t in th[converged & inside]:
        if all(float(np.max(np.abs(t - f))) > 1e-6 for f in found):
            found.append(t)
    return np.array(found).reshape(-1, robot.n)


def ik_seeds(robot: Chain, T: FloatArray, count: int, rng: np.random.Generator) -> FloatArray:
    """Up to ``count`` distinct IK solutions of pose T within the limits, from 4·count random
    starts uniform in the position limits (:func:`ik_solve`)."""
    return ik_solve(robot, T, robot.random_configurations(count * 4, rng, margin=0.0))[:count]


@dataclass(frozen=True)
class Reseeding:
    """New branches along the path (module docstring): at a waypoint where more than ``loss``
    [-] of the previous layer's nodes find no continuation (or a branch that held them ends),
    IK from ``count`` [-] × 4 random starts (RNG ``seed``) and from up to ``count`` of the lost
    nodes seeds new branches, traced back along the path and on; with ``turn_folds``, the far
    sides of the folds where branches end along p (:func:`fold_turns`) seed them too, at
    every waypoint."""

    count: int = 12
    loss: float = 0.25
    seed: int = 0
    turn_folds: bool = False


def duplicates(nodes: FloatArray, existing: FloatArray, tol: float) -> np.ndarray:
    """(P, B) True where ``nodes`` (P, B, n) has a node equal (|Δθ|_∞ < tol) to a node of
    ``existing`` (P, B', n) at the same grid point."""
    if existing.shape[1] == 0 or nodes.shape[1] == 0:
        return np.zeros(nodes.shape[:2], dtype=bool)
    with np.errstate(invalid="ignore"):
        d = np.max(np.abs(nodes[:, :, None, :] - existing[:, None, :, :]), axis=-1)
        return np.asarray(np.any(d < tol, axis=2))


def drop_duplicates(nodes: FloatArray, tol: float) -> None:
    """Remove (set NaN, in place) every node of ``nodes`` (P, B, n) equal (|Δθ|_∞ < tol) to a
    node of a lower branch at the same grid point: a node belongs to one branch only, so a
    change of branch along a path is a real one."""
    B = nodes.shape[1]
    if B < 2:
        return
    with np.errstate(invalid="ignore"):
        d = np.max(np.abs(nodes[:, :, None, :] - nodes[:, None, :, :]), axis=-1)
    lower = np.tril(np.ones((B, B), dtype=bool), -1)  # [b, b'] with b' < b
    nodes[np.any((d < tol) & lower[None], axis=2)] = np.nan


def _overlap(a: FloatArray, b: FloatArray, tol: float) -> bool:
    """True if two sets (P, n) of nodes share a node (same grid point, same θ within tol)."""
    both = ~np.isnan(a[:, 0]) & ~np.isnan(b[:, 0])
    return bool(both.any() and np.min(np.max(np.abs(a[both] - b[both]), axis=1)) < tol)


@dataclass(frozen=True, eq=False)
class _Grid:
    """The p grid of a trace: values (P, k), neighbours (P, 2k), spacing per coordinate (k,)."""

    values: FloatArray
    neighbours: np.ndarray
    spacing: FloatArray


def seed_branches(
    robot: Chain,
    pose: FloatArray,
    seeds: FloatArray,
    grid: _Grid,
    C: FloatArray,
    theta_ref: FloatArray,
    existing: FloatArray,
    tol: float,
) -> FloatArray:
    """New branches (P, S', n) of one waypoint from ``seeds`` (S, n) that solve (or nearly
    solve) its pose: each is pulled onto its nearest grid point by Newton and continued along
    p (:func:`fill_along_p`); a seed landing on a node of ``existing`` (P, B, n) or of an
    earlier seed's branch is dropped, and the nodes a branch shares with ``existing`` are
    removed (branches with no node left are dropped)."""
    P, n = grid.values.shape[0], robot.n
    if seeds.shape[0] == 0:
        return np.full((P, 0, n), np.nan)
    p_seed = (seeds - theta_ref) @ C.T
    scaled = (p_seed[:, None, :] - grid.values[None]) / grid.spacing
    j0 = np.argmin(np.sum(scaled**2, axis=2), axis=1)
    starts = newton_on_manifold(robot, pose, C, theta_ref, grid.values[j0], seeds)
    first = np.full((P, starts.shape[0], n), np.nan)
    first[j0, np.arange(starts.shape[0])] = starts
    first[duplicates(first, existing, tol)] = np.nan
    if np.isnan(first[..., 0]).all():
        return np.full((P, 0, n), np.nan)
    fill_along_p(robot, pose, C, theta_ref, grid.values, grid.neighbours, first)
    keep: list[int] = []
    for s in range(starts.shape[0]):
        if np.isnan(first[j0[s], s, 0]):
            continue
        if any(_overlap(first[:, t], first[:, s], tol) for t in keep):
            continue  # the seed fell on a branch already traced
        keep.append(s)
    out = first[:, keep]
    out[duplicates(out, existing, tol)] = np.nan
    return out[:, ~np.isnan(out[..., 0]).all(axis=0)]


def fold_turns(
    robot: Chain,
    pose: FloatArray,
    grid: _Grid,
    C: FloatArray,
    theta_ref: FloatArray,
    nodes: FloatArray,
    tol: float,
) -> FloatArray:
    """Solutions (M, n) on the far side of the folds where branches of one waypoint end along p.

    A branch of ``nodes`` (P, B, n) whose node θ_f at grid point j has a node θ_b at one grid
    neighbour and none at the opposite one ends there (a fold of p, a singular J, a limit).
    Past a fold the manifold turns back: the other sheet holds a second solution at p_j.
    Newton at p_j from θ_f + h t̂, t̂ the direction θ_f − θ_b projected on the null space of J
    at θ_f (the self-motion tangent), h = |θ_f − θ_b| and 2 |θ_f − θ_b|, finds it; results
    equal to θ_f or to a node of ``nodes`` are dropped."""
    n = nodes.shape[2]
    have = ~np.isnan(nodes[..., 0])
    nb = grid.neighbours
    rows_j: list[np.ndarray] = []
    rows_b: list[np.ndarray] = []
    rows_back: list[np.ndarray] = []
    for d in range(nb.shape[1] // 2):
        for ahead, behind in ((nb[:, 2 * d + 1], nb[:, 2 * d]), (nb[:, 2 * d], nb[:, 2 * d + 1])):
            inside = (ahead >= 0) & (behind >= 0)
            j = np.flatnonzero(inside)
            end = have[j] & ~have[ahead[j]] & have[behind[j]]
            jj, bb = np.nonzero(end)
            rows_j.append(j[jj])
            rows_b.append(bb)
            rows_back.append(behind[j[jj]])
    j = np.concatenate(rows_j)
    if j.size == 0:
        return np.zeros((0, n))
    b = np.concatenate(rows_b)
    back = np.concatenate(rows_back)
    theta_f = nodes[j, b]
    step = theta_f - nodes[back, b]
    T, J6 = robot._fk_and_jacobian(theta_f)
    _, _, Vt = np.linalg.svd(robot.task.jacobian(J6, T))
    N = Vt[:, robot.m :, :]  # (M, k, n): rows span the null space of J
    t = np.einsum("mki,mk->mi", N, np.einsum("mki,mi->mk", N, step))
    size = np.linalg.norm(step, axis=1)
    t /= np.maximum(np.linalg.norm(t, axis=1), 1e-300)[:, None]
    starts = np.concatenate([theta_f + h * size[:, None] * t for h in (1.0, 2.0)])
    found = newton_on_manifold(
        robot, pose, C, theta_ref, np.tile(grid.values[j], (2, 1)), starts, tolerance=NODE_TOLERANCE
    )
    jj = np.tile(j, 2)
    with np.errstate(invalid="ignore"):
        new = np.max(np.abs(found - np.tile(theta_f, (2, 1))), axis=1) > 1e3 * tol
        dup = np.any(np.max(np.abs(found[:, None, :] - nodes[jj]), axis=-1) < tol, axis=1)
    return np.asarray(found[new & ~dup])


def _continue(
    robot: Chain,
    pose: FloatArray,
    grid: _Grid,
    C: FloatArray,
    theta_ref: FloatArray,
    last: FloatArray,
    before: FloatArray | None,
) -> FloatArray:
    """The nodes (P, B, n) of a waypoint continued at the same p from the neighbouring
    waypoint's ``last`` (P, B, n) (started at the linear prediction 2θ_last − θ_before where
    both exist), then along p."""
    P, B, n = last.shape
    start = last
    if before is not None:
        predicted = 2.0 * last - before
        start = np.where(np.isnan(predicted[..., :1]), last, predicted)
    flat = newton_on_manifold(
        robot,
        pose,
        C,
        theta_ref,
        np.repeat(grid.values, B, axis=0),
        start.reshape(-1, n),
        tolerance=NODE_TOLERANCE,
    )
    nodes = flat.reshape(P, B, n)
    fill_along_p(robot, pose, C, theta_ref, grid.values, grid.neighbours, nodes)
    return nodes


def _trace_back(
    robot: Chain,
    poses: FloatArray,
    block: FloatArray,
    w: int,
    theta: FloatArray,
    grid: _Grid,
    C: FloatArray,
    theta_ref: FloatArray,
    tol: float,
) -> None:
    """Continue new branches ``block`` (W, P, S, n), seeded at waypoint w, back along the path
    (in place) until they end or join the existing branches ``theta`` (W, P, B, n): nodes equal
    to existing ones are removed, so a new branch stops where it meets an old one."""
    for v in range(w - 1, -1, -1):
        before = block[v + 2] if v + 2 <= w else None
        nodes = _continue(robot, poses[v], grid, C, theta_ref, block[v + 1], before)
        nodes[duplicates(nodes, theta[v], tol)] = np.nan
        block[v] = nodes
        if np.isnan(nodes[..., 0]).all():
            return


def trace_layers(
    robot: Chain,
    poses: FloatArray,
    seeds: FloatArray,
    p_grid: FloatArray,
    C: FloatArray,
    theta_ref: FloatArray,
    grid_index: np.ndarray | None = None,
    duplicate_tol: float = 1e-6,
    reseed: Reseeding | None = None,
) -> Layers:
    """Nodes for every waypoint and grid point, one branch per distinct seed (module
    docstring).

    ``seeds`` (S, n) solve (or nearly solve) the first pose; each is pulled onto the nearest
    grid point, then continued along the grid and along the path.  ``p_grid`` is (P, k), or
    (P,) for k = 1; ``grid_index`` (P, k) its integer coordinates (default: the row number,
    k = 1 only).  With ``reseed``, new branches are seeded where branches end (module
    docstring); the number of waypoints re-seeded is ``Layers.reseeded``.
    """
    values = np.asarray(p_grid, dtype=np.float64)
    if values.ndim == 1:
        values = values[:, None]
    if grid_index is None:
        grid_index = np.arange(values.shape[0])[:, None]
    W, P, n = poses.shape[0], values.shape[0], robot.n
    # Seeds go onto their nearest grid points, scaled by the grid's spacing per coordinate.
    spacing = np.array(
        [np.min(np.diff(np.unique(values[:, d]))) if P > 1 else 1.0 for d in range(values.shape[1])]
    )
    grid = _Grid(values, grid_neighbours(grid_index), spacing)
    tol = duplicate_tol
    first = seed_branches(robot, poses[0], seeds, grid, C, theta_ref, np.zeros((P, 0, n)), tol)
    theta = np.full((W, P, first.shape[1], n), np.nan)
    theta[0] = first
    rng = None if reseed is None else np.random.default_rng(reseed.seed)
    reseeded: list[int] = []
    for w in range(1, W):
        theta[w] = _continue(
            robot, poses[w], grid, C, theta_ref, theta[w - 1], theta[w - 2] if w >= 2 else None
        )
        had = ~np.isnan(theta[w - 1][..., 0])
        lost = had & np.isnan(theta[w][..., 0])
        drop_duplicates(theta[w], tol)
        if reseed is None or rng is None:
            continue
        found = np.zeros((0, n))
        if reseed.turn_folds:
            found = fold_turns(robot, poses[w], grid, C, theta_ref, theta[w], tol)
        if _needs_seeds(had, lost, reseed.loss):
            # Seeds at w: the lost nodes of w − 1 (the branch's neighbours), random starts.
            j, b = np.nonzero(lost)
            pick = np.unique(np.linspace(0, j.size - 1, min(j.size, reseed.count)).astype(int))
            starts = np.vstack(
                [
                    theta[w - 1][j[pick], b[pick]],
                    robot.random_configurations(4 * reseed.count, rng, margin=0.0),
                ]
            )
            found = np.vstack([found, ik_solve(robot, poses[w], starts)])
            reseeded.append(w)
        if found.shape[0] == 0:
            continue
        new = seed_branches(robot, poses[w], found, grid, C, theta_ref, theta[w], tol)
        if new.shape[1] == 0:
            continue
        block = np.full((W, P, new.shape[1], n), np.nan)
        block[w] = new
        _trace_back(robot, poses, block, w, theta, grid, C, theta_ref, tol)
        theta = np.concatenate([theta, block], axis=2)
    return Layers(
        theta, values.copy(), np.array(grid_index), C.copy(), theta_ref.copy(), tuple(reseeded)
    )


def _needs_seeds(had: np.ndarray, lost: np.ndarray, loss: float) -> bool:
    """True if more than ``loss`` of the last waypoint's nodes found no continuation now, or a
    branch holding more than ``loss`` of them ended (``had``, ``lost`` (P, B))."""
    total = max(int(had.sum()), 1)
    ended = had.any(axis=0) & (lost.sum(axis=0) == had.sum(axis=0))
    big = had.sum(axis=0) > loss * total
    return bool(np.any(ended & big) or lost.sum() > loss * total)


__all__ = [
    "NEWTON_TOLERANCE",
    "NODE_TOLERANCE",
    "Layers",
    "Reseeding",
    "drop_duplicates",
    "duplicates",
    "fill_along_p",
    "fold_turns",
    "grid_neighbours",
    "ik_seeds",
    "ik_solve",
    "newton_on_manifold",
    "product_grid",
    "seed_branches",
    "task_residual",
    "trace_layers",
]
