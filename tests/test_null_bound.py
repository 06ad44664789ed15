"""The null bound (selfmotion.control.null_bound): the self-motion no faster than the
acceleration limits can turn it, so a near-singular start does not leave its pose and p is
not re-anchored off the curve the arm comes back on (issue 11 §2, "prevent").

Start 149 of ``rrc_k1207().random_configurations(160, default_rng(16), margin=0.1)`` (σ_min /
σ_max of J 0.021 on the way), p 0 → 2 → 0 at its pose with the K-1207's acceleration limits
(1.8 rad/s²) on an ideal kinematic arm at 60 Hz: without the bound the acceleration stage
cannot follow the manifold's turn (κ v² reached 6 rad/s²), the hand left its pose (1 cm at
the re-anchoring, 1.9 cm after), p re-anchored there and the cycle ended 0.19 rad from θ₀.
Run time: about 20 s on the shared 2-core machine (the fast kernels cached).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

import selfmotion as sm
import selfmotion.coordinates
from selfmotion.control.null_bound import MIN_STEP, null_speed_factor

DT = 1 / 60
START = 149


def start_149() -> tuple[sm.Chain, np.ndarray]:
    robot = sm.models.rrc_k1207()
    return robot, robot.random_configurations(160, np.random.default_rng(16), margin=0.1)[START]


@dataclasses.dataclass
class Leg:
    """The first leg, p 0 → 2 at the start pose, up to the first re-anchoring."""

    max_translation: float  # the largest hand position error on the way [m]
    at_reanchor: float  # the hand position error on the step that re-anchored [m]
    least_factor: float  # the least null_speed_factor
    slowed: int  # steps with null_speed_factor < 1


@functools.cache
def first_leg(share: float) -> Leg:
    robot, theta0 = start_149()
    ctrl = sm.Controller(robot, sm.ControllerOptions(null_acceleration_share=share))
    state = ctrl.start(theta0)
    goal = sm.ArmGoal(pose=robot.fk(theta0), p=[2.0])
    theta = theta0.copy()
    worst, factors = 0.0, []
    for _ in range(240):
        command, state, info = ctrl.step(state, goal, theta, DT)
        worst = max(worst, info.translation_error)
        factors.append(info.null_speed_factor)
        if info.anchors:
            break
        theta = theta + command.values * DT if command.mode == "velocity" else command.values
    return Leg(worst, info.translation_error, min(factors), sum(f < 1.0 for f in factors))


def test_the_factor_keeps_the_turn_within_the_share_of_the_acceleration_limits() -> None:
    """For random turns of B over a step: c ≤ 1; the acceleration the turn needs at the
    slowed rate, c² |(ΔBᵀu)_i| ‖u‖ / ‖Δθ‖, is within share · a_i on every joint and equal to it
    on one where c < 1; c = 1 where the turn needs less, for share 0, for a step of at most
    MIN_STEP and for B unchanged."""
    rng = np.random.default_rng(3)
    acceleration = rng.uniform(1.0, 10.0, 7)
    slowed = 0
    for _ in range(200):
        B_prev = rng.normal(size=(1, 7))
        B_prev /= np.linalg.norm(B_prev)
        B = B_prev + rng.normal(scale=rng.choice([1e-4, 1e-2, 0.3]), size=(1, 7))
        B /= np.linalg.norm(B)
        theta_prev = rng.normal(size=7)
        theta = theta_prev + rng.normal(scale=0.02, size=7)
        u = rng.normal(scale=2.0, size=1)
        c = null_speed_factor(B_prev, theta_prev, B, theta, u, acceleration, 0.5)
        need = np.abs((B - B_prev).T @ u) * abs(u[0]) / np.linalg.norm(theta - theta_prev)
        assert 0.0 < c <= 1.0
        assert np.all(c * c * need <= 0.5 * acceleration * (1 + 1e-12))
        if c < 1.0:
            slowed += 1
            assert np.max(c * c * need / (0.5 * acceleration)) == pytest.approx(1.0, rel=1e-12)
        else:
            assert np.all(need <= 0.5 * acceleration)
        assert null_speed_factor(B_prev, theta_prev, B, theta, u, acceleration, 0.0) == 1.0
        assert null_speed_factor(B_prev, theta_prev, B_prev, theta, u, acceleration, 0.5) == 1.0
        tiny = theta_prev + MIN_STEP / 8
        assert null_speed_factor(B_prev, theta_prev, B, tiny, u, acceleration, 0.5) == 1.0
    print(f"{slowed} of 200 random turns slowed")
    assert 20 < slowed < 180


def test_bounded_null_steps_keep_the_hand_on_its_pose_through_a_near_singular_start() -> None:
    """Start 149's first leg: with the default share (0.5) the null rate is slowed where the
    manifold turns fast, the hand stays within 1 mm of its pose on the way and re-anchors
    within 1 mm; with the bound off (share 0) it re-anchors with the hand 1 cm off."""
    bounded, free = first_leg(0.5), first_leg(0.0)
    print(
        f"start 149, p 0 → 2: hand off its pose by up to {bounded.max_translation:.2e} m with "
        f"the bound ({bounded.slowed} steps slowed, least factor {bounded.least_factor:.3f}; "
        f"{bounded.at_reanchor:.2e} m at the re-anchoring), {free.max_translation:.2e} m "
        f"without ({free.at_reanchor:.2e} m at the re-anchoring)"
    )
    assert free.slowed == 0 and free.least_factor == 1.0
    assert free.at_reanchor > 5e-3
    assert bounded.slowed > 0 and bounded.least_factor < 0.9
    assert bounded.max_translation < 1e-3 and bounded.at_reanchor < 1e-3


def test_the_bound_alone_prevents_the_jump_of_the_acceleration_limited_cycle(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Start 149's whole cycle with the anchor chain's crease-missed rule switched off
    (coordinates, "A crease missed"): with the bound the re-anchoring is on the final curve,
    the way back crosses the crease (an unwind with |Δp| ≤ |Δθ|, p continuous) and the joints
    return to θ₀ (1e-6 rad); without the bound the same cycle re-anchors twice and ends
    0.19 rad from θ₀ on another branch, reported kept (the bug of issue 11 §2)."""
    import test_closed_cycles as cycles

    monkeypatch.setattr(selfmotion.coordinates, "_missed_crease", lambda V, C, C_below: False)
    robot, theta0 = start_149()
    results = {}
    for share in (0.5, 0.0):
        ctrl = sm.Controller(robot, sm.ControllerOptions(null_acceleration_share=share))
        results[share] = cycles.p_cycle(ctrl, theta0)
    bounded, free = results[0.5], results[0.0]
    print(
        f"start 149 without the crease-missed rule: with the bound |θ_end − θ₀| = "
        f"{bounded.error:.1e} rad ({bounded.anchors} anchor, {bounded.unwinds} unwind, "
        f"|Δp|/|Δθ| at it {bounded.unwind_ratio:.2f}); without {free.error:.3f} rad "
        f"({free.anchors} anchors, depth {free.depth_end}, branch_kept {free.branch_kept})"
    )
    assert bounded.error < cycles.CHAIN_RETURN_TOL and bounded.depth_end == 0
    assert bounded.unwinds >= 1 and bounded.unwind_ratio <= 1.0 + 1e-12
    assert bounded.branch_kept and bounded.statuses == ("reached", "reached")
    assert free.error > 0.1 and free.depth_end >= 1


def test_the_fast_kernel_slows_the_null_rate_as_the_reference_does() -> None:
    """Start 149's first leg on FastController and Controller, step for step up to the
    re-anchoring: the null factor, commands, p and the rates equal to 1e-10 relative to
    max(1, |reference|), with the factor below 1 on steps the kernel ran itself."""
    pytest.importorskip("numba", reason="the fast path needs numba (the 'fast' extra)")
    from selfmotion import fast

    robot, theta0 = start_149()
    ref, fst = sm.Controller(robot), fast.FastController(robot)
    ws = fst.start_arrays(theta0)
    state = ref.start(theta0)
    goal = sm.ArmGoal(pose=robot.fk(theta0), p=[2.0])
    ws.set_goal(goal)
    theta = theta0.copy()
    kernel_slowed = 0
    for _ in range(240):
        command, state, info = ref.step(state, goal, theta, DT)
        fst.step_arrays(ws, theta, DT)
        got = ws.step_info()
        for name in ("null_speed_factor", "theta_dot", "p", "scale", "acceleration_scale"):
            want, have = np.asarray(getattr(info, name)), np.asarray(getattr(got, name))
            assert np.all(np.abs(have - want) <= 1e-10 * np.maximum(1.0, np.abs(want))), name
        assert ws.mode == command.mode
        np.testing.assert_allclose(ws.command, command.values, rtol=1e-10, atol=1e-10)
        if info.null_speed_factor < 1.0 and ws.path in (fast.PATH_QR, fast.PATH_SVD):
            kernel_slowed += 1
        if info.anchors:
            break
        theta = theta + command.values * DT if command.mode == "velocity" else command.values
    print(f"steps the kernel slowed itself, equal to the reference: {kernel_slowed}")
    assert kernel_slowed >= 10


def test_null_speed_factor_kernel_equals_the_reference() -> None:
    """Stage pair (``selfmotion.fast``'s table): the kernel's _null_speed_factor, fed a state
    buffer holding θ_{j−1}, B_{j−1} and p and a goal holding p^G, gives null_speed_factor's c
    to 1e-10 on random turns, steps (some below MIN_STEP) and shares, on the K-1207 (k₀ = 1)
    and a spatial 8-joint arm (k₀ = 2)."""
    pytest.importorskip("numba", reason="the fast path needs numba (the 'fast' extra)")
    from selfmotion.fast._numba import load_kernels
    from selfmotion.fast.convert import CompiledStep

    K = load_kernels()
    k1207 = sm.models.rrc_k1207()
    extra = dataclasses.replace(k1207.joints[-1], name="joint8")
    eight = sm.Chain((*k1207.joints, extra), k1207.tool, k1207.task, "k1207_plus_one")
    rng = np.random.default_rng(11)
    slowed = 0
    for robot in (k1207, eight):
        n, k0 = robot.n, robot.n - robot.m
        for share in (0.0, 0.2, 0.5, 1.0):
            cs = CompiledStep.build(robot, sm.ControllerOptions(null_acceleration_share=share), K)
            accel = cs.model[cs.layout.slots[K.H_ACCEL][0] :][:n]
            for _ in range(50):
                B_prev = np.linalg.qr(rng.normal(size=(n, k0)))[0].T
                B = B_prev + rng.normal(scale=rng.choice([1e-3, 0.1, 0.5]), size=(k0, n))
                theta_prev = rng.normal(size=n)
                step = rng.choice([MIN_STEP / 4, 1e-3, 0.03])
                theta = theta_prev + rng.normal(scale=step, size=n)
                p, p_goal = rng.normal(size=k0), rng.normal(scale=2.0, size=k0)
                state = np.zeros(cs.layout.state_size)
                goal = np.zeros(cs.layout.goal_size)
                state[cs.slot(K.S_THETA)] = theta_prev
                state[cs.slot(K.S_B0)] = B_prev.ravel()
                state[cs.slot(K.S_P)] = p
                goal[cs.slot(K.G_P)] = p_goal
                got = K._null_speed_factor(cs.model, state, goal, theta, B.ravel().copy())
                u = cs.options.self_motion_gain * (p_goal - p)
                want = null_speed_factor(B_prev, theta_prev, B, theta, u, accel, share)
                assert abs(got - want) <= 1e-10, (got, want)
                slowed += want < 1.0
    print(f"{slowed} of 400 random cases slowed, kernel = reference")
    assert slowed > 50
