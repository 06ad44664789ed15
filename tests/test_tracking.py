"""Tracking mode: goals with feed-forward, the law at a predicted configuration, and streamed
trajectories on the simulated arm with the paper's 28 Hz host interface and its latency."""

from __future__ import annotations

import numpy as np
import pytest

import selfmotion as sm
from selfmotion import paths
from selfmotion.lie import log_so3
from selfmotion.tracking import track, tracking_options

STARTS = {
    "iiwa14": np.array([0.2, 0.6, 0.1, -1.3, 0.2, 0.9, 0.1]),
    "panda": np.array([0.1, -0.3, 0.2, -1.8, 0.1, 1.6, 0.3]),
    "rrc_k1207": np.array([0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3]),
}


def _hand_excursion(result: object, T0: np.ndarray) -> tuple[float, float]:
    hand = result.hand  # type: ignore[attr-defined]
    pos = float(np.max(np.linalg.norm(hand[:, :3, 3] - T0[:3, 3], axis=1)))
    rot = max(float(np.linalg.norm(log_so3(T0[:3, :3].T @ H[:3, :3]))) for H in hand)
    return pos, rot


def test_feed_forward_alone_is_e_twist_plus_f_p_rate_in_velocity_mode() -> None:
    """At zero pose and p error the law is θ̇ = E Q_ff + F ṗ_ff (no gain terms), commanded as a
    velocity even though the goal time is 0, and the descent check is not applied."""
    robot = sm.models.iiwa14()
    theta = STARTS["iiwa14"]
    ctrl = sm.Controller(robot)
    state = ctrl.start(theta)
    twist = np.array([0.01, -0.02, 0.0, 0.03, 0.0, -0.01])
    goal = sm.ArmGoal(pose=robot.fk(theta), p=[0.0], twist=twist, p_rate=[0.2])
    command, _, info = ctrl.step(state, goal, theta, 1 / 60)
    E = state.tracker.E
    F = state.tracker.F[:, :1]
    assert command.mode == "velocity" and info.step_fraction == 1.0
    np.testing.assert_allclose(command.values, E @ twist + F @ [0.2], atol=1e-12)
    J = robot.jacobian(theta)
    np.testing.assert_allclose(J @ command.values, twist, atol=1e-12)


def test_a_goal_without_feed_forward_steps_as_before() -> None:
    """Zero or absent feed-forward gives the paper's law exactly (same command and info)."""
    robot = sm.models.panda()
    theta = STARTS["panda"]
    ctrl = sm.Controller(robot, sm.ControllerOptions(prediction_s=0.03))
    state = ctrl.start(theta)
    T = robot.fk(theta)
    T[:3, 3] += [0.01, 0.0, 0.0]
    plain = ctrl.step(state, sm.ArmGoal(pose=T, p=[0.1]), theta, 1 / 60)
    zero = ctrl.step(
        state, sm.ArmGoal(pose=T, p=[0.1], twist=np.zeros(6), p_rate=[0.0]), theta, 1 / 60
    )
    np.testing.assert_array_equal(plain[0].values, zero[0].values)
    assert plain[0].mode == zero[0].mode


def test_the_fast_controller_hands_moving_goals_to_the_reference() -> None:
    """FastController gives the reference's result for a goal with feed-forward (it falls
    back to the reference's tracking law), in both APIs."""
    pytest.importorskip("numba")
    from selfmotion import fast

    robot = sm.models.iiwa14()
    theta = STARTS["iiwa14"]
    opts = tracking_options()
    ref = sm.Controller(robot, opts)
    fst = fast.FastController(robot, opts)
    state = ref.start(theta)
    goal = sm.ArmGoal(pose=robot.fk(theta), p=[0.1], twist=np.full(6, 0.01), p_rate=[0.1])
    moved = theta + 0.001
    a = ref.step(ref.step(state, goal, theta, 1 / 60)[1], goal, moved, 1 / 60)
    b = fst.step(fst.step(state, goal, theta, 1 / 60)[1], goal, moved, 1 / 60)
    np.testing.assert_allclose(a[0].values, b[0].values, atol=1e-12)
    ws = fst.arrays_from_state(state)
    ws.set_goal(goal)
    fst.step_arrays(ws, theta, 1 / 60)
    fst.step_arrays(ws, moved, 1 / 60)
    np.testing.assert_allclose(ws.command, a[0].values, atol=1e-12)


@pytest.mark.parametrize("name", list(STARTS))
def test_a_self_motion_ramp_keeps_the_hand_within_half_a_millimetre(name: str) -> None:
    """p 0 → 1 → −1 → 0 at a fixed pose, 2 s a leg, streamed at 60 Hz to the SimulatedArm
    (28 Hz host, latency): the hand stays within 0.5 mm and 1 mrad of its pose, p ends at 0
    and the joints come back to the start."""
    robot = getattr(sm.models, name)()
    theta0 = STARTS[name]
    T0 = robot.fk(theta0)
    ramp = (
        paths.hold(T0, [0.0], [1.0], duration_s=2.0)
        .then(paths.hold(T0, [1.0], [-1.0], duration_s=2.0))
        .then(paths.hold(T0, [-1.0], [0.0], duration_s=2.0))
    )
    result = track(robot, theta0, ramp, controller_options=tracking_options())
    pos, rot = _hand_excursion(result, T0)
    back = float(np.max(np.abs(result.theta[-1] - theta0)))
    print(f"{name}: hand {pos * 1e3:.3f} mm, {rot * 1e3:.3f} mrad; joints back {back:.1e} rad")
    assert pos <= 0.5e-3 and rot <= 1e-3
    assert abs(result.p[-1, 0]) < 1e-4 and back < 1e-4


@pytest.mark.parametrize("name", ["iiwa14", "panda"])
def test_a_20_cm_line_at_0_2_m_s_stays_on_the_segment(name: str) -> None:
    """A 20 cm line at 0.2 m/s (trapezoidal timing, 0.5 m/s²) at constant p: within 0.5 mm of
    the straight segment (cross-track), the end pose reached to 1e-4."""
    robot = getattr(sm.models, name)()
    theta0 = STARTS[name]
    T0 = robot.fk(theta0)
    T1 = T0.copy()
    T1[:3, 3] += [0.0, 0.2, 0.0]
    limits = paths.HandLimits(speed_m_s=0.2, acceleration_m_s2=0.5)
    line = paths.line(T0, T1, [0.0], limits=limits, law="trapezoidal")
    result = track(robot, theta0, line, controller_options=tracking_options())
    d0, d1 = T0[:3, 3], T1[:3, 3]
    u = (d1 - d0) / np.linalg.norm(d1 - d0)
    x = result.hand[:, :3, 3] - d0
    cross = float(np.max(np.linalg.norm(x - np.outer(x @ u, u), axis=1)))
    end = float(np.linalg.norm(result.hand[-1, :3, 3] - d1))
    print(f"{name}: cross-track {cross * 1e3:.3f} mm, end {end:.1e} m, status {result.info.status}")
    assert cross <= 0.5e-3 and end <= 1e-4
    assert result.info.status == "reached"


def test_an_8_cm_circle_in_6_s_stays_within_a_millimetre_on_the_iiwa() -> None:
    """A full 8 cm circle in the y–z plane in 6 s: within 1 mm of the circle (radius and
    plane), back at the start pose at the end."""
    robot = sm.models.iiwa14()
    theta0 = STARTS["iiwa14"]
    T0 = robot.fk(theta0)
    c = T0[:3, 3] + np.array([0.0, 0.04, 0.0])
    circle = paths.arc(T0, c, [1.0, 0.0, 0.0], 2 * np.pi, [0.0], duration_s=6.0)
    result = track(robot, theta0, circle, controller_options=tracking_options())
    r = result.hand[:, :3, 3] - c
    radial = float(np.max(np.abs(np.linalg.norm(r[:, 1:], axis=1) - 0.04)))
    plane = float(np.max(np.abs(r[:, 0])))
    print(f"circle: radial {radial * 1e3:.3f} mm, plane {plane * 1e3:.3f} mm")
    assert radial <= 1e-3 and plane <= 1e-3
    assert np.linalg.norm(result.hand[-1, :3, 3] - T0[:3, 3]) < 1e-4


def test_a_line_too_fast_for_the_joints_slows_the_setpoint_clock_not_the_path() -> None:
    """A 20 cm line asked in 0.2 s needs more than the speed limits: the controller's speed
    scale exceeds 1, the setpoint clock runs slower than time, and the hand still keeps to
    the segment (within 1 mm) and reaches the end."""
    robot = sm.models.iiwa14()
    theta0 = STARTS["iiwa14"]
    T0 = robot.fk(theta0)
    T1 = T0.copy()
    T1[:3, 3] += [0.0, 0.2, 0.0]
    line = paths.line(T0, T1, [0.0], duration_s=0.2)
    result = track(robot, theta0, line, controller_options=tracking_options(), settle_s=2.0)
    assert result.scale.max() > 1.5
    reached_end = int(np.argmax(result.tau >= line.duration))
    assert result.time[reached_end] > 1.5 * line.duration
    d0, d1 = T0[:3, 3], T1[:3, 3]
    u = (d1 - d0) / np.linalg.norm(d1 - d0)
    x = result.hand[:, :3, 3] - d0
    cross = float(np.max(np.linalg.norm(x - np.outer(x @ u, u), axis=1)))
    print(f"scale max {result.scale.max():.2f}, cross-track {cross * 1e3:.3f} mm")
    assert cross < 1e-3
    assert np.linalg.norm(result.hand[-1, :3, 3] - d1) < 1e-4


@pytest.mark.parametrize(
    ("make", "error"),
    [
        (lambda: sm.ArmGoal(pose=np.eye(4), p=[0.0], twist=[0.0] * 7), sm.InvalidGoalError),
        (lambda: sm.ArmGoal(pose=np.eye(4), p=[0.0], twist=[np.nan] * 6), sm.InvalidGoalError),
        (lambda: sm.ArmGoal(pose=np.eye(4), p=[0.0], p_rate=[0.0, 1.0]), sm.InvalidGoalError),
        (lambda: sm.ControllerOptions(prediction_s=-0.1), sm.OptionsError),
        (lambda: sm.ControllerOptions(prediction_s=2.0), sm.OptionsError),
        (lambda: sm.ControllerOptions(gain=1e300), sm.OptionsError),
        (lambda: tracking_options(host_rate_hz=0.0), sm.InvalidInputError),
        (
            lambda: track(sm.models.panda(), STARTS["panda"], "line"),  # type: ignore[arg-type]
            sm.InvalidInputError,
        ),
    ],
)
def test_bad_tracking_input_raises_named_errors(make: object, error: type[Exception]) -> None:
    """Feed-forward of the wrong size or not finite, bad predictions and gains, a bad host
    rate and a non-trajectory raise the project's named errors."""
    with pytest.raises(error):
        make()  # type: ignore[operator]


def test_a_twist_of_the_wrong_task_size_is_refused_by_the_robot() -> None:
    """A 6-vector twist for a planar robot (3 task rows) is refused when checked for it."""
    robot = sm.models.planar3r()
    goal = sm.ArmGoal(pose=robot.fk(np.array([0.3, 0.4, 0.5])), p=[], twist=np.zeros(6))
    with pytest.raises(sm.InvalidGoalError, match="twist"):
        goal.check_for(robot)
