"""Collision shapes — boxes, spheres, capsules — and a scene of them, with signed distances.

All lengths are metres.  A :class:`Box` has full edge lengths ``size`` and a ``pose`` (4×4, its
centre and axes); a :class:`Sphere` a ``radius`` and a ``center``; a :class:`Capsule` the end
points ``p0``, ``p1`` of its axis and a ``radius``.  Shapes of a :class:`Scene` are in the robot's
base frame.  Distances are signed (:mod:`selfmotion.collision.distance`): > 0 the gap, ≤ 0
contact or penetration.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .._validate import FloatArray, as_finite_array, check_number
from ..errors import InvalidInputError
from ..lie import check_pose
from .distance import segment_box_distance, segment_segment_distance


def _readonly(arr: FloatArray) -> FloatArray:
    out = np.array(arr, dtype=np.float64)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False, init=False)
class Box:
    """A box with full edge lengths ``size`` (3,) [m] at ``pose`` (4, 4)."""

    size: FloatArray
    pose: FloatArray

    def __init__(self, size: ArrayLike, pose: ArrayLike | None = None) -> None:
        s = as_finite_array(size, "size", (3,))
        if np.any(s <= 0.0):
            raise InvalidInputError(f"size: every edge length must be > 0 [m], got {s}")
        T = np.eye(4) if pose is None else check_pose(as_finite_array(pose, "pose", (4, 4)), "pose")
        object.__setattr__(self, "size", _readonly(s))
        object.__setattr__(self, "pose", _readonly(T))

    @property
    def half(self) -> FloatArray:
        """Half edge lengths [m]."""
        return self.size / 2.0


@dataclass(frozen=True, eq=False, init=False)
class Sphere:
    """A sphere of ``radius`` [m] about ``center`` (3,) [m]."""

    radius: float
    center: FloatArray

    def __init__(self, radius: float, center: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        r = check_number(radius, "radius", low=0.0, low_open=True, error=InvalidInputError)
        object.__setattr__(self, "radius", r)
        object.__setattr__(self, "center", _readonly(as_finite_array(center, "center", (3,))))


@dataclass(frozen=True, eq=False, init=False)
class Capsule:
    """The points within ``radius`` [m] of the segment ``p0``–``p1`` [m]."""

    p0: FloatArray
    p1: FloatArray
    radius: float

    def __init__(self, p0: ArrayLike, p1: ArrayLike, radius: float) -> None:
        r = check_number(radius, "radius", low=0.0, error=InvalidInputError)
        object.__setattr__(self, "p0", _readonly(as_finite_array(p0, "p0", (3,))))
        object.__setattr__(self, "p1", _readonly(as_finite_array(p1, "p1", (3,))))
        object.__setattr__(self, "radius", r)

    @classmethod
    def from_row(cls, row: ArrayLike) -> Capsule:
        """A capsule from the 7 numbers x0, y0, z0, x1, y1, z1, r (the TORM/CppFlow format)."""
        v = as_finite_array(row, "capsule row", (7,))
        return cls(v[:3], v[3:6], float(v[6]))


@dataclass(frozen=True, eq=False, init=False)
class Scene:
    """Obstacles in the robot's base frame."""

    boxes: tuple[Box, ...]
    spheres: tuple[Sphere, ...]
    capsules: tuple[Capsule, ...]

    def __init__(
        self,
        boxes: Sequence[Box] = (),
        spheres: Sequence[Sphere] = (),
        capsules: Sequence[Capsule] = (),
    ) -> None:
        for name, items, kind in (
            ("boxes", boxes, Box),
            ("spheres", spheres, Sphere),
            ("capsules", capsules, Capsule),
        ):
            for item in items:
                if not isinstance(item, kind):
                    raise InvalidInputError(
                        f"{name}: expected {kind.__name__} objects, got {type(item).__name__}"
                    )
        object.__setattr__(self, "boxes", tuple(boxes))
        object.__setattr__(self, "spheres", tuple(spheres))
        object.__setattr__(self, "capsules", tuple(capsules))

    @property
    def size(self) -> int:
        """The number of obstacles."""
        return len(self.boxes) + len(self.spheres) + len(self.capsules)

    def capsule_distances(self, p0: ArrayLike, p1: ArrayLike, radius: ArrayLike) -> FloatArray:
        """Signed distances [m] from capsules (axes p0, p1 (..., 3), radii (...)) to every
        obstacle: (..., obstacles) in the order boxes, spheres, capsules."""
        a0 = as_finite_array(p0, "p0")
        a1 = as_finite_array(p1, "p1")
        r = as_finite_array(radius, "radius")
        if a0.shape != a1.shape or a0.shape[-1:] != (3,):
            raise InvalidInputError(
                f"p0, p1: expected (..., 3) arrays alike, got {a0.shape}, {a1.shape}"
            )
        r = np.broadcast_to(r, a0.shape[:-1])
        out = []
        for box in self.boxes:
            out.append(segment_box_distance(a0, a1, box.pose, box.half) - r)
        for sphere in self.spheres:
            out.append(
                segment_segment_distance(a0, a1, sphere.center, sphere.center) - r - sphere.radius
            )
        for cap in self.capsules:
            out.append(segment_segment_distance(a0, a1, cap.p0, cap.p1) - r - cap.radius)
        if not out:
            return np.zeros((*a0.shape[:-1], 0))
        return np.stack(out, axis=-1)

    def point_distances(self, points: ArrayLike) -> FloatArray:
        """Signed distances [m] from points (..., 3) to every obstacle: (..., obstacles)."""
        x = as_finite_array(points, "points")
        return self.capsule_distances(x, x, np.zeros(x.shape[:-1]))


__all__ = ["Box", "Capsule", "Scene", "Sphere"]
