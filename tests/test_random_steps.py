"""Random single steps (issue 11 §3): from random states near the limits and singularities
toward random goals, no command leaves a speed, acceleration or position limit and none is
NaN — on the fast path and on the reference.  ``benchmarks/bench_random_steps.py`` runs 10⁶
per arm on the fast path (and 10⁴ on the reference) with the same harness.

The harness is lean so that many steps fit the suite: the situations are drawn in batches
(batched forward kinematics and null vectors), and the fast path's fresh state at θ is written
straight into one workspace's state buffer (θ, B = C = the unit null vector at θ oriented by
det [J; C] > 0 as ``Controller.start`` does, p = q = 0, no progress record) — no reference
objects per situation.  Each situation takes two steps: the fresh state, then one step on
(the pose-first mode is sticky)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pytest

import selfmotion as sm
from selfmotion.control.limits import JointBounds
from selfmotion.coordinates import AnchorChain

ARMS = ("rrc_k1207", "panda", "iiwa14", "gen3")
DT = 1 / 60
#: Steps per arm in the suite (--run-slow), fast path and reference.  The issue asks 10⁵ and
#: 10⁴; on the CI's 2 shared cores the fast harness runs ≈ 800–3500 steps/s and the reference
#: ≈ 100–300, so 10⁵ + 10⁴ per arm would cost ≈ 10 min: over the suite's budget (≈ 60 s for
#: these tests).  The suite runs the counts below (≈ 35 s + 25 s for the four arms);
#: ``benchmarks/bench_random_steps.py`` runs 10⁶ fast and ``--reference --steps 10000``.
FAST_STEPS = 25_000
REFERENCE_STEPS = 1_500


@dataclass(frozen=True)
class Situations:
    """``count`` random situations: joints θ (N, n), goal poses T^G (N, 4, 4), p^G (N, k₀)."""

    theta: np.ndarray
    T_goal: np.ndarray
    p_goal: np.ndarray


def random_situations(robot: sm.Chain, rng: np.random.Generator, count: int) -> Situations:
    """θ uniform in the limits, with some joints exactly on or within 1e-3 rad of a limit and,
    one time in four, a joint of a straight elbow/wrist pair zeroed (near a singularity); a goal
    pose of a random configuration (or a small step away) and p^G in [−2, 2]."""
    n = robot.n
    lim = robot.position_limits
    finite = np.isfinite(lim).all(axis=1)
    theta = robot.random_configurations(count, rng)
    pick = finite[None, :] & (rng.random((count, n)) < 0.2)
    side = np.where(rng.random((count, n)) < 0.5, lim[:, 0], lim[:, 1])
    mid = np.where(finite, 0.5 * (lim[:, 0] + np.where(finite, lim[:, 1], 0.0)), 0.0)
    inset = np.where(rng.random((count, n)) < 0.5, 0.0, 1e-3)
    theta = np.where(pick, side - np.sign(side - mid) * inset, theta)
    zeroed = rng.random(count) < 0.25
    joint = rng.integers(1, n - 1, count)
    theta[zeroed, joint[zeroed]] = 0.0
    theta = np.clip(theta, lim[:, 0], lim[:, 1])
    far = robot.random_configurations(count, rng)
    near = np.clip(theta + rng.normal(scale=0.2, size=(count, n)), lim[:, 0], lim[:, 1])
    target = np.where((rng.random(count) < 0.5)[:, None], far, near)
    k0 = n - robot.m
    return Situations(theta, robot.fk(target), rng.uniform(-2, 2, size=(count, k0)))


def check_command(
    mode: str,
    values: np.ndarray,
    theta: np.ndarray,
    last_rate: np.ndarray,
    bounds: JointBounds,
    hold: float,
) -> list[str]:
    """What a command breaks: NaN, a speed limit, an acceleration limit (a velocity command's
    change from the last rate, |θ̇ − θ̇_prev| ≤ a dt), or a position limit over its look-ahead."""
    if not np.all(np.isfinite(values)):
        return ["NaN"]
    tol = 1e-9
    bad = []
    if mode == "velocity":
        if np.any(np.abs(values) > bounds.speed * (1 + tol)):
            bad.append("speed")
        if np.any(np.abs(values - last_rate) > bounds.acceleration * DT * (1 + tol) + 1e-12):
            bad.append("acceleration")
        reach = theta + values * max(DT, hold)
        if np.any(reach > bounds.upper + tol) or np.any(reach < bounds.lower - tol):
            bad.append("position")
    elif mode == "position":
        if np.any(values > bounds.upper + tol) or np.any(values < bounds.lower - tol):
            bad.append("position")
    return bad


def _tally(broken: dict[str, int], rules: list[str]) -> None:
    for rule in rules:
        broken[rule] += 1


def check_commands(
    mode: np.ndarray,
    values: np.ndarray,
    theta: np.ndarray,
    last_rate: np.ndarray,
    bounds: JointBounds,
    hold: float,
) -> dict[str, int]:
    """:func:`check_command` on a batch of steps at once: ``mode`` (N,) codes (1 velocity,
    2 position, 0 stop), ``values``, ``theta`` and ``last_rate`` (N, n); the counts."""
    tol = 1e-9
    nan = ~np.all(np.isfinite(values), axis=1)
    vel = (mode == 1) & ~nan
    pos = (mode == 2) & ~nan
    v = np.where(nan[:, None], 0.0, values)
    speed = vel & np.any(np.abs(v) > bounds.speed * (1 + tol), axis=1)
    accel = vel & np.any(
        np.abs(v - last_rate) > bounds.acceleration * DT * (1 + tol) + 1e-12, axis=1
    )
    reach = np.where(vel[:, None], theta + v * max(DT, hold), v)
    beyond = np.any(reach > bounds.upper + tol, axis=1) | np.any(reach < bounds.lower - tol, axis=1)
    position = (vel | pos) & beyond
    return {
        "NaN": int(nan.sum()),
        "speed": int(speed.sum()),
        "acceleration": int(accel.sum()),
        "position": int(position.sum()),
    }


def run_fast_random_steps(controller, robot: sm.Chain, count: int, seed: int) -> dict[str, int]:
    """``count`` situations, two steps each, on ``FastController.step_arrays``: the number of
    commands breaking each rule (checked in batches by :func:`check_commands`), the steps, and
    the steps the reference ran (fallbacks)."""
    from selfmotion.fast.batched import jacobians_and_null_vectors

    rng = np.random.default_rng(seed)
    ref = controller.reference
    bounds, hold = ref.bounds, ref.options.command_hold_s
    broken = {"NaN": 0, "speed": 0, "acceleration": 0, "position": 0, "steps": 0}
    cs = controller.compiled
    k = cs.kernels
    n = robot.n
    done = 0
    ws = controller.start_arrays(robot.random_configurations(1, rng)[0])
    template = ws.state.copy()
    template[cs.slot(k.S_BEST)] = np.inf
    s_theta, s_b0, s_c = cs.slot(k.S_THETA), cs.slot(k.S_B0), cs.slot(k.S_C)
    s_anchor, s_rate = cs.slot(k.S_THETA_ANCHOR), cs.slot(k.S_RATE)
    i_mode = cs.index(k.O_MODE)
    ws.reference_steps = ws.priority_fallbacks = 0
    step = controller.step_arrays
    state, out, command = ws.state, ws.out, ws.command
    while done < count:
        batch = min(2000, count - done)
        sit = random_situations(robot, rng, batch)
        V = jacobians_and_null_vectors(robot, sit.theta).V
        modes = np.zeros(2 * batch, dtype=np.int64)
        values = np.zeros((2 * batch, n))
        thetas = np.zeros((2 * batch, n))
        lasts = np.zeros((2 * batch, n))
        for i in range(batch):
            theta = sit.theta[i].copy()
            state[:] = template
            state[s_theta] = theta
            state[s_anchor] = theta
            B = V[i].T.ravel()
            state[s_b0] = B
            state[s_c] = B
            ws.chain = AnchorChain()
            ws.set_goal(sm.ArmGoal(pose=sit.T_goal[i], p=sit.p_goal[i]))
            for j in (2 * i, 2 * i + 1):
                lasts[j] = state[s_rate]
                thetas[j] = theta
                step(ws, theta, DT)
                mode = int(out[i_mode])
                modes[j] = mode
                values[j] = command
                if mode == 1:
                    theta = theta + command * DT
                elif mode == 2:
                    theta = command.copy()
        for rule, bad in check_commands(modes, values, thetas, lasts, bounds, hold).items():
            broken[rule] += bad
        done += batch
    broken["steps"] = 2 * count
    broken["reference"] = ws.reference_steps
    broken["priority fallback"] = ws.priority_fallbacks
    return broken


def run_random_steps(controller, robot: sm.Chain, count: int, seed: int) -> dict[str, int]:
    """``count`` situations, two steps each, on the reference ``Controller.step`` (a fresh
    ``Controller.start`` state per situation): the number of commands breaking each rule."""
    rng = np.random.default_rng(seed)
    bounds, hold = controller.bounds, controller.options.command_hold_s
    broken = {"NaN": 0, "speed": 0, "acceleration": 0, "position": 0, "steps": 0}
    sit = random_situations(robot, rng, count)
    for i in range(count):
        theta = sit.theta[i].copy()
        goal = sm.ArmGoal(pose=sit.T_goal[i], p=sit.p_goal[i])
        state = controller.start(theta)
        for _ in range(2):
            last = state.rate.copy()
            command, state, _ = controller.step(state, goal, theta, DT)
            _tally(broken, check_command(command.mode, command.values, theta, last, bounds, hold))
            broken["steps"] += 1
            if command.mode == "velocity":
                theta = theta + command.values * DT
            elif command.mode == "position":
                theta = command.values.copy()
    return broken


def _assert_clean(broken: dict[str, int]) -> None:
    assert broken["NaN"] == broken["speed"] == broken["acceleration"] == broken["position"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("arm", ARMS)
def test_random_reference_steps_keep_every_limit(arm: str) -> None:
    """REFERENCE_STEPS random steps per arm on the reference Controller: 0 commands beyond a
    speed, acceleration or position limit, 0 NaN (10⁴ in ``benchmarks/bench_random_steps.py
    --reference``)."""
    robot = getattr(sm.models, arm)()
    start = time.perf_counter()
    broken = run_random_steps(sm.Controller(robot), robot, REFERENCE_STEPS // 2, 11)
    rate = broken["steps"] / (time.perf_counter() - start)
    print(arm, "reference", broken, f"({rate:.0f} steps/s)")
    _assert_clean(broken)
    assert broken["steps"] == REFERENCE_STEPS


@pytest.mark.slow
@pytest.mark.parametrize("arm", ARMS)
def test_random_fast_steps_keep_every_limit(arm: str) -> None:
    """FAST_STEPS random steps per arm on FastController.step_arrays (its pose-first
    steps in the kernel, the steps outside its domain on the reference): 0 commands beyond a
    speed, acceleration or position limit, 0 NaN (10⁶ in the benchmark)."""
    pytest.importorskip("numba")
    from selfmotion.fast import FastController

    robot = getattr(sm.models, arm)()
    controller = FastController(robot)
    start = time.perf_counter()
    broken = run_fast_random_steps(controller, robot, FAST_STEPS // 2, 12)
    rate = broken["steps"] / (time.perf_counter() - start)
    share = broken["reference"] / broken["steps"]
    print(arm, "fast", broken, f"({rate:.0f} steps/s, {100 * share:.1f} % on the reference)")
    _assert_clean(broken)
    assert broken["steps"] == FAST_STEPS


def test_a_few_random_steps_on_both_paths() -> None:
    """The harness itself, by default: 100 fast and 40 reference steps on the Panda keep every
    limit (and the checks catch a command beyond one: a doubled speed fails)."""
    robot = sm.models.panda()
    ctrl = sm.Controller(robot)
    _assert_clean(run_random_steps(ctrl, robot, 20, 3))
    bounds = ctrl.bounds
    too_fast = 2.0 * bounds.speed
    assert "speed" in check_command("velocity", too_fast, np.zeros(7), too_fast, bounds, 0.0)
    batch = check_commands(
        np.array([1, 1, 2]), np.vstack([too_fast, np.full(7, np.nan), bounds.upper + 1]),
        np.tile(0.5 * (bounds.lower + bounds.upper), (3, 1)),
        np.vstack([too_fast, np.zeros(7), np.zeros(7)]), bounds, 0.0,
    )  # fmt: skip
    assert batch == {"NaN": 1, "speed": 1, "acceleration": 0, "position": 1}
    pytest.importorskip("numba")
    from selfmotion.fast import FastController

    broken = run_fast_random_steps(FastController(robot), robot, 50, 4)
    print(broken)
    _assert_clean(broken)
