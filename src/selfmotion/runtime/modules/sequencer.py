"""The paper's Monitor_x (``sequencer``): writes each goal of the experiment into the goal
record at its time, and streams its segments' setpoints at the controller's rate.

The timeline is :class:`~selfmotion.setpoints.SetpointStream`'s, as in the lock-step runner: a
step goal is written once, at the first tick at or after its time; while a segment runs the
sequencer writes its setpoint at every tick (it ticks at the controller's rate then,
:func:`~..options.sequencer_rate_hz`), stamped with the tick's time ``setpoint_s``, with the
feed-forward (twist, ṗ) and the setpoint a prediction ahead (``ahead_*``), and slows the
segment's clock by the speed scale the controller last wrote in its state record.

Readers take a streamed setpoint to their own time along its twist (:func:`goal_from_record`
for the controller, :func:`setpoint_from_record` for the recorder): the sequencer and the
controller tick at the same rate but not in phase, so the newest setpoint is up to one period
old (or, if the controller ticks first, a little from the future).  A streamed setpoint older
than :data:`STREAM_STALL_PERIODS` sequencer periods (the sequencer stalled) is taken that far
and then held without feed-forward, so the arm comes to rest on the path instead of running
on.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from ...control import ArmGoal
from ...kinematics import Chain
from ...paths import Setpoint
from ...setpoints import SetpointStream, StreamPoint, extrapolate
from ..layout import GOAL, STATE
from ..loops import Clock, Tick
from ..options import ModuleConfig, sequencer_rate_hz
from ..process import ModuleBody
from ..records import Record, RecordReader

#: How many sequencer periods a reader extrapolates a streamed setpoint at most.
STREAM_STALL_PERIODS = 3


def setpoint_from_record(
    g: NDArray[np.void], time_s: float, max_age_s: float, ahead: bool = False
) -> tuple[Setpoint, bool]:
    """The setpoint of goal record ``g`` (``ahead``: its ``ahead_*`` fields) taken to
    experiment time ``time_s`` along its twist (module docstring), and whether it is fresh: a
    step goal always is; a streamed setpoint is taken at most ``max_age_s`` [s] either way and
    is stale (False) beyond it."""
    prefix = "ahead_" if ahead else ""
    sp = Setpoint(
        float(g["setpoint_s"]),
        np.array(g[f"{prefix}pose"], dtype=np.float64),
        np.array(g[f"{prefix}twist"], dtype=np.float64),
        np.array(g[f"{prefix}p"], dtype=np.float64),
        np.array(g[f"{prefix}p_rate"], dtype=np.float64),
        0.0,
    )
    if not int(g["streamed"]):
        return sp, True
    delta = time_s - sp.t_s
    fresh = abs(delta) <= max_age_s
    return extrapolate(sp, min(max(delta, -max_age_s), max_age_s)), fresh


def goal_from_record(
    g: NDArray[np.void], robot: Chain, time_s: float, max_age_s: float
) -> ArmGoal | None:
    """The controller's goal at experiment time ``time_s`` (its measured θ's time) from goal
    record ``g``: None before the first; a step goal as written (pose and p); a streamed
    setpoint's ``ahead`` setpoint taken to ``time_s`` with its feed-forward, or — stale —
    taken ``max_age_s`` and held without it (module docstring)."""
    if int(g["count"]) == 0:
        return None
    if not int(g["streamed"]):
        return ArmGoal(pose=np.array(g["pose"]), p=np.array(g["p"]))
    sp, fresh = setpoint_from_record(g, time_s, max_age_s, ahead=True)
    if not fresh:
        return ArmGoal(pose=sp.pose, p=sp.p)
    return sp.goal(robot.task)


def pack_point(buf: NDArray[np.void], point: StreamPoint, robot: Chain, time_s: float) -> None:
    """Fill the setpoint fields of goal record ``buf`` from ``point`` at tick time ``time_s``."""
    buf["index"] = point.index
    buf["time_s"] = point.entry_time_s
    buf["setpoint_s"] = time_s
    buf["streamed"] = int(point.streamed)
    for prefix, sp in (("", point.setpoint), ("ahead_", point.ahead)):
        buf[f"{prefix}pose"] = sp.pose
        buf[f"{prefix}p"] = sp.p
        buf[f"{prefix}twist"] = sp.twist
        buf[f"{prefix}p_rate"] = sp.p_rate
    buf["x"] = robot.task.coordinates(point.setpoint.pose)


class SequencerModule(ModuleBody):
    """The paper's Monitor_x: goal i is written at the first tick at or after its time t_i; a
    running segment's setpoint at every tick (module docstring)."""

    def __init__(self, config: ModuleConfig, records: Mapping[str, Record]) -> None:
        super().__init__(config, records)
        spec = self.spec
        self.goal = records[GOAL]
        self.state = RecordReader(records[STATE])
        self.buf = self.goal.layout.empty()
        self.buf["index"] = -1
        self.stream = SetpointStream(
            spec.robot, spec.schedule, spec.segments, spec.controller_options.prediction_s
        )
        self.written = 0
        self._scale = 1.0

    @property
    def rate_hz(self) -> float:
        return sequencer_rate_hz(self.spec, self.options)

    def setup(self) -> None:
        self._publish_due(0.0, 0.0)

    def tick(self, tick: Tick, clock: Clock) -> None:
        self._publish_due(tick.deadline_s, clock())

    def _publish_due(self, time_s: float, now: float) -> None:
        if self.state.refresh() and int(self.state.value["count"]) > 0:
            self._scale = max(1.0, float(self.state.value["scale"]))
        point = self.stream.at(time_s, self._scale)
        if point is None:
            return
        buf = self.buf
        if point.index == int(buf["index"]) and not point.streamed and not int(buf["streamed"]):
            return  # a step goal or a segment's held end, already written
        pack_point(buf, point, self.spec.robot, time_s)
        buf["count"] = int(buf["count"]) + 1
        buf["written_s"] = now
        self.goal.write(buf)
        self.written += 1

    def extras(self, state: NDArray[np.void]) -> None:
        state["goals_written"] = self.written
        state["goal_index"] = int(self.buf["index"])
