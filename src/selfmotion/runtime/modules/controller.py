"""The paper's Control_x (``controller``): one controller step per tick (Sec. 2.4, Eqs. 25,
37–38, 59–65) on the newest goal and measured θ; writes the JointCommand and ArmState records.
A streamed setpoint (a segment) is taken to the measured θ's time along its feed-forward
(:func:`~.sequencer.goal_from_record`) and steps the tracking law."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ...control import ArmGoal, Controller, ControllerState, StepInfo
from ...control.codes import ModeCode, StatusCode
from ...errors import RuntimeSystemError
from ..layout import COMMAND, GOAL, JOINTS, STATE
from ..loops import Clock, Tick
from ..options import ModuleConfig, sequencer_rate_hz
from ..process import ModuleBody
from ..records import Record, RecordReader
from .common import write_command
from .sequencer import STREAM_STALL_PERIODS, goal_from_record

if TYPE_CHECKING:
    from ...fast import FastController


class ControllerModule(ModuleBody):
    """The paper's Control_x: one :meth:`Controller.step` per tick on the newest goal and θ.

    It steps only on a fresh joint reading: one the arm published at most ``stall_periods``
    arm periods ago (on the shared clock).  On an older one — the arm stalled, and stepping on
    frozen readings would keep commanding a motion nobody measures — it skips the step and
    sends nothing (counted in ``stale_inputs``), so the relay's watchdog stops the arm if this
    lasts, and the arm's own command validity if the relay cannot.
    """

    def __init__(self, config: ModuleConfig, records: Mapping[str, Record]) -> None:
        super().__init__(config, records)
        self.robot = self.spec.robot
        self.controller: Controller | FastController = Controller(
            self.robot, self.spec.controller_options
        )
        if self.options.fast_controller:
            from ...fast import FastController as _FastController

            self.controller = _FastController(self.robot, self.spec.controller_options)
        self.goal = RecordReader(records[GOAL])
        self.joints = RecordReader(records[JOINTS])
        self.command = records[COMMAND]
        self.state_record = records[STATE]
        self.cbuf = self.command.layout.empty()
        self.sbuf = self.state_record.layout.empty()
        self.dt = 1.0 / self.spec.controller_rate_hz
        self.input_tolerance_s = self.options.stall_periods / self.options.arm_rate_hz
        self.stale_inputs = 0
        self.max_input_age_s = 0.0
        self._goal_count = 0
        self._goal: ArmGoal | None = None
        self._goal_record: NDArray[np.void] | None = None
        self._theta_time_s = -math.inf
        self._stream_age_s = STREAM_STALL_PERIODS / sequencer_rate_hz(self.spec, self.options)
        self._goal_index = -1
        self._state: ControllerState | None = None
        self.status = StatusCode.IDLE

    @property
    def rate_hz(self) -> float:
        return self.spec.controller_rate_hz

    @property
    def wake_spin_s(self) -> float:
        return min(self.options.controller_spin_s, 0.5 / self.rate_hz)

    def setup(self) -> None:
        deadline = time.monotonic() + self.options.startup_timeout_s
        while not (self.joints.refresh() and int(self.joints.value["count"]) > 0):
            if time.monotonic() > deadline:
                raise RuntimeSystemError("controller: no joint reading from the arm")
            time.sleep(0.002)
        theta = np.array(self.joints.value["theta"])
        self._state = self.controller.start(theta)
        _, self._state, info = self.controller.step(self._state, None, theta, self.dt)
        self._theta_time_s = float(self.joints.value["time_s"])
        self._write_state(
            0.0,
            theta,
            np.array(self.joints.value["theta_dot"]),
            info,
            float(self.joints.value["time_s"]),
        )

    def _current_goal(self, theta_time_s: float) -> ArmGoal | None:
        if self.goal.refresh():
            g = self.goal.value
            count = int(g["count"])
            if count != self._goal_count:
                self._goal_count = count
                self._goal_index = int(g["index"])
                self._goal_record = g.copy()
                self._goal = goal_from_record(g, self.robot, theta_time_s, self._stream_age_s)
                return self._goal
        record = self._goal_record
        if record is not None and int(record["streamed"]):
            # The same streamed setpoint, taken to this reading's time.
            self._goal = goal_from_record(record, self.robot, theta_time_s, self._stream_age_s)
        return self._goal

    def tick(self, tick: Tick, clock: Clock) -> None:
        if not self.joints.refresh():
            return  # no consistent reading: send nothing; the relay's watchdog acts if this lasts
        age = clock() - float(self.joints.value["wall_s"])
        self.max_input_age_s = max(self.max_input_age_s, age)
        if age > self.input_tolerance_s:
            self.stale_inputs += 1
            return  # a reading that is not new: send nothing (class docstring)
        theta = np.array(self.joints.value["theta"])
        theta_time_s = float(self.joints.value["time_s"])
        goal = self._current_goal(theta_time_s)
        assert self._state is not None
        dt = self.dt
        if goal is not None and goal.moving and theta_time_s > self._theta_time_s:
            # The tracking law's prediction estimates θ̇ from this and the last step's θ: over
            # the time between the two readings, which a late or early tick makes differ from
            # the controller's period.
            dt = theta_time_s - self._theta_time_s
        self._theta_time_s = theta_time_s
        command, self._state, info = self.controller.step(self._state, goal, theta, dt)
        cbuf = self.cbuf
        cbuf["count"] = int(cbuf["count"]) + 1
        cbuf["time_s"] = clock()
        write_command(self.command, cbuf, command)
        self._write_state(
            tick.woke_s, theta, np.array(self.joints.value["theta_dot"]), info, theta_time_s
        )

    def _write_state(
        self,
        time_s: float,
        theta: NDArray[np.float64],
        theta_dot: NDArray[np.float64],
        info: StepInfo,
        theta_time_s: float,
    ) -> None:
        s = self.sbuf
        s["count"] = int(s["count"]) + 1
        s["time_s"] = time_s
        s["theta_time_s"] = theta_time_s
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
        state["stale_inputs"] = self.stale_inputs
        state["max_input_age_s"] = self.max_input_age_s
        state["read_failures"] = self.goal.failures + self.joints.failures
