"""The capsule axes and self-collision distances of :class:`~selfmotion.collision.body.RobotBody`
compiled with numba (the ``fast`` extra), for the planner's large batches.

:func:`capsule_axes` places every capsule's axis, p_k = U_j q_k (Eqs. 56–57), from the partial
products.
:func:`pair_distances` is a line-by-line port of
:func:`~selfmotion.collision.distance.segment_segment_distance` (the clamped solution of the
2×2 normal equations, the same parallel and degenerate cases and thresholds) applied to the
checked capsule pairs: d_cc′(θ) = dist(axis_c, axis_c′) − r_c − r_c′ (module docstring of
:mod:`.body`).  The NumPy code stays the reference; the two agree to 1e-12 (tested).

It is used when numba imports and the compiled kinematics switch is on
(:func:`selfmotion.kinematics._compiled.enabled`, ``SELFMOTION_COMPILED_KINEMATICS``); otherwise
:class:`RobotBody` runs the NumPy code.  numba's on-disk cache makes later processes load it in
milliseconds.
"""

from __future__ import annotations

import importlib
import math
import threading
from typing import Any

from .._validate import FloatArray
from ..kinematics import _compiled as _kinematics

_SIGNATURE = (
    "void(float64[:, :, ::1], float64[:, :, ::1], int64[:, ::1], float64[::1], float64[:, ::1])"
)
_AXES_SIGNATURE = (
    "void(float64[:, :, :, ::1], int64[::1], float64[:, ::1], float64[:, ::1], "
    "float64[:, :, ::1], float64[:, :, ::1])"
)
_EPS = 1e-18
_lock = threading.Lock()
_kernel: Any = None
_axes: Any = None
_unavailable = False


def capsule_axes(
    U: FloatArray, frame: Any, q0: FloatArray, q1: FloatArray, p0: FloatArray, p1: FloatArray
) -> None:
    """p_k (B, C, 3) = U_j q_k for each capsule c on partial product j = frame[c] − 1 (frame 0:
    the base, p = q): the axes of :meth:`RobotBody.capsule_axes` from U (B, n, 4, 4).  Plain
    Python; numba compiles it (:func:`axes_kernel`)."""
    for b in range(U.shape[0]):
        for c in range(frame.shape[0]):
            f = frame[c] - 1
            for r in range(3):
                if f < 0:
                    p0[b, c, r] = q0[c, r]
                    p1[b, c, r] = q1[c, r]
                else:
                    p0[b, c, r] = (
                        U[b, f, r, 0] * q0[c, 0]
                        + U[b, f, r, 1] * q0[c, 1]
                        + U[b, f, r, 2] * q0[c, 2]
                        + U[b, f, r, 3]
                    )
                    p1[b, c, r] = (
                        U[b, f, r, 0] * q1[c, 0]
                        + U[b, f, r, 1] * q1[c, 1]
                        + U[b, f, r, 2] * q1[c, 2]
                        + U[b, f, r, 3]
                    )


def pair_distances(
    p0: FloatArray, p1: FloatArray, pairs: Any, radius: FloatArray, out: FloatArray
) -> None:
    """out (B, P) = dist(axis_i, axis_j) − r_i − r_j for every row b and pair (i, j): axes p0,
    p1 (B, C, 3).  Plain Python; numba compiles it (:func:`kernel`)."""
    for b in range(p0.shape[0]):
        for k in range(pairs.shape[0]):
            i = pairs[k, 0]
            j = pairs[k, 1]
            a00, a01, a02 = p0[b, i, 0], p0[b, i, 1], p0[b, i, 2]
            b00, b01, b02 = p0[b, j, 0], p0[b, j, 1], p0[b, j, 2]
            d10 = p1[b, i, 0] - a00
            d11 = p1[b, i, 1] - a01
            d12 = p1[b, i, 2] - a02
            d20 = p1[b, j, 0] - b00
            d21 = p1[b, j, 1] - b01
            d22 = p1[b, j, 2] - b02
            r0, r1, r2 = a00 - b00, a01 - b01, a02 - b02
            a = d10 * d10 + d11 * d11 + d12 * d12
            e = d20 * d20 + d21 * d21 + d22 * d22
            f = d20 * r0 + d21 * r1 + d22 * r2
            c = d10 * r0 + d11 * r1 + d12 * r2
            bb = d10 * d20 + d11 * d21 + d12 * d22
            denom = a * e - bb * bb
            a_ok = a > _EPS
            e_ok = e > _EPS
            a_safe = a if a_ok else 1.0
            e_safe = e if e_ok else 1.0
            s = 0.0
            if denom > 1e-14 * max(a * e, _EPS):
                s = min(max((bb * f - c * e) / denom, 0.0), 1.0)
            t = (bb * s + f) / e_safe
            tc = min(max(t, 0.0), 1.0)
            if t != tc:
                s = min(max((tc * bb - c) / a_safe, 0.0), 1.0)
            if not e_ok:
                s = min(max(-c / a_safe, 0.0), 1.0)
                tc = 0.0
            if not a_ok:
                s = 0.0
                tc = min(max(f / e_safe, 0.0), 1.0) if e_ok else 0.0
            x0 = (a00 + s * d10) - (b00 + tc * d20)
            x1 = (a01 + s * d11) - (b01 + tc * d21)
            x2 = (a02 + s * d12) - (b02 + tc * d22)
            out[b, k] = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2) - radius[i] - radius[j]


def kernel() -> Any:
    """The compiled :func:`pair_distances`, or None (numba missing, or the compiled
    kinematics switched off)."""
    global _kernel, _axes, _unavailable
    if _unavailable or not _kinematics.enabled():
        return None
    if _kernel is not None:
        return _kernel
    with _lock:
        if _kernel is None and not _unavailable:
            try:
                numba = importlib.import_module("numba")
            except ImportError:
                _unavailable = True
                return None
            jit = numba.njit(cache=True, nogil=True, error_model="numpy")
            axes = jit(capsule_axes)
            axes.compile(_AXES_SIGNATURE)
            axes.disable_compile()
            _axes = axes
            dispatcher = jit(pair_distances)
            dispatcher.compile(_SIGNATURE)
            dispatcher.disable_compile()
            _kernel = dispatcher
    return _kernel


def axes_kernel() -> Any:
    """The compiled :func:`capsule_axes` (loaded with :func:`kernel`), or None like it."""
    return _axes if kernel() is not None else None


__all__ = ["axes_kernel", "capsule_axes", "kernel", "pair_distances"]
