"""The paper's Control module (``relay``): forwards commands to the host interface and is the
watchdog on their age."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from ...control import JointCommand
from ..layout import COMMAND, HOST_COMMAND
from ..loops import Clock, Tick
from ..options import ModuleConfig
from ..process import ModuleBody
from ..records import Record, RecordReader
from .common import write_command


class RelayModule(ModuleBody):
    """The paper's Control module: forwards commands, and is the watchdog on their age.

    The relay sends the arm exactly one host command per tick, time-stamped with the time it
    writes it: the arm executes each only for its validity (``ArmOptions.command_validity_s``),
    so the stream must not pause.  It is a new controller command if there is one; else the
    held one, renewed (``commands_renewed``), while it is fresh; else stop.

    A command is stale when, at a relay tick at time t, the newest controller command was
    written before t − N·T_r (N = ``stale_periods``, T_r the relay period).  Then the relay
    sends zero velocity, sets ``stale`` (counting one ``stale_events``) and keeps sending stop
    until a new command arrives.  Since ticks are T_r apart, the stop is sent at most
    (N + 1)·T_r (plus that tick's period error) after the last command was written.
    """

    def __init__(self, config: ModuleConfig, records: Mapping[str, Record]) -> None:
        super().__init__(config, records)
        self.command = RecordReader(records[COMMAND])
        self.host = records[HOST_COMMAND]
        self.buf = self.host.layout.empty()
        self.stale_after_s = self.options.stale_periods / self.options.relay_rate_hz
        self.source_count = 0
        self.source_time_s = -math.inf
        self.stale = True
        self.stale_since_s = 0.0  # stale from the start until the first command
        self.stale_events = 0
        self.forwarded = 0
        self.renewed = 0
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
            self.stale_since_s = now
            self.stale_events += 1
        if self.stale:
            self._send_stop(now, tick.deadline_s, stale=True)
        else:
            self._renew(now, tick.deadline_s)

    def _renew(self, now: float, deadline: float) -> None:
        buf = self.buf  # still holds the last command forwarded
        buf["count"] = int(buf["count"]) + 1
        buf["time_s"] = now
        buf["deadline_s"] = deadline
        self.host.write(buf)
        self.renewed += 1

    def _send(self, cmd: NDArray[np.void], now: float, deadline: float) -> None:
        buf = self.buf
        buf["count"] = int(buf["count"]) + 1
        buf["time_s"] = now
        buf["deadline_s"] = deadline
        buf["source_count"] = self.source_count
        buf["source_time_s"] = self.source_time_s
        buf["stale"] = 0
        buf["stale_since_s"] = math.nan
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
        buf["stale_since_s"] = self.stale_since_s if stale else math.nan
        write_command(self.host, buf, JointCommand.stop(self.spec.robot.n))
        self.stops += 1

    def close(self) -> None:
        """Leave the arm commanded to stop when the relay ends (normally or not)."""
        now = self._clock() if self._clock is not None else 0.0
        self._send_stop(now, now, stale=False)

    def extras(self, state: NDArray[np.void]) -> None:
        state["stale"] = int(self.stale)
        state["stale_events"] = self.stale_events
        state["commands_forwarded"] = self.forwarded
        state["commands_renewed"] = self.renewed
        state["stops_sent"] = self.stops
        state["last_source_time_s"] = self.source_time_s
        state["read_failures"] = self.command.failures
