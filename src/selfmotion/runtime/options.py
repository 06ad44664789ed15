"""Options of the multi-process runtime and the configuration each module process receives."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

from .._validate import check_bool, check_integer, check_number
from ..errors import OptionsError
from ..experiment_file import ExperimentSpec


@dataclass(frozen=True)
class RuntimeOptions:
    """Validated options of :func:`~selfmotion.runtime.launcher.run_processes` (units in names).

    The controller's and the recorder's rates come from the experiment file
    (``[rates] controller_hz``, ``record_hz``); the others are here.

    arm_rate_hz: the arm process advances the simulated arm and publishes joint readings at
        this rate (its host loop still latches commands at ``ArmOptions.host_rate_hz``).
    relay_rate_hz: the relay (the paper's Control module; 60 Hz in the paper).
    sequencer_rate_hz: the sequencer (Monitor_x) checks the goal list at this rate.
    stale_periods: the relay's watchdog: a command older than this many relay periods is stale
        and the relay commands zero velocity (so the arm is commanded to stop at most
        stale_periods + 1 relay periods after the last command was written).
    start_lead_s: time between "every module ready" and experiment time 0.
    startup_timeout_s: every module must be ready within this time of being started.
    stop_timeout_s: after the experiment's end (or a stop request) a module has this long to
        exit before it is terminated, then killed.
    failure_grace_s: after a module fails the others keep running this long (the relay's
        watchdog stops the arm, the recorder captures it), then all are stopped.
    start_method: ``spawn`` or ``forkserver`` (never ``fork``: the parent may hold BLAS
        threads and locks that a forked child would inherit in an undefined state).
    realtime_priority: None (the default: ordinary time sharing) or a SCHED_FIFO priority
        1–99 for every module process (Linux; needs CAP_SYS_NICE or an rtprio limit — a
        module that is refused fails the run, saying so).  The launcher keeps its own policy.
    fast_controller: run the controller process on :class:`selfmotion.fast.FastController`
        (numba, the ``fast`` extra; same results as the reference to 1e-10) instead of
        :class:`selfmotion.Controller`.  It compiles or loads its kernels while the module
        starts (before the ready signal), never inside the control loop.
    """

    arm_rate_hz: float = 250.0
    relay_rate_hz: float = 60.0
    sequencer_rate_hz: float = 60.0
    stale_periods: int = 2
    start_lead_s: float = 0.2
    startup_timeout_s: float = 60.0
    stop_timeout_s: float = 5.0
    failure_grace_s: float = 0.5
    start_method: Literal["spawn", "forkserver"] = "spawn"
    realtime_priority: int | None = None
    fast_controller: bool = False

    def __post_init__(self) -> None:
        for name in (
            "arm_rate_hz",
            "relay_rate_hz",
            "sequencer_rate_hz",
            "startup_timeout_s",
            "stop_timeout_s",
        ):
            check_number(getattr(self, name), name, low=0.0, low_open=True)
        for name in ("start_lead_s", "failure_grace_s"):
            check_number(getattr(self, name), name, low=0.0)
        check_integer(self.stale_periods, "stale_periods", low=1)
        if self.realtime_priority is not None:
            check_integer(self.realtime_priority, "realtime_priority (None or)", low=1, high=99)
        check_bool(self.fast_controller, "fast_controller")
        if self.start_method not in ("spawn", "forkserver"):
            raise OptionsError(
                f"start_method must be 'spawn' or 'forkserver', got {self.start_method!r}"
            )


@dataclass(frozen=True, eq=False)
class ModuleConfig:
    """What the launcher hands a module process: its ``module`` name, the experiment, the
    options, the shared-memory ``segments`` (record name → segment name), the output folder
    and the launcher's pid (a module exits when its parent is gone)."""

    module: str
    spec: ExperimentSpec
    options: RuntimeOptions
    segments: Mapping[str, str]
    out_dir: str
    launcher_pid: int
