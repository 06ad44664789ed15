"""Global, path-wise choice of the self-motion coordinate p along a Cartesian path.

The paper's stated aim (Introduction, Conclusions; Burdick): with p defined for every posture,
choose p(t) along a whole path so that an objective over the path is best — globally.
:func:`plan_path` does it in four steps:

1. **Nodes** (:mod:`.manifold`): one anchor C = B(θ_ref) for the whole path (Eqs. 26–28), so
   p = C (θ − θ_ref) is one coordinate along it (k of them: a line of p values for k = 1, a
   grid for k = 2); for every waypoint, the solutions on the grid, found by Newton on
   K = [J; C] (Eq. 20) and continuation along p and along the path, from several IK seeds
   (branches: disjoint self-motion manifolds, and the sheets of one between folds of p).
   Where a layer loses its nodes (a branch ends near a singular pose, a fold, a limit), new
   branches are seeded at that waypoint by IK from random starts and from the lost nodes,
   and traced back and on along the path (:class:`~.manifold.Reseeding`); a node belongs to
   one branch only.  With a body, nodes whose smallest distance to the scene or to itself is
   at most the safety margin are dropped.
2. **Search** (:mod:`.search`): a banded dynamic program over the layers with edges only where
   every joint step is within its bound, minimising λ Σ ‖Δθ‖² + Σ c(θ) with the node terms of
   :mod:`.costs` (joint-limit margin, ε, clearance).  With a body, the edges of the cheapest
   path are checked for collision (:mod:`.edges`, straight joint interpolation); colliding
   ones are removed and the DP is run again until the path is free (lazy edge evaluation:
   only edges on candidate paths are collision-checked).  Branch changes happen only along
   edges, i.e. where every joint moves within its step bound (continuously); each is reported
   in ``reconfigurations`` (the waypoint where the new branch starts).  A closed path
   (first pose = last) returns to its start node.
3. **Refinement** (:mod:`.refine`): damped Gauss–Newton on the continuous p_w of the same
   objective, with every node projected back onto its pose by Newton on K (the controller's
   own step at fixed p, to 1e-11), accepted only while the steps, limits and edges stay valid.
4. **Result**: :class:`PathPlan` reports the cost per term and the metrics recomputed from
   forward kinematics and the body's distances.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from .._validate import FloatArray, as_finite_array, check_integer, check_number
from ..coordinates import SelfMotionTracker
from ..errors import InvalidInputError
from ..kinematics import Chain
from ..lie import check_pose
from .costs import CollisionBody, clearance, node_terms
from .edges import edges_free
from .manifold import Layers, Reseeding, ik_seeds, product_grid, trace_layers
from .refine import refine_path
from .search import SearchResult, cheapest_path
from .timed import TimedPlan

#: Relative pose difference below which the last waypoint closes the path onto the first.
CLOSED_TOLERANCE = 1e-9


@dataclass(frozen=True)
class PlanOptions:
    """Options of :func:`plan_path` (units in brackets).

    p_step: [rad] spacing of the p grid (each of the k coordinates); p_min, p_max: [rad] the
    grid's range; seeds: [-] random IK seeds at the first pose (more finds more branches);
    seed: RNG seed; revolute_step: [rad] largest revolute joint step between waypoints (7°);
    prismatic_step: [m] largest prismatic joint step (2 cm); motion_weight, limit_weight,
    singular_weight, clearance_weight: [-] the weights λ, w_limit, w_singular, w_clearance of
    :mod:`.costs`; epsilon_floor: [-] ε below which the singularity term saturates;
    clearance_length: [m] ℓ of the clearance term; safety_margin: [m] smallest distance a node
    or edge sample may have; edge_max_move: [m] largest capsule point motion between two edge
    samples (besides the capsule's radius); refine: run the continuous refinement;
    refine_iterations: [-] its most Gauss–Newton steps; collision_rounds: [-] most DP reruns
    while removing colliding edges; reseed: seed new branches along the path where a branch
    ends or more than reseed_loss [-] of a layer's nodes find no continuation
    (:class:`~selfmotion.plan.manifold.Reseeding`, ``seeds`` IK solutions from random starts
    and from the lost nodes); turn_folds: also seed, at every waypoint, the far side of each
    fold of p where a branch ends (:func:`~selfmotion.plan.manifold.fold_turns`; needs
    reseed).
    """

    p_step: float = 0.1
    p_min: float = -math.pi
    p_max: float = math.pi
    seeds: int = 12
    seed: int = 0
    revolute_step: float = math.radians(7.0)
    prismatic_step: float = 0.02
    motion_weight: float = 1.0
    limit_weight: float = 0.0
    singular_weight: float = 0.0
    clearance_weight: float = 0.0
    epsilon_floor: float = 1e-3
    clearance_length: float = 0.05
    safety_margin: float = 0.001
    edge_max_move: float = 0.01
    refine: bool = True
    refine_iterations: int = 100
    collision_rounds: int = 200
    reseed: bool = True
    reseed_loss: float = 0.25
    turn_folds: bool = False

    def __post_init__(self) -> None:
        check_number(self.p_step, "p_step", low=0.0, low_open=True)
        check_number(self.p_min, "p_min")
        check_number(self.p_max, "p_max", low=self.p_min, low_open=True)
        check_integer(self.seeds, "seeds", low=1, high=10_000)
        check_integer(self.seed, "seed", low=0)
        for name in (
            "revolute_step",
            "prismatic_step",
            "epsilon_floor",
            "clearance_length",
            "edge_max_move",
        ):
            check_number(getattr(self, name), name, low=0.0, low_open=True)
        for name in ("motion_weight", "limit_weight", "singular_weight", "clearance_weight"):
            check_number(getattr(self, name), name, low=0.0)
        check_number(self.safety_margin, "safety_margin", low=0.0)
        check_integer(self.refine_iterations, "refine_iterations", low=0, high=10_000)
        check_integer(self.collision_rounds, "collision_rounds", low=1, high=100_000)
        for name in ("refine", "reseed", "turn_folds"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidInputError(f"{name}: expected a bool, got {getattr(self, name)!r}")
        check_number(self.reseed_loss, "reseed_loss", low=0.0, high=1.0)
        if (self.p_max - self.p_min) / self.p_step > 100_000:
            raise InvalidInputError("p grid: more than 100000 values; raise p_step")


@dataclass(frozen=True, eq=False)
class PathPlan:
    """A planned joint path: ``theta`` (N, n), ``p`` (N, k), ``branch`` (N,), the waypoints
    where the branch changes (``reconfigurations``), the ``cost`` per term (and "total"),
    ``metrics`` (recomputed from forward kinematics and the body), ``valid``, stage
    ``timings_s`` and graph ``counts``."""

    theta: FloatArray
    p: FloatArray
    branch: np.ndarray
    reconfigurations: tuple[int, ...]
    cost: dict[str, float]
    metrics: dict[str, float]
    valid: bool
    timings_s: dict[str, float] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    robot: Chain | None = field(default=None, repr=False)

    def timed(self, speed_limits: ArrayLike, acceleration_limits: ArrayLike) -> TimedPlan:
        """The path in time, fastest within joint speed [rad/s or m/s] and acceleration
        [rad/s² or m/s²] limits (each (n,) or one value), by TOPP-RA (:mod:`.timed`; needs
        the ``toppra`` extra): a :class:`~selfmotion.paths.Trajectory` for
        :func:`selfmotion.tracking.track`."""
        if self.robot is None or self.theta.shape[0] < 2:
            raise InvalidInputError("timed: this plan has no joint path to time")
        return TimedPlan(self.robot, self.theta, speed_limits, acceleration_limits)


def _poses(poses: ArrayLike) -> FloatArray:
    arr = as_finite_array(poses, "poses")
    if arr.ndim != 3 or arr.shape[1:] != (4, 4) or arr.shape[0] < 2:
        raise InvalidInputError(f"poses: expected (N >= 2, 4, 4), got shape {arr.shape}")
    for i in range(arr.shape[0]):
        check_pose(arr[i], f"poses[{i}]")
    return arr


def _terms(
    robot: Chain,
    X: FloatArray,
    opts: PlanOptions,
    body: CollisionBody | None,
    scene: Any,
    distance: FloatArray | None = None,
    extra: Callable[[FloatArray], ArrayLike] | None = None,
) -> dict[str, FloatArray]:
    terms = node_terms(
        robot,
        X,
        limit_weight=opts.limit_weight,
        singular_weight=opts.singular_weight,
        epsilon_floor=opts.epsilon_floor,
        clearance_weight=opts.clearance_weight,
        clearance_length=opts.clearance_length,
        body=body,
        scene=scene,
        distance=distance,
    )
    if extra is not None:
        terms["extra"] = _extra(extra, X)
    return terms


def _extra(extra: Callable[[FloatArray], ArrayLike], X: FloatArray) -> FloatArray:
    value = np.asarray(extra(X), dtype=np.float64)
    if value.shape != (X.shape[0],) or not np.all(np.isfinite(value)):
        raise InvalidInputError(
            f"node_cost: expected finite costs of shape ({X.shape[0]},), got {value.shape}"
        )
    return value


def _node_cost(
    robot: Chain,
    X: FloatArray,
    opts: PlanOptions,
    body: CollisionBody | None,
    scene: Any,
    extra: Callable[[FloatArray], ArrayLike] | None,
) -> FloatArray:
    terms = _terms(robot, X, opts, body, scene, extra=extra)
    return np.asarray(sum(terms.values()), dtype=np.float64)


def _check_scene_body(scene: object | None, body: object | None) -> None:
    if body is not None and not (
        hasattr(body, "distances") and hasattr(body, "capsule_axes") and hasattr(body, "radius")
    ):
        raise InvalidInputError(
            f"body: expected a RobotBody (distances, capsule_axes, radius), got "
            f"{type(body).__name__}"
        )
    if scene is not None:
        if body is None:
            raise InvalidInputError("scene: a scene needs a body (RobotBody) to check against")
        if not hasattr(scene, "capsule_distances"):
            raise InvalidInputError(
                f"scene: expected a selfmotion.collision.Scene, got {type(scene).__name__}"
            )


def _grid(opts: PlanOptions, k: int, centred: bool) -> tuple[FloatArray, np.ndarray]:
    axis = np.arange(opts.p_min, opts.p_max + 0.5 * opts.p_step, opts.p_step)
    if centred:
        axis = axis - axis[np.argmin(np.abs(axis))]  # 0 (the start's p) on the grid
    return product_grid([axis] * k)


def plan_path(
    robot: Chain,
    poses: ArrayLike,
    *,
    scene: object | None = None,
    body: object | None = None,
    theta_start: ArrayLike | None = None,
    options: PlanOptions | None = None,
    node_cost: Callable[[FloatArray], ArrayLike] | None = None,
) -> PathPlan:
    """Choose θ (and so p) at every waypoint of ``poses`` (N, 4, 4) in the base frame
    (module docstring).

    ``body`` (a :class:`selfmotion.collision.body.RobotBody`) gives the clearance term and the
    collision checks of nodes and edges, against ``scene`` (a
    :class:`selfmotion.collision.Scene`) and against itself.  ``theta_start``, if given, must
    solve the first pose; the plan then starts there and C is anchored at it.  ``node_cost``,
    if given, adds a caller's term: joints (M, n) → finite costs (M,) (reported as "extra").
    Raises
    :class:`InvalidInputError` for bad input; a path with no solution within the step bounds
    returns a plan with ``valid = False`` and empty joints.
    """
    opts = options or PlanOptions()
    if not isinstance(robot, Chain):
        raise InvalidInputError(f"robot: expected a Chain, got {type(robot).__name__}")
    _check_scene_body(scene, body)
    bod = cast("CollisionBody | None", body)
    k0 = robot.n - robot.m
    if k0 not in (1, 2):
        raise InvalidInputError(
            f"{robot.name!r}: this planner handles k = 1 or 2 self-motion coordinates, "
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
    p_grid, grid_index = _grid(opts, k0, theta_start is not None)
    reseed = (
        Reseeding(opts.seeds, opts.reseed_loss, opts.seed + 1, opts.turn_folds)
        if opts.reseed
        else None
    )
    layers = trace_layers(robot, P, seeds, p_grid, C, theta_ref, grid_index, reseed=reseed)
    timings["nodes"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    closed = bool(np.max(np.abs(P[0] - P[-1])) < CLOSED_TOLERANCE)
    graph = _graph(robot, layers, opts, bod, scene, theta_start is not None, node_cost)
    timings["node_costs"] = time.perf_counter() - t2
    t3 = time.perf_counter()
    result, edge_checks = _search(robot, graph, layers, opts, bod, scene, closed)
    timings["search"] = time.perf_counter() - t3
    counts = {
        "nodes": int(layers.valid.sum()),
        "nodes_in_collision": graph.dropped,
        "branches": int(layers.theta.shape[2]),
        "reseeded_waypoints": len(layers.reseeded),
        "edge_evaluations": 0 if result is None else result.edge_evaluations,
        "edge_collision_checks": edge_checks,
    }
    if result is None:
        empty = np.zeros((0, robot.n))
        return PathPlan(
            empty, np.zeros((0, k0)), np.zeros(0, int), (), {}, {}, False, timings, counts
        )
    W = P.shape[0]
    theta = np.array([graph.X[w][result.nodes[w]] for w in range(W)])
    branch = np.array([int(graph.index[w][result.nodes[w], 1]) for w in range(W)])
    t4 = time.perf_counter()
    counts["refine_iterations"] = 0
    if opts.refine and opts.refine_iterations > 0:
        bound = _bound(robot, opts)

        def accept(th: FloatArray) -> bool:
            if bod is None:
                return True
            d = clearance(bod, scene, th)
            if np.any(d <= opts.safety_margin):
                return False
            return bool(
                np.all(
                    edges_free(bod, scene, th[:-1], th[1:], opts.safety_margin, opts.edge_max_move)
                )
            )

        ref = refine_path(
            robot,
            P,
            theta,
            C,
            theta_ref,
            lambda X: _node_cost(robot, X, opts, bod, scene, node_cost),
            opts.motion_weight,
            bound,
            closed=closed,
            fixed_start=theta_start is not None,
            accept=accept,
            iterations=opts.refine_iterations,
        )
        theta = ref.theta
        counts["refine_iterations"] = ref.iterations
        counts["refine_trials"] = ref.trials
    timings["refine"] = time.perf_counter() - t4
    p = (theta - theta_ref) @ C.T
    metrics = path_metrics(robot, P, theta, opts, bod, scene)
    terms = _terms(robot, theta[:-1] if closed else theta, opts, bod, scene, extra=node_cost)
    cost = {name: float(np.sum(v)) for name, v in terms.items() if name != "none"}
    cost["motion"] = opts.motion_weight * float(np.sum(np.diff(theta, axis=0) ** 2))
    cost["total"] = float(sum(cost.values()))
    cost["dp_total"] = result.cost
    reconf = tuple(int(w) for w in np.flatnonzero(np.diff(branch) != 0) + 1)
    valid = (
        metrics["max_position_error_m"] <= 1e-4
        and metrics["max_rotation_error_rad"] <= math.radians(0.1)
        and metrics["limit_violations"] == 0
        and metrics["step_violations"] == 0
        and metrics["environment_collisions"] == 0
        and metrics["self_collisions"] == 0
    )
    timings["total"] = time.perf_counter() - t0
    return PathPlan(theta, p, branch, reconf, cost, metrics, bool(valid), timings, counts, robot)


def _bound(robot: Chain, opts: PlanOptions) -> FloatArray:
    return np.asarray(
        np.where(robot.is_revolute, opts.revolute_step, opts.prismatic_step), dtype=np.float64
    )


@dataclass(frozen=True, eq=False)
class _Graph:
    """The nodes of each layer (flattened): joints, (grid point, branch), costs, distances."""

    X: list[FloatArray]
    index: list[np.ndarray]
    cost: list[FloatArray]
    dropped: int


def _graph(
    robot: Chain,
    layers: Layers,
    opts: PlanOptions,
    body: CollisionBody | None,
    scene: Any,
    fixed_start: bool,
    extra: Callable[[FloatArray], ArrayLike] | None,
) -> _Graph:
    W = layers.theta.shape[0]
    valid = layers.valid
    X_all: list[FloatArray] = []
    index: list[np.ndarray] = []
    sizes = []
    for w in range(W):
        jb = np.argwhere(valid[w])
        X = layers.theta[w][valid[w]]
        if fixed_start and w == 0:
            keep = np.max(np.abs(X - layers.theta_ref), axis=1) < 1e-9
            X, jb = X[keep], jb[keep]
        X_all.append(X)
        index.append(jb)
        sizes.append(X.shape[0])
    stacked = np.concatenate(X_all, axis=0)
    dist = clearance(body, scene, stacked) if body is not None else None
    costs = _terms(robot, stacked, opts, body, scene, dist, extra)
    total = np.asarray(sum(costs.values()), dtype=np.float64)
    if dist is not None:
        total = np.where(dist > opts.safety_margin, total, np.inf)
    dropped = 0 if dist is None else int(np.sum(dist <= opts.safety_margin))
    splits = np.cumsum(sizes)[:-1]
    cost_list = list(np.split(total, splits))
    # Nodes in collision are removed from their layers.
    for w in range(W):
        ok = np.isfinite(cost_list[w])
        X_all[w], index[w], cost_list[w] = X_all[w][ok], index[w][ok], cost_list[w][ok]
    return _Graph(X_all, index, cost_list, dropped)


def _search(
    robot: Chain,
    graph: _Graph,
    layers: Layers,
    opts: PlanOptions,
    body: CollisionBody | None,
    scene: Any,
    closed: bool,
) -> tuple[SearchResult | None, int]:
    """The DP (:func:`cheapest_path`), rerun with the colliding edges of its path removed until
    the path is free (module docstring, step 2); returns it and the edges collision-checked."""
    W = len(graph.X)
    if any(X.shape[0] == 0 for X in graph.X):
        return None, 0
    bound = _bound(robot, opts)
    band = np.ceil(np.abs(layers.C) @ bound / opts.p_step).astype(int) + 1
    grid_index = [layers.grid_index[jb[:, 0]] for jb in graph.index]
    blocked: list[np.ndarray] = [np.zeros(0, dtype=np.int64) for _ in range(W - 1)]
    known_free: list[set[int]] = [set() for _ in range(W - 1)]
    checks = 0
    evaluations = 0
    for _ in range(opts.collision_rounds):
        result = cheapest_path(
            graph.X,
            grid_index,
            graph.cost,
            bound,
            band,
            opts.motion_weight,
            closed,
            blocked=blocked,
            grid_spacing=opts.p_step / float(np.linalg.norm(layers.C, 2)),
        )
        if result is None:
            return None, checks
        evaluations = max(evaluations, result.edge_evaluations)
        if body is None:
            return result, checks
        nodes = result.nodes
        keys = [int(nodes[w]) * graph.X[w + 1].shape[0] + int(nodes[w + 1]) for w in range(W - 1)]
        todo = [w for w in range(W - 1) if keys[w] not in known_free[w]]
        if not todo:
            return SearchResult(result.nodes, result.cost, evaluations), checks
        Xa = np.array([graph.X[w][nodes[w]] for w in todo])
        Xb = np.array([graph.X[w + 1][nodes[w + 1]] for w in todo])
        free = edges_free(body, scene, Xa, Xb, opts.safety_margin, opts.edge_max_move)
        checks += len(todo)
        for w, ok in zip(todo, free, strict=True):
            if ok:
                known_free[w].add(keys[w])
            else:
                blocked[w] = np.append(blocked[w], keys[w])
        if free.all():
            return SearchResult(result.nodes, result.cost, evaluations), checks
    return None, checks


def path_metrics(
    robot: Chain,
    poses: FloatArray,
    theta: FloatArray,
    options: PlanOptions,
    body: CollisionBody | None = None,
    scene: Any = None,
) -> dict[str, float]:
    """Max position [m] / rotation [rad] error of θ against the poses (forward kinematics),
    max joint step, limit and step-bound violations, joint path length Σ‖Δθ‖ [rad], min ε,
    and with a body the smallest environment / self distance [m] and the waypoints in
    collision."""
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
    bound = _bound(robot, options)
    lim = robot.position_limits
    env = np.full(theta.shape[0], np.inf)
    own = np.full(theta.shape[0], np.inf)
    if body is not None:
        d = body.distances(theta, scene)
        env, own = np.asarray(d.environment), np.asarray(d.self_collision)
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
        "min_environment_distance_m": float(np.min(env)),
        "min_self_distance_m": float(np.min(own)),
        "environment_collisions": int(np.sum(env <= 0.0)),
        "self_collisions": int(np.sum(own <= 0.0)),
    }


__all__ = ["PathPlan", "PlanOptions", "ik_seeds", "path_metrics", "plan_path"]
