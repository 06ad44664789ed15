"""Random single steps (issue 11 §3): from random states near the limits and singularities
toward random goals, no command leaves a speed, acceleration or position limit, none is NaN
and no step raises — 10⁵ per arm on the fast path and 10⁴ on the reference (``--run-slow``);
``benchmarks/bench_random_steps.py`` runs 10⁶ per arm on the fast path with the same harness
(tests/_random_steps_harness.py).

The slow tests share their chunks out over a pool of two worker processes (the suite runs in
one process on a 2-core CI machine: the second core would idle); the counts are those of a
run in one process (each chunk draws from its own seed), which the default test checks."""

from __future__ import annotations

import time
from collections.abc import Iterator
from concurrent.futures import Executor

import numpy as np
import pytest

import selfmotion as sm
from _random_steps_harness import (
    ARMS,
    StepCounts,
    check_command,
    check_commands,
    count_random_steps,
    fast_chunk,
    run_random_steps,
    step_pool,
)

#: Steps per arm in the suite (--run-slow), as issue 11 asks: fast path and reference.
FAST_STEPS = 100_000
REFERENCE_STEPS = 10_000
#: Situations per chunk in the suite: small enough that a test's last chunks keep both workers
#: busy to within about half a second.
SUITE_CHUNK = 250


@pytest.fixture(scope="module")
def pool() -> Iterator[Executor | None]:
    """Two worker processes for the module's slow tests (None on a one-core machine)."""
    with step_pool() as executor:
        yield executor


def _report(arm: str, path: str, counts: StepCounts, seconds: float) -> None:
    print(f"\n{arm} {path}: {counts.summary()}  ({counts.steps / seconds:.0f} steps/s)")
    for failure in counts.failures:
        print("  raised:", failure)


def _assert_clean(counts: StepCounts, steps: int) -> None:
    assert counts.broken() == {"NaN": 0, "speed": 0, "acceleration": 0, "position": 0, "raised": 0}
    assert counts.steps == steps


@pytest.mark.slow
@pytest.mark.parametrize("arm", ARMS)
def test_random_reference_steps_keep_every_limit(arm: str, pool: Executor | None) -> None:
    """REFERENCE_STEPS (10⁴) random steps per arm on the reference Controller: 0 commands
    beyond a speed, acceleration or position limit, 0 NaN, 0 raised."""
    start = time.perf_counter()
    counts = count_random_steps(arm, "reference", REFERENCE_STEPS, 11, pool, SUITE_CHUNK)
    _report(arm, "reference", counts, time.perf_counter() - start)
    _assert_clean(counts, REFERENCE_STEPS)


@pytest.mark.slow
@pytest.mark.parametrize("arm", ARMS)
def test_random_fast_steps_keep_every_limit(arm: str, pool: Executor | None) -> None:
    """FAST_STEPS (10⁵) random steps per arm on FastController.step_arrays (its steps in the
    kernel, the steps outside its domain on the reference): 0 commands beyond a speed,
    acceleration or position limit, 0 NaN, 0 raised."""
    pytest.importorskip("numba")
    start = time.perf_counter()
    counts = count_random_steps(arm, "fast", FAST_STEPS, 12, pool, SUITE_CHUNK)
    _report(arm, "fast", counts, time.perf_counter() - start)
    _assert_clean(counts, FAST_STEPS)


def test_a_few_random_steps_on_both_paths() -> None:
    """The harness itself, by default: 40 reference and 200 fast steps on the Panda keep every
    limit; the checks catch a command beyond one (a doubled speed, NaN, a position past the
    upper limit); a step that raises is counted and named, and the run goes on; chunks give
    the same counts wherever they run (two chunks summed = each run alone, added)."""
    robot = sm.models.panda()
    ctrl = sm.Controller(robot)
    counts = run_random_steps(ctrl, robot, 20, 3)
    print(counts.summary())
    _assert_clean(counts, 40)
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

    fast = FastController(robot)
    # Each chunk's counts depend on (seed, chunk, size) alone: run in the other order on
    # another controller, they sum to the run's.
    parts = [fast_chunk(fast, robot, 4, c, 50) for c in (1, 0)]
    run = count_random_steps("panda", "fast", 200, 4, chunk=50)
    assert (run.steps, run.broken(), run.reference, run.priority) == (
        200, (parts[0] + parts[1]).broken(), parts[0].reference + parts[1].reference,
        parts[0].priority + parts[1].priority,
    )  # fmt: skip
    total = parts[0] + parts[1]
    print(total.summary())
    _assert_clean(total, 200)

    class Failing:
        """A controller whose every step raises (as the reference's solver once did)."""

        reference, compiled = fast.reference, fast.compiled
        start_arrays = fast.start_arrays

        def step_arrays(self, *_: object) -> int:
            raise sm.errors.SelfMotionError("no solution")

    broken = fast_chunk(Failing(), robot, 4, 0, 5)
    print(broken.failures[0])
    assert broken.raised == 5 and broken.steps == 5
    assert broken.failures[0] == "seed 4 chunk 0 situation 0 step 1: SelfMotionError: no solution"
