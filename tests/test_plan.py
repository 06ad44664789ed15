"""Path-wise planning (selfmotion.plan): Newton on K = [J; C], the banded DP against a dense
brute force, and the Kazerounian–Wang planar 4R circle."""

from __future__ import annotations

import math

import numpy as np
import pytest

import selfmotion as sm
from selfmotion.kinematics import TaskSpace
from selfmotion.kinematics.builders import translation
from selfmotion.plan import (
    PlanOptions,
    cheapest_path,
    newton_on_manifold,
    plan_path,
    task_residual,
)


def kazerounian_wang_4r() -> sm.Chain:
    """The planar 4R of Kazerounian and Wang: links 7, 7, 4, 1.5; task (yaw, x, y)."""
    ex, ez = np.eye(3)[0], np.eye(3)[2]
    return sm.Chain.from_poe(
        [ez] * 4,
        [0 * ex, 7.0 * ex, 7.0 * ex, 4.0 * ex],
        tool=translation(1.5 * ex),
        position_limits=[[-2 * np.pi, 2 * np.pi]] * 4,
        speed_limits=np.ones(4),
        task=TaskSpace("planar"),
        name="kw4r",
    )


def circle_poses(waypoints: int) -> np.ndarray:
    """The circle of radius 4 about (6, 4) with the hand yaw held at −60°, closed."""
    yaw = math.radians(-60.0)
    c, s = math.cos(yaw), math.sin(yaw)
    out = []
    for a in np.linspace(0.0, 2 * np.pi, waypoints + 1):
        T = np.eye(4)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:2, 3] = [6 + 4 * math.cos(a), 4 + 4 * math.sin(a)]
        out.append(T)
    return np.array(out)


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
    opts = PlanOptions(p_step=0.1, seeds=8)
    plan = plan_path(robot, poses, options=opts)
    print(
        f"4R circle: valid {plan.valid}, cost {plan.cost}, counts {plan.counts}, "
        f"timings {plan.timings_s}, metrics {plan.metrics}"
    )
    assert plan.valid
    assert plan.metrics["max_position_error_m"] < 1e-9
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
    ],
)
def test_bad_planning_input_raises_named_errors(make: object, match: str) -> None:
    """Wrong robots, scenes, poses, starts and options raise InvalidInputError naming them."""
    with pytest.raises(sm.InvalidInputError, match=match):
        make()  # type: ignore[operator]
