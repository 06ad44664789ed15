"""The paths an engineer expects — a line, an arc, a hold, smooth waypoints — each with a p
profile, and the functions that build timed trajectories from them.

* **line** T₀ → T₁: the straight hand path d(s) = d₀ + s (d₁ − d₀) with the uniformly
  interpolated rotation R(s) = R₀ exp(s hat(h)), h = log(R₀ᵀ R₁) (the geodesic of R³ × SO(3));
  w_s = R₀ h.  p(s) = p₀ + s (p₁ − p₀).
* **arc**: the hand position turns by the angle Θ about the axis a through the centre c,
  d(s) = c + Rot(a, sΘ)(d₀ − c), so d_s = Θ a × (d − c); the orientation is held
  (``turn_with_arc=False``) or turns with the arc, R(s) = Rot(a, sΘ) R₀, w_s = Θ a.
* **hold** T: the hand at rest while p moves p₀ → p₁ (the paper's pure self-motion, Sec. 3).
* **waypoints** T₀ … T_N (and p at each): a C² cubic spline of the position and scipy's
  ``RotationSpline`` of the orientation (continuous angular rate and acceleration), a
  monotone PCHIP of p, all over the knots u_i ∝ the cumulative chord length
  Σ (|Δd| + ρ |Δφ| + ρ |Δp|) with ρ = ``length_scale_m`` [m/rad].

Each builder takes ``duration_s`` or ``limits`` (:class:`~selfmotion.paths.timing.HandLimits`)
and the timing ``law`` ("quintic" or "trapezoidal"), see :mod:`selfmotion.paths.timing`.
"""

from __future__ import annotations

from collections.abc import Sequence as SequenceOf
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validate import FloatArray, as_finite_array, check_number
from ..errors import InvalidInputError
from ..lie import check_pose, exp_so3, log_so3
from .timing import HandLimits, timing_for
from .trajectory import Segment

#: Samples of s used to find the largest path rates of a spline.
_SIZE_SAMPLES = 257


def _pose(T: ArrayLike, name: str) -> FloatArray:
    return check_pose(as_finite_array(T, name, (4, 4)), name)


def _p(value: ArrayLike, name: str) -> FloatArray:
    arr = as_finite_array(value, name)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise InvalidInputError(f"{name}: expected a vector of self-motion coordinates [rad]")
    return arr


def _p_pair(p_start: ArrayLike, p_end: ArrayLike | None) -> tuple[FloatArray, FloatArray]:
    p0 = _p(p_start, "p_start")
    p1 = p0.copy() if p_end is None else _p(p_end, "p_end")
    if p1.shape != p0.shape:
        raise InvalidInputError(f"p_end: expected {p0.size} values like p_start, got {p1.size}")
    return p0, p1


@dataclass(frozen=True, eq=False)
class LineGeometry:
    """The line T₀ → T₁ with p₀ → p₁ (module docstring)."""

    R0: FloatArray
    d0: FloatArray
    h: FloatArray
    dd: FloatArray
    p0: FloatArray
    dp: FloatArray

    @property
    def k(self) -> int:
        return self.p0.size

    def at(self, s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        return self.R0 @ exp_so3(s * self.h), self.d0 + s * self.dd, self.p0 + s * self.dp

    def rates(self, s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        return self.R0 @ self.h, self.dd.copy(), self.dp.copy()

    def sizes(self) -> tuple[float, float, float]:
        dp = float(np.max(np.abs(self.dp))) if self.dp.size else 0.0
        return float(np.linalg.norm(self.dd)), float(np.linalg.norm(self.h)), dp


@dataclass(frozen=True, eq=False)
class ArcGeometry:
    """The arc about the axis ``a`` through ``c`` by ``angle`` [rad] (module docstring)."""

    R0: FloatArray
    d0: FloatArray
    c: FloatArray
    a: FloatArray
    angle: float
    turn: bool
    p0: FloatArray
    dp: FloatArray

    @property
    def k(self) -> int:
        return self.p0.size

    def at(self, s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        Rs = exp_so3(self.a * (s * self.angle))
        R = Rs @ self.R0 if self.turn else self.R0.copy()
        return R, self.c + Rs @ (self.d0 - self.c), self.p0 + s * self.dp

    def rates(self, s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        _, d, _ = self.at(s)
        w = self.a * self.angle
        return (w.copy() if self.turn else np.zeros(3)), np.cross(w, d - self.c), self.dp.copy()

    def sizes(self) -> tuple[float, float, float]:
        r = self.d0 - self.c
        radius = float(np.linalg.norm(r - self.a * float(self.a @ r)))
        dp = float(np.max(np.abs(self.dp))) if self.dp.size else 0.0
        return radius * abs(self.angle), abs(self.angle) if self.turn else 0.0, dp


class SplineGeometry:
    """Smooth waypoints (module docstring): position spline, RotationSpline, PCHIP of p."""

    def __init__(self, poses: FloatArray, ps: FloatArray, length_scale_m: float) -> None:
        # Imported here: scipy's interpolation and rotation modules take a second to import,
        # which every process of the runtime would pay for lines and arcs that never use them.
        from scipy.interpolate import CubicSpline, PchipInterpolator
        from scipy.spatial.transform import Rotation, RotationSpline

        d = poses[:, :3, 3]
        rotations = Rotation.from_matrix(poses[:, :3, :3])
        steps = (
            np.linalg.norm(np.diff(d, axis=0), axis=1)
            + length_scale_m * (rotations[:-1].inv() * rotations[1:]).magnitude()
            + length_scale_m * (np.max(np.abs(np.diff(ps, axis=0)), axis=1) if ps.shape[1] else 0.0)
        )
        if np.any(steps <= 0.0):
            i = int(np.flatnonzero(steps <= 0.0)[0])
            raise InvalidInputError(f"poses: waypoints {i} and {i + 1} are the same (pose and p)")
        u = np.concatenate([[0.0], np.cumsum(steps)])
        u /= u[-1]
        self._position = CubicSpline(u, d, bc_type="natural")
        self._rotation = RotationSpline(u, rotations)
        self._p = PchipInterpolator(u, ps, axis=0) if ps.shape[1] else None
        self._k = int(ps.shape[1])
        self._p_end = ps[-1]
        self.knots = u

    @property
    def k(self) -> int:
        return self._k

    def at(self, s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        s = min(max(s, 0.0), 1.0)
        R = self._rotation(s).as_matrix()
        p = np.asarray(self._p(s), dtype=np.float64) if self._p is not None else np.zeros(0)
        return R, np.asarray(self._position(s), dtype=np.float64), p

    def rates(self, s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        s = min(max(s, 0.0), 1.0)
        # RotationSpline's rate is in the body frame of R(s) (checked by finite differences
        # in tests/test_paths.py); the spatial rate is R ω_body.
        R = self._rotation(s).as_matrix()
        w_body = np.asarray(self._rotation(s, 1), dtype=np.float64)
        p_s = (
            np.asarray(self._p.derivative()(s), dtype=np.float64)
            if self._p is not None
            else np.zeros(0)
        )
        return R @ w_body, np.asarray(self._position(s, 1), dtype=np.float64), p_s

    def sizes(self) -> tuple[float, float, float]:
        s = np.linspace(0.0, 1.0, _SIZE_SAMPLES)
        length = float(np.max(np.linalg.norm(self._position(s, 1), axis=1)))
        angle = float(np.max(np.linalg.norm(self._rotation(s, 1), axis=1)))
        dp = 0.0
        if self._p is not None:
            dp = float(np.max(np.abs(self._p.derivative()(s))))
        return length, angle, dp


def _segment(
    geometry: LineGeometry | ArcGeometry | SplineGeometry,
    duration_s: float | None,
    limits: HandLimits | None,
    law: str,
) -> Segment:
    length, angle, dp = geometry.sizes()
    return Segment(geometry, timing_for(law, duration_s, limits, length, angle, dp))


def line(
    T0: ArrayLike,
    T1: ArrayLike,
    p_start: ArrayLike = (),
    p_end: ArrayLike | None = None,
    *,
    duration_s: float | None = None,
    limits: HandLimits | None = None,
    law: str = "quintic",
) -> Segment:
    """The straight hand path T₀ → T₁ with p_start → p_end (module docstring)."""
    A, B = _pose(T0, "T0"), _pose(T1, "T1")
    p0, p1 = _p_pair(p_start, p_end)
    h = log_so3(A[:3, :3].T @ B[:3, :3])
    geometry = LineGeometry(A[:3, :3], A[:3, 3], h, B[:3, 3] - A[:3, 3], p0, p1 - p0)
    return _segment(geometry, duration_s, limits, law)


def hold(
    T: ArrayLike,
    p_start: ArrayLike,
    p_end: ArrayLike,
    *,
    duration_s: float | None = None,
    limits: HandLimits | None = None,
    law: str = "quintic",
) -> Segment:
    """The hand held at T while p moves p_start → p_end (pure self-motion)."""
    return line(T, T, p_start, p_end, duration_s=duration_s, limits=limits, law=law)


def arc(
    T0: ArrayLike,
    center: ArrayLike,
    axis: ArrayLike,
    angle_rad: float,
    p_start: ArrayLike = (),
    p_end: ArrayLike | None = None,
    *,
    turn_with_arc: bool = False,
    duration_s: float | None = None,
    limits: HandLimits | None = None,
    law: str = "quintic",
) -> Segment:
    """The hand position turned by ``angle_rad`` about ``axis`` through ``center`` [m] from
    T₀ (a full circle for 2π), orientation held or turning with it (module docstring)."""
    A = _pose(T0, "T0")
    c = as_finite_array(center, "center", (3,))
    a = as_finite_array(axis, "axis", (3,))
    scale = float(np.max(np.abs(a)))
    if scale == 0.0:
        raise InvalidInputError(f"axis: expected a nonzero direction, got {a}")
    a = a / scale  # scaled first, so that 1e308-sized axes normalise without overflow
    a = a / float(np.linalg.norm(a))
    angle = check_number(angle_rad, "angle_rad", error=InvalidInputError)
    p0, p1 = _p_pair(p_start, p_end)
    geometry = ArcGeometry(A[:3, :3], A[:3, 3], c, a, angle, bool(turn_with_arc), p0, p1 - p0)
    return _segment(geometry, duration_s, limits, law)


def waypoints(
    poses: SequenceOf[ArrayLike] | ArrayLike,
    p: SequenceOf[ArrayLike] | ArrayLike | None = None,
    *,
    duration_s: float | None = None,
    limits: HandLimits | None = None,
    law: str = "quintic",
    length_scale_m: float = 0.1,
) -> Segment:
    """A smooth path through the poses (N, 4, 4) and p values (N, k) (module docstring)."""
    arr: Any = as_finite_array(poses, "poses")
    if arr.ndim != 3 or arr.shape[1:] != (4, 4) or arr.shape[0] < 2:
        raise InvalidInputError(f"poses: expected (N >= 2, 4, 4), got shape {arr.shape}")
    for i in range(arr.shape[0]):
        check_pose(arr[i], f"poses[{i}]")
    if p is None:
        ps = np.zeros((arr.shape[0], 0))
    else:
        ps = as_finite_array(p, "p")
        if ps.ndim == 1:
            ps = ps[:, None]
        if ps.ndim != 2 or ps.shape[0] != arr.shape[0]:
            raise InvalidInputError(
                f"p: expected one row of self-motion coordinates per pose ({arr.shape[0]}), "
                f"got shape {ps.shape}"
            )
    scale = check_number(
        length_scale_m, "length_scale_m", low=0.0, low_open=True, error=InvalidInputError
    )
    return _segment(SplineGeometry(arr, ps, scale), duration_s, limits, law)


__all__ = ["ArcGeometry", "LineGeometry", "SplineGeometry", "arc", "hold", "line", "waypoints"]
