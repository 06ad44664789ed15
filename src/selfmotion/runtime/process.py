"""The frame every module process runs: attach, get ready, wait for t₀, tick, report, exit.

Life of a module (one OS process, started by the launcher)::

    attach its records  ─►  phase STARTING  ─►  body.setup()  ─►  phase READY
      ─►  wait until the launcher publishes t₀ (control record)  ─►  phase RUNNING
      ─►  tick k at t₀ + k·T for k = 0 … ⌊duration·f⌋ (:class:`~.loops.FixedRateLoop`),
          publishing its state record after every tick  ─►  phase FINISHED
      (or STOPPED on the launcher's stop request, SIGTERM, or its parent's death;
       FAILED on an exception, whose text goes into the state record)

Real time: before reporting ready a module runs a full garbage collection and freezes what
survives (``gc.freeze``); with ``RuntimeOptions.realtime_priority`` it ticks under SCHED_FIFO
at its priority by rate (:func:`~.options.module_priorities`: the faster loop preempts the
slower) and returns to ordinary scheduling before it tears down.

Records: the module opens them on the run's transport (``config.endpoint``, :mod:`.transport`)
and, before reporting ready, waits until every record it reads reaches its writer
(:meth:`~.records.RecordSet.wait_connected`); each tick its state record carries the messages
its transport dropped, delivered late or refused.

Signals: SIGINT is ignored (a terminal's Ctrl-C reaches the whole process group; only the
launcher acts on it, and stops the modules in order); SIGTERM requests a clean stop.  Modules
never unlink shared memory (see :mod:`.seqlock`).

A module started by hand (``config.remote``, ``selfmotion module NAME --connect …``) has no
parent process: it stops on the launcher's stop request, SIGTERM or its last tick, checks the
control record's :func:`~.options.config_digest` against its own, and takes t₀ from the
launcher's wall clock.
"""

from __future__ import annotations

import abc
import gc
import multiprocessing
import os
import resource
import signal
import sys
import time
from collections.abc import Callable, Mapping
from types import FrameType

import numpy as np
from numpy.typing import NDArray

from ..errors import RuntimeSystemError
from .layout import (
    CONTROL,
    ERROR_TEXT_BYTES,
    PHASE_FAILED,
    PHASE_FINISHED,
    PHASE_READY,
    PHASE_RUNNING,
    PHASE_STARTING,
    PHASE_STOPPED,
    status_record,
    system_layouts,
)
from .loops import Clock, FixedRateLoop, Tick
from .options import ModuleConfig, config_digest, module_priorities
from .records import Record, RecordSet

_GO_POLL_S = 0.002


class ModuleBody(abc.ABC):
    """What one module does; :func:`run_module` supplies the process frame around it."""

    def __init__(self, config: ModuleConfig, records: Mapping[str, Record]) -> None:
        self.config = config
        self.records = records
        self.spec = config.spec
        self.options = config.options

    @property
    @abc.abstractmethod
    def rate_hz(self) -> float:
        """The module's loop rate [Hz]."""

    @property
    def wake_spin_s(self) -> float:
        """How long before each release the loop stops sleeping and spins [s] (see
        :mod:`.loops`); 0 by default."""
        return 0.0

    def setup(self) -> None:  # noqa: B027 - optional hook
        """Work before the module reports ready (no clock yet: experiment time is 0)."""

    @abc.abstractmethod
    def tick(self, tick: Tick, clock: Clock) -> None:
        """One period's work; ``tick`` times and ``clock()`` are experiment time [s]."""

    def extras(self, state: NDArray[np.void]) -> None:  # noqa: B027 - optional hook
        """Fill the module-specific fields of its state record."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release what :meth:`setup` acquired (also after a failure)."""


class _StopFlag:
    def __init__(self) -> None:
        self.signum = 0

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.signum = signum


def _memory_bytes() -> tuple[int, int]:
    """(current, peak) resident set size [bytes] of this process."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    peak *= 1 if sys.platform == "darwin" else 1024
    try:
        with open("/proc/self/statm") as fh:
            current = int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        current = peak
    return current, peak


def _set_realtime(priority: int) -> None:
    """Switch this process to SCHED_FIFO at ``priority``, or raise saying why not."""
    if not hasattr(os, "sched_setscheduler"):
        raise RuntimeSystemError("realtime_priority: SCHED_FIFO is not available on this platform")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        raise RuntimeSystemError(
            f"realtime_priority {priority} refused ({exc.strerror}): it needs CAP_SYS_NICE or an "
            "rtprio limit (ulimit -r)"
        ) from exc


def attach_records(config: ModuleConfig) -> RecordSet:
    """Open every record of the run on its transport; the module's own as their writer."""
    robot = config.spec.robot
    layouts = system_layouts(robot.n, robot.m, max(robot.n - robot.m, 0))
    return config.endpoint.open(config.module, layouts)


def run_module(
    config: ModuleConfig,
    make_body: Callable[[ModuleConfig, Mapping[str, Record]], ModuleBody],
) -> None:
    """Run one module to its end in this process (module docstring); raises on failure."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    stop = _StopFlag()
    signal.signal(signal.SIGTERM, stop)
    records = attach_records(config)
    status = records[status_record(config.module)]
    state = status.layout.empty()
    state["pid"] = os.getpid()
    body: ModuleBody | None = None

    def count_messages() -> None:
        dropped, late, refused = records.message_counts()
        state["messages_dropped"] = dropped
        state["messages_late"] = late
        state["messages_refused"] = refused

    def publish(phase: int) -> None:
        state["phase"] = phase
        state["rss_bytes"], state["peak_rss_bytes"] = _memory_bytes()
        count_messages()
        status.write(state)

    try:
        publish(PHASE_STARTING)
        priorities = module_priorities(config.spec, config.options)
        if priorities is not None:
            _set_realtime(priorities[config.module])
        body = make_body(config, records)
        control = records[CONTROL]
        records.wait_connected(config.options.startup_timeout_s)
        body.setup()
        body.extras(state)
        # What exists now (numpy, the robot, the module) lives until the end: move it out of
        # the cyclic collector's reach, so a full collection during the loop scans only what
        # the loop itself allocated (microseconds instead of milliseconds).
        gc.collect()
        gc.freeze()
        publish(PHASE_READY)
        ctl = control.layout.empty()
        t0 = _wait_for_go(control, ctl, config, stop)
        if t0 is None:
            publish(PHASE_STOPPED)
            return

        def clock() -> float:
            return time.monotonic() - t0

        last = int(np.floor(float(ctl["duration_s"]) * body.rate_hz + 1e-9))
        loop = FixedRateLoop(body.rate_hz, 0.0, clock, last_index=last, spin_s=body.wake_spin_s)
        memory_every = max(int(body.rate_hz), 1)
        state["phase"] = PHASE_RUNNING

        def stop_now() -> bool:
            return _stop_requested(control, ctl, config, stop)

        while (tick := loop.wait(stop_now)) is not None:
            body.tick(tick, clock)
            loop.fill(state)
            body.extras(state)
            state["heartbeat_s"] = tick.woke_s
            count_messages()
            if loop.ticks % memory_every == 1:
                state["rss_bytes"], state["peak_rss_bytes"] = _memory_bytes()
            status.write(state)
        phase = PHASE_FINISHED if loop.finished else PHASE_STOPPED  # stopped: before its end
        loop.fill(state)
        if config.options.realtime_priority is not None:
            # Tear down at ordinary priority: an exiting SCHED_FIFO process would hold a core
            # against the modules still ticking.
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        body.close()
        body.extras(state)
        body = None
        publish(phase)
    except BaseException as exc:
        state["error"] = f"{type(exc).__name__}: {exc}".encode("utf-8", "replace")[
            :ERROR_TEXT_BYTES
        ]
        publish(PHASE_FAILED)
        raise
    finally:
        if body is not None:
            body.close()
        records.close()


def _parent_alive(config: ModuleConfig) -> bool:
    """False once the launcher is gone (its sentinel pipe closed; for spawn, also a new ppid).
    A remote module has no parent to watch: always True."""
    if config.remote:
        return True
    parent = multiprocessing.parent_process()
    if parent is not None:
        return parent.is_alive()
    return os.getppid() == config.launcher_pid


def _wait_for_go(
    control: Record, ctl: NDArray[np.void], config: ModuleConfig, stop: _StopFlag
) -> float | None:
    """The run's t₀ on this process's ``time.monotonic`` once the launcher publishes it, or
    None if asked to stop first (a remote module: converted from the launcher's wall clock,
    and only after the control record's config digest matched its own; it waits at most
    ``startup_timeout_s``)."""
    deadline = time.monotonic() + config.options.startup_timeout_s
    digest = config_digest(config.spec, config.options) if config.remote else b""
    while True:
        got = control.try_read(ctl)
        if got is not None and int(control.version) > 0:
            if config.remote and ctl["config_digest"].tobytes() != digest:
                raise RuntimeSystemError(
                    f"{config.module}: the launcher runs another experiment or other runtime "
                    "options (their config digests differ): start this module with the same "
                    "experiment file and options"
                )
            if int(ctl["stop"]):
                return None
            if float(ctl["t0_s"]) > 0:
                if config.remote:
                    return float(ctl["t0_unix_s"]) - time.time() + time.monotonic()
                return float(ctl["t0_s"])
        if stop.signum or not _parent_alive(config):
            return None
        if config.remote and time.monotonic() > deadline:
            raise RuntimeSystemError(
                f"{config.module}: no start from the launcher within "
                f"{config.options.startup_timeout_s} s"
            )
        time.sleep(_GO_POLL_S)


def _stop_requested(
    control: Record, ctl: NDArray[np.void], config: ModuleConfig, stop: _StopFlag
) -> bool:
    if stop.signum or not _parent_alive(config):
        return True
    got = control.try_read(ctl)
    return got is not None and bool(int(ctl["stop"]))
