"""Benchmark: what the fast path costs a user before and around the first call — each figure
next to the one measured before lazy compilation (issue 15 §2).

Run ``python benchmarks/bench_startup.py [--skip-cold] [--calls 3000]``.  Printed:

* cold compile: a child process on an empty ``NUMBA_CACHE_DIR`` that builds a
  ``FastController`` (the step group only), one that makes a batched call (the batched group
  only), and one that runs ``selfmotion.fast.warm_up()`` (every group); wall and CPU seconds
  (CPU time is the figure an idle machine's wall time would show: compilation is one thread);
* cache load: the same children again on the now filled cache;
* the controller process's resident memory (VmRSS of a process that builds a
  ``FastController`` and steps it 200 times);
* the first single-configuration ``fk`` in a fresh process (numba import + kernel load);
* in this process: ``fast.jacobians_and_null_vectors`` on N = 10 (serial below
  ``SERIAL_BELOW``) and N = 1000 on 1 and 2 threads, and one ``fk_and_jacobian`` / ``fk`` /
  ``jacobian`` on the compiled kernel and on the NumPy reference.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import selfmotion as sm

# Measured before this change (issue 15 §2), on an idle 2-core machine.
BEFORE = {
    "cold": "36–40 s (every kernel)",
    "cache": "0.5 s",
    "n10": "≈ 4 ms",
    "fkj": "≈ 60 µs",
    "rss": "176 MB",
}

_CHILD = r"""
import json, resource, sys, time, warnings
warnings.simplefilter("ignore")
start = time.perf_counter()
import numpy as np
import selfmotion as sm
from selfmotion import fast
what = sys.argv[1]
t0 = time.perf_counter()
robot = sm.models.panda()
theta = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
if what == "controller":
    ctrl = fast.FastController(robot)
    ready = time.perf_counter()
    state = ctrl.start(theta)
    goal = sm.ArmGoal(pose=robot.fk(theta + 0.3), p=[0.0])
    for _ in range(200):
        command, state, info = ctrl.step(state, goal, theta, 1e-3)
elif what == "batched":
    ten = robot.random_configurations(10, np.random.default_rng(0))
    fast.jacobians_and_null_vectors(robot, ten)
    ready = time.perf_counter()
elif what == "warm_up":
    fast.warm_up()
    ready = time.perf_counter()
elif what == "fk":
    robot.fk(theta)
    ready = time.perf_counter()
usage = resource.getrusage(resource.RUSAGE_SELF)
rss = [int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmRSS")]
print(json.dumps({"seconds": ready - t0, "cpu": usage.ru_utime + usage.ru_stime,
                  "rss_mb": rss[0] / 1024, "import": t0 - start}))
"""


def child(what: str, cache_dir: str) -> dict[str, float]:
    """Run one child measurement on ``cache_dir``; its JSON report."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    done = subprocess.run(
        [sys.executable, "-c", _CHILD, what], env=env, capture_output=True, text=True, check=True
    )
    report: dict[str, float] = json.loads(done.stdout.strip().splitlines()[-1])
    return report


def median_us(call: Callable[[], Any], calls: int, blocks: int = 15) -> float:
    """Median over ``blocks`` of the mean time of back-to-back calls [µs]."""
    per_block = max(1, calls // blocks)
    for _ in range(min(per_block, 50)):
        call()
    times = []
    for _ in range(blocks):
        start = time.perf_counter()
        for _ in range(per_block):
            call()
        times.append((time.perf_counter() - start) / per_block)
    return statistics.median(times) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-cold", action="store_true", help="skip the cold compiles")
    parser.add_argument("--calls", type=int, default=3000, help="calls timed per in-process row")
    args = parser.parse_args()
    from selfmotion import fast
    from selfmotion.fast import batched

    load = os.getloadavg()[0]
    print(f"load average {load:.1f} on {os.cpu_count()} cores (wall times scale with it)")
    print(f"{'what':<58} {'now':>24}   before")
    if not args.skip_cold:
        for what, label in (
            ("controller", "FastController process (step group)"),
            ("batched", "batched process (batched group)"),
            ("warm_up", "warm_up() (every group + fk kernel)"),
        ):
            with tempfile.TemporaryDirectory() as cache:
                cold = child(what, cache)
                warm = child(what, cache)
            print(
                f"{'cold compile: ' + label:<58} "
                f"{cold['seconds']:>6.1f} s wall {cold['cpu']:>5.1f} s cpu   {BEFORE['cold']}"
            )
            print(
                f"{'cache load:   ' + label:<58} "
                f"{warm['seconds']:>6.2f} s wall {warm['cpu']:>5.1f} s cpu   {BEFORE['cache']}"
            )
            if what == "controller":
                print(
                    f"{'controller process RSS (built + 200 steps, cached)':<58} "
                    f"{warm['rss_mb']:>15.0f} MB        {BEFORE['rss']}"
                )
    with tempfile.TemporaryDirectory() as cache:
        cold_fk = child("fk", cache)
        warm_fk = child("fk", cache)
    print(
        f"{'first fk in a process: cold cache / cached':<58} "
        f"{cold_fk['seconds']:>7.2f} s / {warm_fk['seconds']:.2f} s   (numpy: none)"
    )

    fast.warm_up()
    robot = sm.models.panda()
    rng = np.random.default_rng(0)
    ten = robot.random_configurations(10, rng)
    thousand = robot.random_configurations(1000, rng)
    n10 = median_us(lambda: fast.jacobians_and_null_vectors(robot, ten), args.calls)
    label = f"jacobians_and_null_vectors N = 10 (serial below {batched.SERIAL_BELOW})"
    print(f"{label:<58} {n10:>18.1f} µs   {BEFORE['n10']}")
    for threads in (1, 2):
        t = median_us(
            lambda t=threads: fast.jacobians_and_null_vectors(robot, thousand, threads=t), 45
        )
        print(f"{f'jacobians_and_null_vectors N = 1000, {threads} thread(s)':<58} {t:>18.1f} µs")
    theta = ten[0]
    rows: tuple[tuple[str, Callable[[], Any]], ...] = (
        ("fk_and_jacobian, one configuration, compiled", lambda: robot.fk_and_jacobian(theta)),
        ("fk, one configuration, compiled", lambda: robot.fk(theta)),
        ("jacobian, one configuration, compiled", lambda: robot.jacobian(theta)),
        (
            "fk_and_jacobian, one configuration, numpy",
            lambda: robot.fk_and_jacobian(theta, "numpy"),
        ),
    )
    for label, call in rows:
        before = BEFORE["fkj"] if "compiled" in label else ""
        print(f"{label:<58} {median_us(call, args.calls):>18.2f} µs   {before}")


if __name__ == "__main__":
    main()
