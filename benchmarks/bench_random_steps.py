"""Random single steps per arm (issue 11 §3): commands beyond a speed, acceleration or
position limit, NaN commands and steps that raised, counted over many random states near the
limits and singularities toward random goals.

    PYTHONPATH=src python benchmarks/bench_random_steps.py                       # 10⁶ fast
    PYTHONPATH=src python benchmarks/bench_random_steps.py --steps 10000 --reference
    PYTHONPATH=src python benchmarks/bench_random_steps.py --arms rrc_k1207 --workers 2
    PYTHONPATH=src python benchmarks/bench_random_steps.py --steps 20000 --reasons

Prints, per arm, the counts (all must be 0; the names of the steps that raised, with their
seed, chunk and situation), the steps per second and the share of steps the fast path handed
to the reference (outside its domain, the anchor chain; of them, the pose-first stage's
hand-overs; with ``--reasons`` why, step by step: tests/_random_steps_reasons.py).  Exits 1
if any count is not 0.  The situations, the harness and the checks are
those of tests/test_random_steps.py (tests/_random_steps_harness.py); ``--workers`` shares
the chunks out over that many processes (the counts do not depend on it).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from _random_steps_harness import ARMS, count_random_steps, pool_workers, step_pool

#: The seed of the benchmark's runs (the suite's are 11 and 12).
SEED = 2026


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1_000_000, help="steps per arm")
    parser.add_argument("--reference", action="store_true", help="the reference Controller")
    parser.add_argument("--arms", nargs="*", default=list(ARMS), choices=ARMS)
    parser.add_argument(
        "--workers", type=int, default=pool_workers(), help="worker processes (0: this one)"
    )
    parser.add_argument(
        "--reasons", action="store_true", help="why the fast path's reference steps ran"
    )
    args = parser.parse_args()
    path = "reference" if args.reference else "fast"
    print(
        f"{path} path, {args.steps} steps per arm, seed {SEED}, {args.workers} workers, "
        f"load {os.getloadavg()[0]:.2f}",
        flush=True,
    )
    failed = False
    with step_pool(args.workers) as pool:
        for arm in args.arms:
            start = time.perf_counter()
            counts = count_random_steps(arm, path, args.steps, SEED, pool, reasons=args.reasons)
            elapsed = time.perf_counter() - start
            failed |= not counts.clean or counts.steps != 2 * max(1, args.steps // 2)
            print(
                f"{arm:10s} {path:9s} {counts.summary()}  ({counts.steps / elapsed:.0f} "
                f"steps/s, {elapsed:.0f} s wall, {counts.seconds:.0f} s in the chunks)",
                flush=True,
            )
            for failure in counts.failures:
                print("  raised:", failure, flush=True)
            for reason, steps in counts.reasons:
                print(f"  {reason:46s} {steps:8d} steps {100 * steps / counts.steps:7.2f} %")
            failed |= any(reason == "unexplained" for reason, _ in counts.reasons)
    print("FAILED: a count is not 0" if failed else "all counts 0", flush=True)
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
