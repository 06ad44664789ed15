"""Options of the multi-process runtime and the configuration each module process receives."""

from __future__ import annotations

import hashlib
import re
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

from .._validate import check_bool, check_integer, check_number
from ..errors import OptionsError
from ..experiment_file import ExperimentSpec
from .layout import ARM, CONTROLLER, MODULES, RECORDER, RELAY, SEQUENCER
from .transport import TRANSPORTS, Endpoint

#: Accepted rates [Hz]: (lowest, highest) of each module's loop (the controller's and the
#: recorder's come from the experiment file and are checked by :func:`module_rates`).
RATE_LIMITS_HZ: Mapping[str, tuple[float, float]] = MappingProxyType(
    {
        "arm_rate_hz": (1.0, 5000.0),
        "relay_rate_hz": (1.0, 1000.0),
        "sequencer_rate_hz": (1.0, 1000.0),
        "controller_rate_hz": (1.0, 10000.0),
        "record_rate_hz": (1.0, 1000.0),
    }
)
#: Accepted times [s]: (lowest, highest); a lowest of 0 is excluded for the names in
#: ``_OPEN_AT_ZERO``.
TIME_LIMITS_S: Mapping[str, tuple[float, float]] = MappingProxyType(
    {
        "starvation_timeout_s": (0.0, 10.0),
        "start_lead_s": (0.0, 60.0),
        "startup_timeout_s": (0.0, 3600.0),
        "stop_timeout_s": (0.0, 600.0),
        "failure_grace_s": (0.0, 60.0),
        "controller_spin_s": (0.0, 1e-3),
    }
)
_OPEN_AT_ZERO = ("starvation_timeout_s", "startup_timeout_s", "stop_timeout_s")
#: A zenoh locator: ``<protocol>/<address>`` (e.g. ``tcp/127.0.0.1:7447``).
_LOCATOR = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/\S+$")
#: A system id: one chunk of a key expression (no ``/``, ``*``, ``$``, ``?``, ``#``).
_SYSTEM_ID = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")
#: The highest ``realtime_priority``: the fastest of up to five rates gets it + 4.
MAX_BASE_PRIORITY = 95


@dataclass(frozen=True)
class RuntimeOptions:
    """Validated options of :func:`~selfmotion.runtime.launcher.run_processes` (units in names).

    The controller's and the recorder's rates come from the experiment file
    (``[rates] controller_hz``, ``record_hz``); the others are here.

    arm_rate_hz: the arm process advances the simulated arm and publishes joint readings at
        this rate (its host loop still latches commands at ``ArmOptions.host_rate_hz``).
    relay_rate_hz: the relay (the paper's Control module; 60 Hz in the paper).  It sends the
        arm one host command per tick, so its period plus the arm's host period must be
        shorter than the arm's ``ArmOptions.command_validity_s`` (checked by
        :func:`module_rates`).
    sequencer_rate_hz: the sequencer (Monitor_x) checks the goal list at this rate; an
        experiment with ``[[segments]]`` streams them at the controller's rate instead
        (:func:`sequencer_rate_hz`).
    stale_periods: the relay's watchdog: a command older than this many relay periods is stale
        and the relay commands zero velocity (so the arm is commanded to stop at most
        stale_periods + 1 relay periods after the last command was written).
    stall_periods: every module's heartbeat (the time of its last tick, in its state record)
        is stale when it is older than this many of the module's own periods while the
        module's process is stopped (SIGSTOP, a debugger) or gone; the launcher then halts the
        arm and fails the run naming the module.  The controller skips its step (sends
        nothing) while the arm's joint reading is older than this many arm periods.
    starvation_timeout_s: a module whose heartbeat is overdue while its process is alive and
        not stopped (runnable, sleeping or in I/O: on a loaded machine a time-shared process
        can be kept from its tick for tens of milliseconds; or it hangs) is stale only after
        this long [s].  Linux tells the two cases apart (/proc); elsewhere every overdue
        heartbeat counts as stopped.
    start_lead_s: time between "every module ready" and experiment time 0.
    startup_timeout_s: every module must be ready within this time of being started.
    stop_timeout_s: after the experiment's end (or a stop request) a module has this long to
        exit before it is terminated, then killed.
    failure_grace_s: after a module fails or goes stale the launcher halts the arm at once;
        the others keep running this long (the recorder captures the stop), then all are
        stopped.
    start_method: ``spawn`` or ``forkserver`` (never ``fork``: the parent may hold BLAS
        threads and locks that a forked child would inherit in an undefined state).
    realtime_priority: None (the default: ordinary time sharing) or the lowest SCHED_FIFO
        priority, 1–95: the modules get priorities by rate (rate-monotonic), the slowest this
        one and each faster rate one more (:func:`module_priorities`), so the fastest loop
        is never kept waiting by a slower one (Linux; needs CAP_SYS_NICE or an rtprio limit —
        a module that is refused fails the run, saying so).  The launcher keeps its own policy.
    controller_spin_s: the controller's loop sleeps until this long before each release and
        spins for the rest (:mod:`.loops`), taking the timer's wake-up latency out of its
        period [s]; 0 to sleep all the way.
    fast_controller: run the controller process on :class:`selfmotion.fast.FastController`
        (numba, the ``fast`` extra; same results as the reference to 1e-10) instead of
        :class:`selfmotion.Controller`.  It compiles or loads its kernels while the module
        starts (before the ready signal), never inside the control loop.

    transport: how the records travel (:mod:`.transport`): ``"shared_memory"`` (one machine,
        the default) or ``"zenoh"`` (extra ``zenoh``: key expressions
        ``selfmotion/<system id>/<record>``, :mod:`.zenoh_transport`).  Over zenoh the age of
        a joint reading includes its message's trip (sub-millisecond on an idle loopback, tens
        of milliseconds on a loaded machine or a network): the controller's freshness bound of
        ``stall_periods`` arm periods (12 ms by default) may then need more periods or a slower
        ``arm_rate_hz`` (the zenoh tests use 5 periods at 100 Hz).
    zenoh_mode: ``"peer"`` (the default: the modules' sessions connect to the launcher's and
        then to each other, no router) or ``"client"`` (every session talks through the
        router at ``zenoh_connect``).
    zenoh_connect: locators every session connects to (a router, or peers), e.g.
        ``("tcp/127.0.0.1:7447",)``; empty (the default, peer mode only): the launcher's session
        listens on ``zenoh_listen`` and the modules connect to it.
    zenoh_listen: where the launcher's session listens when ``zenoh_connect`` is empty, and
        where each module's peer session listens for the other peers; port 0 = a free port
        (the launcher picks one before it starts the modules).  Loopback by default.
    system_id: the ``<system id>`` of the key expressions (letters, digits, ``_ . -``); empty:
        a fresh one per run.  A module started by hand on another host (``selfmotion module
        NAME --connect …``) needs the run's id.
    remote_modules: modules the launcher does not start: they are started elsewhere
        (``selfmotion module NAME --connect …``, zenoh only) and the launcher waits for them
        like the others (up to ``startup_timeout_s``), supervising them through their
        heartbeats alone (no process to look at: stale after ``starvation_timeout_s``).

    Every rate and time is bounded (:data:`RATE_LIMITS_HZ`, :data:`TIME_LIMITS_S`): a run is
    sized by them, and a value outside is a typing slip, not a wish.
    """

    arm_rate_hz: float = 250.0
    relay_rate_hz: float = 60.0
    sequencer_rate_hz: float = 60.0
    stale_periods: int = 2
    stall_periods: int = 3
    starvation_timeout_s: float = 0.5
    start_lead_s: float = 0.2
    startup_timeout_s: float = 60.0
    stop_timeout_s: float = 5.0
    failure_grace_s: float = 0.5
    start_method: Literal["spawn", "forkserver"] = "spawn"
    realtime_priority: int | None = None
    controller_spin_s: float = 1e-4
    fast_controller: bool = False
    transport: Literal["shared_memory", "zenoh"] = "shared_memory"
    zenoh_mode: Literal["peer", "client"] = "peer"
    zenoh_connect: tuple[str, ...] = ()
    zenoh_listen: str = "tcp/127.0.0.1:0"
    system_id: str = ""
    remote_modules: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("arm_rate_hz", "relay_rate_hz", "sequencer_rate_hz"):
            low, high = RATE_LIMITS_HZ[name]
            check_number(getattr(self, name), name, low=low, high=high)
        for name, (low, high) in TIME_LIMITS_S.items():
            open_low = name in _OPEN_AT_ZERO
            check_number(getattr(self, name), name, low=low, high=high, low_open=open_low)
        check_integer(self.stale_periods, "stale_periods", low=1, high=1000)
        check_integer(self.stall_periods, "stall_periods", low=1, high=1000)
        if self.realtime_priority is not None:
            check_integer(
                self.realtime_priority,
                "realtime_priority (None or)",
                low=1,
                high=MAX_BASE_PRIORITY,
            )
        check_bool(self.fast_controller, "fast_controller")
        if self.start_method not in ("spawn", "forkserver"):
            raise OptionsError(
                f"start_method must be 'spawn' or 'forkserver', got {self.start_method!r}"
            )
        self._check_transport()

    def _check_transport(self) -> None:
        if self.transport not in TRANSPORTS:
            raise OptionsError(f"transport must be one of {TRANSPORTS}, got {self.transport!r}")
        if self.zenoh_mode not in ("peer", "client"):
            raise OptionsError(f"zenoh_mode must be 'peer' or 'client', got {self.zenoh_mode!r}")
        if not isinstance(self.zenoh_connect, tuple):
            raise OptionsError(f"zenoh_connect must be a tuple, got {self.zenoh_connect!r}")
        for locator in (*self.zenoh_connect, self.zenoh_listen):
            if not (isinstance(locator, str) and _LOCATOR.match(locator)):
                raise OptionsError(
                    f"zenoh locator {locator!r}: expected <protocol>/<address>, e.g. "
                    "tcp/127.0.0.1:7447"
                )
        if self.zenoh_mode == "client" and not self.zenoh_connect:
            raise OptionsError("zenoh_mode 'client' needs a router to connect to (zenoh_connect)")
        if not isinstance(self.system_id, str) or (
            self.system_id and not _SYSTEM_ID.match(self.system_id)
        ):
            raise OptionsError(
                f"system_id must be empty or 1-64 of letters, digits, '_', '.', '-'; got "
                f"{self.system_id!r}"
            )
        if not isinstance(self.remote_modules, tuple) or any(
            m not in MODULES for m in self.remote_modules
        ):
            raise OptionsError(
                f"remote_modules must be a tuple of {', '.join(MODULES)}; got "
                f"{self.remote_modules!r}"
            )
        if len(set(self.remote_modules)) != len(self.remote_modules):
            raise OptionsError(f"remote_modules names a module twice: {self.remote_modules!r}")
        if self.remote_modules and self.transport != "zenoh":
            raise OptionsError("remote_modules need transport = 'zenoh' (shared memory is local)")


def module_rates(spec: ExperimentSpec, options: RuntimeOptions) -> dict[str, float]:
    """Every module's loop rate [Hz] (the controller's and recorder's from ``spec``), checked
    against :data:`RATE_LIMITS_HZ`; and the relay must renew the arm's command within its
    validity: a command is latched by the arm's host loop up to one relay period plus one host
    period after its time stamp, which must be shorter than ``command_validity_s`` (with the
    defaults 16.7 + 36 ms against 100 ms).  Raises :class:`OptionsError`."""
    for name, value in (
        ("controller_rate_hz", spec.controller_rate_hz),
        ("record_rate_hz", spec.record_rate_hz),
    ):
        low, high = RATE_LIMITS_HZ[name]
        check_number(value, f"{spec.name}: {name}", low=low, high=high)
    arm = spec.arm_options
    validity = arm.command_validity_s
    renewal_s = 1.0 / options.relay_rate_hz + 1.0 / arm.host_rate_hz
    if renewal_s >= validity:
        raise OptionsError(
            f"relay_rate_hz = {options.relay_rate_hz:g}: a command can be up to one relay period "
            f"plus one host period ({renewal_s * 1e3:.1f} ms) old when the arm's host loop "
            f"latches it, which must be shorter than the arm's command_validity_s = "
            f"{validity:g} s, or commands expire between latches"
        )
    return {
        ARM: float(options.arm_rate_hz),
        RELAY: float(options.relay_rate_hz),
        CONTROLLER: float(spec.controller_rate_hz),
        SEQUENCER: sequencer_rate_hz(spec, options),
        RECORDER: float(spec.record_rate_hz),
    }


def sequencer_rate_hz(spec: ExperimentSpec, options: RuntimeOptions) -> float:
    """The sequencer's rate [Hz]: the controller's when the experiment streams segments (a new
    setpoint for every controller step), else ``options.sequencer_rate_hz``."""
    return float(spec.controller_rate_hz if spec.segments else options.sequencer_rate_hz)


def module_priorities(spec: ExperimentSpec, options: RuntimeOptions) -> dict[str, int] | None:
    """SCHED_FIFO priorities by rate (rate-monotonic): ``options.realtime_priority`` for the
    slowest rate and one more for each faster one, so modules of equal rate share a priority
    and the fastest loop (the 1 kHz controller, or the arm) preempts every slower one.  None
    under time sharing."""
    base = options.realtime_priority
    if base is None:
        return None
    rates = module_rates(spec, options)
    levels = sorted(set(rates.values()))
    return {module: base + levels.index(rates[module]) for module in MODULES}


def config_digest(spec: ExperimentSpec, options: RuntimeOptions) -> bytes:
    """16 bytes identifying what every module of a run must agree on: the experiment (name,
    robot dimensions, θ₀, duration, goal times), every module's rate and the watchdog's and
    heartbeat's period counts (published in the control record; :class:`ModuleConfig`)."""
    robot = spec.robot
    rates = sorted(module_rates(spec, options).items())
    text = repr(
        (
            spec.name,
            robot.n,
            robot.m,
            [float(v) for v in spec.theta0],
            float(spec.duration_s),
            [float(e.time_s) for e in spec.schedule],
            rates,
            options.stale_periods,
            options.stall_periods,
        )
    )
    return hashlib.blake2b(text.encode(), digest_size=16).digest()


def stall_tolerances_s(spec: ExperimentSpec, options: RuntimeOptions) -> dict[str, float]:
    """How old each module's heartbeat may grow before it is stale (its process not runnable):
    ``stall_periods`` of the module's own periods [s]."""
    return {m: options.stall_periods / f for m, f in module_rates(spec, options).items()}


@dataclass(frozen=True, eq=False)
class ModuleConfig:
    """What the launcher hands a module process: its ``module`` name, the experiment, the
    options, the transport's ``endpoint`` (how to open the records), the output folder and the
    launcher's pid (a module exits when its parent is gone).  ``remote``: the module was
    started by hand, possibly on another host (``selfmotion module``): it has no parent to
    watch, and takes t₀ from the launcher's wall clock (``t0_unix_s``), which assumes the
    hosts' clocks agree (NTP/PTP) to well within the relay's watchdog window."""

    module: str
    spec: ExperimentSpec
    options: RuntimeOptions
    endpoint: Endpoint
    out_dir: str
    launcher_pid: int
    remote: bool = False
