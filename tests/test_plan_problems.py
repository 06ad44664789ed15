"""The planner on the shared TORM / CppFlow problems (/work/shared/benchmarks/paths): every plan
is checked by :func:`selfmotion.plan.check_path_validity` — code independent of the planner's
own metrics (Pinocchio FK on the URDF for the hand pose when pin is installed; the body's exact
distances, cross-checked against coal in tests/test_body.py) — under the benchmark's
thresholds (hand ≤ 0.1 mm and ≤ 0.1°, joint steps ≤ 7° / 2 cm, limits, no environment or self
collision).  The edges between waypoints (straight joint interpolation) are checked here too,
sampled at 1/4 of the capsules' radius per RobotBody.sweep_bound.  The full problems take tens
of seconds on a busy machine (slow); their 25-waypoint ``_mini`` versions run by default."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from selfmotion.plan import PlanOptions, check_path_validity, load_problem, plan_path

pytest.importorskip("yaml", reason="pyyaml (extra 'plan') is not installed")
ROOT = Path("/work/shared/benchmarks/paths")
pytestmark = pytest.mark.skipif(not ROOT.exists(), reason="benchmark problems not present")
OPTIONS = PlanOptions(p_step=0.1, seeds=12)


def _edge_distances(problem, theta: np.ndarray) -> float:  # type: ignore[no-untyped-def]
    """The smallest distance over samples of every edge (every r/4 of capsule motion)."""
    body = problem.body
    bound = body.sweep_bound(theta[:-1], theta[1:])  # (E, C)
    samples = int(np.ceil(np.max(4.0 * bound / np.maximum(body.radius, 1e-3)))) + 1
    s = np.linspace(0.0, 1.0, samples)
    X = theta[:-1, None, :] + s[None, :, None] * (theta[1:] - theta[:-1])[:, None, :]
    d = body.distances(X.reshape(-1, theta.shape[1]), problem.scene)
    return float(min(np.min(d.environment), np.min(d.self_collision)))


@pytest.mark.parametrize(
    "name",
    [
        "panda__1cube_mini",
        "fetch_arm__hello_mini",
        pytest.param("panda__1cube", marks=pytest.mark.slow),
        pytest.param("fetch_arm__hello", marks=pytest.mark.slow),
    ],
)
def test_shared_problem_plans_valid_under_the_benchmark_thresholds(name: str) -> None:
    """plan_path (given only the robot, poses, scene and body) returns a path the independent
    checker accepts, with collision-free edges, and the planner's own verdict agrees."""
    problem = load_problem(ROOT / "problems" / f"{name}.yaml")
    plan = plan_path(
        problem.robot, problem.poses, scene=problem.scene, body=problem.body, options=OPTIONS
    )
    stages = ", ".join(f"{k} {v:.2f} s" for k, v in plan.timings_s.items())
    print(f"{name}: valid {plan.valid}; stages {stages}; counts {plan.counts}; cost {plan.cost}")
    assert plan.theta.shape == (problem.poses.shape[0], problem.robot.n)
    report = check_path_validity(problem, plan.theta)
    print(
        f"  checker ({report.fk} FK): valid {report.valid}, max position "
        f"{report.max_position_error_m * 1e3:.2e} mm, rotation "
        f"{math.degrees(report.max_rotation_error_rad):.2e} deg, max step "
        f"{math.degrees(report.max_revolute_step_rad):.2f} deg, min env "
        f"{report.min_environment_distance_m:.4f} m, min self {report.min_self_distance_m:.4f} m"
        f"; failures {report.failures}"
    )
    assert report.valid, report.failures
    assert plan.valid
    edge = _edge_distances(problem, plan.theta)
    print(f"  smallest distance along the edges {edge:.4f} m")
    assert edge > 0.0


def test_eight_joint_fetch_with_its_torso_plans_a_short_path_on_a_p_grid_of_two(
    tmp_path: Path,
) -> None:
    """The Fetch with its prismatic torso (8 joints, k = 2): the first 12 waypoints of the
    hello path plan on a 2-D p grid; the independent checker accepts the path (torso steps
    ≤ 2 cm, revolute ≤ 7°), p has two coordinates and the torso moves along the path."""
    import dataclasses

    (tmp_path / "problems").mkdir()
    spec = (ROOT / "problems" / "fetch_arm__hello_mini.yaml").read_text()
    (tmp_path / "problems" / "fetch__hello_mini.yaml").write_text(
        spec.replace('"fetch_arm"', '"fetch"')
    )
    full = load_problem(tmp_path / "problems" / "fetch__hello_mini.yaml", ROOT)
    problem = dataclasses.replace(full, poses=full.poses[:12])
    assert problem.robot.n == 8 and problem.robot.n - problem.robot.m == 2
    plan = plan_path(
        problem.robot,
        problem.poses,
        scene=problem.scene,
        body=problem.body,
        options=PlanOptions(p_step=0.3, seeds=8),
    )
    stages = ", ".join(f"{k} {v:.2f} s" for k, v in plan.timings_s.items())
    print(f"fetch k=2: valid {plan.valid}; stages {stages}; counts {plan.counts}")
    print(f"  torso {plan.theta[:, 0]} m; p range {plan.p.min(axis=0)} .. {plan.p.max(axis=0)}")
    report = check_path_validity(problem, plan.theta)
    print(f"  checker ({report.fk} FK): valid {report.valid}; failures {report.failures}")
    assert report.valid, report.failures
    assert plan.valid and plan.p.shape == (12, 2)
    assert report.max_prismatic_step_m <= 0.02
    # Both self-motion coordinates are used: the torso moves along the planned path.
    assert float(np.ptp(plan.theta[:, 0])) > 1e-3
