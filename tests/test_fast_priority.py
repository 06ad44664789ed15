"""The pose-first (priority) steps on the fast path (issue 11 §3): the kernel runs them
(``_pose_first_rates`` with its exact bounded least squares) and equals the reference's
``Controller.step`` to 1e-10 — stalls at limits, singular J, p yielding — except where the
null space would climb the manipulability, which the kernel hands to the reference.

Closed loops toward random reachable goals on an ideal arm, both fast APIs checked against
the reference at every step, with the counts printed."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

pytest.importorskip("numba", reason="the fast path needs numba (the 'fast' extra)")

import selfmotion as sm
from selfmotion import fast
from test_fast import assert_close, assert_step_equal

OPTIONS = sm.ControllerOptions()


def starts(robot: sm.Chain, rng: np.random.Generator, count: int) -> list[np.ndarray]:
    """Random starts: inside the limits, one with a joint at 1e-3 rad of a limit and one with
    an elbow or wrist joint straightened (J near singular) in each three."""
    lim = robot.position_limits
    out = []
    for i in range(count):
        theta = robot.random_configurations(1, rng, margin=0.05)[0]
        if i % 3 == 1:
            j = int(rng.integers(0, robot.n))
            if np.all(np.isfinite(lim[j])):
                theta[j] = lim[j, int(rng.random() < 0.5)] + (1e-3 if theta[j] < 0 else -1e-3)
                theta[j] = float(np.clip(theta[j], lim[j, 0], lim[j, 1]))
        elif i % 3 == 2:
            j = int(rng.choice([3, 5]))
            theta[j] = (
                float(np.clip(0.02, lim[j, 0], lim[j, 1])) if np.isfinite(lim[j]).all() else 0.02
            )
        out.append(theta)
    return out


def run_pose_first_loops(arm: str, goals: int, steps: int, seed: int) -> Counter[str]:
    """``goals`` closed loops of ``steps`` 60 Hz steps (the arm follows the reference's command
    exactly) toward FK of random configurations with p^G in [−1, 1]: at every step
    FastController.step and step_arrays equal Controller.step; returns the counts."""
    robot = getattr(sm.models, arm)()
    ref = sm.Controller(robot, OPTIONS)
    fst = fast.FastController(robot, OPTIONS)
    rng = np.random.default_rng(seed)
    seen: Counter[str] = Counter()
    dt = 1 / 60
    for theta in starts(robot, rng, goals):
        goal = sm.ArmGoal(
            pose=robot.fk(robot.random_configurations(1, rng)[0]), p=rng.uniform(-1, 1, 1)
        )
        state = ref.start(theta)
        ws = fst.start_arrays(theta)
        ws.set_goal(goal)
        for _ in range(steps):
            expected = ref.step(state, goal, theta, dt)
            before = ws.reference_steps
            got = fst.step(state, goal, theta, dt)
            assert_step_equal(got, expected, (ref, goal, theta, dt))
            fst.step_arrays(ws, theta, dt)
            assert ws.status == expected[2].status
            if ws.step_fraction == expected[2].step_fraction:
                assert_close(ws.command, expected[0].values, "command")
            info = expected[2]
            if info.null_task:
                on_kernel = ws.reference_steps == before
                seen["priority steps"] += 1
                seen["priority steps in the kernel"] += on_kernel
                if on_kernel:
                    seen[f"kernel: null task {info.null_task}"] += 1
                    seen["kernel: p yields"] += bool(info.p_yield)
                    seen["kernel: joints held at a limit"] += bool(info.limited_joints)
                    seen["kernel: J damped (singular)"] += "near singular" in info.detail
                else:
                    seen[f"reference: null task {info.null_task}"] += 1
            seen["steps"] += 1
            command, state, _ = expected
            if command.mode == "velocity":
                theta = theta + command.values * dt
            elif command.mode == "position":
                theta = command.values.copy()
            # The workspace follows the reference state (its own rounding would drift apart).
            ws = fst.arrays_from_state(state)
            ws.set_goal(goal)
    return seen


def test_pose_first_steps_run_in_the_kernel_and_equal_the_reference() -> None:
    """Panda, 3 loops of 80 steps: the pose-first steps run in the kernel (all but the
    manipulability ones), equal to the reference to 1e-10, with p yielding and joints held at
    a limit among them."""
    seen = run_pose_first_loops("panda", 3, 80, 5)
    print(dict(seen))
    assert seen["priority steps in the kernel"] >= 0.5 * seen["priority steps"] > 0
    assert seen["kernel: p yields"] > 0


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["rrc_k1207", "panda", "iiwa14", "gen3"])
def test_pose_first_loops_equal_the_reference_on_every_arm(arm: str) -> None:
    """Every arm, 3 loops of 100 steps from starts at limits and near singularities: every
    step equal to the reference to 1e-10; the kernel runs most pose-first steps, among them
    steps with J damped and with joints held at a limit."""
    seen = run_pose_first_loops(arm, 3, 100, 7)
    print(arm, dict(seen))
    assert seen["priority steps in the kernel"] > 0


def test_recovery_steps_are_the_reference_s_and_equal_it() -> None:
    """K-1207 goal 1 of test_priority's goals from mid-range (the pose-first step stuck on a
    limit, the goal on another IK branch): the kernel hands over the step where the recovery
    could start and every step while one is recorded (control/recovery.py), runs the other
    pose-first steps itself (with pose_first_fractions' line search), and both fast APIs
    equal Controller.step to 1e-10 on steps 580–699 (the recovery starts at 605 — at 671
    with the braking curve that ignored the look-ahead, 609 before the braking bounds; the
    steps before are the reference's alone, to keep the test short)."""
    from test_priority import _goals, _mid_range

    robot = sm.models.rrc_k1207()
    ref = sm.Controller(robot, OPTIONS)
    fst = fast.FastController(robot, OPTIONS)
    T, p = _goals(robot, 2)[1]
    goal = sm.ArmGoal(pose=T, p=p)
    theta = _mid_range(robot)
    state = ref.start(theta)
    seen: Counter[str] = Counter()
    dt = 1 / 60
    for step in range(700):
        expected = ref.step(state, goal, theta, dt)
        if step < 580:
            command, state, info = expected
            theta = theta + command.values * dt if command.mode == "velocity" else command.values
            continue
        got = fst.step(state, goal, theta, dt)
        assert_step_equal(got, expected, (ref, goal, theta, dt))
        ws = fst.arrays_from_state(state)
        ws.set_goal(goal)
        fst.step_arrays(ws, theta, dt)
        info = expected[2]
        assert ws.status == info.status
        if ws.step_fraction == info.step_fraction:
            assert_close(ws.command, expected[0].values, "command")
        assert ws.step_info().recovery == info.recovery
        on_kernel = ws.reference_steps == 0
        seen["steps"] += 1
        seen["recovery steps"] += bool(info.recovery)
        seen["recovery steps on the kernel"] += bool(info.recovery) and on_kernel
        seen["pose-first steps on the kernel"] += bool(info.null_task) and on_kernel
        command, state, _ = expected
        if command.mode == "velocity":
            theta = theta + command.values * dt
        elif command.mode == "position":
            theta = command.values.copy()
    print(dict(seen), info.status)
    assert seen["recovery steps"] > 0 and seen["recovery steps on the kernel"] == 0
    assert seen["pose-first steps on the kernel"] > 0


def run_random_situations(arm: str, count: int, seed: int) -> Counter[str]:
    """``count`` situations of the random-step harness (tests/_random_steps_harness.py: θ near
    limits and singularities, a fresh state, a random goal), two steps each: FastController.
    step equals Controller.step to 1e-10 at both; returns the counts (the pose-first steps,
    those in the kernel, those with every joint at a bound of the box)."""
    from _random_steps_harness import random_situations

    robot = getattr(sm.models, arm)()
    ref = sm.Controller(robot, OPTIONS)
    fst = fast.FastController(robot, OPTIONS)
    rng = np.random.default_rng(seed)
    sit = random_situations(robot, rng, count)
    seen: Counter[str] = Counter()
    dt = 1 / 60
    for i in range(count):
        theta = sit.theta[i].copy()
        goal = sm.ArmGoal(pose=sit.T_goal[i], p=sit.p_goal[i])
        state = ref.start(theta)
        for _ in range(2):
            expected = ref.step(state, goal, theta, dt)
            ws = fst.arrays_from_state(state)
            ws.set_goal(goal)
            before = ws.reference_steps
            got = fst.step(state, goal, theta, dt)
            assert_step_equal(got, expected, (ref, goal, theta, dt))
            fst.step_arrays(ws, theta, dt)
            assert ws.status == expected[2].status
            info = expected[2]
            seen["steps"] += 1
            if info.null_task:
                seen["pose-first steps"] += 1
                on_kernel = ws.reference_steps == before
                seen["pose-first steps in the kernel"] += on_kernel
                rate = info.theta_dot
                bounds = ref.bounds
                all_held = bool(
                    np.all(np.abs(rate - state.rate) >= bounds.acceleration * dt * (1 - 1e-9))
                )
                seen["in the kernel, every joint at its acceleration bound"] += (
                    on_kernel and all_held
                )
            command, state, _ = expected
            if command.mode == "velocity":
                theta = theta + command.values * dt
            elif command.mode == "position":
                theta = command.values.copy()
    return seen


@pytest.mark.parametrize("arm", ["rrc_k1207", "iiwa14"])
def test_random_situations_equal_the_reference(arm: str) -> None:
    """60 situations of the random-step harness per arm (two steps from a fresh state): every
    step equal to the reference to 1e-10, and the kernel runs pose-first steps whose box
    holds every joint at its acceleration bound (a vertex of the box: θ̇₁ is the bounds,
    which it used to hand to the reference)."""
    seen = run_random_situations(arm, 60, 31)
    print(arm, dict(seen))
    assert seen["in the kernel, every joint at its acceleration bound"] > 0
