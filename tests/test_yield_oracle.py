"""The oracle of a p_yielded end (tests/_yield_oracle.py) on constructed cases: a joint on its
limit with p^G beyond it (forced), p^G reachable along the self-motion (not forced), a limit
met part way along the arc (forced, p at that point), a wrong deviation or an arm stopped short
of the limit (not confirmed)."""

from __future__ import annotations

import numpy as np
import pytest

import selfmotion as sm
from _yield_oracle import MATCH_TOLERANCE, check_yield, trace_yield
from selfmotion.coordinates import SelfMotionTracker

THETA = np.array([0.2, -0.3, 0.1, -2.0, 0.1, 1.8, 0.8])


def _case() -> tuple[sm.Chain, SelfMotionTracker, np.ndarray]:
    """The Panda at a well-conditioned θ inside its limits, the tracker started there (p = 0,
    C = B), and the pose there as the goal."""
    robot = sm.models.panda()
    tracker = SelfMotionTracker.start(robot, THETA)
    return robot, tracker, robot.fk(THETA)


def _with_upper(robot: sm.Chain, joint: int, value: float) -> sm.Chain:
    lim = robot.position_limits.copy()
    lim[joint, 1] = value
    return robot.with_limits(position_limits=lim)


def test_the_oracle_finds_a_reachable_p_along_the_self_motion() -> None:
    """Well inside the limits p^G = ±0.3 is reached along the curve (arc ≥ |Δp|: p is
    1-Lipschitz) with the pose held: an end p_yielded there is not confirmed."""
    robot, tracker, T = _case()
    for p_goal in (0.3, -0.3):
        trace = trace_yield(robot, tracker, T, p_goal)
        pose = np.linalg.norm(robot.task.error(T, robot.fk(trace.theta_end)))
        print(p_goal, trace.outcome, trace.arc, trace.p_end, pose)
        assert trace.outcome == "reachable" and trace.sign == np.sign(p_goal)
        assert abs(p_goal) <= trace.arc < abs(p_goal) + 0.05
        assert sign_past(trace.p_end, p_goal) and pose < 1e-10
        check = check_yield(robot, tracker, T, p_goal, abs(p_goal))
        assert not check.confirmed and "reachable" in check.reason


def sign_past(p: float, p_goal: float) -> bool:
    return np.sign(p_goal) * (p - p_goal) >= 0.0 and abs(p - p_goal) < 0.02


def test_a_joint_on_its_limit_with_p_goal_beyond_is_a_forced_yield() -> None:
    """The joint that moves most along +B sits on its (moved) upper limit: p^G = +0.3 lies
    beyond (forced, deviation 0.3, no arc), p^G = −0.3 away from it (reachable)."""
    robot, tracker, T = _case()
    B = tracker.B[0]
    j = int(np.argmax(B))
    held = _with_upper(robot, j, float(THETA[j]))
    trace = trace_yield(held, tracker, T, 0.3)
    print("at the limit:", trace)
    assert trace.outcome == "limit" and trace.joint == j and trace.blocked_at_start
    assert trace.arc == 0.0 and trace.deviation == pytest.approx(0.3, abs=1e-9)
    assert check_yield(held, tracker, T, 0.3, 0.3).confirmed
    assert not check_yield(held, tracker, T, 0.3, 0.1).confirmed
    assert trace_yield(held, tracker, T, -0.3).outcome == "reachable"


def test_a_limit_part_way_along_the_arc_fixes_the_deviation() -> None:
    """A limit placed where the curve has p ≈ 0.15 (from a first trace toward 0.15): the trace
    toward 0.3 ends on that limit with p there, to 1e-6; an arm reported at the start (0.15
    of arc short of the limit) is not confirmed, and neither is a wrong deviation."""
    robot, tracker, T = _case()
    first = trace_yield(robot, tracker, T, 0.15)
    assert first.outcome == "reachable"
    moved = first.theta_end - THETA
    j = int(np.argmax(np.abs(moved)))
    lim = robot.position_limits.copy()
    if moved[j] > 0:
        lim[j, 1] = first.theta_end[j]
    else:
        lim[j, 0] = first.theta_end[j]
    held = robot.with_limits(position_limits=lim)
    trace = trace_yield(held, tracker, T, 0.3)
    print("part way:", trace.outcome, trace.joint, trace.p_end, first.p_end, trace.arc)
    assert trace.outcome == "limit" and trace.joint == j and not trace.blocked_at_start
    assert trace.p_end == pytest.approx(first.p_end, abs=1e-6)
    assert trace.deviation == pytest.approx(0.3 - first.p_end, abs=1e-6)
    check = check_yield(held, tracker, T, 0.3, 0.3 - first.p_end)
    assert not check.confirmed and "short" in check.reason
    at_limit = tracker.update(trace.theta_end)
    assert check_yield(held, at_limit, T, 0.3, trace.deviation).confirmed
    assert not check_yield(held, at_limit, T, 0.3, trace.deviation + 3 * MATCH_TOLERANCE).confirmed


def test_an_arm_off_the_goal_pose_is_not_confirmed() -> None:
    """A goal 5 m away (outside the workspace): θ does not project onto it, the trace says
    "off_pose" and the yield is not confirmed."""
    robot, tracker, T = _case()
    far = T.copy()
    far[:3, 3] += [5.0, 0.0, 0.0]
    check = check_yield(robot, tracker, far, 0.3, 0.3)
    print(check.reason)
    assert check.goal.outcome == "off_pose" and not check.confirmed
