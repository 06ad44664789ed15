"""The module processes of the running system (paper Sec. 3, Fig. 4), one class each.

Each tick (paper's name → ours):

* host interface → ``arm``: apply the newest host command to :class:`SimulatedArm`, advance it
  to the current time, publish the joint readings.
* Control → ``relay``: forward a new controller command to the host interface; if the newest
  one is older than ``stale_periods`` relay periods, command zero velocity and flag ``stale``
  (the watchdog).
* Control_x → ``controller``: read goal and measured θ, run :meth:`Controller.step` (Sec. 2.4,
  Eqs. 25, 37–38, 59–65), write the JointCommand and ArmState records.
* Monitor_x → ``sequencer``: write each goal of the experiment into the goal record at its time.
* Capture → ``recorder``: sample goal and state into ``samples.csv`` (the layout of
  :func:`selfmotion.recording.sample_columns`, as the lock-step runner writes) and the joint
  readings into ``joints.csv`` (:func:`joint_columns`), flushed after every row, so a killed
  recorder loses at most the row in progress.

Rates: controller and recorder from the experiment file, the others from
:class:`~.options.RuntimeOptions`.  :func:`module_main` is the target of every module process.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Mapping
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..arm import SimulatedArm
from ..control import ArmGoal, Controller, ControllerState, JointCommand, StepInfo
from ..control.codes import ModeCode, StatusCode
from ..errors import JointLimitError, RuntimeSystemError
from ..recording import sample_columns, sample_row
from .layout import (
    ARM,
    COMMAND,
    CONTROLLER,
    GOAL,
    HOST_COMMAND,
    JOINTS,
    RECORDER,
    RELAY,
    SEQUENCER,
    STATE,
)
from .loops import Clock, Tick
from .options import ModuleConfig
from .process import ModuleBody, run_module
from .seqlock import RecordReader, SeqlockRecord

if TYPE_CHECKING:
    from ..fast import FastController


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


def _write_command(record: SeqlockRecord, buf: NDArray[np.void], command: JointCommand) -> None:
    buf["mode"] = ModeCode.of(command.mode)
    buf["values"] = command.values
    record.write(buf)


class ArmModule(ModuleBody):
    """The simulated host interface: :class:`~selfmotion.arm.SimulatedArm` in real time."""

    def __init__(self, config: ModuleConfig, records: Mapping[str, SeqlockRecord]) -> None:
        super().__init__(config, records)
        self.arm = SimulatedArm(self.spec.robot, self.spec.theta0, self.spec.arm_options)
        self.host = RecordReader(records[HOST_COMMAND])
        self.joints = records[JOINTS]
        self.buf = self.joints.layout.empty()
        self.received = 0
        self.rejected = 0

    @property
    def rate_hz(self) -> float:
        return self.options.arm_rate_hz

    def setup(self) -> None:
        self._publish(0.0)

    def tick(self, tick: Tick, clock: Clock) -> None:
        if self.host.refresh():
            hc = self.host.value
            if int(hc["count"]) != int(self.buf["received_count"]):
                self._receive(hc)
        self.arm.advance(max(clock(), self.arm.time_s))
        self._publish(clock())

    def _receive(self, hc: NDArray[np.void]) -> None:
        command = JointCommand(ModeCode(int(hc["mode"])).label, np.array(hc["values"]))
        try:
            self.arm.send(command)
        except JointLimitError:
            # The host interface rejects a position command beyond a limit and holds still.
            self.rejected += 1
            self.arm.send(JointCommand.stop(self.spec.robot.n))
        self.received += 1
        buf = self.buf
        buf["received_count"] = hc["count"]
        buf["received_mode"] = hc["mode"]
        buf["received_time_s"] = hc["time_s"]
        buf["received_source_time_s"] = hc["source_time_s"]
        buf["received_stale"] = hc["stale"]

    def _publish(self, wall_s: float) -> None:
        reading = self.arm.read()
        buf = self.buf
        buf["count"] = int(buf["count"]) + 1
        buf["time_s"] = reading.time_s
        buf["wall_s"] = wall_s
        buf["theta"] = reading.theta
        buf["theta_dot"] = reading.theta_dot
        buf["active_mode"] = ModeCode.of(self.arm.active_command.mode)
        self.joints.write(buf)

    def extras(self, state: NDArray[np.void]) -> None:
        state["sim_time_s"] = self.arm.time_s
        state["commands_received"] = self.received
        state["commands_rejected"] = self.rejected
        state["commands_latched"] = self.arm.commands_latched
        state["speed_saturations"] = self.arm.speed_saturations
        state["limit_stops"] = self.arm.limit_stops
        state["read_failures"] = self.host.failures


class RelayModule(ModuleBody):
    """The paper's Control module: forwards commands, and is the watchdog on their age.

    A command is stale when, at a relay tick at time t, the newest controller command was
    written before t − N·T_r (N = ``stale_periods``, T_r the relay period).  Then the relay
    sends zero velocity once and sets ``stale`` until a new command arrives.  Since ticks are
    T_r apart, the stop is sent at most (N + 1)·T_r (plus that tick's period error) after the
    last command was written.
    """

    def __init__(self, config: ModuleConfig, records: Mapping[str, SeqlockRecord]) -> None:
        super().__init__(config, records)
        self.command = RecordReader(records[COMMAND])
        self.host = records[HOST_COMMAND]
        self.buf = self.host.layout.empty()
        self.stale_after_s = self.options.stale_periods / self.options.relay_rate_hz
        self.source_count = 0
        self.source_time_s = -math.inf
        self.stale = True
        self.stale_events = 0
        self.forwarded = 0
        self.stops = 0
        self._clock: Clock | None = None

    @property
    def rate_hz(self) -> float:
        return self.options.relay_rate_hz

    def setup(self) -> None:
        self._send_stop(0.0, 0.0, stale=True)

    def tick(self, tick: Tick, clock: Clock) -> None:
        self._clock = clock
        now = clock()
        if self.command.refresh():
            cmd = self.command.value
            count = int(cmd["count"])
            if count != self.source_count and count > 0:
                self.source_count = count
                self.source_time_s = float(cmd["time_s"])
                self.stale = False
                self._send(cmd, now, tick.deadline_s)
                return
        if not self.stale and now - self.source_time_s > self.stale_after_s:
            self.stale = True
            self.stale_events += 1
            self._send_stop(now, tick.deadline_s, stale=True)

    def _send(self, cmd: NDArray[np.void], now: float, deadline: float) -> None:
        buf = self.buf
        buf["count"] = int(buf["count"]) + 1
        buf["time_s"] = now
        buf["deadline_s"] = deadline
        buf["source_count"] = self.source_count
        buf["source_time_s"] = self.source_time_s
        buf["stale"] = 0
        buf["mode"] = cmd["mode"]
        buf["values"] = cmd["values"]
        self.host.write(buf)
        self.forwarded += 1

    def _send_stop(self, now: float, deadline: float, stale: bool) -> None:
        buf = self.buf
        buf["count"] = int(buf["count"]) + 1
        buf["time_s"] = now
        buf["deadline_s"] = deadline
        buf["source_count"] = self.source_count
        buf["source_time_s"] = self.source_time_s
        buf["stale"] = int(stale)
        _write_command(self.host, buf, JointCommand.stop(self.spec.robot.n))
        self.stops += 1

    def close(self) -> None:
        """Leave the arm commanded to stop when the relay ends (normally or not)."""
        now = self._clock() if self._clock is not None else 0.0
        self._send_stop(now, now, stale=False)

    def extras(self, state: NDArray[np.void]) -> None:
        state["stale"] = int(self.stale)
        state["stale_events"] = self.stale_events
        state["commands_forwarded"] = self.forwarded
        state["stops_sent"] = self.stops
        state["last_source_time_s"] = self.source_time_s
        state["read_failures"] = self.command.failures


class ControllerModule(ModuleBody):
    """The paper's Control_x: one :meth:`Controller.step` per tick on the newest goal and θ."""

    def __init__(self, config: ModuleConfig, records: Mapping[str, SeqlockRecord]) -> None:
        super().__init__(config, records)
        self.robot = self.spec.robot
        self.controller: Controller | FastController = Controller(
            self.robot, self.spec.controller_options
        )
        if self.options.fast_controller:
            from ..fast import FastController as _FastController

            self.controller = _FastController(self.robot, self.spec.controller_options)
        self.goal = RecordReader(records[GOAL])
        self.joints = RecordReader(records[JOINTS])
        self.command = records[COMMAND]
        self.state_record = records[STATE]
        self.cbuf = self.command.layout.empty()
        self.sbuf = self.state_record.layout.empty()
        self.dt = 1.0 / self.spec.controller_rate_hz
        self._goal_count = 0
        self._goal: ArmGoal | None = None
        self._goal_index = -1
        self._state: ControllerState | None = None
        self.status = StatusCode.IDLE

    @property
    def rate_hz(self) -> float:
        return self.spec.controller_rate_hz

    def setup(self) -> None:
        deadline = time.monotonic() + self.options.startup_timeout_s
        while not (self.joints.refresh() and int(self.joints.value["count"]) > 0):
            if time.monotonic() > deadline:
                raise RuntimeSystemError("controller: no joint reading from the arm")
            time.sleep(0.002)
        theta = np.array(self.joints.value["theta"])
        self._state = self.controller.start(theta)
        _, self._state, info = self.controller.step(self._state, None, theta, self.dt)
        self._write_state(0.0, theta, np.array(self.joints.value["theta_dot"]), info)

    def _current_goal(self) -> ArmGoal | None:
        if self.goal.refresh():
            g = self.goal.value
            count = int(g["count"])
            if count != self._goal_count:
                self._goal_count = count
                self._goal_index = int(g["index"])
                self._goal = ArmGoal(pose=np.array(g["pose"]), p=np.array(g["p"]))
        return self._goal

    def tick(self, tick: Tick, clock: Clock) -> None:
        goal = self._current_goal()
        if not self.joints.refresh():
            return  # no consistent reading: send nothing; the relay's watchdog acts if this lasts
        theta = np.array(self.joints.value["theta"])
        assert self._state is not None
        command, self._state, info = self.controller.step(self._state, goal, theta, self.dt)
        cbuf = self.cbuf
        cbuf["count"] = int(cbuf["count"]) + 1
        cbuf["time_s"] = clock()
        _write_command(self.command, cbuf, command)
        self._write_state(tick.woke_s, theta, np.array(self.joints.value["theta_dot"]), info)

    def _write_state(
        self,
        time_s: float,
        theta: NDArray[np.float64],
        theta_dot: NDArray[np.float64],
        info: StepInfo,
    ) -> None:
        s = self.sbuf
        s["count"] = int(s["count"]) + 1
        s["time_s"] = time_s
        s["goal_index"] = self._goal_index if info.status != "idle" else -1
        s["theta"] = theta
        s["theta_dot_meas"] = theta_dot
        s["theta_dot_cmd"] = info.theta_dot
        s["x"] = info.x
        s["p"] = info.p
        s["q"] = info.q
        s["cos_mu"] = info.cos_mu
        s["mu"] = info.mu
        s["epsilon"] = info.epsilon
        s["rank"] = info.rank
        s["anchors"] = info.anchors
        s["goal_time"] = info.goal_time
        s["scale"] = info.scale
        s["mode"] = ModeCode.of(info.mode)
        s["status"] = StatusCode.of(info.status)
        self.status = StatusCode.of(info.status)
        self.state_record.write(s)

    def extras(self, state: NDArray[np.void]) -> None:
        state["steps"] = int(self.sbuf["count"])
        state["status"] = self.status
        state["read_failures"] = self.goal.failures + self.joints.failures


class SequencerModule(ModuleBody):
    """The paper's Monitor_x: goal i is written at the first tick at or after its time t_i."""

    def __init__(self, config: ModuleConfig, records: Mapping[str, SeqlockRecord]) -> None:
        super().__init__(config, records)
        self.goal = records[GOAL]
        self.buf = self.goal.layout.empty()
        self.buf["index"] = -1
        self.next = 0
        self.written = 0

    @property
    def rate_hz(self) -> float:
        return self.options.sequencer_rate_hz

    def setup(self) -> None:
        self._publish_due(0.0, 0.0)

    def tick(self, tick: Tick, clock: Clock) -> None:
        self._publish_due(tick.deadline_s, clock())

    def _publish_due(self, time_s: float, now: float) -> None:
        schedule = self.spec.schedule
        due = self.next
        while due < len(schedule) and schedule[due].time_s <= time_s + 1e-9:
            due += 1
        if due == self.next:
            return
        index = due - 1  # goals due in the same tick: only the latest is current
        event = schedule[index]
        robot = self.spec.robot
        pose = event.goal.target_pose(robot)
        buf = self.buf
        buf["count"] = int(buf["count"]) + 1
        buf["index"] = index
        buf["time_s"] = event.time_s
        buf["written_s"] = now
        buf["pose"] = pose
        buf["x"] = robot.task.coordinates(pose)
        buf["p"] = event.goal.p
        self.goal.write(buf)
        self.next = due
        self.written += 1

    def extras(self, state: NDArray[np.void]) -> None:
        state["goals_written"] = self.written
        state["goal_index"] = int(self.buf["index"])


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


BODIES: dict[str, type[ModuleBody]] = {
    ARM: ArmModule,
    RELAY: RelayModule,
    CONTROLLER: ControllerModule,
    SEQUENCER: SequencerModule,
    RECORDER: RecorderModule,
}


def module_main(config: ModuleConfig) -> None:
    """Entry point of a module process: run the module named ``config.module`` to its end."""
    if config.module not in BODIES:
        raise RuntimeSystemError(f"unknown module {config.module!r}; known: {', '.join(BODIES)}")
    run_module(config, BODIES[config.module])
