"""The random-steps harness of issue 11 §3, shared by tests/test_random_steps.py and
benchmarks/bench_random_steps.py: single steps from random states near the limits and
singularities toward random goals, counting the commands that break a speed, acceleration or
position limit, the NaN commands and the steps that raised.

**Chunks.**  The situations come in chunks of :data:`CHUNK` (the last one shorter); chunk c of
a run with seed s draws everything from ``np.random.default_rng((s, c))``, so a run's counts
do not depend on how its chunks are shared out: :func:`count_random_steps` runs them in this
process or on a process pool (:func:`step_pool`, the idle second core of a one-process test
run) and sums them.  A step that raises is counted (``raised``) and named — seed, chunk,
situation, step and the error — in ``failures``, and its situation ends there; nothing is
hidden: the tests assert ``raised == 0`` and print the names.  Rerun one chunk with
:func:`fast_chunk` / :func:`reference_chunk` (same seed, chunk and size).

**Fast path.**  The fast path's fresh state at θ is written straight into one workspace's
state buffer (θ, B = C = the unit null vector at θ oriented by det [J; C] > 0 as
``Controller.start`` does, p = q = 0, no progress record) — no reference objects per
situation; the situations are drawn in batches (batched forward kinematics and null
vectors).  Each situation takes two steps: the fresh state, then one step on (the pose-first
mode is sticky).  The commands are checked in one batch per chunk (:func:`check_commands`).
"""

from __future__ import annotations

import multiprocessing
import os
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

import selfmotion as sm
from selfmotion.control.limits import JointBounds
from selfmotion.coordinates import AnchorChain

ARMS = ("rrc_k1207", "panda", "iiwa14", "gen3")
DT = 1 / 60
#: Situations per chunk (two steps each): the unit of work of a pool's workers.
CHUNK = 500
#: The rules a command can break (the keys of :meth:`StepCounts.broken`).
RULES = ("NaN", "speed", "acceleration", "position")
#: How many failures a count keeps the names of.
KEEP_FAILURES = 20


@dataclass(frozen=True)
class StepCounts:
    """What a run found: ``steps`` taken, commands that were NaN or beyond a speed,
    acceleration or position limit, steps that ``raised`` (named in ``failures``), and on the
    fast path the steps the reference ran (``reference``; ``priority`` of them handed over by
    the kernel's pose-first stage, PRIORITY) and, where asked, why (``reasons``: (reason,
    steps) pairs, tests/_random_steps_reasons.py).  ``seconds``: the chunks' own run times
    summed (the CPU time a pool shared out)."""

    steps: int = 0
    nan: int = 0
    speed: int = 0
    acceleration: int = 0
    position: int = 0
    raised: int = 0
    reference: int = 0
    priority: int = 0
    failures: tuple[str, ...] = ()
    seconds: float = 0.0
    reasons: tuple[tuple[str, int], ...] = ()

    def __add__(self, other: StepCounts) -> StepCounts:
        values: dict[str, Any] = {}
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if f.name == "failures":
                values[f.name] = (a + b)[:KEEP_FAILURES]
            elif f.name == "reasons":
                values[f.name] = tuple(sorted((Counter(dict(a)) + Counter(dict(b))).items()))
            else:
                values[f.name] = a + b
        return StepCounts(**values)

    def broken(self) -> dict[str, int]:
        """{rule: commands breaking it} and the steps that raised."""
        return {
            "NaN": self.nan,
            "speed": self.speed,
            "acceleration": self.acceleration,
            "position": self.position,
            "raised": self.raised,
        }

    @property
    def clean(self) -> bool:
        """No NaN, no command beyond a limit, no step raised."""
        return not any(self.broken().values())

    def summary(self) -> str:
        """One line: the steps, every count, and (fast path) the share on the reference."""
        text = f"{self.steps} steps: " + ", ".join(f"{k} {v}" for k, v in self.broken().items())
        if self.reference:
            text += (
                f"; on the reference {self.reference} ({100 * self.reference / self.steps:.2f} "
                f"%), of them handed over by the pose-first stage {self.priority} "
                f"({100 * self.priority / self.steps:.2f} %)"
            )
        return text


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


def check_commands(
    mode: np.ndarray,
    values: np.ndarray,
    theta: np.ndarray,
    last_rate: np.ndarray,
    bounds: JointBounds,
    hold: float,
) -> dict[str, int]:
    """:func:`check_command` on a batch of steps at once: ``mode`` (N,) codes (1 velocity,
    2 position, 0 stop or no step), ``values``, ``theta`` and ``last_rate`` (N, n); the counts."""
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


def _failure(seed: int, chunk: int, index: int, step: int, exc: Exception) -> str:
    return f"seed {seed} chunk {chunk} situation {index} step {step}: {type(exc).__name__}: {exc}"


def fast_chunk(
    controller: Any,
    robot: sm.Chain,
    seed: int,
    chunk: int,
    size: int = CHUNK,
    reasons: bool = False,
) -> StepCounts:
    """Chunk ``chunk`` of a run with ``seed``: ``size`` situations, two steps each, on
    ``FastController.step_arrays`` (module docstring); ``reasons``: also count why each step
    the reference ran did (:func:`_random_steps_reasons.handover_reason`, a replay of the
    kernel per step: slower)."""
    from _random_steps_reasons import handover_reason
    from selfmotion.fast.batched import jacobians_and_null_vectors

    started = time.perf_counter()
    rng = np.random.default_rng((seed, chunk))
    ref = controller.reference
    bounds, hold = ref.bounds, ref.options.command_hold_s
    cs = controller.compiled
    k = cs.kernels
    n = robot.n
    ws = controller.start_arrays(robot.random_configurations(1, rng)[0])
    template = ws.state.copy()
    template[cs.slot(k.S_BEST)] = np.inf
    s_theta, s_b0, s_c = cs.slot(k.S_THETA), cs.slot(k.S_B0), cs.slot(k.S_C)
    s_anchor, s_rate = cs.slot(k.S_THETA_ANCHOR), cs.slot(k.S_RATE)
    i_mode = cs.index(k.O_MODE)
    ws.reference_steps = ws.priority_fallbacks = 0
    step = controller.step_arrays
    state, out, command = ws.state, ws.out, ws.command
    fresh = AnchorChain()
    sit = random_situations(robot, rng, size)
    V = jacobians_and_null_vectors(robot, sit.theta).V
    modes = np.zeros(2 * size, dtype=np.int64)
    values = np.zeros((2 * size, n))
    thetas = np.zeros((2 * size, n))
    lasts = np.zeros((2 * size, n))
    steps = raised = 0
    failures: list[str] = []
    why: Counter[str] = Counter()
    for i in range(size):
        theta = sit.theta[i].copy()
        state[:] = template
        state[s_theta] = theta
        state[s_anchor] = theta
        B = V[i].T.ravel()
        state[s_b0] = B
        state[s_c] = B
        ws.chain = fresh
        ws.recovery = None
        ws.set_goal(sm.ArmGoal(pose=sit.T_goal[i], p=sit.p_goal[i]))
        for j in (2 * i, 2 * i + 1):
            lasts[j] = state[s_rate]
            thetas[j] = theta
            steps += 1
            reason = handover_reason(controller, ws, theta, DT) if reasons else None
            before = ws.reference_steps
            try:
                step(ws, theta, DT)
            except Exception as exc:  # counted and named: the run fails on it
                raised += 1
                failures.append(_failure(seed, chunk, i, j - 2 * i + 1, exc))
                break
            ran = ws.reference_steps > before
            if reasons and (ran or reason is not None):
                why[reason if ran and reason is not None else "unexplained"] += 1
            mode = int(out[i_mode])
            modes[j] = mode
            values[j] = command
            if mode == 1:
                theta = theta + command * DT
            elif mode == 2:
                theta = command.copy()
    bad = check_commands(modes, values, thetas, lasts, bounds, hold)
    return StepCounts(
        steps=steps,
        nan=bad["NaN"],
        speed=bad["speed"],
        acceleration=bad["acceleration"],
        position=bad["position"],
        raised=raised,
        reference=ws.reference_steps,
        priority=ws.priority_fallbacks,
        failures=tuple(failures[:KEEP_FAILURES]),
        seconds=time.perf_counter() - started,
        reasons=tuple(sorted(why.items())),
    )


def reference_chunk(
    controller: sm.Controller, robot: sm.Chain, seed: int, chunk: int, size: int = CHUNK
) -> StepCounts:
    """Chunk ``chunk`` of a run with ``seed``: ``size`` situations, two steps each, on the
    reference ``Controller.step`` (a fresh ``Controller.start`` state per situation)."""
    started = time.perf_counter()
    rng = np.random.default_rng((seed, chunk))
    bounds, hold = controller.bounds, controller.options.command_hold_s
    broken = dict.fromkeys(RULES, 0)
    steps = raised = 0
    failures: list[str] = []
    sit = random_situations(robot, rng, size)
    for i in range(size):
        theta = sit.theta[i].copy()
        goal = sm.ArmGoal(pose=sit.T_goal[i], p=sit.p_goal[i])
        state = controller.start(theta)
        for j in (1, 2):
            last = state.rate.copy()
            steps += 1
            try:
                command, state, _ = controller.step(state, goal, theta, DT)
            except Exception as exc:  # counted and named: the run fails on it
                raised += 1
                failures.append(_failure(seed, chunk, i, j, exc))
                break
            for rule in check_command(command.mode, command.values, theta, last, bounds, hold):
                broken[rule] += 1
            if command.mode == "velocity":
                theta = theta + command.values * DT
            elif command.mode == "position":
                theta = command.values.copy()
    return StepCounts(
        steps=steps,
        nan=broken["NaN"],
        speed=broken["speed"],
        acceleration=broken["acceleration"],
        position=broken["position"],
        raised=raised,
        failures=tuple(failures[:KEEP_FAILURES]),
        seconds=time.perf_counter() - started,
    )


def chunk_sizes(count: int, size: int = CHUNK) -> list[int]:
    """``count`` situations as chunks of ``size`` (the last one the rest)."""
    return [min(size, count - start) for start in range(0, count, size)]


@dataclass
class _Arms:
    """One process's robots and controllers, built on first use (a pool worker's cache)."""

    made: dict[tuple[str, str], tuple[Any, sm.Chain]] = field(default_factory=dict)

    def get(self, arm: str, path: str) -> tuple[Any, sm.Chain]:
        key = (arm, path)
        if key not in self.made:
            robot = getattr(sm.models, arm)()
            if path == "fast":
                from selfmotion.fast import FastController

                self.made[key] = (FastController(robot), robot)
            else:
                self.made[key] = (sm.Controller(robot), robot)
        return self.made[key]


_ARMS = _Arms()


def run_chunk(
    arm: str, path: str, seed: int, chunk: int, size: int, reasons: bool = False
) -> StepCounts:
    """One chunk of ``arm`` on ``path`` ("fast" or "reference"), with this process's
    controller for the arm (what a pool worker runs); ``reasons`` as in :func:`fast_chunk`."""
    controller, robot = _ARMS.get(arm, path)
    if path == "fast":
        return fast_chunk(controller, robot, seed, chunk, size, reasons)
    return reference_chunk(controller, robot, seed, chunk, size)


def count_random_steps(
    arm: str,
    path: str,
    steps: int,
    seed: int,
    pool: Executor | None = None,
    chunk: int = CHUNK,
    reasons: bool = False,
) -> StepCounts:
    """``steps`` random steps (``steps`` // 2 situations) of ``arm`` on ``path`` ("fast":
    ``FastController.step_arrays``, "reference": ``Controller.step``), in chunks on ``pool``
    (or in this process) of ``chunk`` situations: the summed counts — the same for any
    pool; ``reasons`` as in :func:`fast_chunk`."""
    sizes = chunk_sizes(max(1, steps // 2), chunk)
    if path == "fast":
        _ARMS.get(arm, path)  # compiles the kernels on a cold cache before workers load them
    if pool is None:
        parts: Sequence[StepCounts] = [
            run_chunk(arm, path, seed, c, size, reasons) for c, size in enumerate(sizes)
        ]
    else:
        futures = [
            pool.submit(run_chunk, arm, path, seed, c, s, reasons) for c, s in enumerate(sizes)
        ]
        parts = [f.result() for f in futures]
    total = StepCounts()
    for part in parts:
        total = total + part
    return total


def run_fast_random_steps(controller: Any, robot: sm.Chain, count: int, seed: int) -> StepCounts:
    """``count`` situations (two steps each) on ``controller`` (a ``FastController``) in this
    process: the chunks of :func:`count_random_steps` with ``steps = 2 count``."""
    total = StepCounts()
    for c, size in enumerate(chunk_sizes(count)):
        total = total + fast_chunk(controller, robot, seed, c, size)
    return total


def run_random_steps(
    controller: sm.Controller, robot: sm.Chain, count: int, seed: int
) -> StepCounts:
    """``count`` situations (two steps each) on the reference ``controller`` in this process."""
    total = StepCounts()
    for c, size in enumerate(chunk_sizes(count)):
        total = total + reference_chunk(controller, robot, seed, c, size)
    return total


def pool_workers() -> int:
    """Workers for :func:`step_pool`: 2 on a machine with 2 or more cores, else 0 (none)."""
    return 2 if (os.cpu_count() or 1) >= 2 else 0


@contextmanager
def step_pool(workers: int | None = None) -> Iterator[Executor | None]:
    """A pool of ``workers`` (default :func:`pool_workers`) fresh interpreters (the spawn
    start method: no forked numba or thread state) that run chunks; None where there is one
    core (the chunks then run in this process).  The kernels are compiled here first
    (``selfmotion.fast.warm_up``: on a cold cache every worker would compile them at once);
    each worker then loads them from numba's on-disk cache once (≈ 1 s) and keeps its
    controllers."""
    count = pool_workers() if workers is None else workers
    if count < 1:
        yield None
        return
    try:
        from selfmotion.fast import warm_up

        warm_up()
    except ImportError:  # pragma: no cover - numba is in CI
        pass
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=count, mp_context=context) as pool:
        yield pool


__all__ = [
    "ARMS",
    "CHUNK",
    "DT",
    "RULES",
    "Situations",
    "StepCounts",
    "check_command",
    "check_commands",
    "chunk_sizes",
    "count_random_steps",
    "fast_chunk",
    "random_situations",
    "reference_chunk",
    "run_chunk",
    "run_fast_random_steps",
    "run_random_steps",
    "step_pool",
]
