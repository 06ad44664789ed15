"""The paper's Monitor_x (``sequencer``): writes each goal of the experiment into the goal
record at its time."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from ..layout import GOAL
from ..loops import Clock, Tick
from ..options import ModuleConfig
from ..process import ModuleBody
from ..records import Record


class SequencerModule(ModuleBody):
    """The paper's Monitor_x: goal i is written at the first tick at or after its time t_i."""

    def __init__(self, config: ModuleConfig, records: Mapping[str, Record]) -> None:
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
