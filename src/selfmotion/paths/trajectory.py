"""Trajectories: a geometric path of the hand pose and p, run by a timing law.

A trajectory gives, at each time t [s], a :class:`Setpoint`: the hand pose T(t), its spatial
twist Q(t) = [w; v] — the same convention as the Jacobian (Eq. 44): w the angular velocity,
v the velocity of the point at the base origin, so hat(Q) = Ṫ T⁻¹ (Eqs. 41–43) — and the
self-motion coordinates p(t) with their rate ṗ(t).  With s(t) from the timing law and the
path's derivatives with respect to s (subscript s):

    w = w_s ṡ,   ḋ = d_s ṡ,   v = ḋ − w × d,   ṗ = p_s ṡ.

:class:`Segment` is one path under one timing law; :class:`Sequence` runs segments one after
the other (their poses and p must meet).  ``goal_at(t)`` is the :class:`~selfmotion.ArmGoal`
(pose and p) the controller is given at t.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence as SequenceOf
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .._validate import FloatArray, check_number
from ..control import ArmGoal
from ..errors import InvalidInputError
from ..kinematics import TaskSpace
from .timing import TimingLaw

#: Largest gap [m or rad] between one segment's end and the next one's start in a Sequence.
JOIN_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class Setpoint:
    """The trajectory at time ``t_s`` [s]: ``pose`` (4, 4), ``twist`` (6,) [w; v] [rad/s, m/s]
    (spatial, hat(twist) = Ṫ T⁻¹), ``p`` (k,) [rad], ``p_rate`` (k,) [rad/s], and the path
    parameter ``s`` ∈ [0, 1] of the segment in force."""

    t_s: float
    pose: FloatArray
    twist: FloatArray
    p: FloatArray
    p_rate: FloatArray
    s: float

    def goal(self, task: TaskSpace | None = None) -> ArmGoal:
        """The controller goal of this setpoint: pose, p and the feed-forward (twist, ṗ).

        The twist is given in the rows of ``task`` (default spatial: [w; v]); planar: (w_z,
        v_x, v_y); point: ḋ = v + w × d on the task's components.
        """
        twist = self.twist
        if task is not None and task.kind == "planar":
            twist = twist[[2, 3, 4]]
        elif task is not None and task.kind == "point":
            d_dot = twist[3:] + np.cross(twist[:3], self.pose[:3, 3])
            twist = d_dot[list(task.components)]
        return ArmGoal(pose=self.pose, p=self.p, twist=twist, p_rate=self.p_rate)


class Geometry(Protocol):
    """A path of the hand and p over s ∈ [0, 1]."""

    @property
    def k(self) -> int:
        """The number of self-motion coordinates."""
        ...

    def at(self, s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(R (3, 3), d (3,) [m], p (k,) [rad]) at s."""
        ...

    def rates(self, s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(w_s (3,) [rad], d_s (3,) [m], p_s (k,) [rad]): derivatives with respect to s
        (w_s is spatial: hat(w_s) = R_s Rᵀ)."""
        ...

    def sizes(self) -> tuple[float, float, float]:
        """(largest |d_s| [m], largest |w_s| [rad], largest |p_s|_∞ [rad]) over s."""
        ...


class Trajectory(ABC):
    """What every trajectory offers: ``duration`` [s], ``sample(t)``, ``goal_at(t)``."""

    @property
    @abstractmethod
    def duration(self) -> float:
        """[s]."""

    @abstractmethod
    def sample(self, t: float) -> Setpoint:
        """The setpoint at t [s] (held at the start before 0 and at the end after duration)."""

    def goal_at(self, t: float, task: TaskSpace | None = None) -> ArmGoal:
        """The goal at t [s], feed-forward in the rows of ``task`` (:meth:`Setpoint.goal`)."""
        return self.sample(t).goal(task)

    def then(self, other: Trajectory) -> Sequence:
        """This trajectory followed by ``other`` (which must start where this one ends)."""
        return Sequence([self, other])


def _time(t: float) -> float:
    return check_number(t, "t", error=InvalidInputError)


class Segment(Trajectory):
    """One geometric path run by one timing law (module docstring)."""

    def __init__(self, geometry: Geometry, timing: TimingLaw) -> None:
        self.geometry = geometry
        self.timing = timing

    @property
    def duration(self) -> float:
        return self.timing.duration

    @property
    def k(self) -> int:
        """The number of self-motion coordinates."""
        return self.geometry.k

    def sample(self, t: float) -> Setpoint:
        t = _time(t)
        s, sd, _ = self.timing.at(t)
        R, d, p = self.geometry.at(s)
        w_s, d_s, p_s = self.geometry.rates(s)
        w = w_s * sd
        v = d_s * sd - np.cross(w, d)
        pose = np.eye(4)
        pose[:3, :3] = R
        pose[:3, 3] = d
        return Setpoint(t, pose, np.concatenate([w, v]), p, p_s * sd, s)


class Sequence(Trajectory):
    """Trajectories run one after the other; each must start where the previous one ends
    (pose and p within :data:`JOIN_TOLERANCE`), so the setpoint is continuous."""

    def __init__(self, parts: SequenceOf[Trajectory]) -> None:
        flat: list[Trajectory] = []
        for part in parts:
            if not isinstance(part, Trajectory):
                raise InvalidInputError(f"parts: expected trajectories, got {type(part).__name__}")
            flat.extend(part.parts if isinstance(part, Sequence) else [part])
        if not flat:
            raise InvalidInputError("parts: a sequence needs at least one trajectory")
        for i in range(len(flat) - 1):
            end = flat[i].sample(flat[i].duration)
            start = flat[i + 1].sample(0.0)
            gap = max(
                float(np.max(np.abs(end.pose - start.pose))),
                float(np.max(np.abs(end.p - start.p))) if end.p.size == start.p.size else math.inf,
            )
            if gap > JOIN_TOLERANCE:
                raise InvalidInputError(
                    f"parts {i} and {i + 1} do not meet: the gap in pose or p is {gap:.3g} "
                    f"(> {JOIN_TOLERANCE:g}); start each part where the previous one ends"
                )
        self.parts: tuple[Trajectory, ...] = tuple(flat)
        self.starts = np.cumsum([0.0] + [p.duration for p in flat[:-1]])

    @property
    def duration(self) -> float:
        return float(self.starts[-1] + self.parts[-1].duration)

    def sample(self, t: float) -> Setpoint:
        t = _time(t)
        i = int(np.searchsorted(self.starts, t, side="right")) - 1
        i = min(max(i, 0), len(self.parts) - 1)
        local = self.parts[i].sample(t - float(self.starts[i]))
        return Setpoint(t, local.pose, local.twist, local.p, local.p_rate, local.s)


__all__ = ["JOIN_TOLERANCE", "Geometry", "Segment", "Sequence", "Setpoint", "Trajectory"]
