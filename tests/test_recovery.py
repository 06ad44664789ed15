"""The recovery stage (``selfmotion.control.recovery``): the bounded IK search for the goal pose
(and p), the joint-space move within the speed and acceleration limits, and when it runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

import selfmotion as sm
from selfmotion.control.recovery import (
    IK_TOLERANCE,
    MAX_ATTEMPTS,
    Recovery,
    SelfMotionRow,
    arrived,
    find_target,
    move_rate,
    move_steps,
    should_recover,
    solve_ik,
)


def _limits(robot: sm.Chain) -> tuple[np.ndarray, np.ndarray]:
    lim = robot.position_limits
    return lim[:, 0], lim[:, 1]


def test_solve_ik_reaches_a_reachable_pose_within_the_limits() -> None:
    """From a seed near a random θ_g inside the limits, the bounded Levenberg–Marquardt
    iteration reaches FK(θ_g) to IK_TOLERANCE tolerance units (the hand within 1e-5 m of it)
    and never leaves the limits, also from a seed beyond them."""
    robot = sm.models.panda()
    lower, upper = _limits(robot)
    rng = np.random.default_rng(3)
    opts = sm.ControllerOptions()
    theta_g = robot.random_configurations(1, rng, margin=0.3)[0]
    T = robot.fk(theta_g)
    errors = []
    for seed in (theta_g + 0.3, np.where(theta_g > 0, upper + 0.5, lower - 0.5)):
        theta, err = solve_ik(robot, T, seed, lower, upper, opts)
        errors.append(err)
        assert np.all(theta >= lower) and np.all(theta <= upper)
    print("IK pose errors [tolerance units]", errors)
    assert errors[0] <= IK_TOLERANCE
    assert (
        np.max(np.abs(robot.fk(solve_ik(robot, T, theta_g + 0.3, lower, upper, opts)[0]) - T))
        < 1e-5
    )


def test_find_target_meets_p_where_a_solution_with_p_exists() -> None:
    """With the p row p̂(θ) = p₀ + C (θ − θ₀) and p^G = p̂(θ_g), θ_g solves pose and p: the
    search returns a solution with p met (deviation 0) and the pose reached."""
    robot = sm.models.iiwa14()
    lower, upper = _limits(robot)
    theta0 = np.zeros(robot.n) + 0.1
    state = sm.Controller(robot).start(theta0)
    C = state.tracker.C
    theta_g = theta0 + np.array([0.4, -0.3, 0.5, 0.6, -0.2, 0.3, 0.1])
    T = robot.fk(theta_g)
    row = SelfMotionRow(C, theta0, np.zeros(1), C @ (theta_g - theta0), 1e-4)
    opts = sm.ControllerOptions()
    target, found, dev = find_target(robot, T, theta0, lower, upper, robot.speed_limits, opts, row)
    print("found", found, "p deviation", dev)
    assert target is not None and found >= 1 and dev == 0.0
    assert np.max(np.abs(row.error(target))) <= IK_TOLERANCE * 1e-4
    assert np.max(np.abs(robot.fk(target) - T)) < 1e-5


def test_find_target_finds_nothing_for_a_pose_out_of_reach() -> None:
    """A hand pose 3 m from the base: no seed converges, the search says so (None, 0)."""
    robot = sm.models.panda()
    lower, upper = _limits(robot)
    T = np.eye(4)
    T[:3, 3] = [3.0, 0.0, 0.5]
    opts = sm.ControllerOptions()
    target, found, dev = find_target(
        robot, T, 0.5 * (lower + upper), lower, upper, robot.speed_limits, opts
    )
    print("found", found)
    assert target is None and found == 0 and math.isinf(dev)


def test_the_move_keeps_its_line_and_the_speed_and_acceleration_limits() -> None:
    """An ideal arm commanded move_rate, with each change of rate cut to a dt (the
    acceleration stage's rule), stays on the segment θ₀ → θ*, within the speed limits, and
    arrives within move_steps."""
    robot = sm.models.rrc_k1207()
    speed, accel = robot.speed_limits, robot.acceleration_limits
    theta = np.zeros(robot.n)
    target = np.array([1.5, -0.8, 2.0, 0.3, -1.0, 0.5, 2.5])
    dt, horizon = 1 / 60, 0.072
    budget = move_steps(theta, target, speed, accel, dt)
    rate = np.zeros(robot.n)
    line = (target - theta) / np.linalg.norm(target - theta)
    off_line, steps = 0.0, 0
    while steps < budget and not arrived(theta, target):
        steps += 1
        want = move_rate(theta, target, speed, accel, horizon)
        assert np.all(np.abs(want) <= speed * (1 + 1e-12))
        change = want - rate
        alpha = 1.0 / max(1.0, float(np.max(np.abs(change) / (accel * dt))))
        rate = rate + alpha * change
        theta = theta + rate * dt
        rel = theta - (theta @ line) * line
        off_line = max(off_line, float(np.linalg.norm(rel)))
    print(f"arrived after {steps} of {budget} steps, off the line by {off_line:.2e} rad")
    assert arrived(theta, target) and off_line < 1e-9


def test_recovery_runs_only_when_stuck_short_of_the_pose() -> None:
    """should_recover: not while the pose progresses or is reached, not during a move, not
    after MAX_ATTEMPTS searches; yes after two shares of stall_steps without progress."""
    assert should_recover(50.0, 120, 180, None)
    assert not should_recover(50.0, 119, 180, None)
    assert not should_recover(0.5, 170, 180, None)
    moving = Recovery(np.zeros(7), 1)
    assert not should_recover(50.0, 150, 180, moving)
    spent = Recovery(None, MAX_ATTEMPTS)
    assert not should_recover(50.0, 150, 180, spent)
    assert should_recover(50.0, 150, 180, Recovery(None, MAX_ATTEMPTS - 1))


@pytest.mark.slow
def test_a_recovery_leaves_no_anchor_of_its_move_in_the_chain() -> None:
    """K-1207 goal 97 of test_priority's goals from mid-range, on the reference controller: the
    recovery's joint-space move re-anchors with the hand off its pose, and the chain restarts
    on every step of it (coordinates, *a move that follows no self-motion*), so no anchor of
    the move is left below the active one (before: 2 here, 7 on the braking bounds of stop 12,
    where the way back met one of their creases at the fold of the anchor below, every step
    unwound it and pushed a new one — 1665 such steps, 1673 anchors in 60 s — and p stood
    still until the stall rule ended the run p_yielded, which the yield oracle refuted).  The
    goal ends reached, or p_yielded with the oracle's confirmation."""
    from _yield_oracle import check_yield
    from test_priority import GOAL_STEPS, _goals, _mid_range

    robot = sm.models.rrc_k1207()
    ctrl = sm.Controller(robot)
    T, p = _goals(robot, 98)[97]
    goal = sm.ArmGoal(pose=T, p=p)
    theta = _mid_range(robot)
    state = ctrl.start(theta)
    move_steps_seen = deepest_in_move = unwind_and_push = 0
    for _ in range(GOAL_STEPS):
        before = state.tracker
        command, state, info = ctrl.step(state, goal, theta, 1 / 60)
        theta = theta + command.values / 60 if command.mode == "velocity" else command.values
        tracker = state.tracker
        if state.recovery is not None and state.recovery.target is not None:
            move_steps_seen += 1
            deepest_in_move = max(deepest_in_move, tracker.chain.depth)
        unwind_and_push += (
            tracker.anchors > before.anchors and 0 < tracker.chain.depth == before.chain.depth
        )
        if info.status in ("reached", "unreachable") or (
            info.status == "p_yielded" and state.steps_without_progress >= ctrl.options.stall_steps
        ):
            break
    check = None
    if info.status == "p_yielded":
        margin = ctrl.options.limit_margin
        check = check_yield(robot, tracker, T, float(p[0]), info.p_deviation, margin)
    print(
        f"status {info.status} at step {state.steps}, anchors {tracker.anchors}, recovery "
        f"move steps {move_steps_seen} (deepest chain on them {deepest_in_move}), steps that "
        f"unwound and pushed {unwind_and_push}, pose error {info.translation_error:.1e} m; "
        f"oracle: {check.reason if check is not None else '-'}"
    )
    assert move_steps_seen > 0 and deepest_in_move == 0
    assert unwind_and_push <= 5
    assert info.translation_error < 1e-4 and robot.within_position_limits(theta)
    assert info.status == "reached" or (check is not None and check.confirmed)
