"""The paper's Capture (``recorder``): samples goal and state into ``samples.csv`` (the layout
of :func:`selfmotion.recording.sample_columns`, as the lock-step runner writes) and the joint
readings into ``joints.csv`` (:func:`joint_columns`), flushed after every row, so a killed
recorder loses at most the row in progress."""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path
from typing import IO

import numpy as np
from numpy.typing import NDArray

from ...control.codes import ModeCode, StatusCode
from ...recording import sample_columns, sample_row
from ..layout import COMMAND, GOAL, JOINTS, STATE
from ..loops import Clock, Tick
from ..options import ModuleConfig
from ..process import ModuleBody
from ..seqlock import RecordReader, SeqlockRecord

#: File names the recorder writes in the output folder.
SAMPLES_FILE = "samples.csv"
JOINTS_FILE = "joints.csv"


def joint_columns(n: int) -> list[str]:
    """Columns of ``joints.csv``: the recorder's sample ``time``, the arm's reading (``arm_time``,
    θ_1..θ_n [rad], θ̇_1..θ̇_n [rad/s]), the host command it holds (``received_count``, ``_mode``,
    ``_time`` the relay wrote it, ``_source_time`` of the controller command behind it,
    ``_stale``), the mode it executes (``active_mode``), and the newest controller command
    (``command_count``, ``command_time``, ``command_mode``).  Modes are
    :class:`~selfmotion.control.codes.ModeCode` values."""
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
        ]
        + ["active_mode", "command_count", "command_time", "command_mode"]
    )


class RecorderModule(ModuleBody):
    """The paper's Capture: one row per tick into each file, flushed at once."""

    def __init__(self, config: ModuleConfig, records: Mapping[str, SeqlockRecord]) -> None:
        super().__init__(config, records)
        robot = self.spec.robot
        self.n, self.m, self.k = robot.n, robot.m, max(robot.n - robot.m, 0)
        self.state = RecordReader(records[STATE])
        self.goal = RecordReader(records[GOAL])
        self.joints = RecordReader(records[JOINTS])
        self.command = RecordReader(records[COMMAND])
        self.rows = 0
        self._files: list[IO[str]] = []

    @property
    def rate_hz(self) -> float:
        return self.spec.record_rate_hz

    def setup(self) -> None:
        out = Path(self.config.out_dir)
        out.mkdir(parents=True, exist_ok=True)
        self._samples_fh = open(out / SAMPLES_FILE, "w", newline="")
        self._files.append(self._samples_fh)
        self._joints_fh = open(out / JOINTS_FILE, "w", newline="")
        self._files.append(self._joints_fh)
        self._samples = csv.writer(self._samples_fh)
        self._joints = csv.writer(self._joints_fh)
        self._samples.writerow(sample_columns(self.n, self.m, self.k))
        self._joints.writerow(joint_columns(self.n))
        for fh in self._files:
            fh.flush()

    def tick(self, tick: Tick, clock: Clock) -> None:
        for reader in (self.state, self.goal, self.joints, self.command):
            reader.refresh()
        t = tick.deadline_s
        s, g, j, c = self.state.value, self.goal.value, self.joints.value, self.command.value
        if int(s["count"]) > 0:
            has_goal = int(g["count"]) > 0
            self._samples.writerow(
                sample_row(
                    t,
                    s["theta"],
                    s["x"],
                    g["x"] if has_goal else np.full(self.m, np.nan),
                    s["p"],
                    s["q"],
                    g["p"] if has_goal else np.full(self.k, np.nan),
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
            float(j["active_mode"]),
        ]
        row += [float(c["count"]), float(c["time_s"]), float(c["mode"])]
        self._joints.writerow(row)
        self._joints_fh.flush()

    def close(self) -> None:
        for fh in self._files:
            fh.close()
        self._files.clear()

    def extras(self, state: NDArray[np.void]) -> None:
        state["rows_written"] = self.rows
        state["read_failures"] = sum(
            r.failures for r in (self.state, self.goal, self.joints, self.command)
        )
