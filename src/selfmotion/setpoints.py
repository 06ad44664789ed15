"""The setpoint stream: what the sequencer gives the controller at each tick (Sec. 3's remedy).

An experiment's timeline holds two kinds of entries, in time order:

* a **step goal** (:class:`GoalEvent`): written once at its time and held — the paper's aGoal,
  which the controller reaches in goal mode;
* a **segment** (:class:`SegmentEvent`): a trajectory of :mod:`selfmotion.paths` (a line, an arc,
  a hold of the pose while p moves) started at its time and streamed at the controller's rate:
  at every tick the setpoint — pose T(τ), p(τ) — with its feed-forward, the twist Q(τ) = [w; v]
  and ṗ(τ) (:meth:`selfmotion.paths.Setpoint.goal`), so the controller runs its tracking law
  θ̇ = E (Q_ff + gain Q) + F (ṗ_ff + self_motion_gain (p^G − p)).  After its end the end pose
  and p are held (at rest: a step goal).

:class:`SetpointStream` is the sequencer's logic, the same in the lock-step runner and in the
multi-process sequencer:

**Clock.**  A segment's clock τ starts at 0 at its time and advances by dt / s per tick, s =
``StepInfo.scale`` ≥ 1 of the controller's last step: when a speed limit binds, the controller
slows θ̇ uniformly by 1/s and the setpoint slows with it instead of running ahead of the arm
(time scaling, as :func:`selfmotion.tracking.track`).  A slowed segment delays what follows:
each entry starts at its time or when the segment before it has finished, whichever is later
(the setpoint stays continuous).

**Prediction.**  The goal given is the setpoint at τ + ``lead_s`` (the controller's
``prediction_s``: it evaluates its law where the arm will be while it executes the command);
the setpoint at τ is what the hand should be at now, which the recorder writes with the
tracking error (:func:`tracking_errors`).

**Between processes** the setpoint is stamped with the time it belongs to and the reader
extrapolates it along its twist to its own time (:func:`extrapolate`): T(t + δ) =
exp(δ hat(Q)) T(t), p(t + δ) = p(t) + δ ṗ (exact for a constant twist; the quintic and
trapezoidal laws change it slowly over the ≤ one period δ spans).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ._validate import FloatArray, is_number
from .control import ArmGoal
from .control.progress import pose_errors
from .errors import InvalidInputError
from .kinematics import Chain
from .lie import exp_se3
from .paths import Setpoint, Trajectory

#: Times closer than this [s] count as equal (tick times are sums of periods).
TIME_TOLERANCE_S = 1e-9


@dataclass(frozen=True, eq=False)
class GoalEvent:
    """A step goal that becomes active at ``time_s`` [s] (finite)."""

    time_s: float
    goal: ArmGoal

    def __post_init__(self) -> None:
        if not (is_number(self.time_s) and math.isfinite(self.time_s)):
            raise InvalidInputError(f"time_s: expected a finite time [s], got {self.time_s!r}")
        if not isinstance(self.goal, ArmGoal):
            raise InvalidInputError(f"goal: expected an ArmGoal, got {type(self.goal).__name__}")


@dataclass(frozen=True, eq=False)
class SegmentEvent:
    """A trajectory streamed from ``time_s`` [s] for its ``trajectory.duration`` [s]."""

    time_s: float
    trajectory: Trajectory

    def __post_init__(self) -> None:
        if not (is_number(self.time_s) and math.isfinite(self.time_s)):
            raise InvalidInputError(f"time_s: expected a finite time [s], got {self.time_s!r}")
        if not isinstance(self.trajectory, Trajectory):
            raise InvalidInputError(
                f"trajectory: expected a Trajectory, got {type(self.trajectory).__name__}"
            )

    @property
    def duration_s(self) -> float:
        """[s]."""
        return float(self.trajectory.duration)

    @property
    def end_s(self) -> float:
        """Its scheduled end [s] (later if time scaling slows it)."""
        return self.time_s + self.duration_s


Entry = GoalEvent | SegmentEvent


@dataclass(frozen=True, eq=False)
class StreamPoint:
    """The stream at one tick.

    ``index``: the entry in force (in :meth:`SetpointStream.entries` order); ``entry_time_s``
    its scheduled time; ``streamed``: a segment still running (the goal carries feed-forward);
    ``tau``: the segment's clock [s] (NaN for a step goal); ``setpoint``: the setpoint now
    (pose, twist [w; v], p, ṗ; a step goal's pose and p at rest); ``ahead``: the setpoint at τ +
    lead, which ``goal`` (the :class:`ArmGoal` given to the controller) holds.  For a step goal,
    ``goal`` is the entry's own goal and ``ahead`` is ``setpoint``.
    """

    index: int
    entry_time_s: float
    streamed: bool
    tau: float
    setpoint: Setpoint
    ahead: Setpoint
    goal: ArmGoal


def at_rest(time_s: float, pose: FloatArray, p: FloatArray) -> Setpoint:
    """The setpoint of a pose and p held still (zero twist and ṗ)."""
    return Setpoint(time_s, pose, np.zeros(6), p, np.zeros_like(p), 1.0)


def check_timeline(entries: Sequence[Entry]) -> None:
    """Raise :class:`InvalidInputError` unless the entries are in time order and no segment
    overlaps another entry: a segment [t, t + duration] ends at or before the next entry's
    time, and no step goal shares a segment's start time."""
    bad = [e for e in entries if not isinstance(e, GoalEvent | SegmentEvent)]
    if bad:
        raise InvalidInputError(
            f"schedule: expected GoalEvent or SegmentEvent entries, got {type(bad[0]).__name__}"
        )
    times = [e.time_s for e in entries]
    if times != sorted(times):
        raise InvalidInputError(f"entry times must be non-decreasing, got {times}")
    for i, entry in enumerate(entries):
        if not isinstance(entry, SegmentEvent):
            continue
        if i > 0 and entries[i - 1].time_s >= entry.time_s - TIME_TOLERANCE_S:
            raise InvalidInputError(
                f"entry {i}: a segment at t = {entry.time_s:g} s shares its start with entry "
                f"{i - 1}: give each segment its own start time"
            )
        if i + 1 < len(entries) and entries[i + 1].time_s < entry.end_s - TIME_TOLERANCE_S:
            raise InvalidInputError(
                f"entry {i}: the segment from t = {entry.time_s:g} s runs until "
                f"{entry.end_s:g} s, past the next entry's time {entries[i + 1].time_s:g} s "
                "(segments may not overlap other entries)"
            )


def merge(goals: Sequence[GoalEvent], segments: Sequence[SegmentEvent]) -> tuple[Entry, ...]:
    """Step goals and segments in one time-ordered timeline (stable: equal times keep goals
    first, in their order), checked by :func:`check_timeline`."""
    for name, items, cls in (("goals", goals, GoalEvent), ("segments", segments, SegmentEvent)):
        bad = [e for e in items if not isinstance(e, cls)]
        if bad:
            raise InvalidInputError(
                f"{name}: expected {cls.__name__} entries, got {type(bad[0]).__name__}"
            )
    goal_times = [e.time_s for e in goals]
    if goal_times != sorted(goal_times):
        raise InvalidInputError(f"goal times must be non-decreasing, got {goal_times}")
    entries: list[Entry] = [*goals, *segments]
    order = sorted(range(len(entries)), key=lambda i: (entries[i].time_s, i))
    merged = tuple(entries[i] for i in order)
    check_timeline(merged)
    return merged


class SetpointStream:
    """The sequencer's logic (module docstring): :meth:`at` gives the :class:`StreamPoint` at
    each tick time, which must not decrease; ``lead_s`` [s] is the controller's prediction."""

    def __init__(
        self,
        robot: Chain,
        goals: Sequence[GoalEvent] = (),
        segments: Sequence[SegmentEvent] = (),
        lead_s: float = 0.0,
    ) -> None:
        if not (is_number(lead_s) and 0.0 <= lead_s <= 1.0):
            raise InvalidInputError(f"lead_s: expected a time in [0, 1] s, got {lead_s!r}")
        self.robot = robot
        self.entries = merge(goals, segments)
        k0 = max(robot.n - robot.m, 0)
        for i, entry in enumerate(self.entries):
            if isinstance(entry, GoalEvent):
                entry.goal.check_for(robot)
            else:
                for t in (0.0, entry.duration_s):
                    sp = entry.trajectory.sample(t)
                    if sp.p.size != k0:
                        raise InvalidInputError(
                            f"entry {i}: the segment has {sp.p.size} self-motion values; "
                            f"{robot.name!r} has {k0}"
                        )
                    sp.goal(robot.task).check_for(robot)
        self.lead_s = float(lead_s)
        self._current = -1
        self._tau = 0.0
        self._done = True
        self._free_since = -math.inf
        self._last_t: float | None = None

    @property
    def has_segments(self) -> bool:
        """True when the timeline streams at least one segment."""
        return any(isinstance(e, SegmentEvent) for e in self.entries)

    def _start(self, index: int, t: float) -> None:
        entry = self.entries[index]
        self._current = index
        if isinstance(entry, GoalEvent):
            self._done = True
            self._free_since = entry.time_s
            return
        # On time, the clock starts at the segment's time; delayed by a slowed segment before
        # it, when that one finished.
        self._tau = max(0.0, t - max(entry.time_s, self._free_since))
        self._done = False
        self._finish_if_due(t, 1.0)

    def _finish_if_due(self, t: float, scale: float) -> None:
        entry = self.entries[self._current]
        assert isinstance(entry, SegmentEvent)
        over = self._tau - entry.duration_s
        if over >= -TIME_TOLERANCE_S:
            self._tau = entry.duration_s
            self._done = True
            self._free_since = t - max(over, 0.0) * scale

    def at(self, time_s: float, scale: float = 1.0) -> StreamPoint | None:
        """The stream at tick time ``time_s`` [s]; ``scale`` is the last step's speed scale
        (``StepInfo.scale``; 1 before the first).  None before the first entry."""
        if not (is_number(time_s) and math.isfinite(time_s)):
            raise InvalidInputError(f"time_s: expected a finite time [s], got {time_s!r}")
        if not (is_number(scale) and math.isfinite(scale) and scale > 0.0):
            raise InvalidInputError(f"scale: expected a finite speed scale > 0, got {scale!r}")
        t = float(time_s)
        if self._last_t is not None and t < self._last_t - TIME_TOLERANCE_S:
            raise InvalidInputError(f"time_s went back from {self._last_t:g} to {t:g} s")
        dt = 0.0 if self._last_t is None else max(t - self._last_t, 0.0)
        self._last_t = t
        s = max(1.0, float(scale))
        if not self._done:
            self._tau += dt / s
            self._finish_if_due(t, s)
        while (
            self._done
            and self._current + 1 < len(self.entries)
            and self.entries[self._current + 1].time_s <= t + TIME_TOLERANCE_S
        ):
            self._start(self._current + 1, t)
        if self._current < 0:
            return None
        return self._point(t)

    def _point(self, t: float) -> StreamPoint:
        index = self._current
        entry = self.entries[index]
        robot = self.robot
        if isinstance(entry, GoalEvent):
            sp = at_rest(t, entry.goal.target_pose(robot), entry.goal.p)
            return StreamPoint(index, entry.time_s, False, math.nan, sp, sp, entry.goal)
        trajectory = entry.trajectory
        end = entry.duration_s
        sp = trajectory.sample(min(self._tau, end))
        ahead = trajectory.sample(min(self._tau + self.lead_s, end)) if self.lead_s else sp
        if self._done:
            sp = ahead = at_rest(t, sp.pose, sp.p)
        return StreamPoint(
            index, entry.time_s, not self._done, self._tau, sp, ahead, ahead.goal(robot.task)
        )


def extrapolate(setpoint: Setpoint, delta_s: float) -> Setpoint:
    """The setpoint δ = ``delta_s`` [s] later along its twist and ṗ (module docstring):
    T = exp(δ hat(Q)) T, p = p + δ ṗ; twist and ṗ unchanged."""
    pose = exp_se3(setpoint.twist * delta_s) @ setpoint.pose
    pose[3] = (0.0, 0.0, 0.0, 1.0)
    return Setpoint(
        setpoint.t_s + delta_s,
        pose,
        setpoint.twist,
        setpoint.p + setpoint.p_rate * delta_s,
        setpoint.p_rate,
        setpoint.s,
    )


def tracking_errors(
    robot: Chain,
    theta: FloatArray,
    p: FloatArray,
    setpoint_pose: FloatArray,
    setpoint_p: FloatArray,
) -> tuple[float, float, float]:
    """(hand position error [m], rotation error [rad], p error [rad]) of the measured joints θ
    and self-motion coordinates p against a setpoint: |d^G − d| and |w| of Q =
    vee(log(T^G T⁻¹)) on the task's components (Eqs. 60–64, as the controller's progress
    stage), and max_i |p^G_i − p_i| (0 without self-motion coordinates)."""
    T = robot.fk(theta)
    Q = robot.task.error(setpoint_pose, T)
    position, rotation = pose_errors(setpoint_pose, T, Q, robot.task)
    dp = np.asarray(setpoint_p, dtype=np.float64) - np.asarray(p, dtype=np.float64)
    return position, rotation, float(np.max(np.abs(dp))) if dp.size else 0.0


__all__ = [
    "TIME_TOLERANCE_S",
    "GoalEvent",
    "SegmentEvent",
    "SetpointStream",
    "StreamPoint",
    "at_rest",
    "check_timeline",
    "extrapolate",
    "merge",
    "tracking_errors",
]
