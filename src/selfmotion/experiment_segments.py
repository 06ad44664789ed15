"""The ``[[segments]]`` of an experiment file: trajectories streamed at the controller's rate.

```toml
[[segments]]
t = 1.0                          # [s] when the segment starts
dx = [0, 0, 0, 0, 0.2, 0]        # the end pose: one of x, dx (added to x at theta0) or pose
p = [0.0]                        # the end p [rad] (default: p at the segment's start)
path = "line"                    # "line" (default), "arc" or "hold"
timing = "trapezoidal"           # "quintic" (default) or "trapezoidal"
limits = { speed_m_s = 0.2, acceleration_m_s2 = 0.5 }   # or duration = 1.5 [s]
```

A segment starts where the setpoint is at its time: the end of the segment before it, the
pose and p of the step goal in force, or the pose at θ₀ with p = 0.  It runs from there to its
end pose and p along its path (:mod:`selfmotion.paths`, which builds it):

* ``line``: the straight hand path with the uniformly interpolated rotation (the SE(3)
  geodesic), p linear along it;
* ``arc``: the hand position turns about ``axis`` (3 values) through ``center`` [m] (3
  values) to the end position, which must lie on that circle (same distance from the axis
  and same height along it, to :data:`ARC_TOLERANCE_M`); the turn is the shorter way round,
  or ``angle`` [rad] (signed, right-handed about ``axis``; 2π for a full circle, whose end pose
  is its start).  The orientation is held if the end orientation is the start's, or turns
  with the arc if it is the start's turned by the angle about the axis (else refused);
* ``hold``: the hand holds its pose while p moves to the end ``p`` (the paper's pure
  self-motion); it takes no end pose.

Timing: ``duration`` [s], or ``limits`` — a table of :class:`~selfmotion.paths.HandLimits`
fields (``speed_m_s``, ``acceleration_m_s2``, ``angular_speed_rad_s``,
``angular_acceleration_rad_s2``, ``p_speed_rad_s``, ``p_acceleration_rad_s2``; a speed and an
acceleration for each part that moves) for the shortest profile within them.

A segment must end by ``duration_s``, may not overlap another segment, and no step goal may
be written while it runs (at or after its start and before its end); segment times increase.
Every refusal is an :class:`~selfmotion.errors.ExperimentError` naming the file and the entry.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import fields
from typing import Any

import numpy as np

from ._validate import FloatArray
from .control import ArmGoal
from .errors import ExperimentError, SelfMotionError
from .experiment_values import known_keys, number, table, vector
from .kinematics import Chain
from .lie import exp_so3, log_so3
from .paths import HandLimits, Segment, arc, hold, line
from .setpoints import TIME_TOLERANCE_S, GoalEvent, SegmentEvent, merge

#: The keys of one ``[[segments]]`` entry.
SEGMENT_KEYS = (
    "t",
    "duration",
    "x",
    "dx",
    "pose",
    "p",
    "path",
    "center",
    "axis",
    "angle",
    "timing",
    "limits",
)
#: The paths a segment may follow and the timing laws it may use.
PATHS = ("line", "arc", "hold")
TIMINGS = ("quintic", "trapezoidal")
#: The keys of a segment's ``limits`` table (fields of HandLimits).
LIMIT_KEYS = tuple(f.name for f in fields(HandLimits))
#: How far [m] an arc's end position may lie off its circle, and [rad] its orientation off
#: the held or turned one.
ARC_TOLERANCE_M = 1e-6
ARC_TOLERANCE_RAD = 1e-6
#: Smallest distance [m] of an arc's start from its axis.
MIN_ARC_RADIUS_M = 1e-4


def entry_goal(
    entry: Mapping[str, Any], robot: Chain, x0: FloatArray, p: FloatArray, where: str
) -> ArmGoal:
    """The goal pose of a ``[[goals]]`` entry or a segment's end: exactly one of ``x`` (the
    task coordinates), ``dx`` (added to x0, the start's) or ``pose`` (4×4), with ``p``;
    checked for ``robot`` (any SelfMotionError becomes an ExperimentError naming ``where``)."""
    given = [k for k in ("x", "dx", "pose") if k in entry]
    if len(given) != 1:
        raise ExperimentError(f"{where}: give exactly one of x, dx or pose, got {given}")
    try:
        if given[0] == "pose":
            goal = ArmGoal(pose=vector(entry["pose"], f"{where}.pose"), p=p)
        else:
            x = vector(entry[given[0]], f"{where}.{given[0]}")
            if x.shape != (robot.m,):
                raise ExperimentError(
                    f"{where}.{given[0]}: expected {robot.m} values, got {x.shape}"
                )
            goal = ArmGoal(x=x0 + x if given[0] == "dx" else x, p=p)
        goal.check_for(robot)
    except ExperimentError:
        raise
    except SelfMotionError as exc:
        raise ExperimentError(f"{where}: {exc}") from exc
    return goal


def _arc_turn(
    entry: Mapping[str, Any], T0: FloatArray, T1: FloatArray, where: str
) -> tuple[FloatArray, FloatArray, float, bool]:
    """(centre, unit axis, angle [rad], orientation turns) of an arc entry from T0 to T1."""
    for key in ("center", "axis"):
        if key not in entry:
            raise ExperimentError(f"{where}: an arc needs {key!r} (3 values)")
    c = vector(entry["center"], f"{where}.center")
    a = vector(entry["axis"], f"{where}.axis")
    for key, value in (("center", c), ("axis", a)):
        if value.shape != (3,):
            raise ExperimentError(f"{where}.{key}: expected 3 values, got shape {value.shape}")
    size = float(np.max(np.abs(a)))
    if size == 0.0:
        raise ExperimentError(f"{where}.axis: expected a nonzero direction, got {a.tolist()}")
    a = a / size
    a = a / float(np.linalg.norm(a))
    r0 = T0[:3, 3] - c
    r1 = T1[:3, 3] - c
    h0, h1 = float(a @ r0), float(a @ r1)
    u0, u1 = r0 - a * h0, r1 - a * h1
    radius = float(np.linalg.norm(u0))
    if radius < MIN_ARC_RADIUS_M:
        raise ExperimentError(
            f"{where}: the segment's start lies on the arc's axis (radius {radius:.3g} m < "
            f"{MIN_ARC_RADIUS_M:g} m): move center"
        )
    if abs(h1 - h0) > ARC_TOLERANCE_M:
        raise ExperimentError(
            f"{where}: the end position is {abs(h1 - h0):.3g} m off the arc's plane (the "
            f"plane through the start normal to axis); it must lie on the circle"
        )
    off = abs(float(np.linalg.norm(u1)) - radius)
    if off > ARC_TOLERANCE_M:
        raise ExperimentError(
            f"{where}: the end position is {float(np.linalg.norm(u1)):.6g} m from the axis, "
            f"the start {radius:.6g} m: the end must lie on the circle (off by {off:.3g} m)"
        )
    shortest = math.atan2(float(a @ np.cross(u0, u1)), float(u0 @ u1))
    if "angle" in entry:
        angle = number(entry["angle"], f"{where}.angle")
        if angle == 0.0 or abs(angle) > 8.0 * math.pi:
            raise ExperimentError(
                f"{where}.angle: expected a nonzero turn of at most 4 full circles [rad], "
                f"got {angle:g}"
            )
        miss = float(np.linalg.norm(exp_so3(a * angle) @ u0 - u1))
        if miss > ARC_TOLERANCE_M:
            raise ExperimentError(
                f"{where}.angle: turning the start by {angle:g} rad about axis lands "
                f"{miss:.3g} m from the end position (the shorter turn is {shortest:.6g} rad)"
            )
    else:
        angle = shortest
        if abs(angle) * radius <= ARC_TOLERANCE_M:
            raise ExperimentError(
                f"{where}: the end position is the start's: give angle (2π for a full circle)"
            )
        if math.pi - abs(angle) <= 1e-9:
            raise ExperimentError(
                f"{where}: the end is half a circle away, either way round: give angle "
                "(π or −π, right-handed about axis)"
            )
    R0, R1 = T0[:3, :3], T1[:3, :3]
    if float(np.linalg.norm(log_so3(R0.T @ R1))) <= ARC_TOLERANCE_RAD:
        return c, a, angle, False
    turned = exp_so3(a * angle) @ R0
    if float(np.linalg.norm(log_so3(turned.T @ R1))) <= ARC_TOLERANCE_RAD:
        return c, a, angle, True
    raise ExperimentError(
        f"{where}: an arc holds the orientation (end orientation = the start's) or turns it "
        f"with the arc (the start's turned by {angle:.6g} rad about axis); the end orientation "
        "is neither"
    )


def _timing(entry: Mapping[str, Any], where: str) -> dict[str, Any]:
    law = entry.get("timing", "quintic")
    if law not in TIMINGS:
        raise ExperimentError(f"{where}.timing: expected one of {list(TIMINGS)}, got {law!r}")
    if ("duration" in entry) == ("limits" in entry):
        raise ExperimentError(
            f"{where}: give exactly one of duration [s] or limits (a table of "
            f"{', '.join(LIMIT_KEYS)})"
        )
    if "duration" in entry:
        duration = number(entry["duration"], f"{where}.duration")
        if not 0.0 < duration <= 3600.0:
            raise ExperimentError(f"{where}.duration: expected (0, 3600] s, got {duration:g}")
        return {"duration_s": duration, "law": law}
    limits = table(entry["limits"], f"{where}.limits")
    known_keys(limits, LIMIT_KEYS, f"{where}.limits")
    values = {k: number(v, f"{where}.limits.{k}") for k, v in limits.items()}
    try:
        return {"limits": HandLimits(**values), "law": law}
    except SelfMotionError as exc:
        raise ExperimentError(f"{where}.limits: {exc}") from exc


def _build(
    entry: Mapping[str, Any],
    robot: Chain,
    x0: FloatArray,
    T0: FloatArray,
    p0: FloatArray,
    where: str,
) -> Segment:
    path = entry.get("path", "line")
    if path not in PATHS:
        raise ExperimentError(f"{where}.path: expected one of {list(PATHS)}, got {path!r}")
    if path != "arc":
        extra = [k for k in ("center", "axis", "angle") if k in entry]
        if extra:
            raise ExperimentError(f'{where}: {extra} belong to an arc (path = "arc")')
    p1 = p0 if "p" not in entry else vector(entry["p"], f"{where}.p")
    if p1.shape != p0.shape:
        raise ExperimentError(
            f"{where}.p: expected {p0.size} self-motion values for {robot.name!r}, got "
            f"shape {p1.shape}"
        )
    timing = _timing(entry, where)
    if path == "hold":
        given = [k for k in ("x", "dx", "pose") if k in entry]
        if given:
            raise ExperimentError(f"{where}: a hold keeps the hand's pose: {given} not allowed")
        T1 = T0
    else:
        T1 = entry_goal(entry, robot, x0, p1, where).target_pose(robot)
    if path != "arc" and np.array_equal(T1, T0) and np.array_equal(p1, p0):
        raise ExperimentError(f"{where}: the segment moves neither the hand nor p")
    try:
        if path == "arc":
            c, a, angle, turn = _arc_turn(entry, T0, T1, where)
            return arc(T0, c, a, angle, p0, p1, turn_with_arc=turn, **timing)
        if path == "hold":
            return hold(T0, p0, p1, **timing)
        return line(T0, T1, p0, p1, **timing)
    except ExperimentError:
        raise
    except SelfMotionError as exc:
        raise ExperimentError(f"{where}: {exc}") from exc


def parse_segments(
    entries: Any,
    robot: Chain,
    theta0: FloatArray,
    x0: FloatArray,
    goals: Sequence[GoalEvent],
    duration_s: float,
    source: str,
) -> tuple[SegmentEvent, ...]:
    """The ``[[segments]]`` list of an experiment file (module docstring), with the step goals
    ``goals`` already parsed; x0 = x at θ₀."""
    if not isinstance(entries, list) or not all(isinstance(e, Mapping) for e in entries):
        raise ExperimentError(
            f"{source}: segments: expected a list of tables ([[segments]] entries), got {entries!r}"
        )
    k0 = max(robot.n - robot.m, 0)
    events: list[SegmentEvent] = []
    for i, entry in enumerate(entries):
        where = f"{source}: segments[{i}]"
        known_keys(entry, SEGMENT_KEYS, where)
        if "t" not in entry:
            raise ExperimentError(f"{where}: missing 't' [s]")
        t = number(entry["t"], f"{where}.t")
        if not 0.0 <= t < duration_s:
            raise ExperimentError(
                f"{where}.t: a segment must start in [0, duration_s = {duration_s:g}) s, got {t:g}"
            )
        previous = events[-1] if events else None
        if previous is not None and t < previous.end_s - TIME_TOLERANCE_S:
            raise ExperimentError(
                f"{where}: starts at t = {t:g} s, before segments[{i - 1}] ends at "
                f"{previous.end_s:g} s (segments may not overlap)"
            )
        # The setpoint in force just before t: the later of the previous segment's end and
        # the last step goal before t; the pose at θ₀ and p = 0 if neither.
        T0, p0 = robot.fk(theta0), np.zeros(k0)
        start_time = -math.inf
        if previous is not None:
            end = previous.trajectory.sample(previous.duration_s)
            T0, p0, start_time = end.pose, end.p, previous.time_s
        for goal in goals:
            if start_time < goal.time_s < t - TIME_TOLERANCE_S:
                T0, p0, start_time = goal.goal.target_pose(robot), goal.goal.p, goal.time_s
        segment = _build(entry, robot, x0, T0, np.asarray(p0, dtype=np.float64), where)
        event = SegmentEvent(t, segment)
        if event.end_s > duration_s + TIME_TOLERANCE_S:
            raise ExperimentError(
                f"{where}: runs from t = {t:g} s for {event.duration_s:.6g} s, past "
                f"duration_s = {duration_s:g} s"
            )
        for j, goal in enumerate(goals):
            if t - TIME_TOLERANCE_S <= goal.time_s < event.end_s - TIME_TOLERANCE_S:
                raise ExperimentError(
                    f"{source}: goals[{j}] at t = {goal.time_s:g} s falls inside segments[{i}] "
                    f"(from {t:g} to {event.end_s:.6g} s): no step goal while a segment runs"
                )
        events.append(event)
    try:
        merge(goals, events)
    except SelfMotionError as exc:
        raise ExperimentError(f"{source}: segments: {exc}") from exc
    return tuple(events)
