"""Random single steps per arm (issue 11 §3): commands beyond a speed, acceleration or
position limit and NaN, counted over many random states near the limits and singularities
toward random goals.

    PYTHONPATH=src python benchmarks/bench_random_steps.py                          # 10⁶ fast
    PYTHONPATH=src python benchmarks/bench_random_steps.py --steps 10000 --reference

Prints, per arm, the counts (all must be 0), the steps per second and the share of steps the
fast path handed to the reference (outside its domain, the anchor chain, the manipulability
objective of the pose-first step).  The situations, the harness and the checks are those of
tests/test_random_steps.py.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import selfmotion as sm
from test_random_steps import ARMS, run_fast_random_steps, run_random_steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1_000_000, help="steps per arm")
    parser.add_argument("--reference", action="store_true", help="the reference Controller")
    parser.add_argument("--arms", nargs="*", default=list(ARMS))
    args = parser.parse_args()
    failed = False
    for arm in args.arms:
        robot = getattr(sm.models, arm)()
        start = time.perf_counter()
        if args.reference:
            broken = run_random_steps(sm.Controller(robot), robot, max(1, args.steps // 2), 2026)
            label, fallback = "reference", ""
        else:
            from selfmotion.fast import FastController

            controller = FastController(robot)
            start = time.perf_counter()
            broken = run_fast_random_steps(controller, robot, max(1, args.steps // 2), 2026)
            label = "fast"
            fallback = (
                f", {100 * broken.pop('reference') / broken['steps']:.2f} % on the reference, "
                f"{100 * broken.pop('priority fallback') / broken['steps']:.2f} % for a "
                "pose-first rule"
            )
        elapsed = time.perf_counter() - start
        steps = broken.pop("steps")
        failed |= any(broken.values())
        print(
            f"{arm:10s} {label:9s} {steps:8d} steps: NaN {broken['NaN']}, beyond speed "
            f"{broken['speed']}, beyond acceleration {broken['acceleration']}, beyond position "
            f"{broken['position']}  ({steps / elapsed:8.0f} steps/s{fallback})",
            flush=True,
        )
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
