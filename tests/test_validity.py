"""check_path_validity, independent of the planner: it accepts a path built to be valid and
rejects each kind of violation (pose, joint step, limit, environment, self collision), each
made alone; Pinocchio's and the chain's FK give the same report."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import selfmotion as sm
from selfmotion.collision import Box, RobotBody, Scene
from selfmotion.errors import InvalidInputError
from selfmotion.kinematics import translation
from selfmotion.plan import PathProblem, check_path_validity, load_problem
from selfmotion.plan.problem import ROBOTS

pytest.importorskip("yaml", reason="pyyaml (extra 'plan') is not installed")
ROOT = Path("/work/shared/benchmarks/paths")
pytestmark = pytest.mark.skipif(not ROOT.exists(), reason="benchmark problems not present")
N = 30


@pytest.fixture(scope="module")
def panda() -> PathProblem:
    return load_problem(ROOT / "problems" / "panda__1cube.yaml")


def _path(theta0: np.ndarray, amplitude_deg: float = 20.0) -> np.ndarray:
    """A smooth joint path of N waypoints around θ0 (steps ≤ amplitude · 2π / N per joint)."""
    s = np.linspace(0.0, 1.0, N)[:, None]
    phase = np.arange(theta0.size)[None, :]
    return theta0 + math.radians(amplitude_deg) * np.sin(2 * math.pi * s + phase)


def _problem_for(
    problem: PathProblem, theta: np.ndarray, scene: Scene | None = None
) -> PathProblem:
    """The problem with the poses the chain's FK gives along θ (valid by construction)."""
    poses = problem.robot.fk(theta)
    return dataclasses.replace(problem, poses=poses, scene=scene or Scene())


READY = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])


def test_a_valid_path_is_accepted_with_pinocchio_and_chain_fk_alike(panda: PathProblem) -> None:
    """A smooth path away from the box, poses from FK: valid; the pose errors by Pinocchio on
    the URDF are rounding (< 1e-12); the chain-FK report says the same."""
    pytest.importorskip("pinocchio", reason="Pinocchio (extra 'peers') is not installed")
    theta = _path(READY)
    far = Scene(boxes=[Box(size=(0.2, 0.2, 0.2), pose=translation([1.5, 0.0, 0.5]))])
    problem = _problem_for(panda, theta, far)
    report = check_path_validity(problem, theta)
    again = check_path_validity(problem, theta, fk="chain")
    print(report.summary())
    assert report.valid and again.valid and report.fk == "pinocchio" and again.fk == "chain"
    assert report.max_position_error_m < 1e-12 and report.max_rotation_error_rad < 1e-7
    assert report.min_environment_distance_m > 0.3 and report.min_self_distance_m > 0.0
    assert report.max_revolute_step_rad < math.radians(7.0)


def test_a_perturbed_path_fails_on_the_pose_only(panda: PathProblem) -> None:
    """θ moved by 1e-3 rad at one waypoint, poses kept: the hand misses its pose by more than
    0.1 mm / 0.1°; steps, limits and collisions stay fine."""
    theta = _path(READY)
    problem = _problem_for(panda, theta)
    bad = theta.copy()
    bad[12, 1] += 2e-3
    report = check_path_validity(problem, bad)
    print(report.failures)
    assert not report.valid
    assert report.max_position_error_m > 1e-4
    assert all(f.startswith(("position", "rotation")) for f in report.failures)
    assert np.argmax(report.position_error_m) == 12


def test_a_joint_jump_fails_on_the_step_only(panda: PathProblem) -> None:
    """A 10° jump of joint 1 between two waypoints (poses from FK): one step violation."""
    theta = _path(READY, amplitude_deg=5.0)
    theta[15:, 0] += math.radians(10.0)
    report = check_path_validity(_problem_for(panda, theta), theta, fk="chain")
    print(report.failures)
    assert report.failures == (
        "1 joint steps over the bound; first: joint panda_joint1 moves "
        f"{math.degrees(theta[15, 0] - theta[14, 0]):.3f} deg from waypoint 14",
    )
    assert report.step_violations == 1


def test_a_limit_crossing_fails_on_the_limits_only(panda: PathProblem) -> None:
    """Joint 4 pushed above its upper limit −0.0698 rad at some waypoints: limit violations."""
    theta = _path(READY, amplitude_deg=3.0)
    theta[:, 3] = np.linspace(-0.2, 0.05, N)
    report = check_path_validity(_problem_for(panda, theta), theta, fk="chain")
    print(report.failures)
    expected = int(np.sum(theta[:, 3] > -0.0698))
    assert report.limit_violations == expected > 0
    assert len(report.failures) == 1 and "outside the limits" in report.failures[0]


def test_a_path_through_a_box_fails_on_the_environment_only(panda: PathProblem) -> None:
    """A 10 cm box on the hand's route: environment collisions at the waypoints inside it."""
    theta = _path(READY)
    hand = panda.robot.fk(theta)[:, :3, 3]
    box = Box(size=(0.1, 0.1, 0.1), pose=translation(hand[N // 2]))
    report = check_path_validity(_problem_for(panda, theta, Scene(boxes=[box])), theta)
    print(report.failures, report.min_environment_distance_m)
    assert report.environment_collisions > 0 and report.min_environment_distance_m < 0.0
    assert len(report.failures) == 1 and "environment" in report.failures[0]
    assert report.environment_distance_m[N // 2] < 0.0


def test_a_self_colliding_configuration_fails_on_self_collision_only(panda: PathProblem) -> None:
    """The arm folded onto itself (joint 2 at 1.7, joint 4 at −3.0) within its limits: self
    collisions, and nothing else."""
    folded = np.array([0.0, 1.7, 0.0, -3.0, 0.0, 0.5, 0.0])
    theta = _path(folded, amplitude_deg=1.0)
    theta[:, 1] = np.minimum(theta[:, 1], 1.76)
    theta[:, 3] = np.maximum(theta[:, 3], -3.07)
    report = check_path_validity(_problem_for(panda, theta), theta, fk="chain")
    print(report.failures, report.min_self_distance_m)
    assert report.self_collisions == N
    assert len(report.failures) == 1 and "self collision" in report.failures[0]


def test_prismatic_steps_are_bounded_by_2_cm() -> None:
    """The 8-joint Fetch: a torso step of 1.5 cm passes, 2.5 cm fails."""
    fetch = load_problem(ROOT / "problems" / "fetch_arm__hello.yaml")
    spec = ROBOTS["fetch"]
    robot = sm.Chain.from_urdf(
        fetch.urdf, spec.base_link, spec.tip_link, locked_joints=spec.locked_joints
    )
    body = RobotBody.from_capsules(robot, {"wrist_roll_link": [[0, 0, 0, 0, 0, 0, 0.05]]})
    base = np.array([0.1, 0.0, -0.5, 0.0, 1.5, 0.0, 1.2, 0.0])
    report = {}
    for step in (0.015, 0.025):
        theta = np.tile(base, (N, 1))
        theta[:, 0] = 0.05 + step * np.arange(N) / 10.0
        theta[10:, 0] += step
        problem = dataclasses.replace(
            fetch, robot=robot, body=body, spec=spec, poses=robot.fk(theta), scene=Scene()
        )
        report[step] = check_path_validity(problem, theta)
        print(step, report[step].max_prismatic_step_m, report[step].failures)
    assert report[0.015].valid
    assert not report[0.025].valid and "torso_lift_joint" in report[0.025].failures[0]


def test_bad_paths_are_refused(panda: PathProblem) -> None:
    """θ with the wrong number of rows or joints, NaN, or an unknown fk: InvalidInputError."""
    rows = panda.poses.shape[0]
    for bad in (np.zeros((rows - 1, 7)), np.zeros((rows, 6)), np.full((rows, 7), np.nan)):
        with pytest.raises(InvalidInputError):
            check_path_validity(panda, bad)
    with pytest.raises(InvalidInputError, match="fk"):
        check_path_validity(panda, np.zeros((rows, 7)), fk="mujoco")  # type: ignore[arg-type]
