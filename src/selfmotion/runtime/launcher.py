"""Start the module processes of an experiment, supervise them, stop them, clean up.

:func:`run_processes` is what ``selfmotion run EXPERIMENT.toml --out DIR --processes`` calls:

1. create every shared-memory record of the run (:func:`~.layout.system_layouts`), named
   ``smrt_<launcher pid>_<random token>_<record>`` so that concurrent runs never collide;
2. start one process per module (``spawn`` by default; BLAS/OpenMP threads pinned to 1 in the
   children; SIGINT blocked while starting so that a Ctrl-C cannot hit a half-started child);
3. wait until every module is ready, publish t₀ (experiment time 0) a little later;
4. supervise: the run ends when every module has finished its last tick (experiment time
   ``duration_s``); a module that dies or exits early fails the run — the others keep running
   for ``failure_grace_s`` (the relay's watchdog stops the arm, the recorder records it), then
   everything is stopped; SIGINT or SIGTERM stops everything at once;
5. stop: set the stop flag, wait ``stop_timeout_s``, then SIGTERM, then SIGKILL stragglers;
6. in a ``finally`` block, read every module's final state and unlink every segment — also
   after a crash of a module or of the supervision itself.  The SIGINT/SIGTERM handlers only
   set a flag, so a signal leads to step 5 and 6 instead of killing the launcher mid-run.

Exit codes (:attr:`RunOutcome.exit_code`): 0 success, 1 a module failed
(:attr:`RunOutcome.failed_module` names it), 128 + signal number when interrupted.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import multiprocessing as mp
import multiprocessing.connection
import os
import secrets
import signal
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from multiprocessing.context import ForkServerContext, SpawnContext
from multiprocessing.process import BaseProcess
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidInputError
from ..experiment_file import ExperimentSpec
from .layout import (
    CONTROL,
    LAUNCHER,
    MODULE_EXTRAS,
    MODULES,
    PHASE_FAILED,
    PHASE_FINISHED,
    PHASE_NAMES,
    PHASE_READY,
    field_text,
    status_record,
    system_layouts,
)
from .loops import LoopReport
from .modules import JOINTS_FILE, SAMPLES_FILE, module_main
from .options import ModuleConfig, RuntimeOptions
from .seqlock import RecordReader, SeqlockRecord

EXIT_OK = 0
EXIT_MODULE_FAILED = 1

#: Environment of every module process: one BLAS / OpenMP thread each.
CHILD_ENVIRONMENT = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1",
}

_POLL_S = 0.02


@dataclass(frozen=True)
class ModuleReport:
    """A module's final state: its process ``pid`` and ``exit_code`` (negative: killed by that
    signal; None: never started), ``phase``, loop statistics, memory [bytes], error text, and
    its module-specific counters (``extras``, see :data:`~.layout.MODULE_EXTRAS`)."""

    name: str
    pid: int
    exit_code: int | None
    phase: str
    loop: LoopReport
    rss_bytes: int
    peak_rss_bytes: int
    error: str
    extras: Mapping[str, float]


@dataclass(frozen=True)
class RunOutcome:
    """What :func:`run_processes` returns.

    ``exit_code`` (0 / 1 / 128 + signal), the ``failed_module`` (None if none) and a
    human-readable ``reason``; per-module :class:`ModuleReport`; the files the recorder wrote;
    the shared-memory ``segments`` used (all unlinked by now); t₀ on ``time.monotonic``
    (NaN if the run never started) and the launcher's wall time [s].
    """

    exit_code: int
    failed_module: str | None
    reason: str
    modules: Mapping[str, ModuleReport]
    out_dir: Path
    samples_path: Path
    joints_path: Path
    segments: tuple[str, ...]
    t0_s: float
    wall_time_s: float

    @property
    def ok(self) -> bool:
        """True if the run completed and every module finished."""
        return self.exit_code == EXIT_OK

    def to_json_dict(self) -> dict[str, Any]:
        """The outcome as JSON-ready data (paths as strings; each module's loop report with its
        ``missed`` count), e.g. for a run's ``run.json``."""
        data = dataclasses.asdict(self)
        for key in ("out_dir", "samples_path", "joints_path"):
            data[key] = str(data[key])
        data["segments"] = list(self.segments)
        for name, report in self.modules.items():
            data["modules"][name]["extras"] = dict(report.extras)
            data["modules"][name]["loop"]["missed"] = report.loop.missed
        return data


@dataclass(frozen=True)
class StartedSystem:
    """Handed to ``on_started`` once t₀ is published: module ``pids``, ``t0_s`` (on
    ``time.monotonic``; experiment time is ``time.monotonic() − t0_s``) and the segments."""

    pids: Mapping[str, int]
    t0_s: float
    segments: tuple[str, ...]


class _SignalGuard:
    """SIGINT/SIGTERM handlers that record the signal (main thread only), restored after."""

    def __init__(self) -> None:
        self.signum = 0
        self._old: dict[int, signal._HANDLER] = {}

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if not self.signum:
            self.signum = signum

    def install(self) -> None:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)

    def restore(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()


@contextlib.contextmanager
def _child_start_conditions() -> Iterator[None]:
    """While starting children: their environment (:data:`CHILD_ENVIRONMENT`) and SIGINT blocked
    (inherited by the children, which ignore it before unblocking)."""
    saved = {key: os.environ.get(key) for key in CHILD_ENVIRONMENT}
    os.environ.update(CHILD_ENVIRONMENT)
    masked = hasattr(signal, "pthread_sigmask")
    old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT}) if masked else set()
    try:
        yield
    finally:
        if masked:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def _exit_description(exit_code: int | None, error: str) -> str:
    if exit_code is None:
        return "did not exit"
    if exit_code < 0:
        try:
            name = signal.Signals(-exit_code).name
        except ValueError:
            name = f"signal {-exit_code}"
        return f"was killed by {name}"
    if exit_code > 0:
        return f"exited with code {exit_code}" + (f": {error}" if error else "")
    return "exited before the end of the experiment"


class _Run:
    """The state of one :func:`run_processes` call (kept together for the finally block)."""

    def __init__(self, spec: ExperimentSpec, out_dir: Path, options: RuntimeOptions) -> None:
        self.spec = spec
        self.out_dir = out_dir
        self.options = options
        robot = spec.robot
        self.layouts = system_layouts(robot.n, robot.m, max(robot.n - robot.m, 0))
        self.prefix = f"smrt_{os.getpid()}_{secrets.token_hex(4)}"
        self.records: dict[str, SeqlockRecord] = {}
        self.procs: dict[str, BaseProcess] = {}
        self.status: dict[str, RecordReader] = {}
        self.guard = _SignalGuard()
        self.failed: str | None = None
        self.reason = ""
        self.t0 = math.nan
        self.control_buf = self.layouts[CONTROL].empty()

    # -- set-up -------------------------------------------------------------------------------
    def create_records(self) -> None:
        for name, layout in self.layouts.items():
            writer = LAUNCHER if layout.writer == LAUNCHER else None
            self.records[name] = SeqlockRecord.create(
                f"{self.prefix}_{name}", layout, writer=writer
            )
        self.control_buf["duration_s"] = self.spec.duration_s
        self.records[CONTROL].write(self.control_buf)
        for module in MODULES:
            self.status[module] = RecordReader(self.records[status_record(module)])

    def start_processes(self) -> None:
        ctx: SpawnContext | ForkServerContext = (
            mp.get_context("spawn")
            if self.options.start_method == "spawn"
            else mp.get_context("forkserver")
        )
        segments = {name: rec.name for name, rec in self.records.items()}
        with _child_start_conditions():
            for module in MODULES:
                config = ModuleConfig(
                    module, self.spec, self.options, segments, str(self.out_dir), os.getpid()
                )
                proc = ctx.Process(
                    target=module_main, args=(config,), name=f"selfmotion-{module}", daemon=True
                )
                proc.start()
                self.procs[module] = proc
                if self.guard.signum:
                    return

    # -- supervision --------------------------------------------------------------------------
    def phase(self, module: str) -> int:
        reader = self.status[module]
        reader.refresh()
        return int(reader.value["phase"])

    def _fail(self, module: str, why: str) -> None:
        if self.failed is None:
            self.failed = module
            self.reason = f"{module} {why}"

    def _check_exits(self, finished_ok: bool) -> None:
        """Record the first module that exited abnormally (or early, unless ``finished_ok``)."""
        for module, proc in self.procs.items():
            code = proc.exitcode
            if code is None:
                continue
            phase = self.phase(module)
            if code != 0 or phase == PHASE_FAILED:
                error = field_text(self.status[module].value, "error")
                self._fail(module, _exit_description(code, error))
            elif phase != PHASE_FINISHED and not finished_ok:
                self._fail(
                    module, f"{_exit_description(code, '')} (phase {PHASE_NAMES.get(phase, phase)})"
                )

    def _wait(self, timeout_s: float) -> None:
        alive = [p.sentinel for p in self.procs.values() if p.exitcode is None]
        if alive:
            multiprocessing.connection.wait(alive, timeout=max(timeout_s, 0.0))
        else:
            time.sleep(max(timeout_s, 0.0))

    def wait_ready(self) -> bool:
        deadline = time.monotonic() + self.options.startup_timeout_s
        while True:
            if self.guard.signum:
                return False
            self._check_exits(finished_ok=False)
            if self.failed is not None:
                return False
            phases = {m: self.phase(m) for m in MODULES}
            broken = [m for m, phase in phases.items() if phase == PHASE_FAILED]
            if broken:
                error = field_text(self.status[broken[0]].value, "error")
                self._fail(broken[0], f"failed while starting: {error}")
                return False
            waiting = [m for m, phase in phases.items() if phase != PHASE_READY]
            if not waiting:
                return True
            if time.monotonic() > deadline:
                self._fail(waiting[0], f"was not ready within {self.options.startup_timeout_s} s")
                return False
            self._wait(_POLL_S)

    def go(self) -> None:
        self.t0 = time.monotonic() + self.options.start_lead_s
        self.control_buf["t0_s"] = self.t0
        self.records[CONTROL].write(self.control_buf)

    def supervise(self) -> None:
        end = self.t0 + self.spec.duration_s + self.options.stop_timeout_s
        failed_at = math.inf
        while True:
            if self.guard.signum:
                return
            now = time.monotonic()
            if self.failed is None:
                self._check_exits(finished_ok=False)
                if self.failed is not None:
                    failed_at = now
            if now - failed_at >= self.options.failure_grace_s:
                return
            if all(p.exitcode is not None for p in self.procs.values()):
                return
            if now > end and self.failed is None:
                late = [m for m, p in self.procs.items() if p.exitcode is None]
                self._fail(
                    late[0],
                    f"did not finish within {self.options.stop_timeout_s} s of the end",
                )
                return
            self._wait(min(_POLL_S, failed_at + self.options.failure_grace_s - now))

    # -- tear-down ----------------------------------------------------------------------------
    def stop(self) -> None:
        control = self.records.get(CONTROL)
        if control is not None:
            self.control_buf["stop"] = 1
            control.write(self.control_buf)
        deadline = time.monotonic() + self.options.stop_timeout_s
        for proc in self.procs.values():
            proc.join(max(deadline - time.monotonic(), 0.0))
        for proc in self.procs.values():
            if proc.exitcode is None:
                proc.terminate()
        for proc in self.procs.values():
            proc.join(1.0)
            if proc.exitcode is None:
                proc.kill()
                proc.join(1.0)

    def reports(self) -> dict[str, ModuleReport]:
        out = {}
        for module in MODULES:
            reader = self.status.get(module)
            state: NDArray[np.void]
            if reader is None:
                state = self.layouts[status_record(module)].empty()
            else:
                reader.refresh()
                state = reader.value
            proc = self.procs.get(module)
            phase = int(state["phase"])
            out[module] = ModuleReport(
                name=module,
                pid=(proc.pid or 0) if proc is not None else 0,
                exit_code=proc.exitcode if proc is not None else None,
                phase=PHASE_NAMES.get(phase, str(phase)),
                loop=LoopReport.from_state(state),
                rss_bytes=int(state["rss_bytes"]),
                peak_rss_bytes=int(state["peak_rss_bytes"]),
                error=field_text(state, "error"),
                extras={name: float(state[name]) for name, _ in MODULE_EXTRAS[module]},
            )
        return out

    def release(self) -> None:
        """Unlink every segment (closing this process's mapping first, if it can)."""
        for rec in self.records.values():
            with contextlib.suppress(BufferError):
                rec.close()
            rec.unlink()


def run_processes(
    spec: ExperimentSpec,
    out_dir: str | Path,
    options: RuntimeOptions | None = None,
    on_started: Callable[[StartedSystem], None] | None = None,
) -> RunOutcome:
    """Run ``spec`` as the multi-process system (module docstring) and write ``out_dir``.

    ``out_dir`` gets ``samples.csv`` (the layout of :func:`selfmotion.recording.sample_columns`,
    as the lock-step runner writes) and ``joints.csv`` (:func:`~.modules.joint_columns`).
    ``on_started`` is called once with the :class:`StartedSystem` when t₀ is published (from
    this thread; the run's supervision waits for it).  Returns a :class:`RunOutcome`; raises
    only for invalid arguments (and re-raises what ``on_started`` raises, after cleaning up).
    """
    if not isinstance(spec, ExperimentSpec):
        raise InvalidInputError(f"spec must be an ExperimentSpec, got {type(spec).__name__}")
    options = options or RuntimeOptions()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    run = _Run(spec, out, options)
    started = time.monotonic()
    run.guard.install()
    try:
        run.create_records()
        run.start_processes()
        if run.wait_ready():
            run.go()
            if on_started is not None:
                pids = {m: p.pid or 0 for m, p in run.procs.items()}
                on_started(StartedSystem(pids, run.t0, tuple(r.name for r in run.records.values())))
            run.supervise()
    finally:
        try:
            run.stop()
            modules = run.reports()
        finally:
            run.release()
            run.guard.restore()
    if run.failed is None and not run.guard.signum:
        for module, report in modules.items():
            if report.exit_code != 0 or report.phase != "finished":
                run._fail(
                    module,
                    f"{_exit_description(report.exit_code, report.error)} (phase {report.phase})",
                )
                break
    if run.failed is not None:
        code = EXIT_MODULE_FAILED
    elif run.guard.signum:
        code = 128 + run.guard.signum
        run.reason = f"interrupted by {signal.Signals(run.guard.signum).name}"
    else:
        code = EXIT_OK
        run.reason = "completed"
    return RunOutcome(
        exit_code=code,
        failed_module=run.failed,
        reason=run.reason,
        modules=modules,
        out_dir=out,
        samples_path=out / SAMPLES_FILE,
        joints_path=out / JOINTS_FILE,
        segments=tuple(f"{run.prefix}_{name}" for name in run.layouts),
        t0_s=run.t0,
        wall_time_s=time.monotonic() - started,
    )


__all__ = [
    "CHILD_ENVIRONMENT",
    "EXIT_MODULE_FAILED",
    "EXIT_OK",
    "ModuleReport",
    "RunOutcome",
    "StartedSystem",
    "run_processes",
]
