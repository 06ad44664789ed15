"""Trajectories (selfmotion.paths): geometry, feed-forward by finite differences, timing laws."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import selfmotion as sm
from selfmotion import paths
from selfmotion.lie import exp_so3, inverse_pose, log_so3, vee
from selfmotion.paths.timing import QUINTIC_PEAK_ACCELERATION, QUINTIC_PEAK_RATE

RNG = np.random.default_rng(7)


def _pose(rng: np.random.Generator) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = exp_so3(rng.normal(size=3))
    T[:3, 3] = rng.normal(scale=0.4, size=3)
    return T


def _twist_by_differences(traj: paths.Trajectory, t: float, h: float = 1e-6) -> np.ndarray:
    """[w; v] from hat(Q) = Ṫ T⁻¹ by central differences of the pose (Eqs. 41–43)."""
    Tp = traj.sample(t + h).pose
    Tm = traj.sample(t - h).pose
    S = (Tp - Tm) / (2 * h) @ inverse_pose(traj.sample(t).pose)
    return np.concatenate([vee(S[:3, :3]), S[:3, 3]])


def _trajectories() -> list[tuple[str, paths.Trajectory]]:
    rng = np.random.default_rng(3)
    T0, T1, T2 = _pose(rng), _pose(rng), _pose(rng)
    return [
        ("line", paths.line(T0, T1, [0.2], [-0.4], duration_s=2.0)),
        ("line_trapezoidal", paths.line(T0, T1, [0.0], [1.0], duration_s=1.5, law="trapezoidal")),
        ("arc_held", paths.arc(T0, [0.1, 0.2, 0.3], [0.0, 1.0, 1.0], 4.0, [0.0], duration_s=3.0)),
        (
            "arc_turning",
            paths.arc(
                T0,
                [0.0, 0.0, 0.5],
                [1.0, 0.0, 0.0],
                -2.0,
                [0.0],
                [0.5],
                turn_with_arc=True,
                duration_s=2.0,
            ),
        ),
        ("hold", paths.hold(T0, [0.0], [1.0], duration_s=2.0)),
        ("waypoints", paths.waypoints([T0, T1, T2], [[0.0], [0.5], [-0.2]], duration_s=4.0)),
    ]


@pytest.mark.parametrize(("name", "traj"), _trajectories(), ids=[n for n, _ in _trajectories()])
def test_twist_and_p_rate_are_the_derivatives_of_pose_and_p(
    name: str, traj: paths.Trajectory
) -> None:
    """The setpoint's twist is hat⁻¹(Ṫ T⁻¹) (spatial [w; v], v of the point at the base
    origin) and its p_rate is ṗ, both against central differences, along the trajectory."""
    worst = 0.0
    for t in np.linspace(0.05, traj.duration - 0.05, 23):
        sp = traj.sample(float(t))
        fd = _twist_by_differences(traj, float(t))
        worst = max(worst, float(np.max(np.abs(sp.twist - fd))))
        dp = (traj.sample(float(t) + 1e-6).p - traj.sample(float(t) - 1e-6).p) / 2e-6
        np.testing.assert_allclose(sp.p_rate, dp, atol=1e-6)
    print(f"{name}: worst twist error against differences {worst:.2e}")
    assert worst < 1e-6


@pytest.mark.parametrize(("name", "traj"), _trajectories(), ids=[n for n, _ in _trajectories()])
def test_trajectories_start_and_end_at_rest(name: str, traj: paths.Trajectory) -> None:
    """Rest-to-rest timing: zero twist and p rate at 0 and at the end; held outside."""
    for t in (0.0, traj.duration, -1.0, traj.duration + 1.0):
        sp = traj.sample(t)
        assert np.all(sp.twist == 0.0) and np.all(sp.p_rate == 0.0)
    np.testing.assert_array_equal(traj.sample(-1.0).pose, traj.sample(0.0).pose)
    np.testing.assert_array_equal(
        traj.sample(traj.duration + 1).pose, traj.sample(traj.duration).pose
    )


def test_line_ends_at_its_poses_and_is_straight_with_uniform_rotation() -> None:
    """A line starts at T0, ends at T1 exactly (1e-12), its points lie on the segment, and
    the rotation angle from R0 grows in proportion to the distance travelled."""
    T0, T1 = _pose(RNG), _pose(RNG)
    traj = paths.line(T0, T1, duration_s=2.0)
    np.testing.assert_allclose(traj.sample(0.0).pose, T0, atol=1e-12)
    np.testing.assert_allclose(traj.sample(2.0).pose, T1, atol=1e-12)
    d0, d1 = T0[:3, 3], T1[:3, 3]
    total = np.linalg.norm(log_so3(T0[:3, :3].T @ T1[:3, :3]))
    for t in np.linspace(0, 2, 17):
        T = traj.sample(float(t)).pose
        u = float((T[:3, 3] - d0) @ (d1 - d0) / ((d1 - d0) @ (d1 - d0)))
        np.testing.assert_allclose(T[:3, 3], d0 + u * (d1 - d0), atol=1e-12)
        angle = np.linalg.norm(log_so3(T0[:3, :3].T @ T[:3, :3]))
        assert abs(angle - u * total) < 1e-9


def test_arc_keeps_its_radius_and_plane() -> None:
    """An arc stays at the start's distance from the axis and in the plane through the start
    normal to the axis; a full turn returns the start pose."""
    T0 = _pose(RNG)
    c, a = np.array([0.1, -0.2, 0.3]), np.array([0.3, 0.4, 1.2])
    a_unit = a / np.linalg.norm(a)
    traj = paths.arc(T0, c, a, 2 * math.pi, duration_s=6.0)
    r0 = T0[:3, 3] - c
    radius = np.linalg.norm(r0 - a_unit * (a_unit @ r0))
    for t in np.linspace(0, 6, 31):
        d = traj.sample(float(t)).pose[:3, 3] - c
        assert abs(np.linalg.norm(d - a_unit * (a_unit @ d)) - radius) < 1e-12
        assert abs(a_unit @ d - a_unit @ r0) < 1e-12
        np.testing.assert_allclose(traj.sample(float(t)).pose[:3, :3], T0[:3, :3], atol=1e-15)
    np.testing.assert_allclose(traj.sample(6.0).pose, T0, atol=1e-12)


def test_waypoints_pass_through_every_pose_and_p() -> None:
    """The spline meets each waypoint (pose and p) at its knot."""
    poses = [_pose(RNG) for _ in range(5)]
    ps = [[0.0], [0.3], [0.1], [-0.5], [0.0]]
    traj = paths.waypoints(poses, ps, duration_s=5.0)
    geometry = traj.geometry
    assert isinstance(geometry, paths.geometry.SplineGeometry)
    for u, T, p in zip(geometry.knots, poses, ps, strict=True):
        R, d, pv = geometry.at(float(u))
        np.testing.assert_allclose(R, T[:3, :3], atol=1e-12)
        np.testing.assert_allclose(d, T[:3, 3], atol=1e-12)
        np.testing.assert_allclose(pv, p, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(
    length=st.floats(0.01, 2.0),
    v=st.floats(0.05, 1.0),
    a=st.floats(0.05, 4.0),
    law=st.sampled_from(["quintic", "trapezoidal"]),
)
def test_timing_under_limits_respects_them_and_is_tight(
    length: float, v: float, a: float, law: str
) -> None:
    """A line timed under a hand speed v and acceleration a never exceeds either (sampled
    finely), and reaches one of them (the law is the shortest within the limits)."""
    T0 = np.eye(4)
    T1 = np.eye(4)
    T1[:3, 3] = [length, 0.0, 0.0]
    limits = paths.HandLimits(speed_m_s=v, acceleration_m_s2=a)
    traj = paths.line(T0, T1, limits=limits, law=law)
    ts = np.linspace(0.0, traj.duration, 1201)
    speed = np.array([np.linalg.norm(traj.sample(float(t)).twist[3:]) for t in ts])
    acc = np.abs(np.gradient(speed, ts))
    assert speed.max() <= v * (1 + 1e-9)
    assert acc[1:-1].max() <= a * (1 + 2e-2)
    assert speed.max() >= v * (1 - 1e-3) or acc.max() >= a * 0.95


def test_quintic_constants_are_its_peaks() -> None:
    """The quintic's peak ṡ·T and |s̈|·T² are 1.875 and 10/√3."""
    law = paths.Quintic(2.0)
    ts = np.linspace(0, 2, 20001)
    rates = np.array([law.at(float(t))[1] for t in ts])
    accs = np.array([law.at(float(t))[2] for t in ts])
    assert abs(rates.max() * 2.0 - QUINTIC_PEAK_RATE) < 1e-6
    assert abs(np.abs(accs).max() * 4.0 - QUINTIC_PEAK_ACCELERATION) < 1e-4


def test_a_sequence_is_continuous_and_refuses_gaps() -> None:
    """A self-motion ramp p 0 → 1 → −1 → 0 at a fixed pose as one sequence: continuous p,
    the pose held; a part that does not start where the last ended is refused."""
    T = _pose(RNG)
    ramp = (
        paths.hold(T, [0.0], [1.0], duration_s=2.0)
        .then(paths.hold(T, [1.0], [-1.0], duration_s=2.0))
        .then(paths.hold(T, [-1.0], [0.0], duration_s=2.0))
    )
    assert ramp.duration == pytest.approx(6.0)
    ts = np.linspace(0, 6, 601)
    p = np.array([ramp.sample(float(t)).p[0] for t in ts])
    assert np.max(np.abs(np.diff(p))) < 0.02
    assert p.max() == pytest.approx(1.0) and p.min() == pytest.approx(-1.0)
    for t in ts:
        np.testing.assert_array_equal(ramp.sample(float(t)).pose, T)
    with pytest.raises(sm.InvalidInputError, match="do not meet"):
        paths.hold(T, [0.0], [1.0], duration_s=1.0).then(
            paths.hold(T, [0.5], [0.0], duration_s=1.0)
        )


def test_goal_at_is_an_arm_goal_the_controller_takes() -> None:
    """goal_at(t) is an ArmGoal with the setpoint's pose and p, valid for the robot."""
    robot = sm.models.iiwa14()
    theta = np.array([0.1, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0])
    T0 = robot.fk(theta)
    T1 = T0.copy()
    T1[:3, 3] += [0.0, 0.2, 0.0]
    traj = paths.line(T0, T1, [0.0], duration_s=1.0)
    goal = traj.goal_at(0.5)
    goal.check_for(robot)
    np.testing.assert_allclose(goal.pose, traj.sample(0.5).pose)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: paths.line(np.eye(4), np.eye(4) * 2, duration_s=1.0), "T1"),
        (lambda: paths.line(np.eye(4), np.eye(4), [0.0], [0.0, 1.0], duration_s=1.0), "p_end"),
        (lambda: paths.line(np.eye(4), np.eye(4)), "exactly one"),
        (
            lambda: paths.line(np.eye(4), np.eye(4), duration_s=1.0, limits=paths.HandLimits()),
            "exactly one",
        ),
        (lambda: paths.line(np.eye(4), np.eye(4), duration_s=-1.0), "duration_s"),
        (lambda: paths.line(np.eye(4), np.eye(4), duration_s=1.0, law="cubic"), "law"),
        (
            lambda: paths.hold(np.eye(4), [0.0], [1.0], limits=paths.HandLimits(speed_m_s=1.0)),
            "unbounded",
        ),
        (lambda: paths.arc(np.eye(4), [0, 0, 0], [0, 0, 0], 1.0, duration_s=1.0), "axis"),
        (lambda: paths.arc(np.eye(4), [0, 0, 0], [0, 0, 1], math.nan, duration_s=1.0), "angle"),
        (lambda: paths.waypoints([np.eye(4)], duration_s=1.0), "poses"),
        (lambda: paths.waypoints([np.eye(4), np.eye(4)], duration_s=1.0), "same"),
        (lambda: paths.HandLimits(speed_m_s=-1.0), "speed_m_s"),
        (lambda: paths.HandLimits(speed_m_s=math.nan), "speed_m_s"),
        (lambda: paths.line(np.eye(4), np.eye(4), duration_s=1.0).sample(math.nan), "t"),
    ],
)
def test_bad_trajectory_input_raises_named_errors(make: object, match: str) -> None:
    """Malformed poses, p, timing and limits raise InvalidInputError naming the field."""
    with pytest.raises(sm.InvalidInputError, match=match):
        make()  # type: ignore[operator]


def test_arc_axis_of_huge_magnitude_normalises() -> None:
    """An axis like (1e308, 1e308, 0) normalises without overflow (to (1, 1, 0)/√2)."""
    traj = paths.arc(np.eye(4), [0.0, 0.0, 0.0], [1e308, 1e308, 0.0], 1.0, duration_s=1.0)
    geometry = traj.geometry
    assert isinstance(geometry, paths.geometry.ArcGeometry)
    np.testing.assert_allclose(geometry.a, np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0))
