"""The paper's Capture (``recorder``): samples goal and state into ``samples.csv`` (the layout
of :func:`selfmotion.recording.sample_columns`, as the lock-step runner writes) and the joint
readings into ``joints.csv`` (:func:`joint_columns`), flushed after every row, so a killed
recorder loses at most the row in progress.

The goal columns hold the setpoint at the time of the measured θ of the state record
(``theta_time_s``): a streamed setpoint is taken there along its twist
(:func:`~.sequencer.setpoint_from_record`), and the tracking error columns compare that θ's
hand pose and p with it (:func:`selfmotion.setpoints.tracking_errors`), as the lock-step runner
does.  For ``arm_backend = "mujoco"`` the rows end with the joint torques of the arm's newest
reading.

**Gaps are logged, never silent.**  Row k belongs to tick k at time k·T (T = 1/record_hz).
A tick the recorder could not run (its loop skipped it: the process was late, stopped or
starved) leaves a row missing from both files; it cannot be filled afterwards (the records
hold only their newest value), so it is logged as a gap in ``gaps.csv``
(:data:`GAP_COLUMNS`: ``first_time`` and ``last_time`` of the missing rows [s], ``rows``
missing, ``trailing`` = 0) when the recorder runs again, and the next ``joints.csv`` row
carries the count in its ``gap_rows`` column.  Rows missing at the end — the recorder stopped,
stalled or was killed before the run's end — are appended with ``trailing`` = 1 by the launcher
once the recorder has exited (:func:`append_gap`).  So samples + missing rows = ticks
scheduled, always.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path
from typing import IO

import numpy as np
from numpy.typing import NDArray

from ...control.codes import ModeCode, StatusCode
from ...recording import sample_columns, sample_row
from ...setpoints import tracking_errors
from ..layout import COMMAND, GOAL, JOINTS, STATE
from ..loops import Clock, Tick
from ..options import ModuleConfig, sequencer_rate_hz
from ..process import ModuleBody
from ..records import Record, RecordReader
from .sequencer import STREAM_STALL_PERIODS, setpoint_from_record

#: File names the recorder writes in the output folder.
SAMPLES_FILE = "samples.csv"
JOINTS_FILE = "joints.csv"
GAPS_FILE = "gaps.csv"

#: Columns of ``gaps.csv`` (module docstring).
GAP_COLUMNS = ("first_time", "last_time", "rows", "trailing")


def append_gap(
    fh: IO[str], first_index: int, last_index: int, rate_hz: float, trailing: bool
) -> None:
    """Append the gap of rows ``first_index`` … ``last_index`` (ticks of a loop at ``rate_hz``)
    to an open ``gaps.csv`` and flush it."""
    csv.writer(fh).writerow(
        [first_index / rate_hz, last_index / rate_hz, last_index - first_index + 1, int(trailing)]
    )
    fh.flush()


def joint_columns(n: int) -> list[str]:
    """Columns of ``joints.csv``.

    The recorder's sample ``time``; the arm's reading (``arm_time``, θ_1..θ_n [rad],
    θ̇_1..θ̇_n [rad/s]); the host command it holds (``received_count``, ``_mode``, ``_time``
    the relay wrote it, ``_source_time`` of the controller command behind it, ``_stale`` and
    ``_stale_since``: when the relay's watchdog first sent its stop); the mode it executes
    (``active_mode``), whether that command has ``expired`` (the arm stops by itself) and
    whether the arm is ``halted`` (by the launcher); the newest controller command
    (``command_count``, ``command_time``, ``command_mode``); ``gap_rows``, the rows missing
    just before this one (module docstring).  Modes are
    :class:`~selfmotion.control.codes.ModeCode` values.
    """
    return (
        ["time", "arm_time"]
        + [f"theta_{i + 1}" for i in range(n)]
        + [f"theta_dot_{i + 1}" for i in range(n)]
        + [
            "received_count",
            "received_mode",
            "received_time",
            "received_source_time",
            "received_stale",
            "received_stale_since",
        ]
        + ["active_mode", "expired", "halted", "command_count", "command_time", "command_mode"]
        + ["gap_rows"]
    )


class RecorderModule(ModuleBody):
    """The paper's Capture: one row per tick into each file, flushed at once; a gap logged."""

    def __init__(self, config: ModuleConfig, records: Mapping[str, Record]) -> None:
        super().__init__(config, records)
        robot = self.spec.robot
        self.n, self.m, self.k = robot.n, robot.m, max(robot.n - robot.m, 0)
        self.state = RecordReader(records[STATE])
        self.goal = RecordReader(records[GOAL])
        self.joints = RecordReader(records[JOINTS])
        self.command = RecordReader(records[COMMAND])
        self.torques = self.spec.arm_backend == "mujoco"
        self._stream_age_s = STREAM_STALL_PERIODS / sequencer_rate_hz(self.spec, self.options)
        self.rows = 0
        self.gaps = 0
        self.rows_missing = 0
        self._last_index = -1
        self._files: list[IO[str]] = []

    @property
    def rate_hz(self) -> float:
        return self.spec.record_rate_hz

    def setup(self) -> None:
        # The tracking error's forward kinematics, once before the loop (it may compile the
        # chain's kernel on first use).
        theta0 = self.spec.theta0
        start = self.spec.robot.fk(theta0)
        tracking_errors(self.spec.robot, theta0, np.zeros(self.k), start, np.zeros(self.k))
        out = Path(self.config.out_dir)
        out.mkdir(parents=True, exist_ok=True)
        self._samples_fh = open(out / SAMPLES_FILE, "w", newline="")
        self._files.append(self._samples_fh)
        self._joints_fh = open(out / JOINTS_FILE, "w", newline="")
        self._files.append(self._joints_fh)
        self._gaps_fh = open(out / GAPS_FILE, "w", newline="")
        self._files.append(self._gaps_fh)
        csv.writer(self._gaps_fh).writerow(GAP_COLUMNS)
        self._samples = csv.writer(self._samples_fh)
        self._joints = csv.writer(self._joints_fh)
        self._samples.writerow(sample_columns(self.n, self.m, self.k, torques=self.torques))
        self._joints.writerow(joint_columns(self.n))
        for fh in self._files:
            fh.flush()

    def tick(self, tick: Tick, clock: Clock) -> None:
        missing = tick.index - self._last_index - 1
        if missing > 0:
            append_gap(self._gaps_fh, self._last_index + 1, tick.index - 1, self.rate_hz, False)
            self.gaps += 1
            self.rows_missing += missing
        self._last_index = tick.index
        for reader in (self.state, self.goal, self.joints, self.command):
            reader.refresh()
        t = tick.deadline_s
        s, g, j, c = self.state.value, self.goal.value, self.joints.value, self.command.value
        if int(s["count"]) > 0:
            robot = self.spec.robot
            goal_x, goal_p = np.full(self.m, np.nan), np.full(self.k, np.nan)
            twist = p_rate = errors = None
            if int(g["count"]) > 0:
                theta = np.array(s["theta"])
                sp, _ = setpoint_from_record(g, float(s["theta_time_s"]), self._stream_age_s)
                goal_x, goal_p = robot.task.coordinates(sp.pose), sp.p
                feed = sp.goal(robot.task)
                twist, p_rate = feed.twist, feed.p_rate
                errors = tracking_errors(robot, theta, np.array(s["p"]), sp.pose, sp.p)
            self._samples.writerow(
                sample_row(
                    t,
                    s["theta"],
                    s["x"],
                    goal_x,
                    s["p"],
                    s["q"],
                    goal_p,
                    s["theta_dot_cmd"],
                    s["theta_dot_meas"],
                    float(s["cos_mu"]),
                    float(s["mu"]),
                    float(s["epsilon"]),
                    int(s["rank"]),
                    int(s["anchors"]),
                    float(s["goal_time"]),
                    float(s["scale"]),
                    ModeCode(int(s["mode"])).label,
                    StatusCode(int(s["status"])).label,
                    twist,
                    p_rate,
                    errors,
                    np.array(j["torque"]) if self.torques else None,
                )
            )
            self._samples_fh.flush()
            self.rows += 1
        row = (
            [t, float(j["time_s"])]
            + [float(v) for v in j["theta"]]
            + [float(v) for v in j["theta_dot"]]
        )
        row += [float(j["received_count"]), float(j["received_mode"]), float(j["received_time_s"])]
        row += [
            float(j["received_source_time_s"]),
            float(j["received_stale"]),
            float(j["received_stale_since_s"]),
            float(j["active_mode"]),
            float(j["expired"]),
            float(j["halted"]),
        ]
        row += [float(c["count"]), float(c["time_s"]), float(c["mode"]), float(missing)]
        self._joints.writerow(row)
        self._joints_fh.flush()

    def close(self) -> None:
        for fh in self._files:
            fh.close()
        self._files.clear()

    def extras(self, state: NDArray[np.void]) -> None:
        state["rows_written"] = self.rows
        state["gaps"] = self.gaps
        state["rows_missing"] = self.rows_missing
        state["read_failures"] = sum(
            r.failures for r in (self.state, self.goal, self.joints, self.command)
        )
