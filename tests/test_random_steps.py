"""Random single steps (issue 11 §3): from random states near the limits and singularities
toward random goals, no command leaves a speed or position limit and none is NaN — on the
fast path and on the reference.  ``benchmarks/bench_random_steps.py`` runs 10⁶ per arm."""

from __future__ import annotations

import numpy as np
import pytest

import selfmotion as sm
from selfmotion.control.limits import JointBounds

ARMS = ("rrc_k1207", "panda", "iiwa14", "gen3")
DT = 1 / 60


def random_situation(robot: sm.Chain, rng: np.random.Generator) -> tuple[np.ndarray, sm.ArmGoal]:
    """θ uniform in the limits, with some joints exactly on or within 1e-3 rad of a limit and,
    one time in four, a joint of a straight elbow/wrist pair zeroed (near a singularity); a goal
    pose of a random configuration (or a small step away) and p^G in [−2, 2]."""
    theta = robot.random_configurations(1, rng)[0]
    lim = robot.position_limits
    finite = np.isfinite(lim).all(axis=1)
    for i in np.flatnonzero(finite & (rng.random(robot.n) < 0.2)):
        side = lim[i, int(rng.random() < 0.5)]
        theta[i] = side - np.sign(side - lim[i].mean()) * float(rng.choice([0.0, 1e-3]))
    if rng.random() < 0.25:
        theta[int(rng.integers(1, robot.n - 1))] = 0.0
    theta = np.clip(theta, lim[:, 0], lim[:, 1])
    if rng.random() < 0.5:
        target = robot.random_configurations(1, rng)[0]
    else:
        target = np.clip(theta + rng.normal(scale=0.2, size=robot.n), lim[:, 0], lim[:, 1])
    goal = sm.ArmGoal(pose=robot.fk(target), p=rng.uniform(-2, 2, size=1))
    return theta, goal


def check_command(
    mode: str, values: np.ndarray, theta: np.ndarray, bounds: JointBounds, hold: float
) -> list[str]:
    """What a command breaks: NaN, a speed limit, or a position limit over its look-ahead."""
    if not np.all(np.isfinite(values)):
        return ["NaN"]
    tol = 1e-9
    bad = []
    if mode == "velocity":
        if np.any(np.abs(values) > bounds.speed * (1 + tol)):
            bad.append("speed")
        reach = theta + values * max(DT, hold)
        if np.any(reach > bounds.upper + tol) or np.any(reach < bounds.lower - tol):
            bad.append("position")
    elif mode == "position":
        if np.any(values > bounds.upper + tol) or np.any(values < bounds.lower - tol):
            bad.append("position")
    return bad


def run_random_steps(controller, robot: sm.Chain, count: int, seed: int) -> dict[str, int]:
    """``count`` random single steps: the number of commands breaking each rule, and the
    number of steps (a "hook" for acceleration limits: once ``robot.acceleration_limits``
    lands, check |θ̇ − θ̇_prev| / dt here too)."""
    rng = np.random.default_rng(seed)
    ref = controller if isinstance(controller, sm.Controller) else controller.reference
    bounds = ref.bounds
    hold = ref.options.command_hold_s
    broken = {"NaN": 0, "speed": 0, "position": 0, "steps": 0}
    for _ in range(count):
        theta, goal = random_situation(robot, rng)
        state = controller.start(theta)
        for _ in range(2):  # a fresh state, then one step on (the pose-first mode is sticky)
            command, state, _ = controller.step(state, goal, theta, DT)
            for rule in check_command(command.mode, command.values, theta, bounds, hold):
                broken[rule] += 1
            broken["steps"] += 1
            if command.mode == "velocity":
                theta = theta + command.values * DT
            elif command.mode == "position":
                theta = command.values.copy()
    return broken


@pytest.mark.slow
@pytest.mark.parametrize("arm", ARMS)
def test_random_reference_steps_keep_every_limit(arm: str) -> None:
    """10³ random steps per arm on the reference Controller (500 situations, two steps each):
    0 commands beyond a speed or position limit, 0 NaN (more in
    ``benchmarks/bench_random_steps.py``)."""
    robot = getattr(sm.models, arm)()
    broken = run_random_steps(sm.Controller(robot), robot, 500, 11)
    print(arm, "reference", broken)
    assert broken["NaN"] == broken["speed"] == broken["position"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("arm", ARMS)
def test_random_fast_steps_keep_every_limit(arm: str) -> None:
    """2·10³ random steps per arm on FastController (10³ situations, two steps each; its
    pose-first steps are the reference's): 0 commands beyond a speed or position limit,
    0 NaN."""
    pytest.importorskip("numba")
    from selfmotion.fast import FastController

    robot = getattr(sm.models, arm)()
    broken = run_random_steps(FastController(robot), robot, 1000, 12)
    print(arm, "fast", broken)
    assert broken["NaN"] == broken["speed"] == broken["position"] == 0
