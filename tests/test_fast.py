"""The fast path, selfmotion.fast: the compiled step and the batched self-motion facts.

Oracles: the reference controller ``selfmotion.Controller.step`` (numpy SVD) for every output
of :class:`FastController.step` and ``step_arrays`` — over random states, goals, anchors and
options on every built-in model and on reduced tasks with k₀ = 0, 1, 2 — and, for the
batched API, ``Chain.task_jacobian``, cofactors by ``numpy.linalg.det`` (the generalized cross
product), ``numpy.linalg.svd`` / ``selfmotion.null_space`` and ``align_null_basis`` per
configuration.  Equality is to 1e-10 relative to max(1, |reference|).
Run time: about 7 s on one core (the kernels load from numba's cache in about 0.5 s; the first
run on a machine compiles them, about 35 s more).
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("numba", reason="the fast path needs numba (the 'fast' extra)")

import selfmotion as sm
from selfmotion import fast
from selfmotion.control.descent import merit
from selfmotion.control.progress import pose_errors
from selfmotion.coordinates import align_null_basis
from selfmotion.lie import exp_se3

TOL = 1e-10
K1207_ELBOW_STRAIGHT = math.atan2(7.375, 21.5) - math.atan2(-0.05, 21.5)


def with_task(chain: sm.Chain, task: sm.TaskSpace, name: str) -> sm.Chain:
    return sm.Chain(chain.joints, chain.tool, task, name)


def robots() -> dict[str, sm.Chain]:
    """Every built-in model, plus planar3r with point tasks of k₀ = 1 and k₀ = 2."""
    chains = {
        name: getattr(sm.models, name)()
        for name in ("panda", "iiwa14", "gen3", "rrc_k1207", "rrc_k1607", "ur5", "planar3r")
    }
    chains["prismatic_revolute"] = sm.models.prismatic_revolute()
    planar = sm.models.planar3r()
    chains["planar3r_point_xy"] = with_task(planar, sm.TaskSpace("point", (0, 1)), "p3r_xy")
    chains["planar3r_point_x"] = with_task(planar, sm.TaskSpace("point", (0,)), "p3r_x")
    return chains


ROBOTS = robots()
OPTIONS = {
    "default": sm.ControllerOptions(),
    "fast_gains": sm.ControllerOptions(gain=2.0, self_motion_gain=0.5, position_mode_time=0.5),
    "whitney_undamped": sm.ControllerOptions(self_motion_gain=0.0, singular_threshold=0.0),
    "margin": sm.ControllerOptions(limit_margin=0.05, stall_steps=3),
}
_controllers: dict[tuple[str, str], tuple[sm.Controller, fast.FastController]] = {}


def controllers(robot_name: str, options_name: str) -> tuple[sm.Controller, fast.FastController]:
    key = (robot_name, options_name)
    if key not in _controllers:
        robot, options = ROBOTS[robot_name], OPTIONS[options_name]
        _controllers[key] = (sm.Controller(robot, options), fast.FastController(robot, options))
    return _controllers[key]


# ------------------------------------------------------------------------------ comparison
def assert_close(actual: Any, expected: Any, what: str) -> None:
    a = np.asarray(actual, dtype=float)
    b = np.asarray(expected, dtype=float)
    assert a.shape == b.shape, f"{what}: shape {a.shape} != {b.shape}"
    if b.size:
        scale = max(1.0, float(np.max(np.abs(b))))
        err = float(np.max(np.abs(a - b)))
        assert err <= TOL * scale, f"{what}: differs by {err:.3g} (scale {scale:.3g})"


INFO_ARRAYS = (
    "x", "p", "q", "task_error", "p_error", "joint_correction", "theta_dot",
)  # fmt: skip
INFO_SCALARS = (
    "cos_mu", "epsilon", "translation_error", "orientation_error", "goal_time", "scale",
    "step_fraction", "acceleration_scale", "chord_fraction", "p_deviation",
)  # fmt: skip
INFO_EXACT = (
    "rank", "k", "anchors", "mode", "status", "detail", "limited_joints", "null_task", "p_yield",
    "recovery", "unbraked_joints",
)  # fmt: skip


def is_rounding_tie(case: Any, expected: Any, fraction: float) -> bool:
    """The reference's descent check Φ(θ + fraction·θ̇h) ≤ Φ₀ (by its own FK and merit) is
    decided by rounding: |ΔΦ| ≤ 1e-12 Φ₀."""
    ctrl, goal, theta, dt = case
    _, new_state, info = expected
    robot = ctrl.robot
    tracker = new_state.tracker
    T_goal = goal.target_pose(robot)
    opts = ctrl.options
    # The controller's look-ahead: 1/gain in position mode, max(dt, command_hold_s) else.
    horizon = 1.0 / opts.gain if info.mode == "position" else max(dt, opts.command_hold_s)
    trial = theta + fraction * (info.theta_dot / info.step_fraction) * horizon
    # A pose-first step's line search judges the pose alone.
    with_p = not new_state.pose_first

    def phi(T: np.ndarray, dp: np.ndarray) -> float:
        errors = pose_errors(T_goal, T, robot.task.error(T_goal, T), robot.task)
        return merit(*errors, dp, opts, with_p)

    phi0 = phi(tracker.T, goal.p - tracker.p)
    phi1 = phi(robot.fk(trial), goal.p - (tracker.p + tracker.C @ (trial - theta)))
    return abs(phi1 - phi0) <= 1e-12 * phi0


def assert_info_equal(
    info: sm.StepInfo, ref: sm.StepInfo, case: Any = None, expected: Any = None
) -> None:
    """All diagnostics equal.  The line search may stop at another 2⁻ʲ only where its test
    is a rounding tie (checked); θ̇ then agrees up to that factor."""
    tie = info.step_fraction != ref.step_fraction
    if tie:
        assert case is not None and min(info.step_fraction, ref.step_fraction) > 0.0, (
            f"step fractions differ: {info.step_fraction} != {ref.step_fraction}"
        )
        larger = max(info.step_fraction, ref.step_fraction)
        assert is_rounding_tie(case, expected, larger), "step fractions differ, not a tie"
        assert_close(
            info.theta_dot / info.step_fraction, ref.theta_dot / ref.step_fraction, "θ̇/fraction"
        )
    for name in INFO_ARRAYS + INFO_SCALARS:
        if not (tie and name in ("theta_dot", "step_fraction")):
            assert_close(getattr(info, name), getattr(ref, name), f"info.{name}")
    for name in INFO_EXACT:
        assert getattr(info, name) == getattr(ref, name), f"info.{name}"
    # μ = arccos(cos μ) magnifies rounding like √ε where cos μ ≈ 1 (just re-anchored).
    mu_tol = TOL if 1.0 - ref.cos_mu > 1e-9 else 1e-6
    assert abs(info.mu - ref.mu) <= mu_tol, "info.mu"


def assert_tracker_equal(tr: sm.SelfMotionTracker, ref: sm.SelfMotionTracker) -> None:
    for name in ("theta", "T", "J", "B", "C", "theta_anchor", "p_anchor", "p", "q", "alignment"):
        assert_close(getattr(tr, name), getattr(ref, name), f"tracker.{name}")
    assert tr.anchors == ref.anchors
    assert tr.rank == ref.rank
    assert_close(tr.null.singular_values, ref.null.singular_values, "singular_values")
    assert_close(tr.null.pinv, ref.null.pinv, "pinv")
    # V and row_basis are bases: compare the projectors they span.
    assert_close(tr.null.V @ tr.null.V.T, ref.null.V @ ref.null.V.T, "null projector")
    rb, rb_ref = tr.null.row_basis, ref.null.row_basis
    assert_close(rb @ rb.T, rb_ref @ rb_ref.T, "row-space projector")


def assert_step_equal(
    result: tuple[sm.JointCommand, sm.ControllerState, sm.StepInfo],
    ref: tuple[sm.JointCommand, sm.ControllerState, sm.StepInfo],
    case: Any = None,
) -> None:
    """Command, new state and info equal; ``case`` = (controller, goal, θ, dt) of the step
    lets a rounding tie of the line search through (see assert_info_equal)."""
    command, state, info = result
    ref_command, ref_state, ref_info = ref
    assert command.mode == ref_command.mode
    assert_info_equal(info, ref_info, case, ref)
    if info.step_fraction == ref_info.step_fraction:
        assert_close(command.values, ref_command.values, "command.values")
    assert_tracker_equal(state.tracker, ref_state.tracker)
    assert state.steps == ref_state.steps
    assert state.goal_key == ref_state.goal_key
    assert (state.pose_first, state.escape_steps) == (ref_state.pose_first, ref_state.escape_steps)
    assert_close(state.rate, ref_state.rate, "last_rate")
    # best_error is the goal error in units of the 1e-4 tolerances: compare it in metres/rad.
    unit = 1e-4
    best, best_ref = (min(e, 1e300) * unit for e in (state.best_error, ref_state.best_error))
    assert_close(best, best_ref, "best_error")
    # At the goal the error is rounding noise (≈ 1e-15 m) and whether it fell by 1 % is a coin
    # toss of the last bits: the stall counters are compared while the error is above it.
    if max(best, best_ref) > 1e-12:
        assert state.steps_without_progress == ref_state.steps_without_progress


def assert_arrays_equal(ws: fast.StepArrays, ref: Any, case: Any = None) -> None:
    """The workspace after step_arrays holds the reference step's command, state and info."""
    ref_command, ref_state, ref_info = ref
    assert ws.mode == ref_command.mode
    info = ws.step_info()
    assert_info_equal(info, ref_info, case, ref)
    if info.step_fraction == ref_info.step_fraction:
        assert_close(ws.command, ref_command.values, "command")
    assert_close(ws.singular_values, ref_state.tracker.null.singular_values, "singular values")
    state = ws.to_state()
    tr, tr_ref = state.tracker, ref_state.tracker
    for name in ("theta", "B", "C", "theta_anchor", "p_anchor", "p", "q"):
        assert_close(getattr(tr, name)[: tr_ref.k0], getattr(tr_ref, name)[: tr_ref.k0], name)
    assert state.goal_key == ref_state.goal_key
    assert state.steps == ref_state.steps
    assert state.steps_without_progress == ref_state.steps_without_progress
    assert (state.pose_first, state.escape_steps) == (ref_state.pose_first, ref_state.escape_steps)
    assert_close(state.rate, ref_state.rate, "last_rate")


# ------------------------------------------------------------------------------ random states
def random_case(
    robot: sm.Chain, ref: sm.Controller, rng: np.random.Generator
) -> tuple[sm.ControllerState, sm.ArmGoal | None, np.ndarray, float]:
    """A state anchored near θ (its own C or a random one, sometimes p ≠ 0), measured joints
    θ a small move away, and a goal near or far (pose or task vector x), or none."""
    k0 = robot.n - robot.m
    lim = robot.position_limits
    theta0 = robot.random_configurations(1, rng, margin=0.02)[0]
    C = np.linalg.qr(rng.normal(size=(robot.n, k0)))[0].T if rng.random() < 0.5 else None
    state = ref.start(theta0, C)
    if rng.random() < 0.5:
        mid = np.clip(theta0 + rng.normal(scale=0.05, size=robot.n), lim[:, 0], lim[:, 1])
        state = ref.step(state, None, mid, 0.01)[1]
    if rng.random() < 0.5:
        # The last velocity command: the acceleration stage counts the change from it.
        speed = robot.speed_limits
        rate = np.clip(rng.normal(scale=0.5, size=robot.n), -speed, speed)
        state = dataclasses.replace(state, last_rate=rate)
    theta = np.clip(state.theta + rng.normal(scale=0.05, size=robot.n), lim[:, 0], lim[:, 1])
    size = 10.0 ** rng.uniform(-5, 0.3)
    target = robot.fk(theta) @ exp_se3(rng.normal(scale=size, size=6))
    p_goal = rng.normal(scale=size, size=k0)
    draw = rng.random()
    if draw < 0.08:
        goal = None
    elif draw < 0.3 or robot.task.kind != "spatial":
        goal = sm.ArmGoal(x=robot.task.coordinates(target), p=p_goal)
    else:
        goal = sm.ArmGoal(pose=target, p=p_goal)
    dt = float(rng.choice([1e-3, 1 / 60, 0.05]))
    return state, goal, theta, dt


CASES = [(r, o) for r in ROBOTS for o in OPTIONS]


@pytest.mark.parametrize(("robot_name", "options_name"), CASES)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_fast_step_equals_reference_step_over_random_states(
    robot_name: str, options_name: str, seed: int
) -> None:
    """For any state, measured θ, goal (pose, x or none) and dt, FastController.step returns
    the reference's command, new state and diagnostics to 1e-10, and step_arrays on the same
    state leaves the same results in its workspace."""
    ref, fst = controllers(robot_name, options_name)
    state, goal, theta, dt = random_case(ROBOTS[robot_name], ref, np.random.default_rng(seed))
    expected = ref.step(state, goal, theta, dt)
    case = (ref, goal, theta, dt)
    assert_step_equal(fst.step(state, goal, theta, dt), expected, case)
    ws = fst.arrays_from_state(state)
    ws.set_goal(goal)
    code = fst.step_arrays(ws, theta, dt)
    assert fast.STATUS_NAMES[code] == expected[2].status
    assert_arrays_equal(ws, expected, case)


def test_random_states_exercise_every_path_and_mode() -> None:
    """The random states above reach the kernel-only path, the damped (SVD) band, the
    joint-limit re-solve, both command modes and the statuses moving, singular, joint_limit,
    reached and idle — so the equality test covers them."""
    paths: set[int] = set()
    modes: set[str] = set()
    statuses: set[str] = set()
    accel: set[str] = set()
    for robot_name in ("panda", "rrc_k1207", "planar3r"):
        ref, fst = controllers(robot_name, "default")
        rng = np.random.default_rng(7)
        for _ in range(150):
            state, goal, theta, dt = random_case(ROBOTS[robot_name], ref, rng)
            ws = fst.arrays_from_state(state)
            ws.set_goal(goal)
            statuses.add(fast.STATUS_NAMES[fst.step_arrays(ws, theta, dt)])
            paths.add(ws.path)
            modes.add(ws.mode)
            if ws.acceleration_scale != 1.0:
                accel.add(
                    "beta"
                    if ws.acceleration_scale > 1.0 or ws.acceleration_scale < 0.0
                    else "scaled"
                )
    print(f"acceleration stage binds: {sorted(accel)}")
    assert "scaled" in accel  # the acceleration limits bind on the random states
    assert {fast.PATH_QR, fast.PATH_SVD} <= paths
    assert fast.PATH_REFERENCE in paths
    assert {"velocity", "position", "stop"} <= modes
    assert {"moving", "singular", "joint_limit", "reached", "idle"} <= statuses


# ------------------------------------------------------------------------------ each path
def near_singular_k1207(ratio_low: float, ratio_high: float) -> np.ndarray:
    """A K-1207 configuration near its stretched elbow (rank 5 at θ₄*) with σ_min / σ_max of
    J in (ratio_low, ratio_high)."""
    robot = ROBOTS["rrc_k1207"]
    for delta in np.geomspace(0.3, 1e-10, 2000):
        theta = np.array([0.0, 0.3, 0.0, K1207_ELBOW_STRAIGHT + delta, 0.0, -0.5, 0.2])
        s = np.linalg.svd(robot.jacobian(theta), compute_uv=False)
        if ratio_low < s[-1] / s[0] < ratio_high:
            return theta
    raise AssertionError("no configuration in the requested band")


def step_both(
    robot_name: str, theta: np.ndarray, goal: sm.ArmGoal | None, options_name: str = "default"
) -> tuple[Any, bool, fast.StepArrays]:
    """Step both APIs from the reference start at θ, check both against the reference, and
    return (reference result, whether the workspace step left ε to be computed on read, ws)."""
    ref, fst = controllers(robot_name, options_name)
    state = ref.start(theta)
    expected = ref.step(state, goal, theta, 1 / 60)
    case = (ref, goal, theta, 1 / 60)
    assert_step_equal(fst.step(state, goal, theta, 1 / 60), expected, case)
    ws = fst.arrays_from_state(state)
    ws.set_goal(goal)
    fst.step_arrays(ws, theta, 1 / 60)
    lazy = bool(ws.out[fst.compiled.index(fst.compiled.kernels.O_SV_VALID)] == 0.0)
    assert_arrays_equal(ws, expected, case)
    return expected, lazy, ws


def test_well_conditioned_step_runs_in_the_kernel_alone() -> None:
    """At a well-conditioned Panda configuration the step uses the QR path only (no SVD, no
    Python re-solve), leaves the singular values to be computed when read (the bound on
    σ_min / σ_max settled the switch rule), and equals the reference — ε included."""
    theta = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    goal = sm.ArmGoal(pose=ROBOTS["panda"].fk(theta + 0.05), p=[0.1])
    expected, lazy, ws = step_both("panda", theta, goal)
    assert ws.path == fast.PATH_QR and lazy
    assert expected[2].status == "moving"
    assert abs(ws.epsilon - expected[2].epsilon) <= TOL


def test_damped_band_step_uses_the_svd_and_equals_the_reference() -> None:
    """Where σ_min < singular_threshold · σ_max the reference damps E; the kernel then takes
    LAPACK's SVD (PATH_SVD) and still equals it, status singular."""
    theta = near_singular_k1207(2e-4, 5e-3)
    goal = sm.ArmGoal(pose=ROBOTS["rrc_k1207"].fk(theta) @ exp_se3(np.full(6, 0.05)), p=[0.0])
    expected, _, ws = step_both("rrc_k1207", theta, goal)
    assert ws.path == fast.PATH_SVD
    assert expected[2].status == "singular"


def test_binding_joint_limit_is_resolved_by_the_reference_code() -> None:
    """A step that would carry joint 4 past its limit goes to the pose-first stage (the
    reference's limit re-solve, whose θ̇ that stage replaces, is skipped) and equals the
    reference: the joint is reported and stopped.  With joint 4 held at its limit next to the
    straight elbow the other joints' columns of W J are singular (level 1's θ̇₁ is then fixed
    by μ alone, ~1e-9 between the paths): the kernel hands that step over (PRIORITY)."""
    robot = ROBOTS["panda"]
    theta = np.array([0.0, 0.2, 0.0, -0.0698 - 1e-4, 0.0, 1.5, 0.0])
    toward = theta.copy()
    toward[3] = -0.5
    pose = robot.fk(theta) @ np.linalg.inv(robot.fk(toward)) @ robot.fk(theta)
    expected, _, ws = step_both("panda", theta, sm.ArmGoal(pose=pose, p=[0.0]))
    assert ws.priority_fallbacks == 1
    assert expected[2].null_task != "" and ws.step_info().null_task == expected[2].null_task
    assert 3 in expected[2].limited_joints
    assert ws.limited_joints == expected[2].limited_joints


def test_rank_deficient_step_is_the_reference_step() -> None:
    """With the K-1207's elbow stretched J has rank 5: the kernel leaves the state untouched
    and the reference step runs (PATH_REFERENCE), rank and k reported as the reference's."""
    theta = np.array([0.0, 0.3, 0.0, K1207_ELBOW_STRAIGHT, 0.0, -0.5, 0.2])
    goal = sm.ArmGoal(pose=ROBOTS["rrc_k1207"].fk(theta + 0.02), p=[0.0])
    expected, _, ws = step_both("rrc_k1207", theta, goal)
    assert ws.path == fast.PATH_REFERENCE
    assert expected[2].rank == 5 and expected[2].k == 2


def test_kappa_above_ten_thousand_falls_back_to_the_reference() -> None:
    """Without damping (singular_threshold = 0), σ_min ≤ 1e-4 σ_max is outside the fast path
    (the switch rule): the reference step runs."""
    theta = near_singular_k1207(1e-7, 5e-5)
    goal = sm.ArmGoal(pose=ROBOTS["rrc_k1207"].fk(theta) @ exp_se3(np.full(6, 0.01)), p=[0.0])
    _, _, ws = step_both("rrc_k1207", theta, goal, "whitney_undamped")
    assert ws.path == fast.PATH_REFERENCE


def test_goal_near_a_half_turn_takes_the_near_pi_logarithm() -> None:
    """Goals rotated by π − 1e-6 … π from the hand (log's near-π branch, both signs of the
    axis) give the reference's Q and command."""
    robot = ROBOTS["iiwa14"]
    theta = np.array([0.3, 0.5, -0.2, -1.0, 0.4, 0.8, 0.1])
    for angle in (math.pi - 1e-2, math.pi - 1e-6, math.pi):
        for axis in (np.array([1.0, 2.0, -0.5]), np.array([0.0, 0.0, 1.0])):
            w = angle * axis / np.linalg.norm(axis)
            pose = robot.fk(theta) @ exp_se3(np.concatenate([w, [0.01, 0.0, 0.0]]))
            step_both("iiwa14", theta, sm.ArmGoal(pose=pose, p=[0.0]))


# ------------------------------------------------------------------------------ trajectories
@pytest.mark.parametrize("robot_name", ["rrc_k1207", "panda", "planar3r_point_x"])
def test_closed_loop_runs_match_the_reference_at_every_step(robot_name: str) -> None:
    """Run 350 steps toward changing goals (p to +3 rad, then to −1 rad, then a new pose) with
    the arm following the reference's commands: at every step the fast object API and the
    fast workspace equal the reference — through re-anchorings (at least one on the K-1207),
    joint limits, goal changes and the progress counters."""
    robot = ROBOTS[robot_name]
    ref, fst = controllers(robot_name, "fast_gains")
    k0 = robot.n - robot.m
    theta = robot.random_configurations(1, np.random.default_rng(3), margin=0.5)[0]
    state_ref = state_fast = ref.start(theta)
    ws = fst.start_arrays(theta)
    pose = robot.fk(theta)
    goals = [
        sm.ArmGoal(pose=pose, p=np.full(k0, 3.0)),
        sm.ArmGoal(pose=pose, p=np.full(k0, -1.0)),
        sm.ArmGoal(pose=robot.fk(theta + 0.2), p=np.zeros(k0)),
    ]
    dt = 1 / 30
    for step in range(350):
        goal = goals[min(step // 150, 2)] if step < 300 else goals[2]
        if step in (0, 150, 300):
            ws.set_goal(goal)
        expected = ref.step(state_ref, goal, theta, dt)
        got = fst.step(state_fast, goal, theta, dt)
        assert_step_equal(got, expected, (ref, goal, theta, dt))
        fst.step_arrays(ws, theta, dt)
        if ws.step_fraction == expected[2].step_fraction:
            assert_close(ws.command, expected[0].values, "command")
        assert_close(ws.p, expected[1].p, "p")
        assert_close(ws.q, expected[1].q, "q")
        assert ws.status == expected[2].status and ws.anchors == expected[2].anchors
        command, state_ref, _ = expected
        state_fast = got[1]
        if command.mode == "velocity":
            theta = theta + command.values * dt
        elif command.mode == "position":
            theta = theta + 0.5 * (command.values - theta)
    if robot_name == "rrc_k1207":
        assert state_ref.tracker.anchors >= 1


def test_states_pass_between_fast_and_reference_controllers() -> None:
    """Alternating Controller.step and FastController.step on each other's states gives the
    same run as the reference alone."""
    robot = ROBOTS["gen3"]
    ref, fst = controllers("gen3", "default")
    theta = np.array([0.2, 0.6, -0.1, 1.5, 0.3, 0.9, -0.2])
    goal = sm.ArmGoal(pose=robot.fk(theta + 0.1), p=[0.3])
    alone = mixed = ref.start(theta)
    for step in range(40):
        expected = ref.step(alone, goal, theta, 0.02)
        got = (fst if step % 2 else ref).step(mixed, goal, theta, 0.02)
        assert_step_equal(got, expected, (ref, goal, theta, 0.02))
        alone, mixed = expected[1], got[1]
        theta = theta + expected[0].values * 0.02 if expected[0].mode == "velocity" else theta


def test_stepping_the_same_state_twice_gives_the_same_result() -> None:
    """step is pure: a state stepped twice (the cached buffer is not reused in place) gives
    identical results."""
    ref, fst = controllers("panda", "default")
    theta = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    goal = sm.ArmGoal(pose=ROBOTS["panda"].fk(theta + 0.05), p=[0.1])
    state = fst.step(ref.start(theta), goal, theta, 0.01)[1]
    first = fst.step(state, goal, theta + 0.01, 0.01)
    second = fst.step(state, goal, theta + 0.01, 0.01)
    assert_step_equal(second, first)
    assert_step_equal(first, ref.step(state, goal, theta + 0.01, 0.01))


# ------------------------------------------------------------------------------ errors, compile
def test_bad_inputs_raise_the_reference_errors() -> None:
    """A bad dt, θ or goal raises the same error type and message as Controller.step, from
    both APIs; a list θ is accepted like the reference accepts it."""
    ref, fst = controllers("panda", "default")
    theta = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    state = ref.start(theta)
    goal = sm.ArmGoal(pose=ROBOTS["panda"].fk(theta), p=[0.0])
    bad = [
        (goal, theta, 0.0),
        (goal, theta, math.nan),
        (goal, theta[:6], 0.01),
        (goal, np.full(7, np.nan), 0.01),
        ("not a goal", theta, 0.01),
        (sm.ArmGoal(pose=np.eye(4), p=[0.0, 1.0]), theta, 0.01),
    ]
    for g, th, dt in bad:
        with pytest.raises(sm.SelfMotionError) as expected:
            ref.step(state, g, th, dt)  # type: ignore[arg-type]
        with pytest.raises(type(expected.value), match=None) as got:
            fst.step(state, g, th, dt)  # type: ignore[arg-type]
        assert str(got.value) == str(expected.value)
    ws = fst.start_arrays(theta)
    ws.set_goal(goal)
    for th, dt in ((theta, 0.0), (theta[:6], 0.01), (np.full(7, np.inf), 0.01)):
        with pytest.raises(sm.InvalidInputError):
            fst.step_arrays(ws, th, dt)
    with pytest.raises(sm.InvalidGoalError):
        ws.set_goal(sm.ArmGoal(pose=np.eye(4), p=[0.0, 1.0]))
    assert_step_equal(fst.step(state, goal, list(theta), 0.01), ref.step(state, goal, theta, 0.01))


def test_other_argument_types_never_compile_a_new_kernel() -> None:
    """After warm-up, θ as a list, an int array or a strided view is converted, not compiled
    for: each kernel keeps its single signature."""
    _, fst = controllers("panda", "default")
    kernels = fst.compiled.kernels
    before = {
        name: len(getattr(kernels, name).signatures) for name in ("step_kernel", "finish_kernel")
    }
    ws = fst.start_arrays(np.zeros(7) + 0.1)
    wide = np.zeros((7, 2))
    for th in ([0.1] * 7, np.zeros(7, dtype=int), wide[:, 0]):
        fst.step_arrays(ws, th, 1e-3)  # type: ignore[arg-type]
    after = {name: len(getattr(kernels, name).signatures) for name in before}
    assert before == after == {"step_kernel": 1, "finish_kernel": 1}


def test_without_numba_the_package_imports_and_first_use_names_the_extra() -> None:
    """In a Python without numba, ``import selfmotion.fast`` works and the first use raises
    FastPathUnavailableError, a SelfMotionError, naming the 'fast' extra."""
    code = (
        "import sys; sys.modules['numba'] = None\n"
        "import selfmotion as sm, selfmotion.fast as f\n"
        "try:\n"
        "    f.FastController(sm.models.panda())\n"
        "except f.FastPathUnavailableError as e:\n"
        "    assert isinstance(e, sm.SelfMotionError) and 'selfmotion[fast]' in str(e), e\n"
        "    print('raised')\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "raised", done.stderr


def test_warm_up_reports_the_cache() -> None:
    """warm_up returns one report (time, cache directory) and is idempotent."""
    first = fast.warm_up()
    assert first is fast.warm_up()
    assert first.seconds > 0.0 and first.cache_dir


# ------------------------------------------------------------------------------ batched
BATCH_ROBOTS = ["panda", "gen3", "rrc_k1207", "prismatic_revolute", "planar3r_point_x", "ur5"]


def batch(robot: sm.Chain, count: int, seed: int) -> np.ndarray:
    return robot.random_configurations(count, np.random.default_rng(seed))


def cofactor_vector(J: np.ndarray) -> np.ndarray:
    """c_j = (−1)^(n+j) det(J without column j) (1-based j), the generalized cross product."""
    n = J.shape[1]
    return np.array(
        [(-1.0) ** (n + j + 1) * np.linalg.det(np.delete(J, j, axis=1)) for j in range(n)]
    )


@pytest.mark.parametrize("robot_name", BATCH_ROBOTS)
def test_batched_jacobians_and_null_vectors_match_independent_oracles(robot_name: str) -> None:
    """J equals Chain.task_jacobian; J V = 0 and Vᵀ V = I; for k₀ = 1 V is the unit
    generalized cross product (cofactors by determinants) with its sign; the manipulability
    is √det(J Jᵀ)."""
    robot = ROBOTS[robot_name]
    theta = batch(robot, 200, 1)
    result = fast.jacobians_and_null_vectors(robot, theta)
    J = robot.task_jacobian(theta)
    assert_close(result.J, J, "J")
    k0 = robot.n - robot.m
    assert result.V.shape == (200, robot.n, k0)
    assert_close(J @ result.V, np.zeros((200, robot.m, k0)), "J V")
    gram = np.swapaxes(result.V, 1, 2) @ result.V
    assert_close(gram, np.broadcast_to(np.eye(k0), gram.shape), "Vᵀ V")
    assert_close(result.manipulability, np.sqrt(np.linalg.det(J @ np.swapaxes(J, 1, 2))), "w")
    if k0 == 1:
        for i in range(0, 200, 10):
            c = cofactor_vector(J[i])
            assert_close(result.V[i, :, 0], c / np.linalg.norm(c), "cofactor direction")


@pytest.mark.parametrize("robot_name", BATCH_ROBOTS)
def test_batched_null_spaces_equal_the_reference_svd(robot_name: str) -> None:
    """rank, singular values and ε equal selfmotion.null_spaces of the Jacobians; the basis is
    orthonormal and its null block spans the reference's null space — singular rows included."""
    robot = ROBOTS[robot_name]
    theta = batch(robot, 150, 2)
    if robot_name == "rrc_k1207":
        theta[::7] = [0.0, 0.3, 0.0, K1207_ELBOW_STRAIGHT, 0.0, -0.5, 0.2]  # rank 5
    got = fast.null_spaces(robot, theta)
    ref = sm.null_spaces(robot.task_jacobian(theta))
    np.testing.assert_array_equal(got.rank, ref.rank)
    assert_close(got.singular_values, ref.singular_values, "singular values")
    assert_close(got.epsilon, ref.epsilon, "epsilon")
    eye = np.broadcast_to(np.eye(robot.n), (150, robot.n, robot.n))
    assert_close(np.swapaxes(got.basis, 1, 2) @ got.basis, eye, "orthonormal basis")
    for i in range(150):
        V, V_ref = got.V(i), ref.V(i)
        assert_close(V @ V.T, V_ref @ V_ref.T, f"null projector {i}")
    if robot_name == "rrc_k1207":
        assert set(got.rank[::7]) == {5}


@pytest.mark.parametrize("robot_name", ["panda", "rrc_k1207", "planar3r_point_x"])
def test_self_motion_samples_equal_the_tracker_quantities(robot_name: str) -> None:
    """At each sample: T = fk, x = the task vector, J, B = the SVD null basis aligned to C
    (align_null_basis), its eigenvalues (cos μ) and p = p* + C (θ − θ*) (Eq. 28)."""
    robot = ROBOTS[robot_name]
    k0 = robot.n - robot.m
    rng = np.random.default_rng(4)
    theta = batch(robot, 120, 5)
    anchor = theta[0]
    C = sm.SelfMotionTracker.start(robot, anchor).C
    p_anchor = rng.normal(size=k0)
    got = fast.self_motion_samples(robot, theta, C, anchor, p_anchor)
    assert_close(got.T, robot.fk(theta), "T")
    assert_close(got.J, robot.task_jacobian(theta), "J")
    assert_close(got.p, p_anchor + (theta - anchor) @ C.T, "p")
    for i in range(120):
        assert_close(got.x[i], robot.task.coordinates(got.T[i]), "x")
        B, eig = align_null_basis(sm.null_space(got.J[i]).V, C)
        assert_close(got.B[i], B[:k0], f"B {i}")
        assert_close(got.alignment[i], eig, f"alignment {i}")
    assert_close(got.cos_mu, got.alignment[:, 0], "cos_mu")


def test_batched_results_do_not_depend_on_the_thread_count() -> None:
    """One and two threads give bit-identical results (each row is computed alone)."""
    robot = ROBOTS["iiwa14"]
    theta = batch(robot, 333, 6)
    one = fast.jacobians_and_null_vectors(robot, theta, threads=1)
    two = fast.jacobians_and_null_vectors(robot, theta, threads=2)
    np.testing.assert_array_equal(one.V, two.V)
    np.testing.assert_array_equal(one.J, two.J)


def test_batched_inputs_are_checked() -> None:
    """A single configuration, a wrong joint count, a bad anchor or thread count raise
    InvalidInputError."""
    robot = ROBOTS["panda"]
    with pytest.raises(sm.InvalidInputError):
        fast.jacobians_and_null_vectors(robot, np.zeros(7))
    with pytest.raises(sm.InvalidInputError):
        fast.null_spaces(robot, np.zeros((3, 6)))
    with pytest.raises(sm.InvalidInputError):
        fast.self_motion_samples(robot, np.zeros((3, 7)), np.zeros((2, 7)), np.zeros(7))
    with pytest.raises(sm.InvalidInputError):
        fast.jacobians_and_null_vectors(robot, np.zeros((3, 7)), threads=0)


def test_a_state_of_other_tracker_options_is_refused_by_both_controllers() -> None:
    """A state whose tracker has other options (here a re-anchoring threshold of 0.9) is not
    this controller's: both step APIs and arrays_from_state raise InvalidStateError, with the
    reference's message."""
    robot = ROBOTS["panda"]
    ref, fst = controllers("panda", "default")
    theta = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    tracker = sm.SelfMotionTracker.start(robot, theta, sm.TrackerOptions(reanchor_threshold=0.9))
    state = replace(ref.start(theta), tracker=tracker)
    goal = sm.ArmGoal(pose=robot.fk(theta), p=[0.0])
    moved = theta + 0.3
    with pytest.raises(sm.InvalidStateError, match="tracker has other options") as expected:
        ref.step(state, goal, moved, 0.01)
    with pytest.raises(sm.InvalidStateError) as got:
        fst.step(state, goal, moved, 0.01)
    assert str(got.value) == str(expected.value)
    with pytest.raises(sm.InvalidStateError):
        fst.arrays_from_state(state)


def test_a_state_that_is_not_this_controllers_is_refused_like_the_reference() -> None:
    """A state of another robot (iiwa14, a 6-joint UR5, another Panda Chain object), None or
    a string raise the reference's InvalidStateError with its message, from step and from
    arrays_from_state — the fast path never steps them with the wrong kinematics."""
    ref, fst = controllers("panda", "default")
    theta = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    goal = sm.ArmGoal(pose=ROBOTS["panda"].fk(theta), p=[0.0])
    bad: list[Any] = [
        sm.Controller(sm.models.iiwa14()).start(theta),
        sm.Controller(sm.models.ur5()).start(theta[:6]),
        sm.Controller(sm.models.panda()).start(theta),
        None,
        "state",
    ]
    for state in bad:
        with pytest.raises(sm.InvalidStateError) as expected:
            ref.step(state, goal, theta, 0.01)
        with pytest.raises(sm.InvalidStateError) as got:
            fst.step(state, goal, theta, 0.01)
        assert str(got.value) == str(expected.value)
        with pytest.raises(sm.InvalidStateError):
            fst.arrays_from_state(state)


def joint_check_refuses_non_real_values() -> bool:
    """Whether Chain.check_joints refuses strings (the check both step paths go through)."""
    try:
        ROBOTS["panda"].check_joints(["0.0"] * 7)
    except sm.InvalidInputError:
        return True
    return False


@pytest.mark.xfail(
    not joint_check_refuses_non_real_values(),
    reason="needs Chain.check_joints to refuse non-real joint values (the kinematics branch)",
    strict=True,
)
@pytest.mark.parametrize("kind", ["strings", "bools", "datetime64", "complex"])
def test_joint_vectors_that_are_not_real_numbers_are_refused_by_every_fast_entry(
    kind: str,
) -> None:
    """Strings, booleans, dates or complex numbers as joints raise InvalidInputError from
    start, step, start_arrays and step_arrays (each goes through Chain.check_joints)."""
    _, fst = controllers("panda", "default")
    theta = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    bad = {
        "strings": [str(v) for v in theta],
        "bools": [True] * 7,
        "datetime64": np.array(["2020-01-01"] * 7, dtype="datetime64[D]"),
        "complex": theta.astype(complex) + 1j,
    }[kind]
    goal = sm.ArmGoal(pose=ROBOTS["panda"].fk(theta), p=[0.0])
    with pytest.raises(sm.InvalidInputError):
        fst.start(bad)
    with pytest.raises(sm.InvalidInputError):
        fst.start_arrays(bad)
    with pytest.raises(sm.InvalidInputError):
        fst.step(fst.start(theta), goal, bad, 0.01)
    ws = fst.start_arrays(theta)
    ws.set_goal(goal)
    with pytest.raises(sm.InvalidInputError):
        fst.step_arrays(ws, bad, 0.01)  # type: ignore[arg-type]
