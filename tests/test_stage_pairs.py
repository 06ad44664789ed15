"""The step's stages, reference against kernel, one test per pair (``selfmotion.fast``'s table).

Each test feeds one reference stage function (``selfmotion.control``: law, limits, progress,
finish, descent) and its kernel counterpart (``fast/_kernels.py``) the same random inputs and
checks they agree to 1e-10 relative to max(1, |reference|) — integer results (codes, counts,
flags) exactly.  A difference in the end-to-end equality tests (tests/test_fast.py) then
points at the stage whose test here fails.

Run time: a few seconds once the kernels' helpers are in numba's cache (the first run compiles
them for Python calls, about 20–40 s).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

pytest.importorskip("numba", reason="the fast path needs numba (the 'fast' extra)")

import selfmotion as sm
from selfmotion.control.codes import ModeCode
from selfmotion.control.descent import (
    MAX_HALVINGS,
    descent_fraction,
    merit,
    pose_first_fractions,
)
from selfmotion.control.finish import idle_step, joint_command, step_status
from selfmotion.control.law import control_law, resolved_rate_matrix
from selfmotion.control.limits import JointBounds, limit_acceleration, resolve_with_limits
from selfmotion.control.priority import (
    FAR_POSE,
    LIMIT_ZONE,
    STALL_SHARE,
    entering_limit_zone,
    needs_priority,
)
from selfmotion.control.progress import (
    goal_error,
    goal_key,
    pose_error,
    pose_errors,
    progress_error,
    track_progress,
    yield_status,
)
from selfmotion.fast._numba import load_kernels
from selfmotion.fast.convert import MODE_NAMES, STATUS_NAMES, CompiledStep, state_to_buffer
from selfmotion.lie import exp_se3
from selfmotion.nullspace import null_space_unchecked

TOL = 1e-10
K = load_kernels()
OPTIONS = {
    "default": sm.ControllerOptions(),
    "gains": sm.ControllerOptions(gain=2.0, self_motion_gain=0.5, position_mode_time=0.5),
    "whitney": sm.ControllerOptions(self_motion_gain=0.0, singular_threshold=0.0),
    "damped": sm.ControllerOptions(singular_threshold=0.3, stall_steps=3),
}
ROBOTS = {"panda": sm.models.panda(), "rrc_k1207": sm.models.rrc_k1207()}
PLANAR = sm.models.planar3r()
POINT = sm.Chain(PLANAR.joints, PLANAR.tool, sm.TaskSpace("point", (0, 1)), "p3r_xy")


def assert_close(actual: Any, expected: Any, what: str) -> None:
    a = np.asarray(actual, dtype=float)
    b = np.asarray(expected, dtype=float)
    assert a.shape == b.shape, f"{what}: shape {a.shape} != {b.shape}"
    if b.size:
        scale = max(1.0, float(np.max(np.abs(b))))
        err = float(np.max(np.abs(a - b)))
        assert err <= TOL * scale, f"{what}: differs by {err:.3g} (scale {scale:.3g})"


def compiled(robot: sm.Chain, options: sm.ControllerOptions) -> CompiledStep:
    return CompiledStep.build(robot, options, K)


def kernel_step(
    cs: CompiledStep,
    state: sm.ControllerState,
    goal: sm.ArmGoal | None,
    theta: np.ndarray,
    dt: float,
) -> tuple[int, np.ndarray]:
    """Run the step kernel from a reference state (the object API's full outputs).  A state
    with anchors passed is the reference's alone (FastController dispatches it there): OUTSIDE,
    as the kernel itself answers for a re-anchoring."""
    buffer = np.zeros(cs.layout.buffer_size)
    state_to_buffer(cs, state, buffer[: cs.layout.state_size])
    k = cs.kernels
    if state.tracker.chain.passed:
        return int(k.OUTSIDE), buffer
    if goal is not None:
        buffer[cs.at[k.G_T]] = goal.target_pose(cs.robot).ravel()
        buffer[cs.at[k.G_P]] = goal.p
        buffer[cs.at[k.G_ACTIVE]] = 1.0
    buffer[cs.at[k.O_FULL]] = 1.0
    hold = cs.options.command_hold_s
    code = int(k.step_kernel(cs.model, buffer, theta, max(dt, hold)))
    return code, buffer


def line_search_parts(
    cs: CompiledStep,
    state: sm.ControllerState,
    T_goal: np.ndarray,
    p_goal: np.ndarray,
    Q: np.ndarray,
    dp: np.ndarray,
    rate: np.ndarray,
    horizon: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The (state, goal, out) buffers a line search of the kernel reads: the reference state,
    T^G and p^G, Q, p^G − p, θ̇, the look-ahead h [s] and the tracker's T."""
    k = cs.kernels
    st, gl, out = cs.parts(np.zeros(cs.layout.buffer_size))
    state_to_buffer(cs, state, st)
    gl[cs.slot(k.G_T)] = T_goal.ravel()
    gl[cs.slot(k.G_P)] = p_goal
    out[cs.slot(k.O_Q)] = Q
    out[cs.slot(k.O_DP)] = dp
    out[cs.slot(k.O_THETA_DOT)] = rate
    out[cs.index(k.O_HORIZON)] = horizon
    out[cs.slot(k.O_T)] = state.tracker.T.ravel()
    return st, gl, out


def random_states(
    robot: sm.Chain, options: sm.ControllerOptions, count: int, seed: int
) -> list[tuple[sm.ControllerState, np.ndarray, sm.ArmGoal]]:
    """States anchored at random configurations (a random C half the time, p ≠ 0 after a
    first step), measured joints a small move away and goals near or far."""
    rng = np.random.default_rng(seed)
    ctrl = sm.Controller(robot, options)
    k0 = robot.n - robot.m
    lim = robot.position_limits
    cases = []
    for _ in range(count):
        theta0 = robot.random_configurations(1, rng, margin=0.05)[0]
        C = np.linalg.qr(rng.normal(size=(robot.n, k0)))[0].T if rng.random() < 0.5 else None
        state = ctrl.start(theta0, C)
        if rng.random() < 0.5:
            mid = np.clip(theta0 + rng.normal(scale=0.05, size=robot.n), lim[:, 0], lim[:, 1])
            state = ctrl.step(state, None, mid, 0.01)[1]
        theta = np.clip(state.theta + rng.normal(scale=0.05, size=robot.n), lim[:, 0], lim[:, 1])
        size = 10.0 ** rng.uniform(-4, 0.3)
        target = robot.fk(theta) @ exp_se3(rng.normal(scale=size, size=6))
        goal = sm.ArmGoal(pose=target, p=rng.normal(scale=size, size=k0))
        cases.append((state, theta, goal))
    return cases


# ------------------------------------------------------------------------------ tracker, idle
@pytest.mark.parametrize("robot_name", list(ROBOTS))
def test_tracker_section_equals_tracker_update(robot_name: str) -> None:
    """The kernel's tracker section leaves θ, B, C, θ*, p*, p, q and the anchor count of
    SelfMotionTracker.update in its state (re-anchorings included)."""
    robot = ROBOTS[robot_name]
    cs = compiled(robot, OPTIONS["default"])
    k = K
    checked = 0
    for state, theta, _ in random_states(robot, cs.options, 60, 1):
        code, buffer = kernel_step(cs, state, None, theta, 0.01)
        if code == k.OUTSIDE:
            continue
        ref = state.tracker.update(theta)
        k0 = ref.k0
        part = buffer[: cs.layout.state_size]
        for key, value in (
            (k.S_THETA, ref.theta),
            (k.S_B0, ref.B[:k0].ravel()),
            (k.S_C, ref.C.ravel()),
            (k.S_THETA_ANCHOR, ref.theta_anchor),
            (k.S_P_ANCHOR, ref.p_anchor),
            (k.S_P, ref.p),
            (k.S_Q, ref.q),
        ):
            assert_close(part[cs.slot(key)], value, f"state slot {key}")
        assert int(part[cs.index(k.S_ANCHORS)]) == ref.anchors
        assert_close(buffer[cs.at[k.O_ALIGNMENT]], ref.alignment, "alignment")
        checked += 1
    assert checked >= 40


def test_idle_section_equals_idle_step() -> None:
    """Without a goal the kernel commands a stop with zero errors and forgets the progress
    record, as idle_step does."""
    robot = ROBOTS["panda"]
    cs = compiled(robot, OPTIONS["default"])
    k = K
    ctrl = sm.Controller(robot, cs.options)
    for state, theta, goal in random_states(robot, cs.options, 20, 2):
        state = ctrl.step(state, goal, state.theta, 0.01)[1]  # a progress record to forget
        code, buffer = kernel_step(cs, state, None, theta, 0.01)
        if code == k.OUTSIDE:
            continue
        command, new_state, info = idle_step(state, state.tracker.update(theta))
        assert STATUS_NAMES[code] == info.status == "idle"
        assert MODE_NAMES[int(buffer[cs.at[k.O_MODE]][0])] == command.mode
        assert_close(buffer[cs.at[k.O_VALUES]], command.values, "command")
        assert_close(buffer[cs.at[k.O_Q]], info.task_error, "task error")
        assert_close(buffer[cs.at[k.O_DP]], info.p_error, "p error")
        assert buffer[cs.at[k.S_HAS_KEY]][0] == 0.0 and new_state.goal_key == b""
        assert buffer[cs.at[k.S_STALE]][0] == new_state.steps_without_progress == 0
        assert math.isinf(buffer[cs.at[k.S_BEST]][0]) and math.isinf(new_state.best_error)


# ------------------------------------------------------------------------------ law
@pytest.mark.parametrize("options_name", list(OPTIONS))
def test_law_section_equals_control_law(options_name: str) -> None:
    """Q, p^G − p, Δθ, F q̇, the unconstrained θ̇, goal time, scale, mode, look-ahead and the
    damped count of the kernel's law section equal control_law's."""
    robot = ROBOTS["rrc_k1207"]
    cs = compiled(robot, OPTIONS[options_name])
    k = K
    bounds = JointBounds.of(robot, cs.options.limit_margin)
    modes = set()
    for state, theta, goal in random_states(robot, cs.options, 60, 3):
        dt = 0.01
        code, b = kernel_step(cs, state, goal, theta, dt)
        if code == k.OUTSIDE:
            continue
        tracker = state.tracker.update(theta)
        law = control_law(tracker, goal.target_pose(robot), goal.p, cs.options, bounds.speed, dt)
        assert_close(b[cs.at[k.O_Q]], law.task_error, "Q")
        assert_close(b[cs.at[k.O_DP]], law.p_error, "p error")
        assert_close(b[cs.at[k.O_CORRECTION]], law.correction, "Δθ")
        assert_close(b[cs.at[k.O_NULL_MOTION]], law.null_motion, "F q̇")
        assert_close(b[cs.at[k.O_FIRST]], law.first, "θ̇ before limits")
        assert_close(b[cs.at[k.O_GOAL_TIME]], [law.goal_time], "goal time")
        assert_close(b[cs.at[k.O_SCALE]], [law.scale], "scale")
        assert_close(b[cs.at[k.O_HORIZON]], [law.horizon], "look-ahead")
        assert (b[cs.at[k.O_NEAR]][0] != 0.0) == law.near
        assert int(b[cs.at[k.O_DAMPED]][0]) == law.damped
        modes.add(law.mode)
    assert modes == {"position", "velocity"}


def test_damped_solve_equals_resolved_rate_matrix() -> None:
    """_damped_solve applies E = Σ g(σ_i) v_i u_iᵀ to a vector, E and the damped count of
    resolved_rate_matrix, on Jacobians whose smallest singular values fall in and below the
    damped band."""
    rng = np.random.default_rng(4)
    m, n = 6, 7
    threshold = 0.05
    model = compiled(ROBOTS["panda"], sm.ControllerOptions(singular_threshold=threshold)).model
    rtol = sm.TrackerOptions().rank_rtol
    damped_seen = set()
    for _ in range(200):
        U = np.linalg.qr(rng.normal(size=(m, m)))[0]
        V = np.linalg.qr(rng.normal(size=(n, n)))[0]
        s = np.sort(10.0 ** rng.uniform(-4, 0, size=m))[::-1]
        J = U @ np.diag(s) @ V[:, :m].T
        rhs = rng.normal(size=m)
        E, damped = resolved_rate_matrix(null_space_unchecked(J, rtol), threshold)
        Us, Ss, Vts = np.linalg.svd(J, full_matrices=False)
        x = np.zeros(n)
        got = K._damped_solve(
            model, Us.ravel().copy(), Ss, Vts.ravel().copy(), m, n, rhs, np.zeros(m), x
        )
        assert got == damped
        assert_close(x, E @ rhs, "E rhs")
        damped_seen.add(damped)
    assert 0 in damped_seen and max(damped_seen) >= 2


# ------------------------------------------------------------------------------ limits
def test_step_bounds_equal_joint_bounds_braking() -> None:
    """_step_bounds gives JointBounds.braking's drawn-in limits (last rate at rest or random) on
    a velocity step (θ near
    and on its limits and beyond them, continuous joints, joints without an acceleration
    limit, several periods and look-aheads) and the limits themselves on a position step;
    braking_speed meets its own definition: from v_b(d), braking by a dt per period stops
    within d (on 2000 random d, a, dt; how much short is printed)."""
    from selfmotion.control.limits import braking_speed

    base = ROBOTS["panda"]
    rng = np.random.default_rng(51)
    lim = base.position_limits.copy()
    lim[6] = (-np.inf, np.inf)  # a continuous joint
    accel = base.acceleration_limits.copy()
    accel[5] = np.inf  # a joint without an acceleration limit
    robot = base.with_limits(position_limits=lim, acceleration_limits=accel)
    cs = compiled(robot, OPTIONS["default"])
    bounds = JointBounds.of(robot, 0.0)
    drawn = 0
    for t in range(300):
        theta = robot.random_configurations(1, rng)[0]
        pick = rng.random(robot.n) < 0.4
        side = np.where(rng.random(robot.n) < 0.5, lim[:, 0], lim[:, 1])
        off = rng.choice([0.0, 1e-4, 1e-2, 0.1, -1e-3], size=robot.n)
        near = np.where(np.isfinite(side), side - np.sign(side) * off, theta)
        theta = np.where(pick, near, theta)
        dt = float(rng.choice([1e-3, 1 / 60, 0.05]))
        horizon = max(dt, float(rng.choice([0.0, 0.072])))
        velocity = t % 5 != 0
        out = np.zeros(cs.layout.out_size)
        out[cs.index(K.O_DT)] = dt
        out[cs.index(K.O_HORIZON)] = horizon
        out[cs.index(K.O_NEAR)] = 0.0 if velocity else 1.0
        last = rng.uniform(-1, 1, robot.n) * robot.speed_limits * float(rng.choice([0.0, 1.0]))
        state = np.zeros(cs.layout.state_size)
        state[cs.slot(K.S_RATE)] = last
        K._step_bounds(cs.model, state, theta, out)
        ref = bounds.braking(theta, horizon, dt, last) if velocity else bounds
        for got, want in ((out[cs.slot(K.O_LOWER_STEP)], ref.lower),
                          (out[cs.slot(K.O_UPPER_STEP)], ref.upper)):  # fmt: skip
            finite = np.isfinite(want)
            assert np.array_equal(got[~finite], want[~finite])
            assert_close(got[finite], want[finite], "step bounds")
        drawn += int(np.sum(ref.upper < bounds.upper) + np.sum(ref.lower > bounds.lower))
    assert drawn > 0
    # braking_speed against the braking sequence itself: from v_b(d), v_k = v − k a dt held
    # for dt keeps θ + v_k h within the limit at every step (h = dt: the path within d)
    from selfmotion.control.limits import BRAKING_SLACK

    assert K._BRAKING_SLACK == BRAKING_SLACK
    worst_slack = 0.0
    for _ in range(2000):
        a = float(10.0 ** rng.uniform(-1, 2))
        dt = float(rng.choice([1e-3, 1 / 60, 0.05]))
        h = dt * float(rng.choice([1.0, 1.5, 4.32, 30.0]))
        d = float(10.0 ** rng.uniform(-6, 0))
        v = float(braking_speed(np.array([d]), np.array([a]), dt, h)[0])
        steps = np.maximum(0.0, v - a * dt * np.arange(int(v / (a * dt)) + 2))
        left = d - dt * np.concatenate(([0.0], np.cumsum(steps)[:-1]))
        assert np.all(steps * h <= left * (1 + 1e-12) + 1e-15)
        worst_slack = max(worst_slack, float(np.min(left - steps * h)) / d)
    print(f"braking_speed: the look-ahead from v_b(d) stays within d (up to {worst_slack:.2f} d)")
    assert float(braking_speed(np.array([-1.0]), np.array([2.0]), 0.01)[0]) == 0.0
    # no acceleration limit: the look-ahead alone (d/h); no position limit: inf
    free = braking_speed(np.array([1.0, np.inf]), np.array([np.inf, 2.0]), 0.01, 0.02)
    assert free[0] == 50.0 and np.isinf(free[1])


def test_limits_bind_equals_resolve_with_limits() -> None:
    """_limits_bind scales θ̇ to the speed limits as resolve_with_limits does, and reports a
    binding limit exactly where resolve_with_limits locks a joint (θ̇ equal where none does),
    on the step's bounds (a velocity step's drawn in for braking, _step_bounds)."""
    robot = ROBOTS["panda"]
    cs = compiled(robot, OPTIONS["default"])
    k = K
    bounds = JointBounds.of(robot, 0.0)
    rng = np.random.default_rng(5)
    outcomes = set()
    for _ in range(300):
        theta = robot.random_configurations(1, rng)[0]
        first = rng.normal(scale=10.0 ** rng.uniform(-2, 1), size=robot.n)
        horizon = float(rng.choice([0.072, 0.5, 1.0]))
        velocity = bool(rng.random() < 0.5)
        step = bounds.braking(theta, horizon, 1 / 60) if velocity else bounds
        J = robot.task_jacobian(theta)
        Q = rng.normal(size=robot.m)
        null_motion = rng.normal(size=robot.n)
        v, limited = resolve_with_limits(
            theta, J, Q, null_motion, first, step.lower, step.upper, bounds.speed,
            horizon, 1e-9, 0.01,
        )  # fmt: skip
        out = np.zeros(cs.layout.out_size)
        out[cs.slot(k.O_FIRST)] = first
        out[cs.index(k.O_HORIZON)] = horizon
        out[cs.index(k.O_DT)] = 1 / 60
        out[cs.index(k.O_NEAR)] = 0.0 if velocity else 1.0
        K._step_bounds(cs.model, np.zeros(cs.layout.state_size), theta, out)
        binds = bool(K._limits_bind(cs.model, theta, out))
        assert binds == bool(limited)
        if not binds:
            assert_close(out[cs.slot(k.O_THETA_DOT)], v, "θ̇")
        outcomes.add(binds)
    assert outcomes == {True, False}


# ------------------------------------------------------------------------------ progress
@pytest.mark.parametrize("robot", [ROBOTS["panda"], PLANAR, POINT], ids=lambda r: r.name)
def test_pose_errors_equal_the_reference(robot: sm.Chain) -> None:
    """_pose_errors gives pose_errors' translation [m] and rotation [rad] errors on spatial,
    planar and point tasks."""
    cs = compiled(robot, OPTIONS["default"])
    rng = np.random.default_rng(6)
    for _ in range(100):
        theta = robot.random_configurations(2, rng)
        T, T_goal = robot.fk(theta)
        Q = robot.task.error(T_goal, T)
        got = K._pose_errors(cs.model, T_goal.ravel().copy(), T.ravel().copy(), Q)
        assert_close(got, pose_errors(T_goal, T, Q, robot.task), "pose errors")


@pytest.mark.parametrize("options_name", list(OPTIONS))
def test_goal_error_equals_the_reference(options_name: str) -> None:
    """_goal_error gives goal_error: the largest error in units of its tolerance, the p term
    only when p is controlled."""
    options = OPTIONS[options_name]
    cs = compiled(ROBOTS["rrc_k1207"], options)
    rng = np.random.default_rng(7)
    for _ in range(200):
        trans, rot = 10.0 ** rng.uniform(-7, 0, size=2)
        dp = rng.normal(scale=10.0 ** rng.uniform(-7, 0), size=1)
        got = K._goal_error(cs.model, trans, rot, dp, 1)
        assert_close(got, goal_error(trans, rot, dp, options), "goal error")


def test_track_progress_equals_the_stall_rule() -> None:
    """_track_progress keeps the best error and the steps without progress as track_progress
    does on progress_error (_progress_error: the goal error, or in the pose-first mode away
    from the pose the root of the pose merit, phase 1), for the same goal (a key bit for bit
    equal), a new goal or phase and no record, with errors on both sides of the 1 % rule."""
    robot = ROBOTS["rrc_k1207"]
    options = OPTIONS["default"]
    cs = compiled(robot, options)
    k = K
    rng = np.random.default_rng(8)
    goals = [(robot.fk(robot.random_configurations(1, rng)[0]), rng.normal(size=1)) for _ in "ab"]
    buffer = np.zeros(cs.layout.buffer_size)
    state, goal, _ = cs.parts(buffer)
    key, best, stale = b"", math.inf, 0
    phases = set()
    for _ in range(300):
        T_goal, p_goal = goals[int(rng.random() < 0.1)]
        goal[cs.slot(k.G_T)] = T_goal.ravel()
        goal[cs.slot(k.G_P)] = p_goal
        trans, rot = (float(v) for v in 1e-4 * 10.0 ** rng.uniform(-1, 1, 2))
        pose_err = pose_error(trans, rot, options)
        err = max(pose_err, float(10.0 ** rng.uniform(-1, 1)))
        if math.isfinite(best) and rng.random() < 0.5:
            err = best * float(rng.uniform(0.985, 0.995))  # about the 1 % rule's edge
            trans, rot = err * 1e-4 / math.sqrt(2.0), err * 1e-4 / math.sqrt(2.0)
            pose_err = pose_error(trans, rot, options)
        pose_first = bool(rng.random() < 0.3)
        phase = pose_first and pose_err > 1.0
        new_key = goal_key(T_goal, p_goal, phase)
        phases.add(pose_err > 1.0)
        want = progress_error(err, trans, rot, options, pose_first)
        best, stale = track_progress(new_key, want, key, best, stale)
        key = new_key
        got = K._progress_error(cs.model, err, trans, rot, pose_first)
        assert got == pytest.approx(want, rel=1e-12)
        K._track_progress(cs.model, state, goal, got, 1.0 if phase else 0.0)
        assert state[cs.index(k.S_BEST)] == pytest.approx(best, rel=1e-12)
        assert state[cs.index(k.S_STALE)] == stale
        assert state[cs.slot(k.S_KEY)].tobytes() == key
    assert phases == {True, False}


def test_needs_priority_equals_the_reference() -> None:
    """_needs_priority hands the step to the reference's pose-first stage exactly where
    needs_priority holds: a joint at a limit, far from the pose a joint driven into its limit
    zone, a cut line search, or a stall share without progress (FAR_POSE, LIMIT_ZONE and
    STALL_SHARE as the kernel's literals)."""
    assert (FAR_POSE, LIMIT_ZONE, STALL_SHARE) == (100.0, 0.1, 3)
    robot = ROBOTS["panda"]
    options = OPTIONS["default"]
    cs = compiled(robot, options)
    bounds = JointBounds.of(robot, 0.0)
    k = K
    rng = np.random.default_rng(21)
    buffer = np.zeros(cs.layout.buffer_size)
    state, _, out = cs.parts(buffer)
    seen = set()
    for _ in range(400):
        theta = robot.random_configurations(1, rng)[0]
        rate = rng.normal(size=robot.n)
        mask = (rng.random(robot.n) < 0.05).astype(float)
        fraction = float(rng.choice([1.0, 0.5]))
        stale = int(rng.integers(0, 80))
        trans = float(10.0 ** rng.uniform(-5, -1))
        state[cs.index(k.S_STALE)] = stale
        out[cs.slot(k.O_LIMITED)] = mask
        out[cs.slot(k.O_THETA_DOT)] = rate
        out[cs.index(k.O_TRANS_ERR)] = trans
        out[cs.index(k.O_ROT_ERR)] = 0.0
        limited = tuple(int(i) for i in np.flatnonzero(mask))
        entering = entering_limit_zone(theta, rate, bounds.lower, bounds.upper)
        want = needs_priority(fraction, stale, options.stall_steps, limited, trans / 1e-4, entering)
        assert bool(K._needs_priority(cs.model, state, theta, out, fraction)) == want
        seen.add(want)
    assert seen == {True, False}


# ------------------------------------------------------------------------------ finish
def test_status_rule_equals_step_status() -> None:
    """_status gives step_status' status from the goal error, the stall count, the joints at
    a limit and the damped count (at full rank, where the kernel runs)."""
    robot = ROBOTS["panda"]
    options = OPTIONS["damped"]
    cs = compiled(robot, options)
    k = K
    theta = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    tracker = sm.Controller(robot, options).start(theta).tracker
    assert tracker.rank == robot.m
    rng = np.random.default_rng(9)
    buffer = np.zeros(cs.layout.buffer_size)
    state, _, out = cs.parts(buffer)
    seen = set()
    for _ in range(300):
        err = float(rng.choice([0.5, 1.0, 1.5, 30.0]))
        stale = int(rng.choice([0, 1, options.stall_steps]))
        mask = (rng.random(robot.n) < 0.1).astype(float)
        damped = int(rng.integers(0, 2))
        state[cs.index(k.S_STALE)] = stale
        out[cs.index(k.O_ERR)] = err
        out[cs.slot(k.O_LIMITED)] = mask
        out[cs.index(k.O_DAMPED)] = damped
        limited = tuple(int(i) for i in np.flatnonzero(mask))
        trans = float(rng.choice([0.5e-4, 3e-4]))
        out[cs.index(k.O_TRANS_ERR)] = trans
        out[cs.index(k.O_ROT_ERR)] = 0.0
        status, detail = step_status(err, stale, limited, damped, tracker, options)
        status, _ = yield_status(
            status, detail, pose_error(trans, 0.0, options), np.array([err * 1e-4]), ""
        )
        assert STATUS_NAMES[K._status(cs.model, state, out)] == status
        seen.add(status)
    assert seen == {"reached", "moving", "joint_limit", "singular", "unreachable", "p_yielded"}


def test_merit_equals_the_reference() -> None:
    """_merit gives Φ = (|Δd|/tol_d)² + (|Δφ|/tol_φ)² + |p^G − p|²/tol_p², the p term only
    when asked for and p is controlled."""
    rng = np.random.default_rng(10)
    for options in OPTIONS.values():
        model = compiled(ROBOTS["rrc_k1207"], options).model
        for _ in range(50):
            trans, rot = (float(v) for v in np.abs(rng.normal(size=2)))
            dp = rng.normal(size=1)
            for with_p in (True, False):
                got = K._merit(model, trans, rot, dp, 1, with_p)
                assert_close(got, merit(trans, rot, dp, options, with_p), "Φ")


@pytest.mark.parametrize("options_name", ["default", "whitney"])
def test_descent_fraction_equals_the_line_search(options_name: str) -> None:
    """_descent_fraction returns descent_fraction's 2⁻ʲ (or 0) for steps from small to far
    too long, with Φ from forward kinematics and p = p + C (θ' − θ)."""
    robot = ROBOTS["rrc_k1207"]
    options = OPTIONS[options_name]
    cs = compiled(robot, options)
    rng = np.random.default_rng(11)
    fractions = set()
    for state, _, goal in random_states(robot, options, 80, 12):
        tracker = state.tracker
        theta = tracker.theta
        T_goal = goal.target_pose(robot)
        Q = robot.task.error(T_goal, tracker.T)
        dp = goal.p - tracker.p
        rate = rng.normal(scale=10.0 ** rng.uniform(-2, 1), size=robot.n)
        horizon = float(rng.choice([0.072, 1.0]))
        st, gl, out = line_search_parts(cs, state, T_goal, goal.p, Q, dp, rate, horizon)
        with_p = bool(rng.random() < 0.7)
        got = K._descent_fraction(cs.model, st, gl, theta.copy(), out, with_p)
        ref = descent_fraction(
            theta, rate * horizon, T_goal, goal.p, tracker, Q, dp, options, with_p
        )
        assert got == ref
        fractions.add(ref)
    assert 1.0 in fractions and min(fractions) < 0.5
    assert 2.0**-MAX_HALVINGS <= min(f for f in fractions if f > 0.0)


@pytest.mark.parametrize("options_name", ["default", "whitney"])
def test_pose_first_fractions_equals_the_line_search(options_name: str) -> None:
    """_pose_first_fractions gives pose_first_fractions's (f, g): the null share cut first
    (g = 1, g = 2⁻ʲ), else g = 0 and f the descent fraction of θ̇₁ h alone (f = 2⁻ʲ or 0),
    and writes θ̇₁ + g (θ̇ − θ̇₁) (1e-10), on pose steps and null shares from small to far
    too long, near the pose (the POSE_BALL) and far from it."""
    robot = ROBOTS["rrc_k1207"]
    options = OPTIONS[options_name]
    cs = compiled(robot, options)
    k = K
    rng = np.random.default_rng(17)
    kinds: dict[str, int] = {}
    for state, _, goal in random_states(robot, options, 120, 18):
        tracker = state.tracker
        theta = tracker.theta
        if rng.random() < 0.4:
            # A goal within a few tolerances (the pose ball decides).
            T_goal = tracker.T @ exp_se3(rng.normal(scale=2e-4, size=6))
            goal = sm.ArmGoal(pose=T_goal, p=goal.p)
        T_goal = goal.target_pose(robot)
        Q = robot.task.error(T_goal, tracker.T)
        dp = goal.p - tracker.p
        J = tracker.J
        pose_rate = np.linalg.lstsq(J, Q, rcond=None)[0] * float(rng.choice([0.5, 1.0, 40.0]))
        null_rate = tracker.null.V @ rng.normal(size=tracker.null.V.shape[1])
        null_rate = null_rate * 10.0 ** rng.uniform(-3, 1)
        rate = pose_rate + null_rate
        horizon = float(rng.choice([0.072, 1.0]))
        st, gl, out = line_search_parts(cs, state, T_goal, goal.p, Q, dp, rate, horizon)
        out[cs.slot(k.O_POSE_RATE)] = pose_rate
        f, g = K._pose_first_fractions(cs.model, st, gl, theta.copy(), out)
        null = rate - pose_rate
        f_ref, g_ref = pose_first_fractions(
            theta, pose_rate * horizon, null * horizon, T_goal, goal.p, tracker, Q, dp, options
        )
        assert (f, g) == (f_ref, g_ref)
        assert_close(out[cs.slot(k.O_THETA_DOT)], pose_rate + g_ref * null, "θ̇₁ + g (θ̇ − θ̇₁)")
        kind = (
            "g = 1"
            if g_ref == 1.0
            else "g = 2^-j"
            if g_ref > 0.0
            else "g = 0, f = 1"
            if f_ref == 1.0
            else "g = 0, f = 2^-j"
            if f_ref > 0.0
            else "g = 0, f = 0"
        )
        kinds[kind] = kinds.get(kind, 0) + 1
    print(options_name, kinds)
    assert {"g = 1", "g = 2^-j"} <= set(kinds)
    assert any(key.startswith("g = 0") for key in kinds)


def test_command_equals_joint_command() -> None:
    """_command gives joint_command's command: a stop once unreachable, θ + θ̇ h clipped to
    the bounds in position mode, θ̇ in velocity mode — and the reported θ̇ and fraction."""
    robot = ROBOTS["panda"]
    options = OPTIONS["default"]
    cs = compiled(robot, options)
    k = K
    bounds = JointBounds.of(robot, 0.0)
    rng = np.random.default_rng(13)
    codes = [STATUS_NAMES.index(s) for s in ("moving", "reached", "unreachable")]
    for _ in range(200):
        theta = robot.random_configurations(1, rng)[0]
        rate = rng.normal(size=robot.n)
        fraction = float(rng.choice([1.0, 0.25, 2.0**-10]))
        horizon = float(rng.choice([0.072, 1.0]))
        near = bool(rng.random() < 0.5)
        code = int(rng.choice(codes))
        out = np.zeros(cs.layout.out_size)
        out[cs.slot(k.O_THETA_DOT)] = fraction * rate  # _finish applies the fraction first
        out[cs.index(k.O_HORIZON)] = horizon
        out[cs.index(k.O_NEAR)] = 1.0 if near else 0.0
        out[cs.index(k.O_MODE)] = ModeCode.POSITION if near else ModeCode.VELOCITY
        K._command(cs.model, theta, out, code, fraction)
        command, mode, theta_dot, frac, chord_fraction = joint_command(
            STATUS_NAMES[code], "position" if near else "velocity", theta, fraction * rate,
            fraction, horizon, bounds,
        )  # fmt: skip
        assert MODE_NAMES[int(out[cs.index(k.O_MODE)])] == mode == command.mode
        assert_close(out[cs.slot(k.O_VALUES)], command.values, "command")
        assert_close(out[cs.slot(k.O_THETA_DOT)], theta_dot, "θ̇")
        assert out[cs.index(k.O_FRACTION)] == frac
        assert chord_fraction == 1.0  # no chord given: the kernel's own command


def test_acceleration_equals_limit_acceleration() -> None:
    """_acceleration gives limit_acceleration's rate and factor on velocity commands — the
    self-motion time scaling β (nearest 1, > 1 or < 0 included), the uniform α where no β
    fits or joints are locked, and a joint near its limit whose a dt misses its bound — and
    the next last rate: θ̇, or the measured rate otherwise."""
    robot = ROBOTS["panda"]
    options = OPTIONS["default"]
    cs = compiled(robot, options)
    k = K
    bounds = JointBounds.of(robot, 0.0)
    rng = np.random.default_rng(29)
    kinds: set[str] = set()
    for t in range(400):
        theta = robot.random_configurations(1, rng, margin=0.05)[0]
        if t % 3 == 0:  # a joint 1e-3 rad from a limit (where its a dt may miss its bound)
            j = t % robot.n
            theta[j] = bounds.upper[j] - 1e-3 if t % 2 else bounds.lower[j] + 1e-3
        last = rng.uniform(-1.0, 1.0, robot.n) * bounds.speed
        null = rng.normal(scale=rng.choice([0.01, 0.5]), size=robot.n)
        task = rng.normal(scale=rng.choice([0.0, 0.01, 0.3]), size=robot.n)
        first = task + null
        scale = max(1.0, float(np.max(np.abs(first) / bounds.speed)))
        fraction = float(rng.choice([1.0, 0.5]))
        rate = fraction * first / scale
        locked = bool(rng.random() < 0.2)
        prio = bool(rng.random() < 0.1)  # after the priority stage: no self-motion share
        dt = float(rng.choice([1e-3, 1 / 60, 0.05]))
        horizon = max(dt, options.command_hold_s)
        measured = rng.normal(size=robot.n)
        velocity = bool(rng.random() < 0.85)
        state = np.zeros(cs.layout.state_size)
        state[cs.slot(k.S_RATE)] = last
        out = np.zeros(cs.layout.out_size)
        out[cs.slot(k.O_THETA_DOT)] = rate
        out[cs.slot(k.O_FIRST)] = first
        out[cs.slot(k.O_NULL_MOTION)] = null
        out[cs.slot(k.O_RATE)] = measured
        out[cs.index(k.O_DT)] = dt
        out[cs.index(k.O_HORIZON)] = horizon
        out[cs.index(k.O_NEAR)] = 0.0 if velocity else 1.0
        if locked:
            out[cs.slot(k.O_LIMITED)][0] = 1.0
        K._step_bounds(cs.model, state, theta, out)
        K._acceleration(cs.model, state, theta.copy(), out, 1, fraction, prio)
        if not velocity:
            assert_close(state[cs.slot(k.S_RATE)], measured, "last rate (position)")
            assert out[cs.index(k.O_ACCEL_SCALE)] == 1.0
            continue
        null_part = None if locked or prio else (fraction / scale) * null
        braked = bounds.braking(theta, horizon, dt, last)
        v, factor, unbraked = limit_acceleration(theta, rate, null_part, last, braked, horizon, dt)
        assert_close(out[cs.slot(k.O_THETA_DOT)], v, "θ̇")
        assert_close(out[cs.index(k.O_ACCEL_SCALE)], factor, "acceleration_scale")
        assert_close(state[cs.slot(k.S_RATE)], v, "last rate")
        if factor != 1.0:
            kinds.add("locked (uniform α)" if locked or prio else "self-motion share given")
        if unbraked:
            kinds.add("a dt misses the bound (the position limit wins)")
    print(f"acceleration stage kinds: {sorted(kinds)}")
    assert kinds == {
        "locked (uniform α)",
        "self-motion share given",
        "a dt misses the bound (the position limit wins)",
    }


# ------------------------------------------------------------------------------ priority
def test_priority_constants_are_the_kernels_literals() -> None:
    """The kernel's priority section copies control.priority's, control.bounded_ls's,
    control.descent's POSE_BALL and control.recovery's STUCK_SHARE as literals (numba caches
    compiled code by value)."""
    from selfmotion.control import bounded_ls, descent, priority, recovery

    pairs = {
        "_POSE_BALL": descent.POSE_BALL,
        "_STUCK_SHARE": recovery.STUCK_SHARE,
        "_REGULARISATION": priority.REGULARISATION,
        "_SHORTFALL": priority.SHORTFALL,
        "_NULL_GAIN": priority.NULL_GAIN,
        "_FAR_POSE": priority.FAR_POSE,
        "_LIMIT_ZONE": priority.LIMIT_ZONE,
        "_BOX_TOLERANCE": priority.BOX_TOLERANCE,
        "_STALL_SHARE": priority.STALL_SHARE,
        "_MULTIPLIER_RTOL": bounded_ls.MULTIPLIER_RTOL,
        "_MAX_ITERATIONS_PER_ROW": bounded_ls.MAX_ITERATIONS_PER_ROW,
        "_ZERO_ROW_RTOL": bounded_ls.ZERO_ROW_RTOL,
        "_STEP_RTOL": bounded_ls.STEP_RTOL,
    }
    for name, value in pairs.items():
        assert getattr(K, name) == value, name


def test_priority_helpers_equal_the_reference() -> None:
    """_rate_box, _limit_zone, _may_escape, _pose_weight and _bound_joints give rate_box,
    limit_zone, may_escape, pose_weight and _bound_joints on random joints near and beyond
    the limits, with and without the acceleration box."""
    from selfmotion.control import priority as prio_ref

    robot = ROBOTS["panda"]
    bounds = JointBounds.of(robot, 0.0)
    lim = robot.position_limits
    rng = np.random.default_rng(41)
    zones = 0
    for _ in range(300):
        theta = rng.uniform(lim[:, 0] - 0.05, lim[:, 1] + 0.05)
        h = float(rng.choice([1 / 60, 0.072, 1.0]))
        last = rng.uniform(-1, 1, robot.n) * bounds.speed
        budget = rng.uniform(0.0, 0.5, robot.n)
        boxed = bool(rng.random() < 0.6)
        box = (last - budget, last + budget) if boxed else None
        lo, hi = prio_ref.rate_box(theta, bounds.lower, bounds.upper, bounds.speed, h, box)
        klo, khi = K._rate_box(
            theta, bounds.lower, bounds.upper, bounds.speed, h, boxed, last - budget, last + budget
        )
        assert np.array_equal(klo, lo) and np.array_equal(khi, hi)
        zone = prio_ref.limit_zone(theta, lim[:, 0], lim[:, 1])
        assert np.array_equal(K._limit_zone(theta, lim[:, 0], lim[:, 1]), zone)
        zones += int(np.any(zone))
        rate = np.where(rng.random(robot.n) < 0.3, np.where(rng.random(robot.n) < 0.5, lo, hi), 0)
        mask = np.zeros(robot.n)
        mask[list(prio_ref._bound_joints(rate, lo, hi))] = 1.0
        assert np.array_equal(K._bound_joints(rate, lo, hi), mask)
        stale, stall, escape = (int(v) for v in rng.integers(0, 70, 3))
        assert K._may_escape(stale, stall, escape) == prio_ref.may_escape(stale, stall, escape)
        T = robot.fk(theta)
        W = prio_ref.pose_weight("spatial", T, 1e-4, 1e-3)
        assert_close(K._pose_weight(T.ravel(), 1e-4, 1e-3), W, "W")
    print(f"priority helpers: {zones} of 300 states with a joint in its limit zone")
    assert zones > 30


def test_bounded_lsq_kernel_equals_the_reference_solver() -> None:
    """_bounded_lsq is control.bounded_ls.bounded_lsq: the same z* to 1e-12 on 400 random
    box and general-bound problems (degenerate ones included)."""
    from selfmotion.control.bounded_ls import bounded_lsq

    rng = np.random.default_rng(43)
    worst = 0.0
    for t in range(400):
        k = int(rng.integers(1, 8))
        M = rng.normal(size=(k + int(rng.integers(0, 6)), k))
        d = 3 * rng.normal(size=M.shape[0])
        G = np.eye(k) if t % 2 else rng.normal(size=(int(rng.integers(1, 2 * k + 2)), k))
        lo = -rng.random(G.shape[0])
        hi = rng.random(G.shape[0])
        lo[rng.random(lo.size) < 0.2] = 0.0
        ref = bounded_lsq(M, d, G, lo, hi, np.zeros(k)).z
        z, ok = K._bounded_lsq(M, d, np.ascontiguousarray(G), lo, hi, np.zeros(k))
        assert ok
        worst = max(worst, float(np.max(np.abs(z - ref))))
    print(f"_bounded_lsq vs bounded_lsq: max |Δz| {worst:.2e}")
    assert worst < 1e-12


@pytest.mark.parametrize("options_name", ["default", "damped", "whitney"])
def test_pose_first_rates_equals_the_reference(options_name: str) -> None:
    """_pose_first_rates gives pose_first_rates's θ̇ (1e-10), null task, p yield and joints
    on random states and boxes (limits in the way, far and near poses, escapes allowed or
    not), and hands to the reference (ok false) exactly where the null space would climb the
    manipulability (J damped and p free, or p controlled and allowed to escape)."""
    from selfmotion.control import priority as prio_ref

    options = OPTIONS[options_name]
    robot = ROBOTS["panda"]
    cs = compiled(robot, options)
    bounds = JointBounds.of(robot, 0.0)
    rng = np.random.default_rng(47)
    ctrl = sm.Controller(robot, options)
    seen: dict[str, int] = {}
    for state, theta, goal in random_states(robot, options, 150, 48):
        tracker = state.tracker.update(theta)
        T_goal = goal.target_pose(robot)
        Q = robot.task.error(T_goal, tracker.T)
        B = tracker.F[:, : tracker.k0].T
        task_rate = options.gain * Q * float(rng.uniform(0.2, 1.0))
        p_rate = options.self_motion_gain * (goal.p - tracker.p)
        h = float(rng.choice([1 / 60, 0.072, 1.0]))
        box = (state.rate - 0.3, state.rate + 0.3) if rng.random() < 0.5 else None
        lo, hi = prio_ref.rate_box(theta, bounds.lower, bounds.upper, bounds.speed, h, box)
        pose_err = float(10.0 ** rng.uniform(-1, 4))
        escape = bool(rng.random() < 0.5)
        scale = float(rng.choice([1.0, 0.072]))
        weight = prio_ref.pose_weight(
            "spatial", tracker.T, options.position_tolerance, options.orientation_tolerance
        )
        s = tracker.null.singular_values
        damped = bool(np.any(s < options.singular_threshold * s[0]))
        controlled = options.self_motion_gain > 0.0
        ref = prio_ref.pose_first_rates(
            robot, theta, tracker.J, tracker.null, B, task_rate, p_rate, lo, hi,
            options.singular_threshold, controlled, pose_err, scale, escape, weight,
        )  # fmt: skip
        rate, null_task, p_yield, which, bound, ok, rate1 = K._pose_first_rates(
            cs.model, theta, tracker.J.copy(), tracker.null.V.copy(), B.copy(), task_rate,
            p_rate, lo, hi, pose_err, scale, escape, tracker.T.ravel().copy(),
        )  # fmt: skip
        falls_back = damped and (not controlled or (pose_err > 1.0 and escape))
        WJ = weight @ tracker.J if weight is not None else tracker.J
        held = K._bound_joints(rate1, lo, hi) != 0.0
        free = np.linalg.svd(WJ[:, ~held], compute_uv=False) if (~held).any() else np.zeros(1)
        rank = min(WJ.shape[0], int((~held).sum()))
        # Every joint held (a vertex of the box: θ̇₁ is the bounds) is not ill conditioned.
        ill = (
            bool(held.any())
            and rank > 0
            and (free.size < rank or free[rank - 1] < K._FREE_RATIO * np.linalg.norm(WJ, 2))
        )
        seen["every joint held"] = seen.get("every joint held", 0) + (rank == 0)
        assert ok == (not (falls_back or ill))
        if not ok:
            key = "reference (manipulability)" if falls_back else "reference (free columns)"
            seen[key] = seen.get(key, 0) + 1
            continue
        assert_close(rate, ref.theta_dot, "θ̇")
        assert_close(rate1, ref.pose_rate, "θ̇₁")
        names = {K.NULL_EMPTY: "", K.NULL_P: "p", K.NULL_JOINT_RANGE: "joint_range"}
        assert names[null_task] == ref.null_task
        assert tuple(np.flatnonzero(bound)) == ref.bound_joints
        joints = [int(i) + 1 for i in np.flatnonzero(which)]
        assert (p_yield != K.YIELD_NONE) == bool(ref.p_yield)
        if p_yield:
            assert str(joints) in ref.p_yield
        label = f"{ref.null_task or 'none'}{' / p yields' if ref.p_yield else ''}"
        seen[label] = seen.get(label, 0) + 1
    print(options_name, seen)
    assert sum(v for key, v in seen.items() if "reference" not in key) > 50
    del ctrl
