"""Global, path-wise choice of the self-motion coordinate p along a Cartesian path.

The paper's stated aim (Introduction, Conclusions; Burdick): with p defined for every posture,
choose p(t) along a whole path so that an objective over the path is best — globally.
:func:`plan_path` does it in three steps:

1. **Nodes** (:mod:`.manifold`): one anchor C = B(θ_ref) for the whole path (Eqs. 26–28), so
   p = C (θ − θ_ref) is one coordinate along it; for every waypoint, the solutions on a grid of
   p (k = 1), found by Newton on K = [J; C] (Eq. 20) and continuation along p and along the path,
   from several IK seeds (branches: disjoint self-motion manifolds).
2. **Search** (:mod:`.search`): a dynamic program over the layers with edges only where every
   joint step is within its bound, minimising λ Σ ‖Δθ‖² + Σ c(θ) with the node cost
   c(θ) = w_limit Σ_i (2 (θ_i − mid_i) / range_i)⁸ (0 mid-range, 1 at a limit; a smooth barrier
   of the kind Baillieul's objective uses) + w_singular / max(ε, ε_floor) with ε = σ_min(J)
   (Eq. 30).  A closed path (first pose = last) must return to its start node.
3. **Result**: the nodes solve their poses to the Newton tolerance (1e-11), so no projection is
   needed; :class:`PathPlan` reports the metrics recomputed from forward kinematics.

Limits of this version (stated, not hidden): k = 1 (one self-motion coordinate; an 8-joint
chain has k = 2 and is refused); no obstacles yet (``scene`` is refused).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from .._validate import FloatArray, as_finite_array, check_integer, check_number
from ..coordinates import SelfMotionTracker
from ..errors import InvalidInputError
from ..kinematics import Chain
from ..lie import check_pose
from .manifold import Layers, task_residual, trace_layers
from .search import SearchResult, cheapest_path

#: Relative pose difference below which the last waypoint closes the path onto the first.
CLOSED_TOLERANCE = 1e-9


@dataclass(frozen=True)
class PlanOptions:
    """Options of :func:`plan_path` (units in brackets).

    p_step: [rad] spacing of the p grid; p_min, p_max: [rad] the grid's range;
    seeds: [-] random IK seeds at the first pose (more finds more branches); seed: RNG seed;
    revolute_step: [rad] largest revolute joint step between waypoints (7°);
    prismatic_step: [m] largest prismatic joint step (2 cm);
    motion_weight, limit_weight, singular_weight: [-] the weights λ, w_limit, w_singular;
    epsilon_floor: [-] ε below which the singularity term saturates.
    """

    p_step: float = 0.05
    p_min: float = -math.pi
    p_max: float = math.pi
    seeds: int = 24
    seed: int = 0
    revolute_step: float = math.radians(7.0)
    prismatic_step: float = 0.02
    motion_weight: float = 1.0
    limit_weight: float = 0.0
    singular_weight: float = 0.0
    epsilon_floor: float = 1e-3

    def __post_init__(self) -> None:
        check_number(self.p_step, "p_step", low=0.0, low_open=True)
        check_number(self.p_min, "p_min")
        check_number(self.p_max, "p_max", low=self.p_min, low_open=True)
        check_integer(self.seeds, "seeds", low=1, high=10_000)
        check_integer(self.seed, "seed", low=0)
        for name in ("revolute_step", "prismatic_step", "epsilon_floor"):
            check_number(getattr(self, name), name, low=0.0, low_open=True)
        for name in ("motion_weight", "limit_weight", "singular_weight"):
            check_number(getattr(self, name), name, low=0.0)
        if (self.p_max - self.p_min) / self.p_step > 100_000:
            raise InvalidInputError("p grid: more than 100000 values; raise p_step")


@dataclass(frozen=True, eq=False)
class PathPlan:
    """A planned joint path: ``theta`` (N, n), ``p`` (N, k), ``branch`` (N,), the ``cost`` and
    its terms, ``metrics`` (recomputed from forward kinematics), ``valid``, stage ``timings_s``
    and graph ``counts``."""

    theta: FloatArray
    p: FloatArray
    branch: np.ndarray
    reconfigurations: tuple[int, ...]
    cost: dict[str, float]
    metrics: dict[str, float]
    valid: bool
    timings_s: dict[str, float] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)


def _poses(poses: ArrayLike) -> FloatArray:
    arr = as_finite_array(poses, "poses")
    if arr.ndim != 3 or arr.shape[1:] != (4, 4) or arr.shape[0] < 2:
        raise InvalidInputError(f"poses: expected (N >= 2, 4, 4), got shape {arr.shape}")
    for i in range(arr.shape[0]):
        check_pose(arr[i], f"poses[{i}]")
    return arr


def ik_seeds(robot: Chain, T: FloatArray, count: int, rng: np.random.Generator) -> FloatArray:
    """Up to ``count`` distinct IK solutions of pose T within the limits, from 4·count random
    starts (damped Gauss–Newton on the task error, minimum-norm steps, all starts batched)."""
    th = robot.random_configurations(count * 4, rng, margin=0.0)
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
        step *= np.minimum(1.0, 0.3 / np.maximum(big, 1e-300))[:, None]
        th = th + np.where(converged[:, None], 0.0, step)
    found: list[FloatArray] = []
    inside = np.all((th >= lower) & (th <= upper), axis=1)
    for t in th[converged & inside]:
        if all(float(np.max(np.abs(t - f))) > 1e-6 for f in found):
            found.append(t)
        if len(found) >= count:
            break
    return np.array(found).reshape(-1, robot.n)


def _node_costs(robot: Chain, X: FloatArray, options: PlanOptions) -> FloatArray:
    cost = np.zeros(X.shape[0])
    if options.limit_weight > 0.0:
        lim = robot.position_limits
        finite = np.isfinite(lim).all(axis=1)
        mid = np.where(finite, lim.mean(axis=1), 0.0)
        half = np.where(finite, (lim[:, 1] - lim[:, 0]) / 2, 1.0)
        u = np.where(finite, (X - mid) / half, 0.0)
        cost += options.limit_weight * np.sum(u**8, axis=1)
    if options.singular_weight > 0.0:
        T, J6 = robot.fk_and_jacobian(X)
        J = robot.task.jacobian(J6, T)
        eps = np.linalg.svd(J, compute_uv=False)[:, -1]
        cost += options.singular_weight / np.maximum(eps, options.epsilon_floor)
    return cost


def plan_path(
    robot: Chain,
    poses: ArrayLike,
    *,
    theta_start: ArrayLike | None = None,
    scene: object | None = None,
    options: PlanOptions | None = None,
) -> PathPlan:
    """Choose θ (and so p) at every waypoint of ``poses`` (N, 4, 4) (module docstring).

    ``theta_start``, if given, must solve the first pose; the plan then starts there and C is
    anchored at it.  Raises :class:`InvalidInputError` for bad input; a path with no solution
    within the step bounds returns a plan with ``valid = False`` and empty joints.
    """
    opts = options or PlanOptions()
    if not isinstance(robot, Chain):
        raise InvalidInputError(f"robot: expected a Chain, got {type(robot).__name__}")
    if scene is not None:
        raise InvalidInputError("scene: obstacles are not supported by this planner version yet")
    k0 = robot.n - robot.m
    if k0 != 1:
        raise InvalidInputError(
            f"{robot.name!r}: this planner handles one self-motion coordinate (k = 1), "
            f"this chain has k = {k0}"
        )
    P = _poses(poses)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    rng = np.random.default_rng(opts.seed)
    seeds = ik_seeds(robot, P[0], opts.seeds, rng)
    if theta_start is not None:
        start = robot.check_joints(theta_start, "theta_start")
        Tq = robot.task.error(P[0], robot.fk(start))
        if float(np.max(np.abs(Tq))) > 1e-9:
            raise InvalidInputError("theta_start does not solve the first pose (|Q| > 1e-9)")
        theta_ref = start
        seeds = np.vstack([start[None], seeds])
    elif seeds.shape[0]:
        theta_ref = seeds[0]
    else:
        raise InvalidInputError("poses[0]: no inverse-kinematics solution within the limits found")
    C = SelfMotionTracker.start(robot, theta_ref).C
    timings["seeds"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    p_grid = np.arange(opts.p_min, opts.p_max + 0.5 * opts.p_step, opts.p_step)
    if theta_start is not None:
        p_grid = p_grid - p_grid[np.argmin(np.abs(p_grid))]  # 0 (the start's p) on the grid
    layers = trace_layers(robot, P, seeds, p_grid, C, theta_ref)
    timings["nodes"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    closed = bool(np.max(np.abs(P[0] - P[-1])) < CLOSED_TOLERANCE)
    result, flat, index = _search(robot, layers, opts, closed, theta_start is not None)
    timings["search"] = time.perf_counter() - t2
    counts = {
        "nodes": int(layers.valid.sum()),
        "branches": int(layers.theta.shape[2]),
        "edge_evaluations": 0 if result is None else result.edge_evaluations,
    }
    if result is None:
        empty = np.zeros((0, robot.n))
        return PathPlan(
            empty, np.zeros((0, 1)), np.zeros(0, int), (), {}, {}, False, timings, counts
        )
    theta = np.array([flat[w][result.nodes[w]] for w in range(P.shape[0])])
    branch = np.array([int(index[w][result.nodes[w], 1]) for w in range(P.shape[0])])
    p = (theta - theta_ref) @ C.T
    metrics = path_metrics(robot, P, theta, opts)
    steps = np.abs(np.diff(theta, axis=0))
    motion = float(np.sum(steps**2))
    node_total = float(sum(_node_costs(robot, theta, opts)))
    cost = {"total": result.cost, "motion": opts.motion_weight * motion, "nodes": node_total}
    reconf = tuple(int(w) for w in np.flatnonzero(np.diff(branch) != 0) + 1)
    valid = (
        metrics["max_position_error_m"] <= 1e-4
        and metrics["max_rotation_error_rad"] <= math.radians(0.1)
        and metrics["limit_violations"] == 0
        and metrics["step_violations"] == 0
    )
    return PathPlan(theta, p, branch, reconf, cost, metrics, bool(valid), timings, counts)


def _search(
    robot: Chain, layers: Layers, opts: PlanOptions, closed: bool, fixed_start: bool
) -> tuple[SearchResult | None, list[FloatArray], list[np.ndarray]]:
    W = layers.theta.shape[0]
    flat: list[FloatArray] = []
    index: list[np.ndarray] = []
    costs = []
    for w in range(W):
        jb = np.argwhere(layers.valid[w])
        X = layers.theta[w][layers.valid[w]]
        if fixed_start and w == 0:
            keep = np.max(np.abs(X - layers.theta_ref), axis=1) < 1e-9
            X, jb = X[keep], jb[keep]
        flat.append(X)
        index.append(jb)
        costs.append(_node_costs(robot, X, opts))
        if X.shape[0] == 0:
            return None, flat, index
    bound = np.where(robot.is_revolute, opts.revolute_step, opts.prismatic_step)
    band = np.ceil(np.abs(layers.C) @ bound / opts.p_step).astype(int) + 1
    grid_index = [layers.grid_index[jb[:, 0]] for jb in index]
    result = cheapest_path(flat, grid_index, costs, bound, band, opts.motion_weight, closed)
    return result, flat, index


def path_metrics(
    robot: Chain, poses: FloatArray, theta: FloatArray, options: PlanOptions
) -> dict[str, float]:
    """Max position [m] / rotation [rad] error of θ against the poses (forward kinematics),
    max joint step, limit and step-bound violations, joint path length Σ‖Δθ‖ [rad]."""
    T, J6 = robot._fk_and_jacobian(theta)
    pos = 0.0
    rot = 0.0
    for i in range(theta.shape[0]):
        Q = robot.task.error(poses[i], T[i])
        if robot.task.kind == "spatial":
            pos = max(pos, float(np.linalg.norm(poses[i][:3, 3] - T[i][:3, 3])))
            rot = max(rot, float(np.linalg.norm(Q[:3])))
        elif robot.task.kind == "planar":
            pos = max(pos, float(np.linalg.norm(poses[i][:2, 3] - T[i][:2, 3])))
            rot = max(rot, abs(float(Q[0])))
        else:
            pos = max(pos, float(np.linalg.norm(Q)))
    steps = np.abs(np.diff(theta, axis=0))
    bound = np.where(robot.is_revolute, options.revolute_step, options.prismatic_step)
    lim = robot.position_limits
    return {
        "max_position_error_m": pos,
        "max_rotation_error_rad": rot,
        "max_joint_step": float(steps.max()) if steps.size else 0.0,
        "step_violations": int(np.sum(np.any(steps > bound + 1e-12, axis=1))),
        "limit_violations": int(np.sum((theta < lim[:, 0]) | (theta > lim[:, 1]))),
        "path_length_rad": float(np.sum(np.linalg.norm(np.diff(theta, axis=0), axis=1))),
        "min_epsilon": float(
            np.min(np.linalg.svd(robot.task.jacobian(J6, T), compute_uv=False)[:, -1])
        ),
    }


__all__ = ["PathPlan", "PlanOptions", "ik_seeds", "path_metrics", "plan_path"]
