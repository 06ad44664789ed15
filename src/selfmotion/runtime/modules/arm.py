"""The host interface module (``arm``): the experiment's arm host interface in real time —
:class:`~selfmotion.arm.SimulatedArm`, or :class:`~selfmotion.mujoco_arm.MujocoArm` for
``arm_backend = "mujoco"`` (both :class:`~selfmotion.arm.HostInterface`).

Each tick, in this order:

1. advance the simulated arm to the current time under the command it holds — after a stall of
   this process that is the whole stall, during which the arm's own command validity
   (``ArmOptions.command_validity_s``) stops it, as a real arm's interface would have while
   nobody was looking;
2. take the newest host command from the relay, time-stamped with the relay's write time, so
   the arm executes it only for its validity (:meth:`SimulatedArm.send`);
3. obey the launcher's halt (control record): :meth:`SimulatedArm.halt` once, and from then on
   record the host commands that arrive without executing them;
4. publish the joint readings (with ``expired`` and ``halted`` flags).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from ...control import JointCommand
from ...control.codes import ModeCode
from ...errors import JointLimitError
from ...lockstep import make_arm
from ..layout import CONTROL, HOST_COMMAND, JOINTS
from ..loops import Clock, Tick
from ..options import ModuleConfig
from ..process import ModuleBody
from ..records import Record, RecordReader


class ArmModule(ModuleBody):
    """The simulated host interface: :class:`~selfmotion.arm.SimulatedArm` in real time."""

    def __init__(self, config: ModuleConfig, records: Mapping[str, Record]) -> None:
        super().__init__(config, records)
        self.arm = make_arm(
            self.spec.arm_backend, self.spec.robot, self.spec.theta0, self.spec.arm_options
        )
        self.host = RecordReader(records[HOST_COMMAND])
        self.control = RecordReader(records[CONTROL])
        self.joints = records[JOINTS]
        self.buf = self.joints.layout.empty()
        self.received = 0
        self.rejected = 0
        self.halted = False

    @property
    def rate_hz(self) -> float:
        return self.options.arm_rate_hz

    def setup(self) -> None:
        self._publish(0.0)

    def tick(self, tick: Tick, clock: Clock) -> None:
        self.arm.advance(max(clock(), self.arm.time_s))
        if self.host.refresh():
            hc = self.host.value
            if int(hc["count"]) != int(self.buf["received_count"]):
                self._receive(hc)
        if not self.halted and self.control.refresh() and int(self.control.value["halt"]):
            self.arm.halt()
            self.halted = True
        self._publish(clock())

    def _receive(self, hc: NDArray[np.void]) -> None:
        if not self.halted:
            command = JointCommand(ModeCode(int(hc["mode"])).label, np.array(hc["values"]))
            sent_s = float(hc["time_s"])
            try:
                self.arm.send(command, sent_s=sent_s)
            except JointLimitError:
                # The host interface rejects a position command beyond a limit and holds still.
                self.rejected += 1
                self.arm.send(JointCommand.stop(self.spec.robot.n), sent_s=sent_s)
        self.received += 1
        buf = self.buf
        buf["received_count"] = hc["count"]
        buf["received_mode"] = hc["mode"]
        buf["received_time_s"] = hc["time_s"]
        buf["received_source_time_s"] = hc["source_time_s"]
        buf["received_stale"] = hc["stale"]
        buf["received_stale_since_s"] = hc["stale_since_s"]

    def _publish(self, wall_s: float) -> None:
        reading = self.arm.read()
        buf = self.buf
        buf["count"] = int(buf["count"]) + 1
        buf["time_s"] = reading.time_s
        buf["wall_s"] = wall_s
        buf["theta"] = reading.theta
        buf["theta_dot"] = reading.theta_dot
        buf["active_mode"] = ModeCode.of(self.arm.active_command.mode)
        buf["expired"] = int(self.arm.expired)
        buf["halted"] = int(self.halted)
        buf["torque"] = np.nan if reading.torque is None else reading.torque
        self.joints.write(buf)

    def extras(self, state: NDArray[np.void]) -> None:
        state["sim_time_s"] = self.arm.time_s
        state["commands_received"] = self.received
        state["commands_rejected"] = self.rejected
        state["commands_latched"] = self.arm.commands_latched
        state["speed_saturations"] = self.arm.speed_saturations
        state["limit_stops"] = self.arm.limit_stops
        state["command_expiries"] = self.arm.command_expiries
        state["halted"] = int(self.halted)
        state["read_failures"] = self.host.failures + self.control.failures
