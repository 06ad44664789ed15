"""Path-wise planning (selfmotion.plan): Newton on K = [J; C], the banded DP against a dense
brute force, and the Kazerounian–Wang planar 4R circle."""

from __future__ import annotations

import math

import numpy as np
import pytest

import selfmotion as sm
from _kw4r import circle_poses, kazerounian_wang_4r
from selfmotion.plan import (
    PlanOptions,
    cheapest_path,
    newton_on_manifold,
    plan_path,
    task_residual,
)


def _dense_dp(layers, costs, bound, closed):  # type: ignore[no-untyped-def]
    """Brute force: every pair of every layer, every start (independent of the banded DP)."""
    best = math.inf
    starts = range(layers[0].shape[0])
    for s in starts:
        V = np.full(layers[0].shape[0], np.inf)
        V[s] = costs[0][s]
        for w in range(len(layers) - 1):
            d = layers[w + 1][None, :, :] - layers[w][:, None, :]
            E = np.where(np.all(np.abs(d) <= bound, axis=-1), np.sum(d * d, axis=-1), np.inf)
            V = np.min(V[:, None] + E, axis=0) + costs[w + 1]
        if closed:
            match = np.max(np.abs(layers[-1] - layers[0][s]), axis=1) <= 1e-6
            best = min(best, float(np.min(np.where(match, V, np.inf))))
        else:
            best = min(best, float(np.min(V)))
    return best


@pytest.mark.parametrize("closed", [False, True])
def test_banded_dp_finds_the_brute_force_optimum(closed: bool) -> None:
    """On random layers the banded DP's cost equals a dense DP over every pair (the band
    drops only pairs that violate the step bound), and its path's cost adds up to it."""
    rng = np.random.default_rng(4)
    for trial in range(20):
        W, n = 6, 3
        grid = [np.sort(rng.integers(0, 12, size=8)) for _ in range(W)]
        layers = [g[:, None] * 0.1 + rng.normal(scale=0.02, size=(8, n)) for g in grid]
        if closed:
            layers[-1] = layers[0].copy()
            grid[-1] = grid[0].copy()
        costs = [rng.uniform(0, 0.01, size=8) for _ in range(W)]
        bound = np.full(n, 0.25)
        band = math.ceil(np.sum(np.full(n, 1.0) * bound) / 0.1) + 1
        result = cheapest_path(layers, grid, costs, bound, band, 1.0, closed)
        want = _dense_dp(layers, costs, bound, closed)
        if result is None:
            assert want == math.inf
            continue
        assert result.cost == pytest.approx(want, rel=1e-12), trial
        path = np.array([layers[w][result.nodes[w]] for w in range(W)])
        total = sum(costs[w][result.nodes[w]] for w in range(W)) + np.sum(
            np.diff(path, axis=0) ** 2
        )
        assert total == pytest.approx(result.cost, rel=1e-12)
        if closed:
            np.testing.assert_allclose(path[0], path[-1], atol=1e-6)


def test_task_residual_vanishes_at_the_pose_and_moves_with_minus_j() -> None:
    """e(T_goal, T(θ)) = 0 at T_goal = T(θ), and de/dθ = −J there (central differences), for
    spatial, planar and point tasks."""
    rng = np.random.default_rng(2)
    for robot in (sm.models.panda(), kazerounian_wang_4r(), sm.models.prismatic_revolute()):
        theta = robot.random_configurations(1, rng, margin=0.1)[0]
        T0 = robot.fk(theta)
        assert np.max(np.abs(task_residual(robot, T0, T0[None]))) < 1e-14
        J = robot.task_jacobian(theta)
        v = rng.normal(size=robot.n)
        h = 1e-6
        de = (
            task_residual(robot, T0, robot.fk(theta + h * v)[None])[0]
            - task_residual(robot, T0, robot.fk(theta - h * v)[None])[0]
        ) / (2 * h)
        np.testing.assert_allclose(de, -J @ v, atol=1e-7)


def test_newton_solves_pose_and_p_in_a_batch_like_one_at_a_time() -> None:
    """Newton on K = [J; C] lands on T(θ) = T_goal and C(θ − θ_ref) = p (1e-10) for a batch of
    p values, each row equal to the single solve from the same start."""
    robot = sm.models.iiwa14()
    theta_ref = np.array([0.2, 0.6, 0.1, -1.3, 0.2, 0.9, 0.1])
    C = sm.SelfMotionTracker.start(robot, theta_ref).C
    T_goal = robot.fk(theta_ref)
    p = np.linspace(-0.3, 0.3, 7)[:, None]
    starts = np.repeat(theta_ref[None], 7, axis=0)
    batch = newton_on_manifold(robot, T_goal, C, theta_ref, p, starts)
    assert not np.isnan(batch).any()
    np.testing.assert_allclose((batch - theta_ref) @ C.T, p, atol=1e-10)
    for i in range(7):
        assert np.max(np.abs(robot.fk(batch[i]) - T_goal)) < 1e-10
        one = newton_on_manifold(robot, T_goal, C, theta_ref, p[i : i + 1], starts[i : i + 1])
        np.testing.assert_allclose(one[0], batch[i], atol=1e-12)


def test_the_4r_circle_plan_is_valid_closed_and_no_worse_than_any_constant_p_path() -> None:
    """The Kazerounian–Wang circle (72 waypoints): the plan solves every pose (1e-9), keeps
    joint steps within 7°, returns to its start joints (a closed cycle), and its Σ‖Δθ‖² is at
    most that of every constant-p path on one branch that exists."""
    robot = kazerounian_wang_4r()
    poses = circle_poses(72)
    opts = PlanOptions(p_step=0.1, seeds=8, refine=False)
    plan = plan_path(robot, poses, options=opts)
    print(
        f"4R circle: valid {plan.valid}, cost {plan.cost}, counts {plan.counts}, "
        f"timings {plan.timings_s}, metrics {plan.metrics}"
    )
    assert plan.valid
    assert plan.metrics["max_position_error_m"] < 1e-8
    assert plan.metrics["max_joint_step"] <= math.radians(7.0) + 1e-12
    np.testing.assert_allclose(plan.theta[0], plan.theta[-1], atol=1e-6)
    # Independent recomputation of the cost.
    assert plan.cost["motion"] == pytest.approx(float(np.sum(np.diff(plan.theta, axis=0) ** 2)))
    # Constant-p paths: every (grid value, branch) whose nodes exist at every waypoint.
    from selfmotion.plan.manifold import trace_layers
    from selfmotion.plan.planner import ik_seeds

    seeds = ik_seeds(robot, poses[0], 8, np.random.default_rng(0))
    C = sm.SelfMotionTracker.start(robot, seeds[0]).C
    grid = np.arange(opts.p_min, opts.p_max + 0.05, 0.1)
    layers = trace_layers(robot, poses, seeds, grid, C, seeds[0])
    constant = []
    for j in range(grid.size):
        for b in range(layers.theta.shape[2]):
            path = layers.theta[:, j, b]
            if not np.isnan(path).any() and np.max(np.abs(np.diff(path, axis=0))) <= math.radians(
                7
            ):
                if np.max(np.abs(path[0] - path[-1])) < 1e-6:
                    constant.append(float(np.sum(np.diff(path, axis=0) ** 2)))
    print(f"{len(constant)} closed constant-p paths; best {min(constant) if constant else None}")
    assert constant, "the circle admits closed constant-p paths"
    assert plan.cost["total"] <= min(constant) + 1e-12


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: plan_path(sm.models.planar3r(), circle_poses(4)), "k = 1"),
        (lambda: plan_path(kazerounian_wang_4r(), circle_poses(4), scene=object()), "scene"),
        (lambda: plan_path(kazerounian_wang_4r(), np.eye(4)[None]), "poses"),
        (
            lambda: plan_path(kazerounian_wang_4r(), circle_poses(4), theta_start=np.zeros(4)),
            "theta_start",
        ),
        (lambda: plan_path("kw4r", circle_poses(4)), "robot"),  # type: ignore[arg-type]
        (lambda: PlanOptions(p_step=0.0), "p_step"),
        (lambda: PlanOptions(p_min=1.0, p_max=0.0), "p_max"),
        (lambda: PlanOptions(p_step=1e-9), "grid"),
        (lambda: PlanOptions(refine="yes"), "refine"),  # type: ignore[arg-type]
        (lambda: PlanOptions(reseed=1), "reseed"),  # type: ignore[arg-type]
        (lambda: PlanOptions(turn_folds="no"), "turn_folds"),  # type: ignore[arg-type]
        (lambda: PlanOptions(reseed_loss=1.5), "reseed_loss"),
        (lambda: PlanOptions(safety_margin=-0.1), "safety_margin"),
        (lambda: PlanOptions(clearance_length=0.0), "clearance_length"),
        (lambda: plan_path(kazerounian_wang_4r(), circle_poses(4), body=object()), "body"),
        (
            lambda: plan_path(
                kazerounian_wang_4r(),
                circle_poses(4),
                node_cost=lambda X: np.zeros(3),
                options=PlanOptions(p_step=0.5, seeds=2),
            ),
            "node_cost",
        ),
        (
            lambda: plan_path(
                kazerounian_wang_4r(), circle_poses(72)[:5], options=PlanOptions(seeds=2)
            ).timed([1.0, 1.0], 1.0),
            "speed_limits",
        ),
        (
            lambda: plan_path(
                kazerounian_wang_4r(), circle_poses(72)[:5], options=PlanOptions(seeds=2)
            ).timed(1.0, -1.0),
            "acceleration_limits",
        ),
    ],
)
def test_bad_planning_input_raises_named_errors(make: object, match: str) -> None:
    """Wrong robots, scenes, bodies, node costs, poses, starts, options and timing limits raise
    InvalidInputError naming them."""
    with pytest.raises(sm.InvalidInputError, match=match):
        make()  # type: ignore[operator]


def _centre_term(X: np.ndarray) -> np.ndarray:
    """0.9 exp(−d² / 2), d the distance from the circle's centre to the 4R's link segments."""
    from _kw4r import PlanarLinks

    p0, p1 = PlanarLinks(kazerounian_wang_4r()).capsule_axes(X)
    c = np.array([6.0, 4.0, 0.0])
    d = p1 - p0
    t = np.clip(np.einsum("bci,bci->bc", c - p0, d) / np.einsum("bci,bci->bc", d, d), 0, 1)
    dist = np.linalg.norm(p0 + t[..., None] * d - c, axis=-1).min(axis=1)
    return np.asarray(0.9 * np.exp(-(dist**2) / 2.0))


@pytest.mark.parametrize(
    ("motion_weight", "term", "coarse", "fine"),
    [
        pytest.param(1.0, None, 0.1, 0.025, marks=pytest.mark.slow),
        pytest.param(0.1, _centre_term, 0.05, 0.025, marks=pytest.mark.slow),
    ],
    ids=["motion", "motion+obstacle"],
)
def test_refined_4r_circle_is_within_one_percent_of_a_finer_grid_optimum(
    motion_weight: float, term: object, coarse: float, fine: float
) -> None:
    """The refined plan on a coarse p grid (72 waypoints) costs at most 1 % more than the exact
    DP optimum on a grid 2–4× finer (and less than its own DP), stays valid and closed, and is
    a local minimum: moving p by 10⁻³ at any single waypoint (re-projected onto its pose)
    saves less than 10⁻⁶ of the cost, unless the move breaks a step bound."""
    robot = kazerounian_wang_4r()
    poses = circle_poses(72)
    plan = plan_path(
        robot,
        poses,
        options=PlanOptions(p_step=coarse, seeds=8, motion_weight=motion_weight),
        node_cost=term,  # type: ignore[arg-type]
    )
    fine_plan = plan_path(
        robot,
        poses,
        options=PlanOptions(p_step=fine, seeds=8, motion_weight=motion_weight, refine=False),
        node_cost=term,  # type: ignore[arg-type]
    )
    best = fine_plan.cost["total"]
    print(
        f"refined {plan.cost['total']:.6f} (DP {plan.cost['dp_total']:.6f}), fine grid "
        f"{best:.6f}: gap {100 * (plan.cost['total'] / best - 1):+.3f} %; counts {plan.counts}"
    )
    assert plan.valid and fine_plan.valid
    assert plan.cost["total"] <= 1.01 * best
    assert plan.cost["total"] < plan.cost["dp_total"]
    np.testing.assert_allclose(plan.theta[-1], plan.theta[0], atol=1e-12)
    assert plan.metrics["max_position_error_m"] < 1e-9

    def total(theta: np.ndarray) -> float:
        value = motion_weight * float(np.sum(np.diff(theta, axis=0) ** 2))
        return value + (0.0 if term is None else float(np.sum(term(theta[:-1]))))  # type: ignore[operator]

    assert total(plan.theta) == pytest.approx(plan.cost["total"], rel=1e-12)
    C = sm.SelfMotionTracker.start(robot, plan.theta[0]).C
    rng = np.random.default_rng(3)
    checked = 0
    for w in rng.choice(np.arange(1, 72), size=6, replace=False):
        for dp in (-1e-3, 1e-3):
            moved = plan.theta.copy()
            p_w = (plan.theta[w] - plan.theta[0]) @ C.T + dp
            node = newton_on_manifold(robot, poses[w], C, plan.theta[0], p_w[None], moved[w][None])
            moved[w] = node[0]
            if np.max(np.abs(np.diff(moved, axis=0))) > math.radians(7.0):
                continue
            checked += 1
            assert total(moved) >= plan.cost["total"] * (1 - 1e-6)
    print(f"{checked} feasible single-waypoint moves, none cheaper")
    assert checked >= 4


# ------------------------------------------------------------------------ reconfigurations
def _radial_poses(radii: np.ndarray) -> np.ndarray:
    """4R hand poses with yaw −60° and the wrist (joint 4) at distance r along (1, 1)/√2: the
    sub-chain 7, 7, 4 reaches it with the elbow up or down, two disjoint self-motion manifolds
    for r < 10 = 7 + 7 − 4, one for 10 < r < 18 (the halves meet where links 1, 2 are
    straight)."""
    yaw = math.radians(-60.0)
    c, s = math.cos(yaw), math.sin(yaw)
    out = []
    for r in radii:
        T = np.eye(4)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:2, 3] = r * np.array([1.0, 1.0]) / math.sqrt(2.0) + 1.5 * np.array([c, s])
        out.append(T)
    return np.array(out)


def _elbow_up_start(robot: sm.Chain, pose: np.ndarray) -> np.ndarray:
    from selfmotion.plan import ik_seeds

    seeds = ik_seeds(robot, pose, 200, np.random.default_rng(1))
    up = seeds[(seeds[:, 1] > 0.3) & (seeds[:, 1] < 3.0)]
    return np.asarray(up[np.argmin(np.max(np.abs(up), axis=1))])


def _elbow_down_cost(X: np.ndarray) -> np.ndarray:
    """1 with the elbow up (sin θ2 > 0), 0 down, a smooth step 0.1 wide."""
    return np.asarray(0.5 * (1.0 + np.tanh(np.sin(X[:, 1]) / 0.1)))


@pytest.mark.slow
def test_a_branch_change_at_a_fold_is_flagged_with_joints_continuous() -> None:
    """The 4R's wrist goes out to r = 11 and back, the elbow up at the start, a node cost
    favouring elbow down: past r = 10 the elbow-up and elbow-down halves are one manifold,
    and the cheapest path moves along it to where links 1, 2 are straight, a fold of p where
    the traced branch ends; with fold turning it goes on along the far sheet.  That change
    of branch is in ``reconfigurations`` (the waypoint index), the joints move within the
    7° bound there, at the first |C t| (t the self-motion tangent) is under half its median
    (near a fold, where it vanishes), and the plan costs less than the one without the far sheet,
    which never changes branch (it stays elbow up)."""
    robot = kazerounian_wang_4r()
    poses = _radial_poses(
        np.concatenate([np.linspace(9.0, 11.0, 30), np.linspace(11.0, 9.0, 30)[1:]])
    )
    start = _elbow_up_start(robot, poses[0])
    base = dict(p_step=0.05, seeds=8, refine=False)
    plans = {
        turn: plan_path(
            robot,
            poses,
            theta_start=start,
            options=PlanOptions(turn_folds=turn, **base),  # type: ignore[arg-type]
            node_cost=_elbow_down_cost,
        )
        for turn in (False, True)
    }
    for turn, plan in plans.items():
        print(
            f"turn_folds {turn}: cost {plan.cost['total']:.4f}, reconfigurations "
            f"{plan.reconfigurations}, branches {plan.branch.tolist()}, counts {plan.counts}"
        )
        print(f"  p {np.round(plan.p[:, 0], 2).tolist()}")
        assert plan.valid
        changes = tuple(int(w) for w in np.flatnonzero(np.diff(plan.branch)) + 1)
        assert plan.reconfigurations == changes
    assert plans[False].reconfigurations == ()
    plan = plans[True]
    assert plan.reconfigurations
    assert plan.cost["total"] < plans[False].cost["total"] - 0.1
    # |C t| (t the unit self-motion tangent, null vector of J) vanishes at a fold of p.
    C = sm.SelfMotionTracker.start(robot, start).C
    tangent = np.array([np.linalg.svd(robot.task_jacobian(th))[2][-1] for th in plan.theta])
    slope = np.abs(tangent @ C[0])
    print(f"  |C t| along the path: median {np.median(slope):.3f}")
    for w in plan.reconfigurations:
        step = float(np.max(np.abs(plan.theta[w] - plan.theta[w - 1])))
        print(
            f"  waypoint {w}: branch {plan.branch[w - 1]} -> {plan.branch[w]}, step {step:.4f} "
            f"rad, |C t| {slope[w - 1]:.3f} -> {slope[w]:.3f}"
        )
        assert plan.branch[w] != plan.branch[w - 1]
        assert step <= math.radians(7.0) + 1e-12
    # The first change is where the sheets meet: near a fold of p.
    w = plan.reconfigurations[0]
    assert min(slope[w - 1], slope[w]) < 0.5 * np.median(slope)


@pytest.mark.slow
def test_a_discontinuous_branch_change_is_refused() -> None:
    """At r = 9 the elbow-up and elbow-down manifolds are disjoint: from an elbow-up start,
    with a node cost favouring elbow down (100 × the step), the plan within the 7° step bound
    stays elbow up (no reconfiguration); with the bound raised to π the same search jumps to
    elbow down at the first step, flagged as a reconfiguration at waypoint 1 with a joint
    step > 7°."""
    robot = kazerounian_wang_4r()
    poses = _radial_poses(np.linspace(9.0, 9.1, 5))
    start = _elbow_up_start(robot, poses[0])
    bounded = plan_path(
        robot,
        poses,
        theta_start=start,
        options=PlanOptions(p_step=0.1, seeds=8, refine=False),
        node_cost=lambda X: 100.0 * _elbow_down_cost(X),
    )
    jumping = plan_path(
        robot,
        poses,
        theta_start=start,
        options=PlanOptions(p_step=0.1, seeds=8, refine=False, revolute_step=math.pi),
        node_cost=lambda X: 100.0 * _elbow_down_cost(X),
    )
    jump = float(np.max(np.abs(jumping.theta[1] - jumping.theta[0])))
    print(
        f"7 deg bound: elbow sin {np.round(np.sin(bounded.theta[:, 1]), 2).tolist()}, "
        f"reconfigurations {bounded.reconfigurations}; pi bound: reconfigurations "
        f"{jumping.reconfigurations}, first step {jump:.3f} rad"
    )
    assert bounded.valid
    assert np.all(np.sin(bounded.theta[:, 1]) > 0.3)
    assert bounded.reconfigurations == ()
    assert bounded.metrics["max_joint_step"] <= math.radians(7.0) + 1e-12
    assert np.all(np.sin(jumping.theta[1:, 1]) < 0.0)
    assert jumping.reconfigurations[:1] == (1,)
    assert jump > math.radians(7.0)


@pytest.mark.slow
def test_branches_seeded_along_the_path_find_what_one_seed_misses() -> None:
    """The 4R circle from a single IK seed: without re-seeding the plan has that one branch;
    with it, where a layer loses more than 10 % of its nodes new branches are seeded (IK from
    random starts and from the lost nodes) and traced back and on, and the plan is valid,
    closed and at least as cheap as the one from 8 seeds at the start (printed)."""
    robot = kazerounian_wang_4r()
    poses = circle_poses(72)
    plans = {
        rs: plan_path(
            robot,
            poses,
            options=PlanOptions(
                p_step=0.1, seeds=1, seed=3, refine=False, reseed=rs, reseed_loss=0.1
            ),
        )
        for rs in (False, True)
    }
    eight = plan_path(robot, poses, options=PlanOptions(p_step=0.1, seeds=8, refine=False))
    for rs, plan in plans.items():
        print(
            f"one seed, reseed {rs}: cost {plan.cost['total']:.6f}, counts {plan.counts}, "
            f"reconfigurations {plan.reconfigurations}"
        )
    print(f"8 seeds: cost {eight.cost['total']:.6f}, branches {eight.counts['branches']}")
    assert plans[False].counts["branches"] == 1
    plan = plans[True]
    assert plan.valid
    assert plan.counts["reseeded_waypoints"] >= 1 and plan.counts["branches"] > 1
    np.testing.assert_allclose(plan.theta[0], plan.theta[-1], atol=1e-6)
    assert plan.cost["total"] <= eight.cost["total"] + 1e-12
    assert plan.cost["total"] < plans[False].cost["total"] - 0.05
