"""Benchmark: the wall time a user waits for ``selfmotion experiment 3`` and ``selfmotion
experiment all`` (with figures), next to the figures before issue 15.

Run ``python benchmarks/bench_experiments.py [--repeats 3] [--gif] [--base /path/to/old/src]``.

Each command runs in a fresh interpreter (``python -m selfmotion.cli ...``), as a user runs it,
so the times include Python's start-up and the imports; the median and the spread over
``repeats`` runs are printed.  ``--gif`` also times ``experiment 3 --gif`` (on the base: plain
``experiment 3``, which drew the GIF anyway).  ``--base SRC`` times the same commands on
another checkout's ``src`` (e.g. the code before this change) in the same session, so both sets
see the same machine load.

Figures before issue 15 (on the 2-core development machine; the GIF was always drawn for
experiment 3): ``experiment 3`` 21–42 s under load (issue 15's figure; the GIF 31 s of it) and
7.0 s idle; ``experiment all`` 12.2 s idle.  Targets: ≤ 5 s and ≤ 15 s on an idle 2-core machine.
Timings on a shared machine are noisy: read the spread, and the load average printed with them.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

BEFORE = {
    "experiment 3": "21–42 s under load (issue 15), 7.0 s idle (GIF included)",
    "experiment 3 --gif": "the GIF alone 31 s under load, 4.8 s idle",
    "experiment all": "12.2 s idle (GIF included)",
}


def wall_time(src: Path, args: list[str]) -> float:
    """Seconds for ``python -m selfmotion.cli ARGS --out <fresh folder>`` with ``src`` first on
    the path."""
    env = {**os.environ, "PYTHONPATH": str(src)}
    with tempfile.TemporaryDirectory() as out:
        started = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "selfmotion.cli", *args, "--out", out],
            env=env,
            check=True,
            stdout=subprocess.DEVNULL,
        )
        return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--gif", action="store_true", help="also time experiment 3 --gif")
    parser.add_argument("--base", type=Path, help="another checkout's src to time as well")
    args = parser.parse_args()
    commands = [["experiment", "3"], ["experiment", "all"]]
    if args.gif:
        commands.insert(1, ["experiment", "3", "--gif"])
    sources = [("this checkout", SRC)] + ([("base", args.base)] if args.base else [])
    print(f"load average before: {os.getloadavg()[0]:.2f} (1 min), {os.cpu_count()} CPUs")
    for label, src in sources:
        for command in commands:
            name = " ".join(command)
            base_args = (
                command if label == "this checkout" else [c for c in command if c != "--gif"]
            )
            times = [wall_time(src, base_args) for _ in range(args.repeats)]
            spread = f"{min(times):.2f}–{max(times):.2f}"
            before = BEFORE.get(name, "")
            print(
                f"{label:>14}: selfmotion {name:<20} median {statistics.median(times):5.2f} s "
                f"(range {spread} s over {len(times)})   before issue 15: {before}"
            )
    print(f"load average after: {os.getloadavg()[0]:.2f} (1 min)")


if __name__ == "__main__":
    main()
