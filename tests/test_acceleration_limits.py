"""Joint acceleration limits (issue 10): the models' limits and their sources, the chain
option, the controller's acceleration stage (:func:`selfmotion.control.limits.limit_acceleration`)
and SimulatedArm's enforcement."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import selfmotion as sm
from selfmotion.arm import SimulatedArm
from selfmotion.control.limits import JointBounds, limit_acceleration
from selfmotion.control.records import JointCommand


# ---------------------------------------------------------------- models and chains
def test_models_carry_their_stated_acceleration_limits() -> None:
    """Panda: Franka's published 15, 7.5, 10, 12.5, 15, 20, 20 rad/s²; iiwa 14, Gen3 and
    K-1207: the stated estimates (10, 5, 1.8 rad/s² per joint); a chain without any: inf."""
    cases = {
        "panda": [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0],
        "iiwa14": [10.0] * 7,
        "gen3": [5.0] * 7,
        "rrc_k1207": [1.8] * 7,
    }
    for name, expected in cases.items():
        got = getattr(sm.models, name)().acceleration_limits
        print(f"{name}: {got.tolist()} rad/s²")
        np.testing.assert_array_equal(got, expected)
    assert np.all(np.isinf(sm.models.planar3r().acceleration_limits))


def test_with_limits_sets_acceleration_limits_and_refuses_bad_ones() -> None:
    """with_limits(acceleration_limits=...) replaces them; a wrong shape, 0, a negative value
    or NaN is a ModelError."""
    robot = sm.models.panda().with_limits(acceleration_limits=np.full(7, 3.0))
    np.testing.assert_array_equal(robot.acceleration_limits, np.full(7, 3.0))
    np.testing.assert_array_equal(robot.speed_limits, sm.models.panda().speed_limits)
    for bad in (np.full(6, 3.0), np.zeros(7), np.full(7, -1.0), np.full(7, np.nan)):
        with pytest.raises(sm.ModelError, match="acceleration"):
            sm.models.panda().with_limits(acceleration_limits=bad)


# ---------------------------------------------------------------- the acceleration stage
def test_a_velocity_step_from_rest_changes_each_joint_by_at_most_a_dt() -> None:
    """From rest toward a far goal the first velocity command is within a dt of 0 on every
    joint, the stage reports its factor, and the task correction keeps its share (the hand
    does not drift while the elbow speeds up: only the self-motion part is scaled)."""
    robot = sm.models.rrc_k1207()
    theta = np.array([0.0, 2.2511, 0.0, -2.111683552816128, 0.0, -0.7854, 0.2172860105575809])
    ctrl = sm.Controller(robot)
    state = ctrl.start(theta)
    goal = sm.ArmGoal(pose=robot.fk(theta), p=[1.0])
    dt = 1 / 60
    command, state, info = ctrl.step(state, goal, theta, dt)
    budget = robot.acceleration_limits * dt
    print(f"first command {np.abs(command.values).max():.4f} rad/s, a dt {budget[0]:.4f}, "
          f"acceleration_scale {info.acceleration_scale:.4f}")  # fmt: skip
    assert command.mode == "velocity"
    assert np.all(np.abs(command.values) <= budget * (1 + 1e-9))
    assert 0.0 < info.acceleration_scale < 1.0
    np.testing.assert_allclose(state.rate, command.values)


def test_limit_acceleration_scales_the_change_uniformly_without_a_self_motion_share() -> None:
    """Without the self-motion share (None: joints locked by the limits stage) the change
    θ̇ − θ̇_prev is scaled by one factor α to the tightest joint's a dt."""
    robot = sm.models.panda()
    bounds = JointBounds.of(robot, 0.0)
    theta = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    last = np.full(7, 0.1)
    want = np.array([1.0, -0.5, 0.2, 0.0, 0.3, 0.1, -0.2])
    dt = 0.01
    v, alpha, held = limit_acceleration(theta, want, None, last, bounds, 0.072, dt)
    change = (want - last) / (bounds.acceleration * dt)
    assert alpha == pytest.approx(1.0 / np.abs(change).max())
    np.testing.assert_allclose(v, last + alpha * (want - last))
    assert held == ()
    assert np.max(np.abs(v - last) / (bounds.acceleration * dt)) == pytest.approx(1.0)


@st.composite
def situations(draw: st.DrawFn):
    """A robot with acceleration limits, θ inside its limits, a last rate within its speed
    limits, a goal near or far, options and dt."""
    robot = draw(st.sampled_from([sm.models.panda(), sm.models.rrc_k1207(), sm.models.iiwa14()]))
    lim = robot.position_limits
    lo, hi = lim[:, 0], lim[:, 1]
    u = np.array(draw(st.lists(st.floats(0.05, 0.95), min_size=robot.n, max_size=robot.n)))
    theta = lo + u * (hi - lo)
    w = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=robot.n, max_size=robot.n)))
    last = w * robot.speed_limits
    ug = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=robot.n, max_size=robot.n)))
    far = draw(st.booleans())
    pose = robot.fk(lo + ug * (hi - lo) if far else theta + 0.05 * (ug - 0.5))
    goal = sm.ArmGoal(pose=pose, p=[draw(st.floats(-2.0, 2.0))])
    options = sm.ControllerOptions(
        gain=draw(st.floats(0.2, 5.0)),
        self_motion_gain=draw(st.floats(0.0, 3.0)),
        position_mode_time=draw(st.floats(0.0, 0.5)),
    )
    dt = draw(st.floats(0.002, 0.05))
    return robot, options, theta, last, goal, dt


@settings(max_examples=200, deadline=None)
@given(situations())
def test_no_velocity_command_exceeds_a_speed_or_acceleration_limit(situation) -> None:
    """For any state, last rate and goal: |θ̇_i| ≤ θ̇max_i, and a velocity command is within
    a_i dt of the last rate on every joint — except a joint whose acceleration budget
    [θ̇_prev ± a dt] misses its position bounds [(θ_min − θ)/h, (θ_max − θ)/h] (the
    documented rule: the position limit wins there; the bounds are the step's, drawn in to
    where the joint can still brake: a random last rate toward a near limit may already be
    beyond what the acceleration limit can stop in time)."""
    robot, options, theta, last, goal, dt = situation
    ctrl = sm.Controller(robot, options)
    state = dataclasses.replace(ctrl.start(theta), last_rate=last)
    command, _, info = ctrl.step(state, goal, theta, dt)
    assert np.all(np.isfinite(command.values))
    if command.mode != "velocity":
        return
    v = command.values
    assert np.all(np.abs(v) <= robot.speed_limits * (1 + 1e-9))
    over = np.abs(v - last) > robot.acceleration_limits * dt * (1 + 1e-9) + 1e-12
    if over.any():
        alpha = info.acceleration_scale
        scaled = last + alpha * (v - last)
        horizon = max(dt, options.command_hold_s)
        step = ctrl.bounds.braking(theta, horizon, dt, last)
        budget = robot.acceleration_limits * dt
        lo = np.maximum((step.lower - theta) / horizon, last - budget)
        hi = np.minimum((step.upper - theta) / horizon, last + budget)
        reach = theta + scaled * horizon
        crosses = (reach > step.upper) | (reach < step.lower)
        assert 0.0 < alpha < 1.0 and np.all((crosses & (lo > hi))[over])


# ---------------------------------------------------------------- the simulated arm
THETA0 = np.array([0.0, 2.2511, 0.0, -2.111683552816128, 0.0, -0.7854, 0.2172860105575809])


def test_simulated_arm_saturates_a_velocity_command_that_changes_too_fast_and_counts_it() -> None:
    """Velocity commands sent every 1/60 s: a ramp within a (1/60 s) per command is executed
    as sent (nothing counted); a jump to 1 rad/s is latched as the change the limit allows
    since the last command (one factor, direction kept) and counted; the arm then follows
    within the limit.  Without acceleration limits the jump is executed as sent."""
    robot = sm.models.rrc_k1207()
    a = robot.acceleration_limits
    direction = np.array([1.0, -0.5, 0.25, 0.5, -1.0, 0.75, 0.1])
    arm = SimulatedArm(robot, THETA0)
    dt = 1 / 60
    for j in range(1, 31):  # the compliant ramp: 0.99 a dt per command
        arm.send(JointCommand("velocity", 0.99 * a[0] * dt * j * direction))
        arm.advance(j * dt)
    print(f"ramp: {arm.acceleration_saturations} saturations")
    assert arm.acceleration_saturations == 0
    last = arm.active_command.values.copy()
    arm.send(JointCommand("velocity", direction))  # a jump far beyond a dt
    arm.advance(31 * dt)
    latched = arm.active_command.values
    change = latched - last
    print(f"jump: latched change {np.abs(change).max():.4f} rad/s "
          f"(a dt ≈ {a[0] * dt:.4f}), {arm.acceleration_saturations} saturation(s)")  # fmt: skip
    assert arm.acceleration_saturations == 1
    # Since the command latched before it, sent one or two controller periods earlier.
    assert np.abs(change).max() <= a[0] * (2 * dt + 2 / 512) * (1 + 1e-9)
    wanted = direction - last
    np.testing.assert_allclose(
        change / np.abs(change).max(), wanted / np.abs(wanted).max(), atol=1e-12
    )
    free = SimulatedArm(robot.with_limits(acceleration_limits=np.full(7, np.inf)), THETA0)
    free.send(JointCommand("velocity", direction))
    free.advance(dt)
    assert free.acceleration_saturations == 0
    np.testing.assert_array_equal(free.active_command.values, direction)


def test_experiments_run_without_an_acceleration_saturation() -> None:
    """The shipped experiments' commands respect the K-1207's acceleration limits: the
    simulated arm saturates none of them (experiments 3 and 4 here)."""
    from selfmotion import experiments
    from selfmotion.lockstep import run_lockstep

    for number in (3, 4):
        s = experiments.load_experiment(number)
        result = run_lockstep(
            s.robot, s.theta0, s.schedule, s.duration_s, s.controller_options, s.arm_options,
            s.controller_rate_hz, s.record_rate_hz,
        )  # fmt: skip
        print(f"experiment {number}: {result.arm.acceleration_saturations} saturations")
        assert result.arm.acceleration_saturations == 0


def test_a_position_command_is_left_to_its_servo_and_not_counted() -> None:
    """A position command's servo profile is its own design (as for the speed limits): no
    acceleration clip, nothing counted, the target reached."""
    robot = sm.models.rrc_k1207()
    arm = SimulatedArm(robot, THETA0)
    arm.send(JointCommand("position", THETA0 + 0.2))
    arm.advance(2.0)
    assert arm.acceleration_saturations == 0
    np.testing.assert_allclose(arm.read().theta, THETA0 + 0.2, atol=1e-3)


def test_box_floor_is_the_least_fraction_the_box_keeps() -> None:
    """descent.box_floor: the least f with lo ≤ f s ≤ hi on every joint — 0 where the box
    holds 0, the binding joint's ratio where the arm's momentum keeps the box away from 0 —
    checked against a fine scan of f."""
    from selfmotion.control.descent import box_floor

    rng = np.random.default_rng(61)
    for _ in range(300):
        last = rng.normal(size=5) * rng.choice([0.0, 0.01, 1.0])
        half = rng.uniform(0.01, 0.2, 5)
        lo, hi = last - half, last + half
        step = rng.uniform(lo, hi)
        f = box_floor(step, lo, hi)
        scan = np.linspace(0.0, 1.0, 20001)
        inside = np.all(
            (scan[:, None] * step >= lo - 1e-12) & (scan[:, None] * step <= hi + 1e-12), axis=1
        )
        assert 0.0 <= f <= 1.0
        assert abs(f - scan[inside].min()) <= 1e-4 + 1e-9
        assert np.all(f * step >= lo - 1e-12) and np.all(f * step <= hi + 1e-12)


def test_a_floored_line_search_returns_the_least_rise_the_box_allows() -> None:
    """descent.descent_fraction with a floor: where no fraction lowers Φ it returns the tried
    fraction (≥ the floor) with the least Φ rather than 0 (the momentum the acceleration stage
    would restore); without a floor it returns 0 as before."""
    from selfmotion.control.descent import descent_fraction, merit
    from selfmotion.control.progress import pose_errors

    robot = sm.models.panda()
    options = sm.ControllerOptions()
    tracker = (
        sm.Controller(robot, options).start(np.array([0.1, -0.4, 0.2, -2.0, 0.1, 1.7, 0.5])).tracker
    )
    T_goal = tracker.T.copy()  # the pose is reached: any step raises Φ_x
    Q = robot.task.error(T_goal, tracker.T)
    dp = np.zeros(1)
    step = np.array([0.02, -0.01, 0.03, 0.01, -0.02, 0.01, 0.02])
    args = (tracker.theta, step, T_goal, np.zeros(1), tracker, Q, dp, options, False)
    assert descent_fraction(*args) == 0.0
    got = descent_fraction(*args, floor=0.2)

    def phi(f: float) -> float:
        T1 = robot.fk(tracker.theta + f * step)
        return merit(
            *pose_errors(T_goal, T1, robot.task.error(T_goal, T1), robot.task), dp, options, False
        )

    tried = [1.0, 0.5, 0.25]  # the halvings down to the floor 0.2
    print(f"floored line search: f = {got}, Φ at the tried fractions {[phi(f) for f in tried]}")
    assert got == min(tried, key=phi) and got >= 0.2


@pytest.mark.parametrize("dt", [0.0, -0.01, float("nan"), float("inf")])
def test_braking_refuses_a_period_that_is_not_a_finite_positive_time(dt: float) -> None:
    """braking_speed / JointBounds.braking: a dt that is not a finite period > 0 raises
    InvalidInputError (a SelfMotionError) instead of dividing by it."""
    from selfmotion.control.limits import braking_speed
    from selfmotion.errors import InvalidInputError, SelfMotionError

    bounds = JointBounds.of(sm.models.panda(), 0.0)
    with pytest.raises(InvalidInputError, match="dt must be"):
        braking_speed(np.ones(3), np.ones(3), dt)
    with pytest.raises(SelfMotionError):
        bounds.braking(np.zeros(7), 0.072, dt)


@pytest.mark.parametrize("model", ["rrc_k1207", "panda", "iiwa14", "gen3"])
def test_a_rate_within_the_braking_bounds_always_leaves_one_within_a_dt_for_the_next(
    model: str,
) -> None:
    """JointBounds.braking is viable: on random walks that drive every joint into its limits
    at the largest rates allowed (each joint holds a direction for a while and takes its
    box's end that way), the next step's rate box — the braking bounds' (θ_b − θ)/h, the
    speed limits and θ̇_prev ± a dt — is never empty, for look-aheads h from dt to 12 dt.
    Before the braking curve took h into account (and the uniform stop its floor θ̇_prev −
    a dt), d/h or d/(T/2 + dt) fell faster than a dt per step near a limit and the box
    emptied (the closed p-cycles' last acceleration violations).  The worst gap hi − lo and
    the steps at which a drawn-in bound held a joint are printed."""
    robot = getattr(sm.models, model)()
    bounds = JointBounds.of(robot, 0.05)
    rng = np.random.default_rng(61)
    worst = np.inf
    braked = walks = 0
    for dt, h in ((1 / 60, 0.072), (1 / 60, 1 / 60), (1e-3, 0.012), (0.05, 0.072)):
        for _ in range(5):
            theta = robot.random_configurations(1, rng, margin=0.05)[0]
            last = np.zeros(robot.n)
            push = rng.choice([-1.0, 1.0], robot.n)
            walks += 1
            for _ in range(int(min(2.0, 500 * dt) / dt)):
                step = bounds.braking(theta, h, dt, last)
                budget = bounds.acceleration * dt
                lo = np.maximum.reduce([(step.lower - theta) / h, last - budget, -bounds.speed])
                hi = np.minimum.reduce([(step.upper - theta) / h, last + budget, bounds.speed])
                worst = min(worst, float(np.min(hi - lo)))
                assert np.all(lo <= hi), (model, dt, h, np.flatnonzero(lo > hi))
                held = (step.upper - theta) / h < np.minimum(last + budget, bounds.speed)
                braked += int(np.any(held))
                flip = rng.random(robot.n) < 2.0 * dt
                push = np.where(flip, -push, push)
                last = np.where(push > 0, hi, lo)
                theta = theta + last * dt
    print(f"{model}: {walks} walks, smallest hi − lo {worst:.3g} rad/s, {braked} steps braked")
    assert braked > 0


def arriving_too_fast(
    ctrl: sm.Controller,
) -> tuple[np.ndarray, np.ndarray, sm.ControllerState, sm.ArmGoal, float]:
    """(θ, θ̇_prev, state, goal, dt): the K-1207 with joint 5 0.01 rad from its (margin-shrunk)
    upper limit at 0.4 rad/s toward it, holding its pose with p^G = 1, at 60 Hz."""
    theta = THETA0.copy()
    theta[4] = ctrl.bounds.upper[4] - 0.01
    last = np.zeros(7)
    last[4] = 0.4
    state = dataclasses.replace(ctrl.start(theta), last_rate=last)
    return theta, last, state, sm.ArmGoal(pose=ctrl.robot.fk(theta), p=[1.0]), 1 / 60


def test_a_joint_that_arrives_faster_than_it_can_brake_keeps_its_limit_and_breaks_the_least() -> (
    None
):
    """K-1207 joint 5 0.01 rad from its (margin-shrunk) upper limit at 0.4 rad/s toward it
    (a state no braking bound shaped: v_b(0.01) ≈ 0.14 rad/s): no rate within a dt keeps the
    position bound, so the position limit wins — the velocity command is the bound's end
    nearest the last rate, θ + θ̇ h at the step's braking bound, the least break of the
    acceleration limit it allows (the upstream rate kept before: 20.3 a dt) — and
    limit_acceleration names the joint."""
    robot = sm.models.rrc_k1207()
    ctrl = sm.Controller(robot)
    bounds = ctrl.bounds
    theta, last, state, goal, dt = arriving_too_fast(ctrl)
    command, _, _ = ctrl.step(state, goal, theta, dt)
    horizon = max(dt, ctrl.options.command_hold_s)
    step = bounds.braking(theta, horizon, dt, last)
    end = (step.upper[4] - theta[4]) / horizon
    ratio = np.abs(command.values - last) / (bounds.acceleration * dt)
    print(
        f"joint 5: {last[4]} → {command.values[4]:.4f} rad/s (the bound's end {end:.4f}), "
        f"{ratio[4]:.2f} a dt; the other joints at most {np.delete(ratio, 4).max():.3f} a dt"
    )
    assert command.mode == "velocity"
    assert abs(command.values[4] - end) <= 1e-12
    assert theta[4] + command.values[4] * horizon <= bounds.upper[4] + 1e-12
    assert np.all(np.delete(ratio, 4) <= 1 + 1e-9)
    rate = np.zeros(7)
    rate[4] = -0.2  # an upstream rate that brakes harder still
    v, _, unbraked = limit_acceleration(theta, rate, None, last, step, horizon, dt)
    assert unbraked == (4,) and abs(v[4] - end) <= 1e-12


def test_a_step_that_cannot_brake_says_so_on_both_paths() -> None:
    """The state of the test above (K-1207 joint 5 at 0.4 rad/s, 0.01 rad from its limit):
    ``StepInfo.unbraked_joints`` names joint 5 (index 4) and ``detail`` says the position
    limit wins, on ``Controller.step``, ``FastController.step`` and ``step_arrays`` alike
    (the kernel's O_UNBRAKED); the next step, from a rate that can brake, names none."""
    pytest.importorskip("numba")
    from selfmotion.fast import FastController

    robot = sm.models.rrc_k1207()
    ctrl = sm.Controller(robot)
    fast = FastController(robot)
    theta, _, state, goal, dt = arriving_too_fast(ctrl)
    command, after, info = ctrl.step(state, goal, theta, dt)
    _, _, fast_info = fast.step(state, goal, theta, dt)
    ws = fast.arrays_from_state(state)
    ws.set_goal(goal)
    fast.step_arrays(ws, theta, dt)
    print(f"unbraked {info.unbraked_joints}; detail: {info.detail}")
    assert info.unbraked_joints == fast_info.unbraked_joints == ws.unbraked_joints == (4,)
    assert info.detail.startswith("joints [5] cannot brake")
    assert fast_info.detail == ws.step_info().detail == info.detail
    theta = theta + command.values * dt
    _, _, calm = ctrl.step(after, goal, theta, dt)
    assert calm.unbraked_joints == () and "cannot brake" not in calm.detail
