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

Timing depends on what else the machine runs, so ``--repeat N`` runs each rate N times and
prints the spread (min / median / max) of the controller's missed deadlines and p99 period
error; the load average before each run is printed with it.  ``--realtime PRIO`` runs the
modules SCHED_FIFO with priorities by rate from PRIO up (the fastest loop highest).
``--seqlock`` also measures how fast one process can rewrite a record while two read it (the
rate the seqlock stress test used to assert).

``--transports shared_memory zenoh`` (the default: both, when the ``zenoh`` extra is
installed) runs every rate on each transport in the same invocation and prints, per
transport, the **record latency** — one-way time of a 7-joint command record between two
processes, half the round trip of a ping answered by an echo process polling every 0.1 ms
(p50 / p99 over ``--latency-samples`` pings, both through the runtime's Transport/Endpoint
interface) — and the loop figures above, then the ratios zenoh / shared memory.  Zenoh runs on
loopback in peer mode (no router).

    python benchmarks/bench_runtime.py                  # 20 s per rate
    python benchmarks/bench_runtime.py --duration 600   # the 10-minute memory run
    python benchmarks/bench_runtime.py --rates 1000 --fast --duration 15 --repeat 3 --realtime 10
    python benchmarks/bench_runtime.py --rates 1000 --out runs/bench
    python benchmarks/bench_runtime.py --duration 10 --transports shared_memory zenoh
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import multiprocessing as mp
import os
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from selfmotion.experiment_file import ExperimentSpec, parse_experiment
from selfmotion.runtime import RunOutcome, RuntimeOptions, StartedSystem, run_processes
from selfmotion.runtime.launcher import make_transport
from selfmotion.runtime.layout import LAUNCHER, RecordLayout, command_dtype
from selfmotion.runtime.options import module_priorities
from selfmotion.runtime.seqlock import SeqlockRecord
from selfmotion.runtime.transport import Endpoint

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


SEQLOCK = RecordLayout("joint_command", command_dtype(512), "controller")


def _seqlock_reader(name: str, stop: Any) -> None:
    rec = SeqlockRecord.attach(name, SEQLOCK)
    out = SEQLOCK.empty()
    while not stop.is_set():
        rec.try_read(out, max_attempts=1)
    rec.close()


def _seqlock_writer(name: str, duration_s: float, results: Any) -> None:
    rec = SeqlockRecord.attach(name, SEQLOCK, writer="controller")
    buf = SEQLOCK.empty()
    writes = 0
    start = time.monotonic()
    while time.monotonic() - start < duration_s:
        writes += 1
        buf["count"] = writes
        buf["values"] = np.full(512, float(writes))
        rec.write(buf)
    results.put(writes / (time.monotonic() - start))
    rec.close()


def seqlock_rate(duration_s: float = 2.0) -> float:
    """Writes per second of a 4 KB record by one process while two others read it."""
    ctx = mp.get_context("spawn")
    rec = SeqlockRecord.create(f"smrt_bench_{os.getpid()}", SEQLOCK, writer="controller")
    try:
        stop = ctx.Event()
        results = ctx.Queue()
        readers = [ctx.Process(target=_seqlock_reader, args=(rec.name, stop)) for _ in range(2)]
        for r in readers:
            r.start()
        writer = ctx.Process(target=_seqlock_writer, args=(rec.name, duration_s, results))
        writer.start()
        rate = float(results.get(timeout=120))
        writer.join()
        stop.set()
        for r in readers:
            r.join()
    finally:
        rec.close()
        rec.unlink()
    return rate


PING = RecordLayout("ping", command_dtype(7), LAUNCHER)
PONG = RecordLayout("pong", command_dtype(7), "echo")
LATENCY_LAYOUTS = {"ping": PING, "pong": PONG}
_POLL_S = 1e-4


def _echo(endpoint: Endpoint, count: int) -> None:
    """Answer every ping (a new ``count``) with a pong of the same count, polling."""
    records = endpoint.open("echo", LATENCY_LAYOUTS)
    try:
        ping, pong = records["ping"], records["pong"]
        records.wait_connected(60.0)
        buf = PONG.empty()
        seen = 0
        got = PING.empty()
        deadline = time.monotonic() + 300.0
        while seen < count and time.monotonic() < deadline:
            if ping.try_read(got) is not None and int(got["count"]) != seen:
                seen = int(got["count"])
                buf["count"] = seen
                pong.write(buf)
            time.sleep(_POLL_S)
    finally:
        records.close()


def record_latency_ms(transport_name: str, samples: int) -> tuple[float, float]:
    """(p50, p99) one-way record latency [ms] on ``transport_name`` (module docstring)."""
    options = RuntimeOptions(transport=transport_name)  # type: ignore[arg-type]
    transport = make_transport(options, f"smrt_lat_{os.getpid()}")
    records = transport.open(LATENCY_LAYOUTS)
    ctx = mp.get_context("spawn")
    echo = ctx.Process(target=_echo, args=(transport.endpoint(), samples))
    echo.start()
    try:
        ping, pong = records["ping"], records["pong"]
        records.wait_connected(60.0)
        buf = PING.empty()
        got = PONG.empty()
        while int(pong.version) == 0 and echo.is_alive():  # the echo's first answer
            buf["count"] = 1
            ping.write(buf)
            time.sleep(0.01)
        half_trips = []
        for k in range(2, samples + 1):
            buf["count"] = k
            start = time.monotonic()
            ping.write(buf)
            while not (pong.try_read(got) is not None and int(got["count"]) == k):
                if time.monotonic() - start > 5.0:
                    raise RuntimeError(f"{transport_name}: no answer to ping {k} in 5 s")
                time.sleep(_POLL_S)
            half_trips.append((time.monotonic() - start) / 2)
            time.sleep(0.002)
        echo.join(30)
    finally:
        if echo.is_alive():
            echo.terminate()
        records.close()
        transport.release()
    ms = np.array(half_trips) * 1e3
    return float(np.percentile(ms, 50)), float(np.percentile(ms, 99))


def _spread(values: list[float]) -> str:
    return f"min {min(values):.3f}  median {statistics.median(values):.3f}  max {max(values):.3f}"


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--duration", type=float, default=20.0, help="run length per rate [s]")
    parser.add_argument(
        "--rates", type=float, nargs="+", default=[60.0, 1000.0], help="controller rates [Hz]"
    )
    parser.add_argument("--repeat", type=int, default=1, help="runs per rate (for the spread)")
    parser.add_argument(
        "--realtime",
        type=int,
        default=None,
        metavar="PRIO",
        help="run the modules SCHED_FIFO from this priority up, by rate "
        "(RuntimeOptions.realtime_priority)",
    )
    parser.add_argument(
        "--spin-us",
        type=float,
        default=RuntimeOptions().controller_spin_s * 1e6,
        help="the controller's wake-up spin [µs] (RuntimeOptions.controller_spin_s)",
    )
    parser.add_argument("--out", type=Path, default=None, help="keep the recorded files here")
    parser.add_argument(
        "--fast", action="store_true", help="controller on selfmotion.fast.FastController"
    )
    parser.add_argument(
        "--seqlock", action="store_true", help="also measure the seqlock's write rate"
    )
    try:
        import zenoh  # noqa: F401

        default_transports = ["shared_memory", "zenoh"]
    except ImportError:
        default_transports = ["shared_memory"]
    parser.add_argument(
        "--transports",
        nargs="+",
        choices=["shared_memory", "zenoh"],
        default=default_transports,
        help="transports to run each rate on (default: both if zenoh is installed)",
    )
    parser.add_argument(
        "--latency-samples", type=int, default=2000, help="pings per record-latency measurement"
    )
    args = parser.parse_args()
    base = RuntimeOptions(
        realtime_priority=args.realtime,
        fast_controller=args.fast,
        controller_spin_s=args.spin_us * 1e-6,
        startup_timeout_s=600.0,
    )
    print(
        f"scheduling: {f'SCHED_FIFO from {args.realtime}' if args.realtime else 'time sharing'}"
        f"; controller spin {args.spin_us:g} µs; {os.cpu_count()} CPUs"
    )
    if args.seqlock:
        print(f"seqlock: {seqlock_rate():,.0f} writes/s of a 4 KB record with two readers")
    latency: dict[str, tuple[float, float]] = {}
    for name in args.transports:
        load = os.getloadavg()[0]
        latency[name] = record_latency_ms(name, args.latency_samples)
        p50, p99 = latency[name]
        print(
            f"record latency, {name}: p50 {p50:.3f} ms, p99 {p99:.3f} ms "
            f"({args.latency_samples} pings; load average before {load:.2f})"
        )
    results: dict[tuple[str, float], list[dict[str, float]]] = {}
    failed = False
    with tempfile.TemporaryDirectory() as tmp:
        root = args.out or Path(tmp)
        for rate in args.rates:
            spec = experiment(args.duration, rate)
            priorities = module_priorities(spec, base)
            if priorities:
                print(f"priorities by rate: {priorities}")
            for run in range(args.repeat):
                # The transports alternate within each repeat, so both see the same load.
                for name in args.transports:
                    options = dataclasses.replace(base, transport=name)
                    memory = MemorySampler()
                    load = os.getloadavg()[0]
                    try:
                        outcome = run_processes(
                            spec,
                            root / f"{name}_controller_{rate:g}hz_{run}",
                            options,
                            on_started=memory.start,
                        )
                    finally:
                        memory.stop()
                    failed |= not outcome.ok
                    print(
                        f"\n[{name}] run {run + 1}/{args.repeat}, load average before: {load:.2f}"
                    )
                    results.setdefault((name, rate), []).append(report(rate, outcome, memory))
    print("\n=== targets")
    for (name, rate), runs in results.items():
        print(f"--- {name}")
        missed = [r["controller_missed_pct"] for r in runs]
        p99 = [r["controller_p99_ms"] for r in runs]
        worst = max(r["worst_p99_ms"] for r in runs)
        peak = max(r["peak_mb"] for r in runs)
        print(f"{rate:g} Hz, {len(runs)} run(s): controller missed deadlines [%] {_spread(missed)}")
        print(f"{rate:g} Hz, {len(runs)} run(s): controller p99 period error [ms] {_spread(p99)}")
        if rate <= 60.0:
            verdict = "met" if worst < 2.0 else "NOT met"
            print(
                f"{rate:g} Hz: worst module p99 period error {worst:.3f} ms, "
                f"target < 2 ms: {verdict}"
            )
        if rate >= 1000.0:
            verdict = "met" if max(missed) < 0.1 else "NOT met"
            print(
                f"{rate:g} Hz: controller missed deadlines, target < 0.1 %: {verdict} (worst run)"
            )
        verdict = "met" if peak < 150 else "NOT met"
        growth = max(r["growth_mb"] for r in runs)
        print(
            f"{rate:g} Hz: peak resident {peak:.1f} MB, target < 150 MB: {verdict}; "
            f"growth after warm-up {growth:+.2f} MB"
        )
    if "shared_memory" in latency and "zenoh" in latency:
        print("\n=== zenoh / shared memory (same invocation)")
        (s50, s99), (z50, z99) = latency["shared_memory"], latency["zenoh"]
        print(
            f"record latency: p50 {z50:.3f} / {s50:.3f} ms = {z50 / s50:.1f}x, "
            f"p99 {z99:.3f} / {s99:.3f} ms = {z99 / s99:.1f}x"
        )
        for rate in args.rates:
            shm, zen = results[("shared_memory", rate)], results[("zenoh", rate)]
            for key, label in (
                ("controller_p99_ms", "controller p99 period error [ms]"),
                ("worst_p99_ms", "worst module p99 period error [ms]"),
                ("controller_missed_pct", "controller missed deadlines [%]"),
                ("peak_mb", "peak resident [MB]"),
            ):
                a = statistics.median(r[key] for r in zen)
                b = statistics.median(r[key] for r in shm)
                ratio = f"{a / b:.2f}x" if b > 0 else ("1.00x" if a == 0 else "inf")
                print(f"{rate:g} Hz {label}: zenoh {a:.3f} / shared memory {b:.3f} = {ratio}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
