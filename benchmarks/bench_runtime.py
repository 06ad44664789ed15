"""Benchmark of the multi-process runtime (paper Sec. 3, Fig. 4): timing and memory.

Runs the five module processes with the controller at 60 Hz and at 1 kHz on an experiment
that keeps the arm moving (a cycle in the self-motion coordinate p: 1, −1, 0, … every 3 s,
with a small hand motion), and prints for every module: ticks, period error p50 / p99 / max
(histogram upper bounds, 12 % resolution), missed deadlines (overruns + skipped ticks) and
peak resident memory; plus each process's resident memory sampled once a second, to show
whether it stays flat (the recorder streams its rows to disk).

Targets on the project's 2-core machine: at 60 Hz the p99 period error < 2 ms; at 1 kHz
< 0.1 % missed deadlines (the controller); no process above 150 MB resident; memory flat
over a 10-minute run (``--duration 600``).

    python benchmarks/bench_runtime.py                  # 20 s per rate
    python benchmarks/bench_runtime.py --duration 600   # the 10-minute memory run
    python benchmarks/bench_runtime.py --rates 1000 --out runs/bench
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import threading
import time
from pathlib import Path

from selfmotion.experiment_file import ExperimentSpec, parse_experiment
from selfmotion.runtime import RunOutcome, RuntimeOptions, StartedSystem, run_processes

THETA0 = [0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3]
GOAL_PERIOD_S = 3.0
P_CYCLE = (1.0, -1.0, 0.0)
DX_CYCLE = (0.02, -0.02, 0.0)


def experiment(duration_s: float, controller_hz: float) -> ExperimentSpec:
    """The benchmark's experiment: goals every GOAL_PERIOD_S cycling p and the hand's x_4."""
    lines = [
        'name = "bench_runtime"',
        'robot = "rrc_k1207"',
        f"theta0 = {THETA0}",
        f"duration_s = {duration_s}",
        "[rates]",
        f"controller_hz = {controller_hz}",
        "record_hz = 20.0",
    ]
    count = max(1, math.ceil(duration_s / GOAL_PERIOD_S))
    for i in range(count):
        j = i % len(P_CYCLE)
        lines += [
            "[[goals]]",
            f"t = {i * GOAL_PERIOD_S}",
            f"dx = [0.0, 0.0, 0.0, {DX_CYCLE[j]}, 0.0, 0.0]",
            f"p = [{P_CYCLE[j]}]",
        ]
    return parse_experiment("\n".join(lines) + "\n", "bench_runtime")


def _rss_bytes(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


class MemorySampler:
    """Samples every module's resident memory once a second from /proc while the run lasts."""

    def __init__(self) -> None:
        self.samples: dict[str, list[tuple[float, int]]] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self, started: StartedSystem) -> None:
        def run() -> None:
            while not self._stop.wait(1.0):
                now = time.monotonic() - started.t0_s
                for name, pid in started.pids.items():
                    rss = _rss_bytes(pid)
                    if rss is not None:
                        self.samples.setdefault(name, []).append((now, rss))

        self._thread = threading.Thread(target=run, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:8.3f}"


def report(rate_hz: float, outcome: RunOutcome, memory: MemorySampler) -> dict[str, float]:
    """Print one run's table; return the numbers the targets are judged on."""
    print(
        f"\n=== controller at {rate_hz:g} Hz: {outcome.reason} (exit {outcome.exit_code}), "
        f"wall {outcome.wall_time_s:.1f} s"
    )
    print(
        f"{'module':<11}{'rate Hz':>8}{'ticks':>9}{'missed':>8}{'missed %':>10}"
        f"{'p50 ms':>9}{'p99 ms':>9}{'max ms':>9}{'late ms':>9}{'peak MB':>9}"
    )
    for name, r in outcome.modules.items():
        loop = r.loop
        print(
            f"{name:<11}{loop.rate_hz:8.0f}{loop.ticks:9d}{loop.missed:8d}"
            f"{100 * loop.missed_fraction:10.3f}{_ms(loop.period_error_p50_s)}"
            f"{_ms(loop.period_error_p99_s)}{_ms(loop.period_error_max_s)}"
            f"{_ms(loop.max_lateness_s)}{r.peak_rss_bytes / 1e6:9.1f}"
        )
    print(
        "resident memory [MB] sampled each second: first after 1 s, at 10 % of the run, last, max"
    )
    growth = 0.0
    for name, series in memory.samples.items():
        values = [rss for _, rss in series]
        ref = values[min(len(values) - 1, len(values) // 10)]
        growth = max(growth, (values[-1] - ref) / 1e6)
        mb = [v / 1e6 for v in (values[0], ref, values[-1], max(values))]
        print(f"  {name:<11}" + "".join(f"{v:8.1f}" for v in mb))
    ctrl = outcome.modules["controller"].loop
    return {
        "controller_p99_ms": ctrl.period_error_p99_s * 1e3,
        "worst_p99_ms": max(r.loop.period_error_p99_s for r in outcome.modules.values()) * 1e3,
        "controller_missed_pct": 100 * ctrl.missed_fraction,
        "peak_mb": max(r.peak_rss_bytes for r in outcome.modules.values()) / 1e6,
        "growth_mb": growth,
    }


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--duration", type=float, default=20.0, help="run length per rate [s]")
    parser.add_argument(
        "--rates", type=float, nargs="+", default=[60.0, 1000.0], help="controller rates [Hz]"
    )
    parser.add_argument(
        "--realtime",
        type=int,
        default=None,
        metavar="PRIO",
        help="run the modules SCHED_FIFO at this priority (RuntimeOptions.realtime_priority)",
    )
    parser.add_argument("--out", type=Path, default=None, help="keep the recorded files here")
    parser.add_argument(
        "--fast", action="store_true", help="controller on selfmotion.fast.FastController"
    )
    args = parser.parse_args()
    options = RuntimeOptions(realtime_priority=args.realtime, fast_controller=args.fast)
    print(
        f"scheduling: {'SCHED_FIFO ' + str(args.realtime) if args.realtime else 'time sharing'}; "
        f"load average before: {os.getloadavg()[0]:.2f}"
    )
    results: dict[float, dict[str, float]] = {}
    failed = False
    with tempfile.TemporaryDirectory() as tmp:
        root = args.out or Path(tmp)
        for rate in args.rates:
            memory = MemorySampler()
            spec = experiment(args.duration, rate)
            try:
                outcome = run_processes(
                    spec, root / f"controller_{rate:g}hz", options, on_started=memory.start
                )
            finally:
                memory.stop()
            failed |= not outcome.ok
            results[rate] = report(rate, outcome, memory)
    print("\n=== targets")
    for rate, r in results.items():
        if rate <= 60.0:
            verdict = "met" if r["worst_p99_ms"] < 2.0 else "NOT met"
            print(
                f"{rate:g} Hz: controller p99 period error {r['controller_p99_ms']:.3f} ms "
                f"(worst module {r['worst_p99_ms']:.3f} ms), target < 2 ms: {verdict}"
            )
        if rate >= 1000.0:
            verdict = "met" if r["controller_missed_pct"] < 0.1 else "NOT met"
            print(
                f"{rate:g} Hz: controller missed deadlines {r['controller_missed_pct']:.3f} %, "
                f"target < 0.1 %: {verdict}"
            )
        verdict = "met" if r["peak_mb"] < 150 else "NOT met"
        print(
            f"{rate:g} Hz: peak resident {r['peak_mb']:.1f} MB, target < 150 MB: {verdict}; "
            f"growth after warm-up {r['growth_mb']:+.2f} MB"
        )
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
