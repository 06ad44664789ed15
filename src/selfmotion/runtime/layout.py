"""Fixed binary layouts of the shared-memory records of the running system (paper Sec. 3, Fig. 4).

The paper's modules talk through three data structures in shared memory: aGoal (the Cartesian
goal x^G and the self-motion goal p^G), rrGoal (a joint goal: velocity or position) and aState
(the state of the system).  Here they are :func:`goal_dtype` (ArmGoal), :func:`command_dtype`
(JointCommand) and :func:`arm_state_dtype` (ArmState), plus what the paper's host interface
provides over its bus: the arm's joint readings (:func:`joints_dtype`) and the command sent to
the host (:func:`host_command_dtype`).  Each module also publishes its own state
(:func:`module_state_dtype`: loop ticks, missed deadlines, period-error histogram, memory), and
the launcher publishes the run's start time and stop request (:func:`control_dtype`).

Every record is a numpy structured dtype (``align=True``, so each field sits at its natural
alignment) whose sizes depend only on the robot's n joints, m task rows and k₀ = n − m
self-motion coordinates.  A record has exactly one writer, named in its :class:`RecordLayout`.
:data:`LAYOUT_VERSION` and a digest of the dtype are stored in each segment's header and
checked when a process attaches (:mod:`selfmotion.runtime.seqlock`), so two programs built from
different layouts refuse to talk instead of misreading each other's bytes.

Units: times [s] on the run's experiment clock (``time.monotonic() − t0``), angles [rad],
joint rates [rad/s]; codes of modes and statuses are :mod:`selfmotion.control.codes`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import RuntimeSystemError

#: Bump when any record's fields change meaning (the dtype digest catches changed shapes).
LAYOUT_VERSION = 3

#: Module names (the paper's Fig. 4: Control = relay, Control_x = controller,
#: Monitor_x = sequencer, Capture = recorder; arm = the host interface).
ARM = "arm"
RELAY = "relay"
CONTROLLER = "controller"
SEQUENCER = "sequencer"
RECORDER = "recorder"
MODULES = (ARM, RELAY, CONTROLLER, SEQUENCER, RECORDER)
LAUNCHER = "launcher"

#: Record names.
CONTROL = "control"
GOAL = "goal"
COMMAND = "command"
STATE = "state"
HOST_COMMAND = "host_command"
JOINTS = "joints"

#: Module phases published in ``module_state["phase"]``.
PHASE_STARTING = 0
PHASE_READY = 1
PHASE_RUNNING = 2
PHASE_FINISHED = 3
PHASE_STOPPED = 4
PHASE_FAILED = 5
PHASE_NAMES = {
    PHASE_STARTING: "starting",
    PHASE_READY: "ready",
    PHASE_RUNNING: "running",
    PHASE_FINISHED: "finished",
    PHASE_STOPPED: "stopped",
    PHASE_FAILED: "failed",
}

#: Period-error histogram: 20 log-spaced bins per decade from 1 µs to 1 s, one underflow bin
#: (< 1 µs) in front and one overflow bin (≥ 1 s) at the end.
PERIOD_ERROR_EDGES_S: NDArray[np.float64] = np.geomspace(1e-6, 1.0, 121)
PERIOD_ERROR_BINS = PERIOD_ERROR_EDGES_S.size + 1

#: Bytes kept of a failed module's error message.
ERROR_TEXT_BYTES = 200


class LayoutMismatchError(RuntimeSystemError):
    """A shared-memory segment does not hold the record layout the attaching process expects."""


def field_text(record: NDArray[np.void], name: str) -> str:
    """A text field (numpy ``S`` type) of a record as str, without its NUL padding."""
    value = np.asarray(record[name]).item()
    return bytes(value).decode("utf-8", "replace")


def status_record(module: str) -> str:
    """The name of ``module``'s own state record."""
    return f"status_{module}"


@dataclass(frozen=True, eq=False)
class RecordLayout:
    """One record: its ``kind`` (a name), numpy ``dtype`` and the one module that writes it."""

    kind: str
    dtype: np.dtype[np.void]
    writer: str

    @property
    def digest(self) -> bytes:
        """16 bytes identifying kind, field names, types, shapes and offsets."""
        text = f"{LAYOUT_VERSION}|{self.kind}|{self.dtype.descr!r}|{self.dtype.itemsize}"
        return hashlib.blake2b(text.encode(), digest_size=16).digest()

    def empty(self) -> NDArray[np.void]:
        """A zeroed 0-d payload of this layout (a private buffer to fill and write)."""
        return np.zeros((), dtype=self.dtype)


def _dtype(fields: list[tuple[Any, ...]]) -> np.dtype[np.void]:
    return np.dtype(fields, align=True)


def control_dtype() -> np.dtype[np.void]:
    """The launcher's record: ``t0_s`` (monotonic epoch of experiment time 0; 0 before the
    start) and ``t0_unix_s`` (the same instant on the launcher's wall clock, for a module on
    another host), ``duration_s``, ``stop`` (1 = every module must stop now), ``halt`` (1 = the
    arm must stop now and hold, whatever it is sent: a module failed or went stale) and
    ``config_digest`` (:func:`~.options.config_digest` of the run: a module started by hand
    refuses a launcher running another experiment or other options)."""
    return _dtype(
        [
            ("t0_s", "f8"),
            ("t0_unix_s", "f8"),
            ("duration_s", "f8"),
            ("stop", "u4"),
            ("halt", "u4"),
            ("config_digest", "S16"),
        ]
    )


def goal_dtype(n: int, m: int, k: int) -> np.dtype[np.void]:
    """ArmGoal (the paper's aGoal) or a streamed setpoint (:mod:`selfmotion.setpoints`).

    The setpoint at experiment time ``setpoint_s``: T^G as ``pose`` (4×4), its task vector
    ``x`` (m,), the self-motion goal ``p`` (k₀,) [rad], and its feed-forward ``twist`` (6,)
    (spatial [w; v], rad/s and m/s, hat(twist) = Ṫ T⁻¹) and ``p_rate`` (k₀,) [rad/s]; the
    ``ahead_*`` fields are the same at ``setpoint_s`` + the controller's ``prediction_s``,
    the goal the controller is given.  ``streamed`` = 1 while a segment runs: the setpoint
    moves, and a reader extrapolates it along its twist to its own time
    (:func:`selfmotion.setpoints.extrapolate`); 0 for a step goal (zero feed-forward, the
    ``ahead_*`` fields equal the setpoint) or a segment's held end.  ``index`` is the entry in
    the experiment's timeline (step goals and segments in time order; −1: none yet), its
    scheduled ``time_s``, the ``written_s`` time; ``count`` = records written so far (one per
    sequencer tick while streaming)."""
    del n
    return _dtype(
        [
            ("count", "u8"),
            ("index", "i8"),
            ("time_s", "f8"),
            ("written_s", "f8"),
            ("setpoint_s", "f8"),
            ("streamed", "u1"),
            ("pose", "f8", (4, 4)),
            ("x", "f8", (m,)),
            ("p", "f8", (k,)),
            ("twist", "f8", (6,)),
            ("p_rate", "f8", (k,)),
            ("ahead_pose", "f8", (4, 4)),
            ("ahead_p", "f8", (k,)),
            ("ahead_twist", "f8", (6,)),
            ("ahead_p_rate", "f8", (k,)),
        ]
    )


def command_dtype(n: int) -> np.dtype[np.void]:
    """JointCommand (the paper's rrGoal), written by the controller: ``mode`` code, ``values``
    (θ̇ [rad/s] or θ [rad]), the write time ``time_s`` and ``count`` (1, 2, … per command)."""
    return _dtype([("count", "u8"), ("time_s", "f8"), ("mode", "i4"), ("values", "f8", (n,))])


def host_command_dtype(n: int) -> np.dtype[np.void]:
    """The command the relay sends to the arm's host interface.

    ``count`` (1, 2, … per send), ``time_s`` (when the relay wrote it), ``deadline_s`` (the
    relay tick's scheduled time), ``source_count`` / ``source_time_s`` (the controller command
    forwarded — for a watchdog stop, the last one seen, −inf if none), ``stale`` (1: this is
    the watchdog's zero-velocity command) with ``stale_since_s`` (when the watchdog first sent
    it: the relay repeats it every tick; NaN while the commands are fresh), ``mode`` and
    ``values``.
    """
    return _dtype(
        [
            ("count", "u8"),
            ("time_s", "f8"),
            ("deadline_s", "f8"),
            ("source_count", "u8"),
            ("source_time_s", "f8"),
            ("stale", "u1"),
            ("stale_since_s", "f8"),
            ("mode", "i4"),
            ("values", "f8", (n,)),
        ]
    )


def joints_dtype(n: int) -> np.dtype[np.void]:
    """The arm's joint readings: θ [rad] and θ̇ [rad/s] at simulated time ``time_s`` (read at
    ``wall_s``), and the host command the interface holds (``received_*``: its count, mode,
    relay write time, controller source time, stale flag and stale-since time) and executes
    (``active_mode``);
    ``expired`` = 1 while the held command has outlived its validity (the arm stops by
    itself), ``halted`` = 1 once the arm obeyed the launcher's halt; ``torque`` [N·m or N]
    the joint torques last applied (MuJoCo; NaN for the kinematic arm)."""
    return _dtype(
        [
            ("count", "u8"),
            ("time_s", "f8"),
            ("wall_s", "f8"),
            ("theta", "f8", (n,)),
            ("theta_dot", "f8", (n,)),
            ("received_count", "u8"),
            ("received_mode", "i4"),
            ("received_time_s", "f8"),
            ("received_source_time_s", "f8"),
            ("received_stale", "u1"),
            ("received_stale_since_s", "f8"),
            ("active_mode", "i4"),
            ("expired", "u1"),
            ("halted", "u1"),
            ("torque", "f8", (n,)),
        ]
    )


def arm_state_dtype(n: int, m: int, k: int) -> np.dtype[np.void]:
    """ArmState (the paper's aState), written by the controller after each step.

    The measured ``theta`` and ``theta_dot_meas`` the step used, its outputs ``theta_dot_cmd``,
    x (m,), p and q (k₀,) [rad] (Eqs. 26–28), cos μ, μ [rad], ε (Sec. 2.3), the rank of J,
    the re-anchoring count, the goal time [s] and speed scale, the command ``mode`` and the
    ``status`` codes; ``goal_index`` is the goal it steered to (−1: none); ``time_s`` the step's
    start, ``theta_time_s`` the arm's time of the measured θ; ``count`` = steps written.
    """
    return _dtype(
        [
            ("count", "u8"),
            ("time_s", "f8"),
            ("theta_time_s", "f8"),
            ("goal_index", "i8"),
            ("theta", "f8", (n,)),
            ("theta_dot_meas", "f8", (n,)),
            ("theta_dot_cmd", "f8", (n,)),
            ("x", "f8", (m,)),
            ("p", "f8", (k,)),
            ("q", "f8", (k,)),
            ("cos_mu", "f8"),
            ("mu", "f8"),
            ("epsilon", "f8"),
            ("rank", "i4"),
            ("anchors", "i4"),
            ("goal_time", "f8"),
            ("scale", "f8"),
            ("mode", "i4"),
            ("status", "i4"),
        ]
    )


#: Fields every module publishes about its fixed-rate loop (see :mod:`.loops`).
_LOOP_FIELDS: list[tuple[Any, ...]] = [
    ("phase", "i4"),
    ("pid", "i8"),
    ("rate_hz", "f8"),
    ("heartbeat_s", "f8"),
    ("ticks", "u8"),
    ("last_index", "i8"),
    ("overruns", "u8"),
    ("skipped", "u8"),
    ("max_lateness_s", "f8"),
    ("max_period_error_s", "f8"),
    ("sum_sq_period_error_s2", "f8"),
    ("period_error_counts", "u8", (PERIOD_ERROR_BINS,)),
    ("rss_bytes", "u8"),
    ("peak_rss_bytes", "u8"),
    ("error", f"S{ERROR_TEXT_BYTES}"),
    ("messages_dropped", "u8"),
    ("messages_late", "u8"),
    ("messages_refused", "u8"),
]

#: Module-specific counters, after the loop fields.
MODULE_EXTRAS: dict[str, list[tuple[str, str]]] = {
    ARM: [
        ("sim_time_s", "f8"),
        ("commands_received", "u8"),
        ("commands_rejected", "u8"),
        ("commands_latched", "u8"),
        ("speed_saturations", "u8"),
        ("limit_stops", "u8"),
        ("command_expiries", "u8"),
        ("halted", "u1"),
        ("read_failures", "u8"),
    ],
    RELAY: [
        ("stale", "u1"),
        ("stale_events", "u8"),
        ("commands_forwarded", "u8"),
        ("commands_renewed", "u8"),
        ("stops_sent", "u8"),
        ("last_source_time_s", "f8"),
        ("read_failures", "u8"),
    ],
    CONTROLLER: [
        ("steps", "u8"),
        ("status", "i4"),
        ("stale_inputs", "u8"),
        ("max_input_age_s", "f8"),
        ("read_failures", "u8"),
    ],
    SEQUENCER: [("goals_written", "u8"), ("goal_index", "i8")],
    RECORDER: [
        ("rows_written", "u8"),
        ("gaps", "u8"),
        ("rows_missing", "u8"),
        ("read_failures", "u8"),
    ],
}


def module_state_dtype(module: str) -> np.dtype[np.void]:
    """A module's own state: the loop fields (ticks, missed deadlines = overruns + skipped,
    lateness and period-error statistics, the period-error histogram over
    :data:`PERIOD_ERROR_EDGES_S`), memory, phase and error text, the messages of the records
    it reads that its transport dropped, delivered late or refused (:mod:`.records`; always 0
    on shared memory), then its extras."""
    if module not in MODULE_EXTRAS:
        raise RuntimeSystemError(f"unknown module {module!r}; known: {', '.join(MODULES)}")
    return _dtype(_LOOP_FIELDS + list(MODULE_EXTRAS[module]))


def system_layouts(n: int, m: int, k: int) -> dict[str, RecordLayout]:
    """Every record of a run for a robot with n joints, m task rows and k₀ = k: name → layout."""
    layouts = {
        CONTROL: RecordLayout("control", control_dtype(), LAUNCHER),
        GOAL: RecordLayout("arm_goal", goal_dtype(n, m, k), SEQUENCER),
        COMMAND: RecordLayout("joint_command", command_dtype(n), CONTROLLER),
        STATE: RecordLayout("arm_state", arm_state_dtype(n, m, k), CONTROLLER),
        HOST_COMMAND: RecordLayout("host_command", host_command_dtype(n), RELAY),
        JOINTS: RecordLayout("joint_readings", joints_dtype(n), ARM),
    }
    for module in MODULES:
        layouts[status_record(module)] = RecordLayout(
            f"state_{module}", module_state_dtype(module), module
        )
    return layouts
