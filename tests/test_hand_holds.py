"""Issue 10 §1: in goal mode (the paper's step goals) the hand holds its pose while p moves the
elbow, on ``SimulatedArm`` with the paper's 28 Hz host and its latency.

Measured on every controller tick from the joints the arm reports (forward kinematics of the
measured θ against the start pose), not from the controller's own errors.  The bounds are the
issue's: 1 mm and 2 mrad (before the bounded mode switch of
:func:`selfmotion.control.finish.position_target` and the prediction of velocity commands:
13.7 mm and 26 mrad in experiment 3).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import selfmotion as sm
from selfmotion import experiments
from selfmotion.arm import SimulatedArm
from selfmotion.lie import log_se3
from selfmotion.lockstep import run_lockstep

#: The issue's bounds on the hand's excursion during a pure self-motion [m, rad].
MAX_TRANSLATION = 1e-3
MAX_ROTATION = 2e-3


def hand_excursion(robot: sm.Chain, thetas: np.ndarray) -> tuple[float, float]:
    """max |d(θ) − d(θ₀)| [m] and max |log(R(θ) R(θ₀)ᵀ)| [rad] over the rows of ``thetas``."""
    T0 = robot.fk(thetas[0])
    worst_t = worst_r = 0.0
    for th in thetas:
        T = robot.fk(th)
        worst_t = max(worst_t, float(np.linalg.norm(T[:3, 3] - T0[:3, 3])))
        worst_r = max(worst_r, float(np.linalg.norm(log_se3(T @ np.linalg.inv(T0))[:3])))
    return worst_t, worst_r


def test_experiment3_as_shipped_holds_the_hand_within_1_mm_and_2_mrad() -> None:
    """Experiment 3 (p 0 → 1 → −1 → 0 at a fixed pose) from its shipped file, every tick."""
    s = experiments.load_experiment(3)
    result = run_lockstep(
        s.robot,
        s.theta0,
        s.schedule,
        s.duration_s,
        s.controller_options,
        s.arm_options,
        s.controller_rate_hz,
        None,
    )
    trans, rot = hand_excursion(s.robot, result.samples.vector("theta"))
    print(f"experiment 3: hand moved {trans * 1e3:.3f} mm, {rot * 1e3:.3f} mrad")
    assert result.info.status == "reached"
    assert trans <= MAX_TRANSLATION and rot <= MAX_ROTATION


#: The prediction the experiment files ship for the 28 Hz host [s].
PREDICTION_S = experiments.load_experiment(3).controller_options.prediction_s

#: Start configurations of the swing, well inside the limits.
SWING_STARTS = {
    "iiwa14": [0.2, 0.6, -0.3, -1.3, 0.4, 0.9, 0.1],
    "panda": [0.1, -0.3, 0.2, -2.0, 0.1, 1.9, 0.6],
    "rrc_k1207": [0.0, 2.2511, 0.0, -2.111683552816128, 0.0, -0.7854, 0.2172860105575809],
}


def elbow_swing(
    robot: sm.Chain, theta0: list[float], self_motion_gain: float, leg_s: float = 12.0
) -> tuple[np.ndarray, list[str], list[float]]:
    """p 0 → −1 → 1 → 0 at the start pose as step goals (each given once the last is reached,
    at most ``leg_s`` s each), on SimulatedArm at 60 Hz with the default options, the
    prediction for the paper's 28 Hz host (:data:`PREDICTION_S`, as the experiment files ship
    it) and ``self_motion_gain``.  Returns the measured θ of every tick, each leg's final
    status and the time each leg took [s]."""
    options = sm.ControllerOptions(self_motion_gain=self_motion_gain, prediction_s=PREDICTION_S)
    ctrl = sm.Controller(robot, options)
    arm = SimulatedArm(robot, theta0)
    state = ctrl.start(arm.read().theta)
    pose = robot.fk(np.asarray(theta0))
    dt = 1.0 / 60.0
    thetas, statuses, times = [], [], []
    t = 0.0
    for p in (-1.0, 1.0, 0.0):
        goal = sm.ArmGoal(pose=pose, p=[p])
        start = t
        info = None
        while t - start < leg_s:
            reading = arm.read()
            thetas.append(reading.theta)
            command, state, info = ctrl.step(state, goal, reading.theta, dt)
            if info.status == "reached":
                break
            arm.send(command)
            t += dt
            arm.advance(t)
        assert info is not None
        statuses.append(info.status)
        times.append(t - start)
    return np.array(thetas), statuses, times


@pytest.mark.parametrize(
    "self_motion_gain",
    # 0.3 and 3 take about 15 s together: the full suite (--run-slow) runs them.
    [pytest.param(0.3, marks=pytest.mark.slow), 1.0, pytest.param(3.0, marks=pytest.mark.slow)],
)
@pytest.mark.parametrize("model", ["iiwa14", "panda", "rrc_k1207"])
def test_elbow_swing_holds_the_hand_within_1_mm_and_2_mrad(
    model: str, self_motion_gain: float
) -> None:
    """The swing p 0 → −1 → 1 → 0 at a fixed pose, for self_motion_gain 0.3, 1 and 3."""
    robot = getattr(sm.models, model)()
    thetas, statuses, times = elbow_swing(robot, SWING_STARTS[model], self_motion_gain)
    trans, rot = hand_excursion(robot, thetas)
    legs = ", ".join(f"{s} in {t:.2f} s" for s, t in zip(statuses, times, strict=True))
    print(
        f"{model} self_motion_gain={self_motion_gain}: hand moved {trans * 1e3:.3f} mm, "
        f"{rot * 1e3:.3f} mrad; legs: {legs}"
    )
    assert statuses == ["reached"] * 3
    assert trans <= MAX_TRANSLATION and rot <= MAX_ROTATION


def test_fast_controller_equals_the_reference_where_the_chord_cuts_a_position_step() -> None:
    """FastController (object and array APIs) gives the reference's commands to 1e-10 on a
    self-motion whose position steps the chord rule cuts (chord_fraction < 1)."""
    from selfmotion.fast import FastController

    robot = sm.models.rrc_k1207()
    theta0 = np.array(SWING_STARTS["rrc_k1207"])
    options = sm.ControllerOptions(position_mode_time=0.3)
    ref = sm.Controller(robot, options)
    fast = FastController(robot, options)
    goal = sm.ArmGoal(pose=robot.fk(theta0), p=[0.4])
    s_ref, s_fast = ref.start(theta0), fast.start(theta0)
    ws = fast.start_arrays(theta0)
    ws.set_goal(goal)
    theta = theta0.copy()
    cut = 0
    for _ in range(40):
        c_ref, s_ref, i_ref = ref.step(s_ref, goal, theta, 1 / 60)
        c_fast, s_fast, i_fast = fast.step(s_fast, goal, theta, 1 / 60)
        fast.step_arrays(ws, theta, 1 / 60)
        assert c_ref.mode == c_fast.mode == ws.mode
        np.testing.assert_allclose(c_fast.values, c_ref.values, rtol=0, atol=1e-10)
        np.testing.assert_allclose(ws.command, c_ref.values, rtol=0, atol=1e-10)
        assert abs(i_fast.chord_fraction - i_ref.chord_fraction) <= 1e-10
        assert abs(ws.chord_fraction - i_ref.chord_fraction) <= 1e-10
        cut += i_ref.chord_fraction < 1.0
        theta = np.array(c_ref.values if c_ref.mode == "position" else theta + c_ref.values / 60)
    print(f"{cut} of 40 position steps cut by the chord rule")
    assert cut > 0


def test_report_says_what_changed_in_goal_mode_from_the_run() -> None:
    """Experiment 3's report paragraph states the goal-mode changes with the run's own hand
    excursion (computed from the samples, 'holds' only when within 1 mm and 2 mrad)."""
    from selfmotion.experiments import prose

    s = experiments.load_experiment(3)
    result = run_lockstep(
        s.robot, s.theta0, s.schedule, s.duration_s, s.controller_options, s.arm_options,
        s.controller_rate_hz, s.record_rate_hz,
    )  # fmt: skip
    facts = prose.run_facts(s, result.samples)
    text = prose._goal_mode(facts)
    print(text)
    assert f"{facts.max_hand_error_m * 1000:.2g} mm" in text
    assert f"{facts.max_hand_rotation_rad * 1000:.2g} mrad" in text
    assert "holds its pose" in text
    worse = prose._goal_mode(dataclasses.replace(facts, max_hand_error_m=0.0137))
    assert "does not hold its pose" in worse and "14 mm" in worse


#: p-cycles of tests/test_closed_cycles.py (p 0 → 2 → 0 at a fixed pose, the model's
#: acceleration limits, 60 Hz, FastController) that ran a joint into its limit, with what
#: they did before the braking bounds: (arm, start, hand bound [m], before).
BRAKING_CYCLES = [
    ("rrc_k1207", 2, 1e-3, "9 commands beyond an acceleration limit (14×), hand 35 mm, recovery"),
    (
        "rrc_k1207",
        4,
        1.5e-3,
        "2 beyond an acceleration limit, hand 476 mm, recovery to θ 1.9 rad away",
    ),
    ("rrc_k1207", 10, 1.5e-3, "2 beyond, hand 879 mm, recovery to θ 3.8 rad away"),
    ("iiwa14", 7, 1e-3, "1 beyond (5×), hand 439 mm, recovery to θ 2.4 rad away"),
    # Still broken with the first braking bounds (their curve ignored the look-ahead h, and
    # the uniform stop's d/(T/2 + dt) fell faster than the joint that sets T may brake):
    ("rrc_k1207", 1, 1e-3, "braking bounds without h: 1 beyond (1.02×, joint 5 on d/h)"),
    ("rrc_k1207", 6, 1e-3, "without h: 3 beyond (1.44×, joint 7 on d/(T/2 + dt), then d/h)"),
    ("iiwa14", 0, 1e-3, "braking bounds without h: 1 beyond (1.77×, joint 3 on d/h)"),
]


@pytest.mark.parametrize(("arm", "start", "hand_bound", "before"), BRAKING_CYCLES)
def test_a_p_cycle_that_runs_a_joint_into_its_limit_brakes_and_holds_the_hand(
    arm: str, start: int, hand_bound: float, before: str
) -> None:
    """A random p-cycle whose self-motion runs a joint toward its limit.  K-1207 start 2:
    joint 1 comes at 0.48 rad/s and needs 0.064 rad to stop; it used to arrive 0.04 rad short
    at that speed and be stopped within a few steps, the other joints could not follow, and
    the hand left its pose (the recovery stage then moved the arm to another IK solution).
    Now every velocity step's position bounds are drawn in to where each joint, and the
    whole arm slowing together, can still brake (control.limits.JointBounds.braking), and a
    pose-first step is never cut below what its acceleration box allows
    (control.descent.box_floor): every velocity command keeps its a dt, the hand (FK of the
    joints against the start pose) stays within ``hand_bound``, no recovery runs, and the
    cycle returns to θ₀."""
    pytest.importorskip("numba")
    from selfmotion.fast import FastController

    robot = getattr(sm.models, arm)()
    ctrl = FastController(robot)
    bounds = ctrl.reference.bounds
    theta0 = robot.random_configurations(12, np.random.default_rng(16), margin=0.1)[start]
    pose = robot.fk(theta0)
    state = ctrl.start(theta0)
    theta = theta0.copy()
    dt = 1 / 60
    worst_accel = hand = 0.0
    recovery_steps = 0
    top = 0.0
    for p_goal in (2.0, 0.0):
        goal = sm.ArmGoal(pose=pose, p=[p_goal])
        for _ in range(480):
            last = state.rate.copy()
            command, state, info = ctrl.step(state, goal, theta, dt)
            recovery_steps += bool(info.recovery)
            if command.mode == "velocity":
                change = np.abs(command.values - last) / (bounds.acceleration * dt)
                worst_accel = max(worst_accel, float(np.max(change)))
                theta = theta + command.values * dt
            elif command.mode == "position":
                theta = command.values.copy()
            hand = max(hand, float(np.linalg.norm(robot.fk(theta)[:3, 3] - pose[:3, 3])))
            top = max(top, float(info.p[0]))
    error = float(np.max(np.abs(theta - theta0)))
    print(
        f"{arm} start {start}: largest |Δθ̇| / (a dt) {worst_accel:.3f}, hand {hand * 1e3:.3f} "
        f"mm, recovery steps {recovery_steps}, p reached {top:.3f} of 2, |θ_end − θ₀| "
        f"{error:.1e} (before: {before})"
    )
    assert worst_accel <= 1.0 + 1e-9
    assert hand < hand_bound
    assert recovery_steps == 0
    assert error < 1e-9
