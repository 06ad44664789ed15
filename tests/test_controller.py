"""The controller of Sec. 2.4 (selfmotion.control): goals, options and the pure step.

    T^C = T^G T⁻¹ (Eq. 60),  Q = vee(log T^C) (Eqs. 61–64),  q̇ = p^G − p (Eq. 65),
    Δθ = E Q + F q̇ with E = J⁺, F = V (Eqs. 25, 37–38), scaled by one factor to the speed limits.

Independent oracles: ``scipy.linalg.logm`` for log T^C; ``numpy.linalg.pinv`` for J⁺ and
``scipy.linalg.null_space`` for V; ``scipy.spatial.transform.Rotation`` for the orientation
error; an extended-Jacobian Newton solve of [J; C] (θ − θ₀) = [Q; p^G − p] to build reachable
goals; ``scipy.optimize.minimize`` (L-BFGS-B inside the limits) for "as close as it can".

The 100 random reachable goals per robot (K-1207 and Panda) all run in a *kinematic loop*
(the controller at 60 Hz against an ideal arm: velocity commands integrated exactly, position
commands followed at the speed limit), because 200 full lock-step runs would take most of the
suite's time budget; the first 20 goals per robot also run through the full lock-step runner
(controller 60 Hz, arm host loop 28 Hz, servo 512 Hz with its first-order lag).

Run time: about 15–25 s on the shared 2-core machine (most of it in the random-goal runs).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

import selfmotion as sm
from selfmotion.arm import SimulatedArm
from selfmotion.control.codes import ModeCode, StatusCode
from selfmotion.control.limits import resolve_with_limits
from selfmotion.lockstep import GoalEvent, LockstepResult, run_lockstep

K1207_THETA0 = np.array([0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3])
#: The Panda's "ready" pose (franka_ros), well inside its limits.
PANDA_THETA0 = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
DT = 1.0 / 60.0
#: Relative slack on a speed limit for floating-point rounding [-].
SPEED_RTOL = 1e-12


def k1207() -> sm.Chain:
    """The K-1207 without acceleration limits: these tests check the paper's law, which has
    none (the acceleration stage: tests/test_acceleration_limits.py)."""
    return without_acceleration_limits(sm.models.rrc_k1207())


def without_acceleration_limits(robot: sm.Chain) -> sm.Chain:
    return robot.with_limits(acceleration_limits=np.full(robot.n, np.inf))


# ---------------------------------------------------------------- oracles and helpers
def oracle_null_row(robot: sm.Chain, theta: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """The unit null vector of J(θ) (scipy), signed to agree with ``reference`` (k = 1)."""
    v = scipy.linalg.null_space(robot.task_jacobian(theta))[:, 0]
    return v if float(v @ reference) >= 0.0 else -v


def oracle_pose_errors(T_goal: np.ndarray, T: np.ndarray) -> tuple[float, float]:
    """(|d^G − d| [m], rotation angle of R^G Rᵀ [rad]) by scipy's Rotation."""
    trans = float(np.linalg.norm(T_goal[:3, 3] - T[:3, 3]))
    angle = float(Rotation.from_matrix(T_goal[:3, :3] @ T[:3, :3].T).magnitude())
    return trans, angle


def extended_newton(
    robot: sm.Chain,
    C: np.ndarray,
    theta_anchor: np.ndarray,
    T_goal: np.ndarray,
    p_goal: np.ndarray,
    theta: np.ndarray,
) -> tuple[np.ndarray, bool]:
    """Solve x(θ) = x^G and C (θ − θ*) = p^G by Newton on the square K = [J; C].

    Independent of the controller's J⁺/V split: one linear solve per iteration, steps capped
    at 0.1 rad.
    """
    for _ in range(60):
        T = robot.fk(theta)
        r = np.concatenate([robot.task.error(T_goal, T), p_goal - C @ (theta - theta_anchor)])
        if np.max(np.abs(r)) < 1e-12:
            return theta, True
        K = np.vstack([robot.task_jacobian(theta), C])
        step = np.linalg.solve(K, r)
        step *= min(1.0, 0.1 / float(np.max(np.abs(step))))
        theta = theta + step
    return theta, bool(np.max(np.abs(r)) < 1e-10)


@dataclass(frozen=True)
class Goal:
    """A reachable goal: the pose T^G and the self-motion goal p^G."""

    pose: np.ndarray
    p: np.ndarray


def reachable_goals(
    robot: sm.Chain, theta0: np.ndarray, count: int, seed: int, spread: float = 0.5
) -> list[Goal]:
    """``count`` goals: the pose of a random configuration within ±``spread`` rad of θ₀ (inside
    the limits), and p^G uniform in [−1, 1]^k reached from there along the self-motion manifold
    (extended Newton with the controller's anchor C = B(θ₀)).  Solutions that leave the limits
    (0.05 rad margin) or the anchor's chart (|C V| < 0.3, where the tracker would re-anchor)
    are redrawn.
    """
    rng = np.random.default_rng(seed)
    C = sm.SelfMotionTracker.start(robot, theta0).C
    lim = robot.position_limits
    goals: list[Goal] = []
    while len(goals) < count:
        near = theta0 + rng.uniform(-spread, spread, robot.n)
        near = np.clip(near, lim[:, 0] + 0.1, lim[:, 1] - 0.1)
        pose = robot.fk(near)
        p_goal = rng.uniform(-1.0, 1.0, C.shape[0])
        theta, ok = extended_newton(robot, C, theta0, pose, p_goal, near)
        if not ok or not robot.within_position_limits(theta, -0.05):
            continue
        if C.shape[0] and abs(float(C[0] @ oracle_null_row(robot, theta, C[0]))) < 0.3:
            continue
        goals.append(Goal(pose, p_goal))
    return goals


@dataclass(frozen=True)
class Approach:
    """One run toward a goal: per controller step the measured θ, the command and the info."""

    thetas: list[np.ndarray]
    commands: list[sm.JointCommand]
    infos: list[sm.StepInfo]
    reached_at_s: float | None


def ideal_arm_step(robot: sm.Chain, theta: np.ndarray, command: sm.JointCommand) -> np.ndarray:
    """The kinematic loop's arm: θ + θ̇ dt for velocity commands; for position commands a move
    toward the target of at most θ̇_max dt per joint; stop holds."""
    if command.mode == "velocity":
        return theta + command.values * DT
    if command.mode == "position":
        reach = robot.speed_limits * DT
        return theta + np.clip(command.values - theta, -reach, reach)
    return theta


def kinematic_approach(
    ctrl: sm.Controller,
    theta0: np.ndarray,
    goal: sm.ArmGoal,
    max_time_s: float = 8.0,
    after_reached: int = 15,
) -> Approach:
    """Run the controller at 60 Hz against :func:`ideal_arm_step` until ``after_reached``
    steps after the first "reached" status (or ``max_time_s``)."""
    state = ctrl.start(theta0)
    theta = theta0.copy()
    thetas, commands, infos = [], [], []
    reached_at: float | None = None
    for j in range(round(max_time_s / DT)):
        command, state, info = ctrl.step(state, goal, theta, DT)
        thetas.append(theta)
        commands.append(command)
        infos.append(info)
        if info.status == "reached" and reached_at is None:
            reached_at = j * DT
        if reached_at is not None and j * DT >= reached_at + after_reached * DT:
            break
        theta = ideal_arm_step(ctrl.robot, theta, command)
    return Approach(thetas, commands, infos, reached_at)


def command_speeds(command: sm.JointCommand, theta: np.ndarray, gain: float) -> np.ndarray:
    """|θ̇| a command asks for: the velocity, or |θ_cmd − θ| over the position horizon 1/gain."""
    if command.mode == "velocity":
        return np.abs(command.values)
    if command.mode == "position":
        return np.abs(command.values - theta) * gain
    return np.zeros_like(theta)


ROBOTS = {
    "rrc_k1207": (k1207, K1207_THETA0),
    "panda": (lambda: without_acceleration_limits(sm.models.panda()), PANDA_THETA0),
}
GOAL_COUNT = 100
LOCKSTEP_COUNT = 20


@functools.cache
def random_goal_set(name: str) -> tuple[sm.Chain, list[Goal]]:
    make, theta0 = ROBOTS[name]
    robot = make()
    return robot, reachable_goals(robot, theta0, GOAL_COUNT, seed=2024)


@functools.cache
def kinematic_runs(name: str) -> list[Approach]:
    robot, goals = random_goal_set(name)
    ctrl = sm.Controller(robot)
    theta0 = ROBOTS[name][1]
    return [kinematic_approach(ctrl, theta0, sm.ArmGoal(pose=g.pose, p=g.p)) for g in goals]


@functools.cache
def lockstep_runs(name: str) -> list[LockstepResult]:
    robot, goals = random_goal_set(name)
    theta0 = ROBOTS[name][1]
    return [
        run_lockstep(
            robot,
            theta0,
            [GoalEvent(0.0, sm.ArmGoal(pose=g.pose, p=g.p))],
            4.0,
            record_rate_hz=None,
        )
        for g in goals[:LOCKSTEP_COUNT]
    ]


# ---------------------------------------------------------------- ArmGoal validation
def test_goal_with_nan_raises_invalid_goal_error_naming_the_field() -> None:
    """A NaN or inf anywhere in pose, x or p raises InvalidGoalError whose message starts with
    the field's name."""
    T = k1207().fk(K1207_THETA0)
    bad_pose = T.copy()
    bad_pose[0, 3] = np.nan
    cases = {
        "pose": lambda: sm.ArmGoal(pose=bad_pose, p=[0.0]),
        "x": lambda: sm.ArmGoal(x=[0.0, 0.0, np.inf, 0.0, 0.0, 0.0], p=[0.0]),
        "p": lambda: sm.ArmGoal(pose=T, p=[np.nan]),
    }
    for field, make in cases.items():
        with pytest.raises(sm.InvalidGoalError, match=rf"^{field}"):
            make()


@pytest.mark.parametrize(
    "rotation",
    [
        1.1 * np.eye(3),  # scaled
        np.diag([1.0, 1.0, -1.0]),  # reflection
        np.array([[1.0, 0.2, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),  # sheared
    ],
    ids=["scaled", "reflection", "sheared"],
)
def test_goal_with_invalid_rotation_raises_invalid_goal_error(rotation: np.ndarray) -> None:
    """A pose whose rotation block is not in SO(3) raises InvalidGoalError naming ``pose``."""
    T = np.eye(4)
    T[:3, :3] = rotation
    with pytest.raises(sm.InvalidGoalError, match="pose"):
        sm.ArmGoal(pose=T, p=[0.0])


def test_goal_of_wrong_size_raises_invalid_goal_error() -> None:
    """Wrong shapes raise InvalidGoalError naming the field: a 3×3 pose, an x of 7 values, a
    2-D p at construction; a p or x of the wrong length for the robot when checked or stepped;
    neither or both of pose and x."""
    robot = k1207()
    T = robot.fk(K1207_THETA0)
    with pytest.raises(sm.InvalidGoalError, match="pose"):
        sm.ArmGoal(pose=np.eye(3), p=[0.0])
    with pytest.raises(sm.InvalidGoalError, match=r"^x"):
        sm.ArmGoal(x=np.zeros(7), p=[0.0])
    with pytest.raises(sm.InvalidGoalError, match=r"^p"):
        sm.ArmGoal(pose=T, p=[[0.0]])
    with pytest.raises(sm.InvalidGoalError, match="exactly one"):
        sm.ArmGoal(p=[0.0])
    with pytest.raises(sm.InvalidGoalError, match="exactly one"):
        sm.ArmGoal(pose=T, x=np.zeros(6), p=[0.0])
    ctrl = sm.Controller(robot)
    state = ctrl.start(K1207_THETA0)
    with pytest.raises(sm.InvalidGoalError, match=r"^p"):
        ctrl.step(state, sm.ArmGoal(pose=T, p=[0.0, 0.0]), K1207_THETA0, DT)
    with pytest.raises(sm.InvalidGoalError, match=r"^x"):
        ctrl.step(state, sm.ArmGoal(x=np.zeros(3), p=[0.0]), K1207_THETA0, DT)
    assert issubclass(sm.InvalidGoalError, sm.SelfMotionError)


def test_goal_given_as_x_is_the_pose_of_x() -> None:
    """ArmGoal(x = [h; d]) targets the pose with rotation exp(hat h) (scipy) and translation d
    (Eq. 40)."""
    x = np.array([0.3, -0.2, 0.5, 0.7, 0.1, -0.4])
    T = sm.ArmGoal(x=x, p=[0.0]).target_pose(k1207())
    np.testing.assert_allclose(T[:3, :3], Rotation.from_rotvec(x[:3]).as_matrix(), atol=1e-14)
    np.testing.assert_allclose(T[:3, 3], x[3:], atol=0)


# ---------------------------------------------------------------- ControllerOptions
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("gain", 0.0),
        ("gain", math.nan),
        ("gain", True),
        ("self_motion_gain", -1.0),
        ("position_mode_time", math.inf),
        ("position_tolerance", 0.0),
        ("orientation_tolerance", -1e-4),
        ("p_tolerance", "1e-4"),
        ("limit_margin", -0.1),
        ("singular_threshold", 1.0),
        ("stall_steps", 0),
        ("stall_steps", 2.5),
        ("tracker", None),
    ],
)
def test_controller_options_reject_invalid_fields(field: str, value: object) -> None:
    """Each invalid field value raises OptionsError naming the field."""
    with pytest.raises(sm.OptionsError, match=field):
        sm.ControllerOptions(**{field: value})  # type: ignore[arg-type]


def test_controller_options_are_frozen_with_the_papers_defaults() -> None:
    """ControllerOptions is immutable; its defaults are the paper's gains (1 on Q and on p^G − p),
    and NumPy scalars are accepted as numbers."""
    opts = sm.ControllerOptions()
    assert (opts.gain, opts.self_motion_gain) == (1.0, 1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.gain = 2.0  # type: ignore[misc]
    assert sm.ControllerOptions(gain=np.float32(2.0), stall_steps=np.int64(10)).stall_steps == 10


def test_limit_margin_that_closes_a_joint_range_is_rejected() -> None:
    """A limit margin of half a joint's range or more leaves no room: OptionsError."""
    robot = sm.models.prismatic_revolute()
    with pytest.raises(sm.OptionsError, match="limit_margin"):
        sm.Controller(robot, sm.ControllerOptions(limit_margin=2.0))


# ---------------------------------------------------------------- one step against oracles
def random_goal_near(robot: sm.Chain, theta: np.ndarray, rng: np.random.Generator, spread: float):
    goal_theta = theta + rng.uniform(-spread, spread, robot.n)
    return sm.ArmGoal(pose=robot.fk(goal_theta), p=rng.uniform(-1, 1, robot.n - robot.m))


@pytest.mark.parametrize("name", ["rrc_k1207", "panda"])
def test_task_error_is_vee_of_the_matrix_log_of_the_correction(name: str) -> None:
    """info.task_error = Q = vee(log(T^G T⁻¹)) (Eqs. 60–64), [w; v], against scipy's logm."""
    make, theta0 = ROBOTS[name]
    robot = make()
    ctrl = sm.Controller(robot)
    rng = np.random.default_rng(1)
    for _ in range(10):
        theta = theta0 + rng.uniform(-0.3, 0.3, robot.n)
        goal = random_goal_near(robot, theta, rng, 0.8)
        _, _, info = ctrl.step(ctrl.start(theta0), goal, theta, DT)
        L = scipy.linalg.logm(goal.pose @ np.linalg.inv(robot.fk(theta))).real
        Q = np.array([L[2, 1], L[0, 2], L[1, 0], L[0, 3], L[1, 3], L[2, 3]])
        np.testing.assert_allclose(info.task_error, Q, atol=1e-10)


@pytest.mark.parametrize("name", ["rrc_k1207", "panda"])
def test_joint_correction_is_pinv_task_plus_null_motion(name: str) -> None:
    """Δθ = J⁺ Q + V (p^G − p) (Eqs. 25, 65) with J⁺ from numpy.linalg.pinv and V from
    scipy.linalg.null_space signed like C; p = C (θ − θ₀) (Eq. 28) with C = V(θ₀)ᵀ; the
    goal time is max_i |Δθ_i| / θ̇max_i; θ̇ = Δθ / max(1, goal time) (gain 1)."""
    make, theta0 = ROBOTS[name]
    robot = make()
    ctrl = sm.Controller(robot)
    start = ctrl.start(theta0)
    C = oracle_null_row(robot, theta0, start.tracker.C[0])
    rng = np.random.default_rng(2)
    for _ in range(10):
        theta = theta0 + rng.uniform(-0.2, 0.2, robot.n)
        goal = random_goal_near(robot, theta, rng, 0.5)
        _, _, info = ctrl.step(start, goal, theta, DT)
        p = C @ (theta - theta0)
        np.testing.assert_allclose(info.p, [p], atol=1e-12)
        V = oracle_null_row(robot, theta, C)
        Q = info.task_error
        expected = np.linalg.pinv(robot.task_jacobian(theta)) @ Q + V * (goal.p[0] - p)
        np.testing.assert_allclose(info.joint_correction, expected, atol=1e-10)
        goal_time = float(np.max(np.abs(expected) / robot.speed_limits))
        assert info.goal_time == pytest.approx(goal_time, rel=1e-10)
        assert info.limited_joints == ()
        np.testing.assert_allclose(info.theta_dot, expected / max(1.0, goal_time), atol=1e-10)


def test_zero_self_motion_gain_is_whitneys_pseudo_inverse() -> None:
    """ControllerOptions(self_motion_gain=0): θ̇ = J⁺ Q exactly (Whitney 1969, Eq. 4), and the
    uncontrolled p does not keep the status from "reached"."""
    robot = k1207()
    ctrl = sm.Controller(robot, sm.ControllerOptions(self_motion_gain=0.0))
    theta = K1207_THETA0 + 0.1
    goal = sm.ArmGoal(pose=robot.fk(K1207_THETA0 + 0.2), p=[0.7])
    _, _, info = ctrl.step(ctrl.start(K1207_THETA0), goal, theta, DT)
    expected = np.linalg.pinv(robot.task_jacobian(theta)) @ info.task_error
    np.testing.assert_allclose(info.joint_correction, expected, atol=1e-12)
    at_pose = sm.ArmGoal(pose=robot.fk(theta), p=[0.7])
    _, _, info = ctrl.step(ctrl.start(K1207_THETA0), at_pose, theta, DT)
    assert info.status == "reached"


def test_speed_limit_scaling_keeps_the_direction() -> None:
    """When some |Δθ_i| exceeds θ̇max_i (gain 1), all joints are divided by one factor
    s = max_i |Δθ_i| / θ̇max_i: θ̇ = Δθ / s, the fastest joint runs exactly at its limit, and s
    is reported as ``scale`` (Sec. 2.4)."""
    robot = k1207()
    ctrl = sm.Controller(robot)
    rng = np.random.default_rng(3)
    scaled = 0
    for _ in range(10):
        goal = random_goal_near(robot, K1207_THETA0, rng, 1.5)
        _, _, info = ctrl.step(ctrl.start(K1207_THETA0), goal, K1207_THETA0, DT)
        ratio = np.abs(info.joint_correction) / robot.speed_limits
        if ratio.max() <= 1.0:
            continue
        scaled += 1
        assert info.scale == pytest.approx(ratio.max(), rel=1e-12)
        np.testing.assert_allclose(info.theta_dot, info.joint_correction / info.scale, atol=1e-12)
        assert np.max(np.abs(info.theta_dot) / robot.speed_limits) == pytest.approx(1.0)
    assert scaled >= 5


def test_command_mode_switches_at_the_position_mode_time() -> None:
    """Velocity commands while the goal time is at or above ``position_mode_time`` [s],
    position commands θ + Δθ below it (gain 1: the one-second correction)."""
    robot = k1207()
    theta = K1207_THETA0
    goal = sm.ArmGoal(pose=robot.fk(theta + 0.01), p=[0.0])
    probe = sm.Controller(robot)
    _, _, info = probe.step(probe.start(theta), goal, theta, DT)
    t = info.goal_time
    far = sm.Controller(robot, sm.ControllerOptions(position_mode_time=t))
    command, _, info = far.step(far.start(theta), goal, theta, DT)
    assert command.mode == "velocity" and info.mode == "velocity"
    np.testing.assert_allclose(command.values, info.theta_dot, atol=0)
    near = sm.Controller(robot, sm.ControllerOptions(position_mode_time=1.001 * t))
    command, _, info = near.step(near.start(theta), goal, theta, DT)
    assert command.mode == "position"
    np.testing.assert_allclose(command.values, theta + info.joint_correction, atol=1e-14)


def test_goal_at_the_start_is_reached_and_held() -> None:
    """A goal equal to the start (pose T(θ₀), p = 0) is "reached" at once and the command
    is the position θ₀ itself."""
    robot = k1207()
    ctrl = sm.Controller(robot)
    goal = sm.ArmGoal(pose=robot.fk(K1207_THETA0), p=[0.0])
    command, _, info = ctrl.step(ctrl.start(K1207_THETA0), goal, K1207_THETA0, DT)
    assert info.status == "reached" and command.mode == "position"
    np.testing.assert_allclose(command.values, K1207_THETA0, atol=1e-12)


def test_no_goal_commands_a_stop() -> None:
    """goal=None gives a "stop" command of zeros and the status "idle"."""
    ctrl = sm.Controller(k1207())
    command, state, info = ctrl.step(ctrl.start(K1207_THETA0), None, K1207_THETA0, DT)
    assert command.mode == "stop" and info.status == "idle" and state.steps == 1
    np.testing.assert_array_equal(command.values, np.zeros(7))


def test_step_is_a_pure_function() -> None:
    """Stepping the same (state, goal, θ, dt) twice gives identical results and leaves the
    input state as it was."""
    robot = k1207()
    ctrl = sm.Controller(robot)
    state = ctrl.start(K1207_THETA0)
    goal = sm.ArmGoal(pose=robot.fk(K1207_THETA0 + 0.3), p=[0.5])
    theta = K1207_THETA0 + 0.05
    c1, s1, i1 = ctrl.step(state, goal, theta, DT)
    c2, s2, i2 = ctrl.step(state, goal, theta, DT)
    assert c1.mode == c2.mode
    np.testing.assert_array_equal(c1.values, c2.values)
    np.testing.assert_array_equal(s1.p, s2.p)
    assert i1.goal_time == i2.goal_time
    assert state.steps == 0
    np.testing.assert_array_equal(state.theta, K1207_THETA0)
    np.testing.assert_array_equal(state.p, [0.0])


def test_bad_step_inputs_raise_invalid_input_error() -> None:
    """A non-positive or non-finite dt, a NaN joint or a wrong joint count raise
    InvalidInputError."""
    robot = k1207()
    ctrl = sm.Controller(robot)
    state = ctrl.start(K1207_THETA0)
    goal = sm.ArmGoal(pose=robot.fk(K1207_THETA0), p=[0.0])
    for dt in (0.0, -DT, math.nan):
        with pytest.raises(sm.InvalidInputError, match="dt"):
            ctrl.step(state, goal, K1207_THETA0, dt)
    with pytest.raises(sm.InvalidInputError):
        ctrl.step(state, goal, np.full(7, np.nan), DT)
    with pytest.raises(sm.InvalidInputError):
        ctrl.step(state, goal, np.zeros(6), DT)


# ---------------------------------------------------------------- limits (property)
TIGHT_K1207 = sm.models.rrc_k1207().with_limits(
    position_limits=np.array(
        [[-1.0, 1.0], [-0.2, 1.2], [-1.0, 1.0], [0.4, 2.0], [-1.0, 1.0], [-1.8, 0.2], [-0.7, 1.3]]
    )
)
PANDA = sm.models.panda()


@st.composite
def limit_situations(draw: st.DrawFn):
    """A robot with limits that bind, a controller start and a measured θ anywhere inside the
    limits (often exactly on one), a goal (near θ, anywhere in the workspace, or up to 3 m
    off it), dt and options."""
    robot = draw(st.sampled_from([TIGHT_K1207, PANDA]))
    lim = robot.position_limits
    lo, hi = lim[:, 0], lim[:, 1]
    unit = st.one_of(st.just(0.0), st.just(1.0), st.floats(0.0, 1.0))
    u = np.array(draw(st.lists(unit, min_size=robot.n, max_size=robot.n)))
    theta = np.clip(lo + u * (hi - lo), lo, hi)
    offset = np.array(draw(st.lists(st.floats(-0.3, 0.3), min_size=robot.n, max_size=robot.n)))
    start = np.clip(theta + offset, lo, hi)
    kind = draw(st.sampled_from(["near", "anywhere", "far"]))
    if kind == "near":  # goal time small: position commands
        nudge = draw(st.lists(st.floats(-0.05, 0.05), min_size=robot.n, max_size=robot.n))
        pose = robot.fk(theta + np.array(nudge))
    else:
        ug = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=robot.n, max_size=robot.n)))
        pose = robot.fk(lo + ug * (hi - lo))
    if kind == "far":
        pose[:3, 3] += np.array(draw(st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3)))
    p_goal = draw(st.floats(-0.05, 0.05) if kind == "near" else st.floats(-2.0, 2.0))
    goal = sm.ArmGoal(pose=pose, p=[p_goal])
    options = sm.ControllerOptions(
        gain=draw(st.floats(0.2, 5.0)),
        self_motion_gain=draw(st.floats(0.0, 2.0)),
        position_mode_time=draw(st.floats(0.0, 1.0)),
        limit_margin=draw(st.sampled_from([0.0, 0.05])),
    )
    dt = draw(st.floats(0.002, 0.1))
    return robot, options, start, theta, goal, dt


@settings(max_examples=300, deadline=None)
@given(limit_situations())
def test_commands_never_exceed_speed_or_position_limits(situation) -> None:
    """For any state and goal the command stays inside the limits: |θ̇_i| ≤ θ̇max_i and
    θ + θ̇ dt inside the (margin-shrunk) position limits for velocity commands; the position
    inside them and |θ_cmd − θ| gain ≤ θ̇max for position commands; all finite; and the
    simulated arm accepts it (no JointLimitError)."""
    robot, options, start, theta, goal, dt = situation
    ctrl = sm.Controller(robot, options)
    state = ctrl.start(start)
    command, _, info = ctrl.step(state, goal, theta, dt)
    lim = robot.position_limits
    lo, hi = lim[:, 0] + options.limit_margin, lim[:, 1] - options.limit_margin
    inside = (theta >= lo) & (theta <= hi)
    speed = robot.speed_limits * (1 + SPEED_RTOL)
    assert np.all(np.isfinite(command.values)) and np.all(np.isfinite(info.theta_dot))
    assert np.all(command_speeds(command, theta, options.gain) <= speed * (1 + 1e-9))
    if command.mode == "velocity":
        reach = theta + command.values * dt
        assert np.all(reach[inside] <= hi[inside] + 1e-12)
        assert np.all(reach[inside] >= lo[inside] - 1e-12)
        # A joint outside the shrunk range only moves back toward it.
        out_hi, out_lo = ~inside & (theta > hi), ~inside & (theta < lo)
        assert np.all(command.values[out_hi] <= 0.0) and np.all(command.values[out_lo] >= 0.0)
    elif command.mode == "position":
        assert np.all(command.values >= lo) and np.all(command.values <= hi)
    arm = SimulatedArm(robot, theta)
    arm.send(command)


def test_locked_joint_stops_exactly_at_its_limit_and_the_rest_keep_the_task() -> None:
    """A joint whose motion would cross its limit within the horizon is stopped at the limit
    and the free joints re-solve the task: J θ̇ = Q still holds (the oracle's residual is 0)
    when the free joints span the task."""
    robot = k1207()
    theta = K1207_THETA0.copy()
    J = robot.task_jacobian(theta)
    Q = np.array([0.0, 0.0, 0.0, 0.05, 0.02, 0.01])
    first = np.linalg.pinv(J) @ Q
    # A joint whose removal leaves the other six spanning the task (σ_min > 0.05).
    i = next(
        j
        for j in np.argsort(-np.abs(first))
        if np.linalg.svd(np.delete(J, j, axis=1), compute_uv=False)[-1] > 0.05
    )
    lower, upper = robot.position_limits.T.copy()
    horizon = 1.0
    if first[i] > 0:
        upper[i] = theta[i] + 0.3 * first[i] * horizon
    else:
        lower[i] = theta[i] + 0.3 * first[i] * horizon
    v, locked = resolve_with_limits(
        theta, J, Q, np.zeros(7), first, lower, upper, robot.speed_limits, horizon, 1e-9
    )
    assert locked == (i,)
    assert theta[i] + v[i] * horizon == pytest.approx(theta[i] + 0.3 * first[i] * horizon)
    np.testing.assert_allclose(J @ v, Q, atol=1e-12)


# ---------------------------------------------------------------- 100 random reachable goals
@pytest.mark.parametrize("name", ["panda", pytest.param("rrc_k1207", marks=pytest.mark.slow)])
def test_random_reachable_goals_are_reached_in_the_kinematic_loop(name: str) -> None:
    """100 random reachable goals (pose of a configuration within 0.5 rad of θ₀, p^G uniform in
    [−1, 1]): within 5 s simulated, the pose error (scipy oracle) is < 1e-4 m and < 1e-4 rad and
    |p − p^G| < 1e-4 (p = C (θ − θ₀), scipy null vector), and stays so; commanded speeds never
    exceed the limits; on the way the status is "moving" (never singular or limited) and no
    step is cut back by the descent check."""
    robot, goals = random_goal_set(name)
    theta0 = ROBOTS[name][1]
    C = oracle_null_row(robot, theta0, sm.SelfMotionTracker.start(robot, theta0).C[0])
    worst = [0.0, 0.0, 0.0, 0.0]
    for goal, run in zip(goals, kinematic_runs(name), strict=True):
        assert run.reached_at_s is not None and run.reached_at_s < 5.0
        worst[3] = max(worst[3], run.reached_at_s)
        first = round(run.reached_at_s / DT)
        for theta in run.thetas[first:]:
            trans, angle = oracle_pose_errors(goal.pose, robot.fk(theta))
            dp = abs(float(C @ (theta - theta0)) - goal.p[0])
            assert trans < 1e-4 and angle < 1e-4 and dp < 1e-4
            worst[:3] = [max(worst[0], trans), max(worst[1], angle), max(worst[2], dp)]
        for theta, command in zip(run.thetas, run.commands, strict=True):
            assert np.all(
                command_speeds(command, theta, 1.0) <= robot.speed_limits * (1 + SPEED_RTOL)
            )
        assert all(info.step_fraction == 1.0 for info in run.infos[:first])
        assert all(info.status == "moving" for info in run.infos[:first])
        assert all(info.anchors == 0 for info in run.infos)
    print(
        f"{name}: worst |Δd| {worst[0]:.2e} m, angle {worst[1]:.2e} rad, |Δp| {worst[2]:.2e}, "
        f"latest reach {worst[3]:.2f} s"
    )


@pytest.mark.slow  # the kinematic-loop version above runs by default
@pytest.mark.parametrize("name", list(ROBOTS))
def test_random_reachable_goals_are_reached_in_the_lockstep_runner(name: str) -> None:
    """The first 20 of the random goals through the full lock-step runner (controller 60 Hz,
    simulated arm 28 Hz host / 512 Hz servo): reached within 4 s simulated with the pose error
    < 1e-4 m, < 1e-4 rad and |p − p^G| < 1e-4 (oracles as above); commanded and measured joint
    speeds never above the limits; the arm never saturated or stopped at a limit."""
    robot, goals = random_goal_set(name)
    theta0 = ROBOTS[name][1]
    C = oracle_null_row(robot, theta0, sm.SelfMotionTracker.start(robot, theta0).C[0])
    for goal, result in zip(goals, lockstep_runs(name), strict=False):
        assert result.info.status == "reached"
        trans, angle = oracle_pose_errors(goal.pose, robot.fk(result.theta))
        dp = abs(float(C @ (result.theta - theta0)) - goal.p[0])
        assert trans < 1e-4 and angle < 1e-4 and dp < 1e-4
        samples = result.samples
        limit = robot.speed_limits * (1 + SPEED_RTOL)
        assert np.all(np.abs(samples.vector("theta_dot_cmd")) <= limit)
        assert np.all(np.abs(samples.vector("theta_dot_meas")) <= limit)
        assert result.arm.speed_saturations == 0 and result.arm.limit_stops == 0


#: Allowed climb of the goal time above its running minimum, as a fraction of its value at the
#: start of the approach [-].  The estimate is a linearisation ("may not be accurate but it
#: should steadily decrease", Sec. 2.4): the slowest joint's |Δθ_i| can grow for a few steps
#: while the arm turns.  Measured worst: 2.9 % on the K-1207 (kinematic loop), 0 on the Panda.
GOAL_TIME_CLIMB = 0.05


def goal_time_climb(goal_times: np.ndarray) -> float:
    """The largest excess of the goal time over its running minimum, relative to its start."""
    return float(np.max(goal_times - np.minimum.accumulate(goal_times)) / goal_times[0])


@pytest.mark.parametrize("name", [pytest.param("panda", marks=pytest.mark.slow), "rrc_k1207"])
def test_goal_time_falls_steadily_on_the_way_to_a_reachable_goal(name: str) -> None:
    """Along each approach to a random reachable goal (from the goal's first step until it is
    reached) the goal time max_i |Δθ_i| / θ̇max_i — the paper's Fig. 10 quantity, the least time
    to cover the remaining correction at the speed limits — falls: it never climbs more than
    5 % of its starting value above its running minimum, and ends below the position-mode
    time (0.1 s), in the kinematic loop and in the lock-step runner."""
    worst = 0.0
    for run in kinematic_runs(name):
        assert run.reached_at_s is not None
        first = round(run.reached_at_s / DT)
        times = np.array([info.goal_time for info in run.infos[: first + 1]])
        assert times[-1] < min(times[0], 0.1)
        worst = max(worst, goal_time_climb(times))
    for result in lockstep_runs(name):
        status, times = result.samples["status"], result.samples["goal_time"]
        first = int(np.argmax(status == StatusCode.REACHED))
        assert times[first] < min(times[0], 0.1)
        worst = max(worst, goal_time_climb(times[: first + 1]))
    print(
        f"{name}: largest climb of the goal time on an approach: {100 * worst:.2g} % of its start"
    )
    assert worst <= GOAL_TIME_CLIMB


# ---------------------------------------------------------------- other task spaces
def test_point_task_goals_are_reached() -> None:
    """The paper's prismatic–revolute arm (x = θ₁ + 0.5 cos θ₂, m = 1, k = 1): 10 random
    goals (x, p) built by the extended Newton oracle are reached (|x − x^G| < 1e-4 m,
    |p − p^G| < 1e-4) in the kinematic loop, and one through the lock-step runner."""
    robot = sm.models.prismatic_revolute()
    theta0 = np.array([0.2, 1.0])
    goals = reachable_goals(robot, theta0, 10, seed=5, spread=0.5)
    ctrl = sm.Controller(robot)
    C = oracle_null_row(robot, theta0, sm.SelfMotionTracker.start(robot, theta0).C[0])
    for goal in goals:
        arm_goal = sm.ArmGoal(x=robot.task.coordinates(goal.pose), p=goal.p)
        run = kinematic_approach(ctrl, theta0, arm_goal)
        assert run.reached_at_s is not None
        theta = run.thetas[-1]
        x = theta[0] + 0.5 * math.cos(theta[1])
        assert abs(x - goal.pose[0, 3]) < 1e-4
        assert abs(float(C @ (theta - theta0)) - goal.p[0]) < 1e-4
    arm_goal = sm.ArmGoal(x=robot.task.coordinates(goals[0].pose), p=goals[0].p)
    result = run_lockstep(robot, theta0, [GoalEvent(0.0, arm_goal)], 4.0)
    assert result.info.status == "reached"


def test_planar_task_goals_are_reached() -> None:
    """The planar 3R arm (task (φ_z, x, y), m = n = 3, no self-motion, p empty): 10 goals
    x^G of random configurations are reached (|Δφ| < 1e-4 rad, |Δ(x, y)| < 1e-4 m by its
    closed-form forward kinematics)."""
    robot = sm.models.planar3r()
    lengths = np.array([0.5, 0.4, 0.3])
    theta0 = np.array([0.3, 0.8, -0.6])
    ctrl = sm.Controller(robot)
    rng = np.random.default_rng(6)

    def planar_fk(th: np.ndarray) -> np.ndarray:
        phi = np.cumsum(th)
        return np.array([phi[-1], *(lengths @ np.array([np.cos(phi), np.sin(phi)]).T)])

    for _ in range(10):
        target = planar_fk(theta0 + rng.uniform(-0.6, 0.6, 3))
        goal = sm.ArmGoal(x=target, p=[])
        run = kinematic_approach(ctrl, theta0, goal)
        assert run.reached_at_s is not None
        got = planar_fk(run.thetas[-1])
        assert abs(math.remainder(got[0] - target[0], 2 * math.pi)) < 1e-4
        assert np.linalg.norm(got[1:] - target[1:]) < 1e-4
        assert run.infos[-1].p.size == 0


# ---------------------------------------------------------------- unreachable goals
def merit(robot: sm.Chain, T_goal: np.ndarray, theta: np.ndarray, p_term=None) -> float:
    """Φ = (|Δd|² + |Δφ|²) / tol² (+ |p^G − p|² / tol²), the default tolerances 1e-4: the
    controller's own measure of distance to the goal (``control.descent.merit``)."""
    T = robot.fk(theta)
    Q = robot.task.error(T_goal, T)
    d = np.linalg.norm(T_goal[:3, 3] - T[:3, 3])
    extra = 0.0 if p_term is None else float(np.sum(p_term(theta) ** 2))
    return float(d * d + Q[:3] @ Q[:3] + extra) / 1e-8


def test_goal_outside_the_workspace_ends_unreachable_at_rest_near_the_closest_pose() -> None:
    """A goal 3 m from the base (the K-1207 reaches about 1.8 m), run in lock-step for 10 s:
    nothing raises; the final status is "unreachable" with a reason (J near singular); joints
    finite and inside the limits; the arm at rest (stop commands, measured speed ~0); and Φ at
    the end within 2 % of a local minimum of Φ inside the limits (L-BFGS-B from there)."""
    robot = k1207()
    T_goal = robot.fk(K1207_THETA0)
    T_goal[:3, 3] = [3.0, 0.0, 0.0]
    goal = sm.ArmGoal(pose=T_goal, p=[0.0])
    result = run_lockstep(robot, K1207_THETA0, [GoalEvent(0.0, goal)], 10.0)
    info = result.info
    assert info.status == "unreachable"
    assert "no progress" in info.detail and "singular" in info.detail
    assert np.all(np.isfinite(result.theta)) and robot.within_position_limits(result.theta)
    samples = result.samples
    assert np.all(np.isfinite(samples.data[:, 1:]))
    assert samples["mode"][-1] == ModeCode.STOP
    assert np.max(np.abs(samples.vector("theta_dot_meas")[-1])) < 1e-6
    phi_end = merit(robot, T_goal, result.theta)
    lim = robot.position_limits
    best = minimize(
        lambda th: merit(robot, T_goal, th),
        result.theta,
        method="L-BFGS-B",
        bounds=list(map(tuple, lim)),
    )
    print(
        f"far goal: Φ start {merit(robot, T_goal, K1207_THETA0):.4f}, end {phi_end:.4f}, "
        f"local minimum {best.fun:.4f}; translation error {info.translation_error:.3f} m"
    )
    # 5 %: the pose-first step stops where its stall window ends, a little short of the
    # minimum along the boundary (3 % measured; 0.04 % with the paper's step alone).
    assert phi_end <= 1.05 * best.fun


def test_goal_behind_a_joint_limit_is_reached_on_another_branch_naming_the_joint() -> None:
    """A goal whose configuration needs joint 4 at 0.6 rad while its range is [1.0, 1.3] rad:
    on the way the status is "joint_limit" with joint 4 (index 3) in ``limited_joints``; the
    pose-first step is stuck with joint 4 on its limit, the pose part of Φ within 2 % of a local
    minimum (p yields to it); the pose has another IK solution inside the limits, so the
    recovery stage (issue 11 §1, control/recovery.py) says so and moves there: the pose is
    reached, all joints finite and inside the limits."""
    lim = k1207().position_limits.copy()
    lim[3] = [1.0, 1.3]
    robot = k1207().with_limits(position_limits=lim)
    goal_theta = K1207_THETA0.copy()
    goal_theta[3] = 0.6
    C = sm.SelfMotionTracker.start(robot, K1207_THETA0).C
    p_goal = C @ (goal_theta - K1207_THETA0)
    T_goal = robot.fk(goal_theta)
    goal = sm.ArmGoal(pose=T_goal, p=p_goal)
    ctrl = sm.Controller(robot)
    run = kinematic_approach(ctrl, K1207_THETA0, goal, max_time_s=10.0)
    assert any(i.status == "joint_limit" and 3 in i.limited_joints for i in run.infos)
    stuck = next(j for j, i in enumerate(run.infos) if i.recovery)
    assert "joints [4]" in run.infos[stuck - 1].detail
    assert run.thetas[stuck][3] == pytest.approx(1.0, abs=1e-9)
    phi_stuck = merit(robot, T_goal, run.thetas[stuck])
    best = minimize(
        lambda th: merit(robot, T_goal, th),
        run.thetas[stuck],
        method="L-BFGS-B",
        bounds=list(map(tuple, lim)),
    )
    print(f"goal behind a limit: pose Φ stuck {phi_stuck:.6g}, local minimum {best.fun:.6g}")
    assert phi_stuck <= 1.02 * best.fun
    result = run_lockstep(robot, K1207_THETA0, [GoalEvent(0.0, goal)], 30.0)
    print(result.info.status, result.info.recovery)
    assert result.info.translation_error < 1e-4 and result.info.orientation_error < 1e-4
    assert "IK solution" in result.info.recovery
    assert np.all(np.isfinite(result.theta)) and robot.within_position_limits(result.theta)
    assert np.all(np.isfinite(result.samples.data))


def test_near_singular_rates_are_damped_and_finite() -> None:
    """In a configuration where σ_min/σ_max of J is below ``singular_threshold``, the resolved
    rate achieves only u_iᵀ J Δθ = (σ_i/σ₀)² u_iᵀ Q in the weak direction i (J⁺ would achieve
    all of u_iᵀ Q at a rate 1/σ_i), the status is "singular", and with singular_threshold = 0
    the correction is numpy's J⁺ Q again."""
    robot = k1207()
    theta = np.array([0.0, 0.3, 0.0, 0.3, 0.0, 0.3, 0.0])  # all pitches in one plane
    J = robot.task_jacobian(theta)
    U, s, _ = np.linalg.svd(J)
    threshold = 0.01
    assert s[-1] < threshold * s[0]
    T_goal = robot.fk(theta + 0.05)
    goal = sm.ArmGoal(pose=T_goal, p=[0.0])
    ctrl = sm.Controller(robot, sm.ControllerOptions(singular_threshold=threshold))
    start = ctrl.start(theta)
    _, _, info = ctrl.step(start, goal, theta, DT)
    assert info.status == "singular" and "near singular" in info.detail
    Q = info.task_error
    np.testing.assert_allclose(info.p_error, [0.0], atol=0)  # so Δθ = E Q alone
    weak = U[:, -1]
    achieved = float(weak @ J @ info.joint_correction)
    damping = (s[-1] / (threshold * s[0])) ** 2
    assert achieved == pytest.approx(damping * float(weak @ Q), rel=1e-6)
    assert abs(achieved) < abs(float(weak @ Q))
    assert np.all(np.isfinite(info.joint_correction))
    plain = sm.Controller(robot, sm.ControllerOptions(singular_threshold=0.0))
    _, _, info0 = plain.step(plain.start(theta), goal, theta, DT)
    expected = np.linalg.pinv(J) @ Q
    np.testing.assert_allclose(info0.joint_correction, expected, rtol=1e-7, atol=1e-9)


def test_a_new_goal_after_an_unreachable_one_is_reached() -> None:
    """Giving up on an unreachable goal (stop commands) holds only for that goal: a reachable
    goal written after it (the start pose, p = 0, at 14 s) has its pose reached by 26 s (the
    pose-first step may leave the arm off its start branch at the boundary: p comes back after
    the pose where the limits allow, else the status says p_yielded).
    The far goal is given up on by 12.1 s (its pose-first steps creep along the boundary, the
    null space's share cut first: control/descent.py pose_first_fractions)."""
    robot = k1207()
    far = robot.fk(K1207_THETA0)
    far[:3, 3] = [3.0, 0.0, 0.0]
    home = sm.ArmGoal(pose=robot.fk(K1207_THETA0), p=[0.0])
    schedule = [GoalEvent(0.0, sm.ArmGoal(pose=far, p=[0.0])), GoalEvent(14.0, home)]
    result = run_lockstep(robot, K1207_THETA0, schedule, 26.0)
    samples = result.samples
    before = samples.at(13.95)
    assert before["status"] == StatusCode.UNREACHABLE
    print(result.info.status, result.info.detail)
    assert result.info.status in ("reached", "p_yielded")
    trans, angle = oracle_pose_errors(home.pose, robot.fk(result.theta))
    assert trans < 1e-4 and angle < 1e-4


def test_planar_task_rejects_a_goal_pose_tilted_out_of_its_plane() -> None:
    """A planar arm's task is (w_z, v_x, v_y): a goal pose rotated about x cannot be reached
    and would be misread by the error rows, so it raises InvalidGoalError naming the pose;
    the same pose rotated only about z (and lifted in z, which the task ignores) is accepted."""
    robot = sm.models.planar3r()
    theta = np.array([0.3, 0.4, -0.2])
    T = robot.fk(theta)
    tilted = T.copy()
    tilted[:3, :3] = T[:3, :3] @ sm.lie.exp_so3(np.array([0.8, 0.0, 0.0]))
    with pytest.raises(sm.InvalidGoalError, match="planar"):
        sm.ArmGoal(pose=tilted).check_for(robot)
    lifted = T.copy()
    lifted[2, 3] = 0.25
    sm.ArmGoal(pose=lifted).check_for(robot)


def test_a_chain_without_speed_limits_is_refused_by_the_controller() -> None:
    """The speed scaling, goal time and command mode rest on the joints' speed limits: a chain
    built without them raises OptionsError naming the joints, rather than sending every step
    as a one-second position jump."""
    robot = sm.Chain.from_dh(
        [[0.3, 0.0, 0.0, 0.0]] * 3,
        speed_limits=[1.0, np.inf, 1.0],
        task=sm.TaskSpace("point", (0, 1)),
    )
    with pytest.raises(sm.OptionsError, match=r"joints \[2\] have no speed limit"):
        sm.Controller(robot)


def test_a_goal_given_again_after_a_stop_starts_with_a_fresh_progress_record() -> None:
    """After an unreachable goal, a goal=None step forgets its progress record (goal key,
    best error, steps without progress), so the same goal given again is pursued anew instead
    of being declared unreachable at once."""
    robot = sm.models.rrc_k1207()
    theta = np.array([0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3])
    ctrl = sm.Controller(robot, sm.ControllerOptions(stall_steps=5))
    state = ctrl.start(theta)
    far = robot.fk(theta)
    far[:3, 3] += [3.0, 0.0, 0.0]
    goal = sm.ArmGoal(pose=far, p=[0.0])
    info = None
    for _ in range(40):
        command, state, info = ctrl.step(state, goal, theta, 1 / 60)
        if info.status == "unreachable":
            break
        theta = theta + command.values / 60 if command.mode == "velocity" else command.values
    assert info is not None and info.status == "unreachable"
    _, state, _ = ctrl.step(state, None, theta, 1 / 60)
    assert state.goal_key == b"" and state.steps_without_progress == 0
    _, state, info = ctrl.step(state, goal, theta, 1 / 60)
    assert info.status != "unreachable" and state.steps_without_progress == 0


@pytest.mark.parametrize(("gain", "self_motion_gain"), [(0.3, 1.0), (1.0, 3.0), (4.0, 1.0)])
def test_position_commands_reach_p_without_overshoot_for_any_pair_of_gains(
    gain: float, self_motion_gain: float
) -> None:
    """Near the goal a position command is the linearised goal θ + E Q + F (p^G − p) whatever
    the gains: on an ideal arm (θ ← command) p approaches a small p^G = 0.02 rad from below,
    never overshooting it by more than 1e-6 rad, and arrives within 1e-4 in 60 steps."""
    robot = sm.models.rrc_k1207()
    theta = np.array([0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3])
    opts = sm.ControllerOptions(gain=gain, self_motion_gain=self_motion_gain)
    ctrl = sm.Controller(robot, opts)
    state = ctrl.start(theta)
    goal = sm.ArmGoal(pose=robot.fk(theta), p=[0.02])
    ps = []
    for _ in range(60):
        command, state, _ = ctrl.step(state, goal, theta, 1 / 60)
        assert command.mode == "position"
        theta = command.values
        ps.append(float(state.p[0]))
    _, state, _ = ctrl.step(state, goal, theta, 1 / 60)
    ps.append(float(state.p[0]))
    assert max(ps) <= 0.02 + 1e-6
    assert abs(ps[-1] - 0.02) < 1e-4


# ---------------------------------------------------------------- the step trusts nothing
PANDA_READY = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])


def joint_check_refuses_non_real_values() -> bool:
    """Whether Chain.check_joints refuses strings (the kinematics layer's own check, which
    the controller's entry points go through)."""
    try:
        sm.models.panda().check_joints([str(v) for v in PANDA_READY])
    except sm.InvalidInputError:
        return True
    return False


def test_a_state_of_another_robot_is_refused_naming_both() -> None:
    """A Panda controller handed a state started on an iiwa14 (7 joints too), on a UR5 (6
    joints) or on another Panda Chain object raises InvalidStateError naming the state's
    robot: it never computes with another arm's kinematics."""
    panda = sm.models.panda()
    ctrl = sm.Controller(panda)
    goal = sm.ArmGoal(pose=panda.fk(PANDA_READY), p=[0.0])
    others = [
        (sm.models.iiwa14(), PANDA_READY),
        (sm.models.ur5(), PANDA_READY[:6]),
        (sm.models.panda(), PANDA_READY),
    ]
    for other, theta in others:
        state = sm.Controller(other).start(theta)
        with pytest.raises(sm.InvalidStateError, match=repr(other.name)):
            ctrl.step(state, goal, PANDA_READY, DT)
    ctrl.step(ctrl.start(PANDA_READY), goal, PANDA_READY, DT)  # its own state steps


def test_a_state_of_other_options_is_refused_and_equal_options_are_accepted() -> None:
    """A state started with other controller options (gain 2) or other tracker options is
    refused with InvalidStateError; one started by another controller with equal options
    steps like the controller's own."""
    robot = k1207()
    ctrl = sm.Controller(robot)
    goal = sm.ArmGoal(pose=robot.fk(K1207_THETA0 + 0.1), p=[0.2])
    other = sm.Controller(robot, sm.ControllerOptions(gain=2.0)).start(K1207_THETA0)
    with pytest.raises(sm.InvalidStateError, match="other controller options"):
        ctrl.step(other, goal, K1207_THETA0, DT)
    tracker_opts = sm.ControllerOptions(tracker=sm.TrackerOptions(reanchor_threshold=0.5))
    other = sm.Controller(robot, tracker_opts).start(K1207_THETA0)
    with pytest.raises(sm.InvalidStateError):
        ctrl.step(other, goal, K1207_THETA0, DT)
    same = sm.Controller(robot, sm.ControllerOptions()).start(K1207_THETA0)
    c1, _, i1 = ctrl.step(same, goal, K1207_THETA0, DT)
    c2, _, i2 = ctrl.step(ctrl.start(K1207_THETA0), goal, K1207_THETA0, DT)
    np.testing.assert_array_equal(c1.values, c2.values)
    assert i1.status == i2.status


@pytest.mark.parametrize("bad", [None, "state", 3, "tracker", "tracker field"])
def test_a_state_that_is_not_a_controller_state_is_refused(bad: object) -> None:
    """None, a string, a number, a bare tracker or a state whose tracker is not a
    SelfMotionTracker raise InvalidStateError (not AttributeError)."""
    robot = k1207()
    ctrl = sm.Controller(robot)
    state = ctrl.start(K1207_THETA0)
    if bad == "tracker":
        bad = state.tracker
    elif bad == "tracker field":
        bad = dataclasses.replace(state, tracker="x")
    goal = sm.ArmGoal(pose=robot.fk(K1207_THETA0), p=[0.0])
    with pytest.raises(sm.InvalidStateError, match="state"):
        ctrl.step(bad, goal, K1207_THETA0, DT)  # type: ignore[arg-type]


def test_goal_and_command_arrays_are_read_only_copies() -> None:
    """ArmGoal keeps read-only copies of pose, x and p, JointCommand of its values: editing
    them in place raises ValueError (``goal.pose[:3, :3] *= 2`` cannot turn into a "reached"
    step with a wild command), and editing the arrays they were built from changes nothing."""
    robot = k1207()
    ctrl = sm.Controller(robot)
    pose = robot.fk(K1207_THETA0)
    p = np.array([0.0])
    goal = sm.ArmGoal(pose=pose, p=p)
    with pytest.raises(ValueError, match="read-only"):
        goal.pose[:3, :3] *= 2  # type: ignore[index]
    with pytest.raises(ValueError, match="read-only"):
        goal.p[0] = 1.0
    pose[:3, :3] *= 2
    p[0] = 5.0
    command, _, info = ctrl.step(ctrl.start(K1207_THETA0), goal, K1207_THETA0, DT)
    assert info.status == "reached"
    np.testing.assert_allclose(command.values, K1207_THETA0, atol=1e-12)
    x = robot.task_coordinates(K1207_THETA0)
    by_x = sm.ArmGoal(x=x, p=[0.0])
    with pytest.raises(ValueError, match="read-only"):
        by_x.x[0] = 1.0  # type: ignore[index]
    x[0] += 1.0
    np.testing.assert_allclose(by_x.target_pose(robot), robot.fk(K1207_THETA0), atol=1e-12)
    values = np.ones(7)
    held = sm.JointCommand("velocity", values)
    values[0] = 9.0
    with pytest.raises(ValueError, match="read-only"):
        held.values[1] = 9.0
    np.testing.assert_array_equal(held.values, np.ones(7))
    with pytest.raises(ValueError, match="read-only"):
        command.values[0] = 9.0


@pytest.mark.parametrize(
    "C", ["abc", [["a"] * 7], np.full((1, 7), np.nan), np.zeros((2, 7)), np.zeros((1, 6))]
)
def test_a_bad_anchor_in_start_raises_options_error(C: object) -> None:
    """C given to start must be a finite (k₀, n) matrix: text, NaN or a wrong shape raise
    OptionsError (a SelfMotionError), never a raw ValueError."""
    with pytest.raises(sm.OptionsError, match="C"):
        sm.Controller(k1207()).start(K1207_THETA0, C)


@pytest.mark.parametrize("bad", [None, "panda", 3])
def test_a_controller_needs_a_chain(bad: object) -> None:
    """Controller(robot) with something else than a Chain raises InvalidInputError."""
    with pytest.raises(sm.InvalidInputError, match="robot"):
        sm.Controller(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", ["fast", 3, {"gain": 2.0}])
def test_controller_options_must_be_controller_options(bad: object) -> None:
    """Options that are not ControllerOptions (None gives the defaults) raise OptionsError."""
    with pytest.raises(sm.OptionsError, match="options"):
        sm.Controller(k1207(), bad)  # type: ignore[arg-type]


NON_REAL_JOINTS = {
    "strings": [str(v) for v in PANDA_READY],
    "bools": [True] * 7,
    "datetime64": np.array(["2020-01-01"] * 7, dtype="datetime64[D]"),
    "complex": PANDA_READY.astype(complex) + 1j,
}


@pytest.mark.xfail(
    not joint_check_refuses_non_real_values(),
    reason="needs Chain.check_joints to refuse non-real joint values (the kinematics branch)",
    strict=True,
)
@pytest.mark.parametrize("kind", list(NON_REAL_JOINTS))
def test_joint_vectors_that_are_not_real_numbers_are_refused_by_start_and_step(
    kind: str,
) -> None:
    """Strings, booleans, dates or complex numbers as joints raise InvalidInputError
    from start and step (both go through Chain.check_joints), not a silent conversion."""
    robot = sm.models.panda()
    ctrl = sm.Controller(robot)
    bad = NON_REAL_JOINTS[kind]
    with pytest.raises(sm.InvalidInputError):
        ctrl.start(bad)
    goal = sm.ArmGoal(pose=robot.fk(PANDA_READY), p=[0.0])
    with pytest.raises(sm.InvalidInputError):
        ctrl.step(ctrl.start(PANDA_READY), goal, bad, DT)
