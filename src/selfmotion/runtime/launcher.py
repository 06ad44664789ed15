"""Start the module processes of an experiment, supervise them, stop them, clean up.

:func:`run_processes` is what ``selfmotion run EXPERIMENT.toml --out DIR --processes`` calls:

1. create every record of the run (:func:`~.layout.system_layouts`) on its transport
   (:mod:`.transport`): shared-memory segments named
   ``smrt_<launcher pid>_<random token>_<record>`` so that concurrent runs never collide, or
   zenoh key expressions ``selfmotion/<system id>/<record>`` (the same unique name is the
   system id unless ``RuntimeOptions.system_id`` gives one);
2. start one process per module (but the ``remote_modules``, started by hand elsewhere;
   ``spawn`` by default; BLAS/OpenMP threads pinned to 1 in the
   children; SIGINT blocked while starting so that a Ctrl-C cannot hit a half-started child);
3. wait until every module is ready, publish t₀ (experiment time 0) a little later;
4. supervise: the run ends when every module has finished its last tick (experiment time
   ``duration_s``).  A module fails the run when it dies or exits early, or when its
   **heartbeat** (the time of its last tick, published in its state record every tick) goes
   stale: older than ``stall_periods`` of its own periods while its process is stopped
   (SIGSTOP, a debugger) or gone, or older than ``starvation_timeout_s`` while it is alive and
   not stopped — runnable, sleeping or in I/O: kept from its tick by a loaded machine, or hung
   (Linux tells these apart through ``/proc/<pid>/stat``; elsewhere every overdue heartbeat
   counts as stopped).  The
   launcher polls often enough to see it within that bound (a quarter of the smallest
   tolerance, 1–20 ms) and, the moment a module fails, **halts the arm** (the control record's
   ``halt``: the arm module stops the arm from its next servo tick and executes nothing more);
   the others keep running for ``failure_grace_s`` (the recorder records the stop), then
   everything is stopped.  SIGINT or SIGTERM stops everything at once;
5. stop: set the stop flag, wait ``stop_timeout_s``, then SIGTERM, then SIGKILL stragglers;
6. in a ``finally`` block, read every module's final state, log the rows the recorder did not
   write before the end as a trailing gap in ``gaps.csv`` (:mod:`.modules.recorder`), and
   release the transport (unlink every segment, close the zenoh session) — also after a crash
   of a module or of the supervision itself.  The
   SIGINT/SIGTERM handlers only set a flag, so a signal leads to step 5 and 6 instead of
   killing the launcher mid-run.

The stop path has three layers, each enough on its own to stop the arm: the arm's own command
validity (it stops when the relay's commands stop coming), the relay's watchdog (it commands
stop when the controller's commands stop coming), and the launcher's halt (any module failed
or stale).

Exit codes (:attr:`RunOutcome.exit_code`): 0 success, 1 a module failed or went stale
(:attr:`RunOutcome.failed_module` names it, :attr:`RunOutcome.reason` says what went stale),
128 + signal number when interrupted.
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
    MODULE_EXTRAS,
    MODULES,
    PHASE_FAILED,
    PHASE_FINISHED,
    PHASE_NAMES,
    PHASE_READY,
    PHASE_RUNNING,
    PHASE_STARTING,
    RECORDER,
    field_text,
    status_record,
    system_layouts,
)
from .loops import LoopReport
from .modules import GAP_COLUMNS, GAPS_FILE, JOINTS_FILE, SAMPLES_FILE, append_gap, module_main
from .options import (
    ModuleConfig,
    RuntimeOptions,
    config_digest,
    module_rates,
    stall_tolerances_s,
)
from .records import RecordReader, RecordSet
from .transport import SharedMemoryTransport, Transport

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
_MIN_POLL_S = 0.001
#: How long the launcher waits for the last state of a module that exited (zenoh) [s].
_FINAL_STATE_WAIT_S = 1.0

#: What the state letter of ``/proc/<pid>/stat`` says about a process whose heartbeat is late.
_PROCESS_STATES = {
    "R": "runnable but not running",
    "S": "sleeping (blocked in a call)",
    "D": "blocked in uninterruptible I/O",
    "T": "stopped by a signal (SIGSTOP?)",
    "t": "stopped by a tracer",
    "Z": "a zombie",
    "X": "dead",
}


#: States of a process that is alive and not stopped: an overdue heartbeat then means the
#: machine kept it from its tick (a CPU it waits for; a wake-up delayed on a loaded or virtual
#: machine — measured here as "sleeping" 17 ms past its release at load 11 on 2 cores) or a
#: hang, told apart only by how long it lasts.
_NOT_STOPPED = frozenset("RSDI")

#: States of a process that has exited and awaits its parent's wait (or is being reaped).
_EXITED = frozenset("ZX")


def make_transport(options: RuntimeOptions, name: str) -> Transport:
    """The transport ``options.transport`` names, for the run whose unique name is ``name``
    (the shared-memory segments' prefix; the zenoh system id unless ``options.system_id``)."""
    if options.transport == "zenoh":
        from .zenoh_transport import ZenohTransport

        return ZenohTransport.from_options(options, options.system_id or name)
    return SharedMemoryTransport(name)


def process_state(pid: int) -> str | None:
    """The state letter of process ``pid`` from ``/proc/<pid>/stat`` (``R`` runnable, ``S``
    sleeping, ``D`` in I/O, ``T`` stopped, …), or None where there is no /proc or no such
    process."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            text = fh.read()
    except OSError:
        return None
    end = text.rfind(")")
    return text[end + 2] if 0 <= end < len(text) - 2 else None


@dataclass(frozen=True)
class ModuleReport:
    """A module's final state: its process ``pid`` and ``exit_code`` (negative: killed by that
    signal; None: never started), ``phase``, loop statistics, memory [bytes], error text, and
    its module-specific counters (``extras``, see :data:`~.layout.MODULE_EXTRAS`), the
    oldest its heartbeat was when the launcher looked (``max_heartbeat_age_s``, NaN if it never
    looked), and the messages of the records it reads that the transport dropped, delivered
    late or refused (:mod:`.records`; 0 on shared memory)."""

    name: str
    pid: int
    exit_code: int | None
    phase: str
    loop: LoopReport
    rss_bytes: int
    peak_rss_bytes: int
    error: str
    extras: Mapping[str, float]
    max_heartbeat_age_s: float = math.nan
    messages_dropped: int = 0
    messages_late: int = 0
    messages_refused: int = 0


@dataclass(frozen=True)
class RunOutcome:
    """What :func:`run_processes` returns.

    ``exit_code`` (0 / 1 / 128 + signal), the ``failed_module`` (None if none) and a
    human-readable ``reason``, with ``failed_at_s`` the experiment time the launcher noticed it
    (NaN if nothing failed); per-module :class:`ModuleReport`; the files the recorder wrote
    (``gaps_path``: the rows it could not write); the ``segments`` used (shared-memory segment
    names, all unlinked by now, or zenoh key expressions); t₀ on ``time.monotonic`` (NaN if
    the run never started), the launcher's wall time [s], and ``supervision_max_gap_s``, the
    longest the launcher went between two looks at the modules (its own lateness, which widens
    every detection time).
    """

    exit_code: int
    failed_module: str | None
    reason: str
    modules: Mapping[str, ModuleReport]
    out_dir: Path
    samples_path: Path
    joints_path: Path
    gaps_path: Path
    segments: tuple[str, ...]
    t0_s: float
    wall_time_s: float
    failed_at_s: float = math.nan
    supervision_max_gap_s: float = math.nan

    @property
    def ok(self) -> bool:
        """True if the run completed and every module finished."""
        return self.exit_code == EXIT_OK

    def to_json_dict(self) -> dict[str, Any]:
        """The outcome as JSON-ready data (paths as strings; each module's loop report with its
        ``missed`` count), e.g. for a run's ``run.json``."""
        data = dataclasses.asdict(self)
        for key in ("out_dir", "samples_path", "joints_path", "gaps_path"):
            data[key] = str(data[key])
        data["segments"] = list(self.segments)
        for name, report in self.modules.items():
            data["modules"][name]["extras"] = dict(report.extras)
            data["modules"][name]["loop"]["missed"] = report.loop.missed
        return data


@dataclass(frozen=True)
class StartedSystem:
    """Handed to ``on_started`` once t₀ is published: module ``pids`` (of the processes the
    launcher started), ``t0_s`` (on ``time.monotonic``; experiment time is
    ``time.monotonic() − t0_s``) and the segments (or key expressions)."""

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
        self.transport = make_transport(options, self.prefix)
        self.records: RecordSet = RecordSet({})
        self.remote = tuple(m for m in MODULES if m in options.remote_modules)
        self.procs: dict[str, BaseProcess] = {}
        self.status: dict[str, RecordReader] = {}
        self.guard = _SignalGuard()
        self.failed: str | None = None
        self.reason = ""
        self.failed_at = math.nan
        self.t0 = math.nan
        self.stopped_at = math.nan
        self.control_buf = self.layouts[CONTROL].empty()
        self.rates = module_rates(spec, options)
        self.tolerances = stall_tolerances_s(spec, options)
        self.last_index = {
            m: math.floor(spec.duration_s * rate + 1e-9) for m, rate in self.rates.items()
        }
        self.max_age: dict[str, float] = {}
        self.poll_s = min(_POLL_S, max(_MIN_POLL_S, min(self.tolerances.values()) / 4))
        self.max_gap = math.nan
        self.released = False

    # -- set-up -------------------------------------------------------------------------------
    def create_records(self) -> None:
        self.records = self.transport.open(self.layouts)
        self.control_buf["duration_s"] = self.spec.duration_s
        self.control_buf["config_digest"] = config_digest(self.spec, self.options)
        self.records[CONTROL].write(self.control_buf)
        for module in MODULES:
            self.status[module] = RecordReader(self.records[status_record(module)])

    def start_processes(self) -> None:
        ctx: SpawnContext | ForkServerContext = (
            mp.get_context("spawn")
            if self.options.start_method == "spawn"
            else mp.get_context("forkserver")
        )
        endpoint = self.transport.endpoint()
        with _child_start_conditions():
            for module in MODULES:
                if module in self.remote:
                    continue
                config = ModuleConfig(
                    module, self.spec, self.options, endpoint, str(self.out_dir), os.getpid()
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

    def _fail(self, module: str, why: str, seen_s: float | None = None) -> None:
        """Record the run's first failure (``seen_s``: the monotonic time of the look that
        found it, default now) and halt the arm."""
        if self.failed is None:
            self.failed = module
            self.reason = f"{module} {why}"
            if not math.isnan(self.t0):
                self.failed_at = (time.monotonic() if seen_s is None else seen_s) - self.t0
                self.halt()

    def halt(self) -> None:
        """Tell the arm to stop now and hold (the control record's ``halt``)."""
        control = self.records.get(CONTROL)
        if control is not None and not self.released:
            self.control_buf["halt"] = 1
            control.write(self.control_buf)

    def check_heartbeats(self, now: float) -> None:
        """Fail the first running module whose heartbeat is stale (module docstring, step 4)."""
        t = now - self.t0
        for module, proc in self.procs.items():
            if proc.exitcode is not None or proc.pid is None:
                continue
            age = self._heartbeat_age(module, t)
            if age is None or age <= self.tolerances[module]:
                continue
            letter = process_state(proc.pid)
            if letter in _EXITED or proc.exitcode is not None:
                continue  # it died since the look above: _check_exits reports how (a signal)
            if letter in _NOT_STOPPED and age <= self.options.starvation_timeout_s:
                continue  # kept from its tick by the machine: late, not (yet) stale
            age = self._heartbeat_age(module, time.monotonic() - self.t0)  # it may just have ticked
            if age is None or age <= self.tolerances[module]:
                continue
            what = _PROCESS_STATES.get(letter or "", "in an unknown state")
            self._fail(
                module,
                f"went stale: no heartbeat for {age * 1e3:.0f} ms, more than "
                f"{self.options.stall_periods} of its periods ({self.tolerances[module] * 1e3:.1f}"
                f" ms); its process is {what}",
                seen_s=now,
            )
            return
        for module in self.remote:
            age = self._heartbeat_age(module, t)
            if age is not None and age > max(
                self.tolerances[module], self.options.starvation_timeout_s
            ):
                self._fail(
                    module,
                    f"went stale: no heartbeat for {age * 1e3:.0f} ms from the remote module "
                    f"(more than starvation_timeout_s = {self.options.starvation_timeout_s} s)",
                    seen_s=now,
                )
                return

    def _heartbeat_age(self, module: str, t: float) -> float | None:
        """How long ago [s] ``module`` last ticked, at experiment time ``t``; None if it is not
        expected to tick (not started or past its last tick)."""
        reader = self.status[module]
        reader.refresh()
        state = reader.value
        phase = int(state["phase"])
        if phase == PHASE_READY:
            beat = 0.0  # its first tick is due at experiment time 0
        elif phase == PHASE_RUNNING and int(state["last_index"]) < self.last_index[module]:
            beat = float(state["heartbeat_s"])
        else:
            return None
        age = t - beat
        self.max_age[module] = max(self.max_age.get(module, 0.0), age)
        return age

    def _check_exits(self, finished_ok: bool) -> None:
        """Record the first module that exited abnormally (or early, unless ``finished_ok``)."""
        for module, proc in self.procs.items():
            code = proc.exitcode
            if code is None:
                continue
            phase = self.final_phase(module)
            if code != 0 or phase == PHASE_FAILED:
                error = field_text(self.status[module].value, "error")
                self._fail(module, _exit_description(code, error))
            elif phase != PHASE_FINISHED and not finished_ok:
                self._fail(
                    module, f"{_exit_description(code, '')} (phase {PHASE_NAMES.get(phase, phase)})"
                )

    def final_phase(self, module: str) -> int:
        """The phase of a module whose process has exited.  Over shared memory its last state
        is already in its record; over zenoh it may still be on its way, so a phase that is not
        final is looked at again for up to :data:`_FINAL_STATE_WAIT_S`."""
        deadline = time.monotonic() + _FINAL_STATE_WAIT_S
        phase = self.phase(module)
        while phase in (PHASE_STARTING, PHASE_READY, PHASE_RUNNING) and self.options.transport == (
            "zenoh"
        ):
            if time.monotonic() > deadline:
                break
            time.sleep(_MIN_POLL_S)
            phase = self.phase(module)
        return phase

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

    def remote_done(self) -> bool:
        """True when every remote module has published a final phase (or there are none)."""
        return all(self.phase(m) not in (PHASE_READY, PHASE_RUNNING) for m in self.remote)

    def go(self) -> None:
        lead = self.options.start_lead_s
        self.t0 = time.monotonic() + lead
        self.control_buf["t0_unix_s"] = time.time() + lead
        self.control_buf["t0_s"] = self.t0
        self.records[CONTROL].write(self.control_buf)

    def supervise(self) -> None:
        end = self.t0 + self.spec.duration_s + self.options.stop_timeout_s
        failed_at = math.inf
        last_look = math.nan
        self.max_gap = 0.0
        while True:
            if self.guard.signum:
                return
            now = time.monotonic()
            if now >= self.t0 and not math.isnan(last_look):
                self.max_gap = max(self.max_gap, now - last_look)
            last_look = now
            if self.failed is None:
                self._check_exits(finished_ok=False)
                if self.failed is None and now >= self.t0:
                    self.check_heartbeats(now)
                if self.failed is not None:
                    failed_at = now
            if now - failed_at >= self.options.failure_grace_s:
                return
            if all(p.exitcode is not None for p in self.procs.values()) and self.remote_done():
                return
            if now > end and self.failed is None:
                late = [m for m, p in self.procs.items() if p.exitcode is None]
                self._fail(
                    late[0],
                    f"did not finish within {self.options.stop_timeout_s} s of the end",
                )
                return
            self._wait(min(self.poll_s, failed_at + self.options.failure_grace_s - now))

    # -- tear-down ----------------------------------------------------------------------------
    def stop(self) -> None:
        control = self.records.get(CONTROL)
        if control is not None:
            self.stopped_at = time.monotonic()
            self.control_buf["stop"] = 1
            control.write(self.control_buf)
        deadline = time.monotonic() + self.options.stop_timeout_s
        for proc in self.procs.values():
            proc.join(max(deadline - time.monotonic(), 0.0))
        while self.remote and not self.remote_done() and time.monotonic() < deadline:
            time.sleep(_POLL_S)  # a remote module's last state has yet to arrive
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
                pid=(proc.pid or 0) if proc is not None else int(state["pid"]),
                exit_code=proc.exitcode if proc is not None else None,
                phase=PHASE_NAMES.get(phase, str(phase)),
                loop=LoopReport.from_state(state),
                rss_bytes=int(state["rss_bytes"]),
                peak_rss_bytes=int(state["peak_rss_bytes"]),
                error=field_text(state, "error"),
                extras={name: float(state[name]) for name, _ in MODULE_EXTRAS[module]},
                max_heartbeat_age_s=self.max_age.get(module, math.nan),
                messages_dropped=int(state["messages_dropped"]),
                messages_late=int(state["messages_late"]),
                messages_refused=int(state["messages_refused"]),
            )
        return out

    def log_trailing_gap(self) -> None:
        """Append to ``gaps.csv`` the rows the recorder did not write between its last tick and
        the run's end (the experiment's end, or when the stop flag was set)."""
        reader = self.status.get(RECORDER)
        if reader is None or math.isnan(self.t0):
            return
        reader.refresh()
        written_to = int(reader.value["last_index"])
        end_s = self.spec.duration_s
        if not math.isnan(self.stopped_at):
            end_s = min(end_s, self.stopped_at - self.t0)
        rate = self.rates[RECORDER]
        due_to = min(math.floor(end_s * rate + 1e-9), self.last_index[RECORDER])
        if due_to <= written_to:
            return
        path = self.out_dir / GAPS_FILE
        new = not path.exists()
        with open(path, "a", newline="") as fh:
            if new:
                fh.write(",".join(GAP_COLUMNS) + "\n")
            append_gap(fh, written_to + 1, due_to, rate, trailing=True)

    def release(self) -> None:
        """Release the transport: unlink every segment, close the zenoh session."""
        self.released = True
        self.transport.release()


def run_processes(
    spec: ExperimentSpec,
    out_dir: str | Path,
    options: RuntimeOptions | None = None,
    on_started: Callable[[StartedSystem], None] | None = None,
) -> RunOutcome:
    """Run ``spec`` as the multi-process system (module docstring) and write ``out_dir``.

    ``out_dir`` gets ``samples.csv`` (the layout of :func:`selfmotion.recording.sample_columns`,
    as the lock-step runner writes), ``joints.csv`` (:func:`~.modules.joint_columns`) and
    ``gaps.csv`` (the rows the recorder could not write; :mod:`.modules.recorder`).
    ``on_started`` is called once with the :class:`StartedSystem` when t₀ is published (from
    this thread; the run's supervision waits for it).  Returns a :class:`RunOutcome`; raises
    only for invalid arguments — :class:`OptionsError` for rates outside
    :data:`~.options.RATE_LIMITS_HZ` — (and re-raises what ``on_started`` raises, after
    cleaning up).
    """
    if not isinstance(spec, ExperimentSpec):
        raise InvalidInputError(f"spec must be an ExperimentSpec, got {type(spec).__name__}")
    options = options or RuntimeOptions()
    module_rates(spec, options)  # bounded rates, and a relay fast enough for the arm's validity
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
                on_started(StartedSystem(pids, run.t0, run.transport.names()))
            run.supervise()
    finally:
        try:
            run.stop()
            modules = run.reports()
            run.log_trailing_gap()
        finally:
            run.release()
            run.guard.restore()
    if run.failed is None and not run.guard.signum:
        for module, report in modules.items():
            remote = module in run.remote
            if (report.exit_code != 0 and not remote) or report.phase != "finished":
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
        gaps_path=out / GAPS_FILE,
        segments=run.transport.names(),
        t0_s=run.t0,
        wall_time_s=time.monotonic() - started,
        failed_at_s=run.failed_at,
        supervision_max_gap_s=run.max_gap,
    )


__all__ = [
    "CHILD_ENVIRONMENT",
    "EXIT_MODULE_FAILED",
    "EXIT_OK",
    "ModuleReport",
    "RunOutcome",
    "StartedSystem",
    "make_transport",
    "process_state",
    "run_processes",
]
