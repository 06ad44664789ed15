"""Lie-group maps for SO(3) and SE(3) in the paper's conventions (Sec. 2.2).

Twists are ordered ``Q = [w; v]`` (Eq. 44): ``w`` is the angular velocity and ``v`` the
velocity of the point of the moving body that is at the base origin.  The tangent operator of
a motion ``T(t)`` is ``S = Ṫ T⁻¹ = [[Ω, v], [0, 0]]`` (Eqs. 41–43) with ``Ω = hat(w)``.

The pose vector of the paper is ``x = [h; d]`` (Eq. 40): ``h`` the rotation vector
(axis times angle, exponential coordinates) of ``R`` and ``d`` the translation.

All functions take single elements (a (3,), (6,), (3, 3) or (4, 4) array); ``hat``/``vee``
also accept a leading batch axis.  Rotations are checked to :data:`ROTATION_TOLERANCE`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._validate import FloatArray, as_finite_array
from .errors import InvalidInputError, InvalidRotationError

#: Largest accepted ``‖RᵀR − I‖_max`` for a matrix taken as a rotation.
ROTATION_TOLERANCE = 1e-6

#: Below this angle [rad] the Taylor series of the sinc-like coefficients are used (published
#: for the fast path, whose logarithm takes the same branches).
SMALL_ANGLE = 1e-4
#: Above π minus this margin [rad] the axis is recovered from the symmetric part of R
#: (published for the fast path).
NEAR_PI = 1e-3


def _trailing(value: Any, name: str, shape: tuple[int, ...]) -> FloatArray:
    """A finite real array whose last axes are ``shape`` (any leading batch axes)."""
    arr = as_finite_array(value, name)
    if arr.shape[arr.ndim - len(shape) :] != shape or arr.ndim < len(shape):
        want = ", ".join(str(s) for s in shape)
        raise InvalidInputError(f"{name}: expected shape (..., {want}), got {arr.shape}")
    return arr


def _poses(T: Any, name: str) -> FloatArray:
    """Finite (..., 4, 4) rigid transforms (rotation blocks in SO(3), last row [0, 0, 0, 1])."""
    arr = _trailing(T, name, (4, 4))
    if arr.ndim == 2:
        return check_pose(arr, name)
    for index in np.ndindex(arr.shape[:-2]):
        check_pose(arr[index], f"{name}[{', '.join(str(i) for i in index)}]")
    return arr


def hat(w: Any) -> FloatArray:
    """Skew matrix Ω of a 3-vector w (Eq. 43): ``hat(w) @ u == cross(w, u)``; batched on axis 0."""
    return _hat(_trailing(w, "w", (3,)))


def _hat(w: FloatArray) -> FloatArray:
    out = np.zeros((*w.shape[:-1], 3, 3))
    out[..., 0, 1] = -w[..., 2]
    out[..., 0, 2] = w[..., 1]
    out[..., 1, 0] = w[..., 2]
    out[..., 1, 2] = -w[..., 0]
    out[..., 2, 0] = -w[..., 1]
    out[..., 2, 1] = w[..., 0]
    return out


def vee(W: Any) -> FloatArray:
    """The 3-vector w of a skew matrix Ω (inverse of :func:`hat`; the skew part is used)."""
    return _vee(_trailing(W, "W", (3, 3)))


def _vee(W: FloatArray) -> FloatArray:
    return 0.5 * np.stack(
        [W[..., 2, 1] - W[..., 1, 2], W[..., 0, 2] - W[..., 2, 0], W[..., 1, 0] - W[..., 0, 1]],
        axis=-1,
    )


def hat_se3(Q: Any) -> FloatArray:
    """The 4×4 tangent operator S = [[hat(w), v], [0, 0]] of a twist Q = [w; v] (Eqs. 42, 44)."""
    Q = _trailing(Q, "Q", (6,))
    out = np.zeros((*Q.shape[:-1], 4, 4))
    out[..., :3, :3] = _hat(Q[..., :3])
    out[..., :3, 3] = Q[..., 3:]
    return out


def vee_se3(S: Any) -> FloatArray:
    """The twist Q = [w; v] of a tangent operator S (inverse of :func:`hat_se3`)."""
    S = _trailing(S, "S", (4, 4))
    return np.concatenate([_vee(S[..., :3, :3]), S[..., :3, 3]], axis=-1)


def check_rotation(R: Any, name: str = "R", tol: float = ROTATION_TOLERANCE) -> FloatArray:
    """Return R as a float array after checking it is a finite 3×3 rotation to ``tol``."""
    Rm: FloatArray = as_finite_array(R, name, (3, 3))
    err = float(np.max(np.abs(Rm.T @ Rm - np.eye(3))))
    if err > tol:
        raise InvalidRotationError(f"{name}: not orthonormal (max |RᵀR − I| = {err:.3g} > {tol:g})")
    if np.linalg.det(Rm) < 0.0:
        raise InvalidRotationError(
            f"{name}: determinant is negative (a reflection, not a rotation)"
        )
    return Rm


def check_pose(T: Any, name: str = "T", tol: float = ROTATION_TOLERANCE) -> FloatArray:
    """Return T as a float array after checking it is a finite homogeneous transform (Eq. 39)."""
    Tm: FloatArray = as_finite_array(T, name, (4, 4))
    if float(np.max(np.abs(Tm[3] - (0.0, 0.0, 0.0, 1.0)))) > tol:
        raise InvalidRotationError(f"{name}: last row must be [0, 0, 0, 1], got {Tm[3]}")
    check_rotation(Tm[:3, :3], f"{name}[:3, :3]", tol)
    return Tm


def exp_so3(w: Any) -> FloatArray:
    """R = exp(hat(w)) by Rodrigues' formula; w is the rotation vector h (axis × angle)."""
    w = as_finite_array(w, "w", (3,))
    return _exp_so3(w)


def _exp_so3(w: FloatArray) -> FloatArray:
    th2 = float(w @ w)
    th = math.sqrt(th2)
    W = _hat(w)
    if th < SMALL_ANGLE:
        a = 1.0 - th2 / 6.0 + th2 * th2 / 120.0
        b = 0.5 - th2 / 24.0 + th2 * th2 / 720.0
    else:
        a = math.sin(th) / th
        b = (1.0 - math.cos(th)) / th2
    return np.eye(3) + a * W + b * (W @ W)


def log_so3(R: Any) -> FloatArray:
    """The rotation vector h with exp(hat(h)) = R and |h| ≤ π.

    Accurate near angle 0 (series) and near π (axis from the symmetric part of R).  At an
    angle of exactly π the axis is determined only up to sign; we return the one whose
    largest-magnitude component is positive, so the choice is consistent.
    """
    return _log_so3(check_rotation(R))


def _log_so3(R: FloatArray) -> FloatArray:
    s = _vee(R)  # sin(θ) · axis
    sin_th = math.sqrt(float(s @ s))
    cos_th = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    th = math.atan2(sin_th, cos_th)
    if th < SMALL_ANGLE:
        return s * (1.0 + th * th / 6.0 + 7.0 * th**4 / 360.0)
    if th < math.pi - NEAR_PI:
        return s * (th / sin_th)
    # Near π: R + Rᵀ = 2 cos θ I + 2 (1 − cos θ) a aᵀ.
    M = (0.5 * (R + R.T) - cos_th * np.eye(3)) / (1.0 - cos_th)
    i = int(np.argmax(np.diag(M)))
    axis = M[:, i] / math.sqrt(max(M[i, i], 1e-300))
    dot = float(axis @ s)
    if dot < 0.0 or (dot == 0.0 and axis[int(np.argmax(np.abs(axis)))] < 0.0):
        axis = -axis
    out: FloatArray = axis * th
    return out


def _left_jacobian_coefficients(th: float) -> tuple[float, float]:
    """(b, c) with V = I + b W + c W², the SE(3) left Jacobian of SO(3) at angle θ."""
    th2 = th * th
    if th < SMALL_ANGLE:
        return 0.5 - th2 / 24.0, 1.0 / 6.0 - th2 / 120.0
    # 1 − cos θ = 2 sin²(θ/2) avoids the cancellation that costs eps/θ² of relative accuracy.
    s = math.sin(0.5 * th)
    return 2.0 * s * s / th2, (th - math.sin(th)) / (th2 * th)


def exp_se3(Q: Any) -> FloatArray:
    """T = exp(hat_se3(Q)) for a twist Q = [w; v] (Sec. 2.4, Eq. 61)."""
    Q = as_finite_array(Q, "Q", (6,))
    return _exp_se3(Q)


def _exp_se3(Q: FloatArray) -> FloatArray:
    w, v = Q[:3], Q[3:]
    th = math.sqrt(float(w @ w))
    W = _hat(w)
    b, c = _left_jacobian_coefficients(th)
    T = np.eye(4)
    T[:3, :3] = _exp_so3(w)
    T[:3, 3] = v + b * (W @ v) + c * (W @ (W @ v))
    return T


def log_se3(T: Any) -> FloatArray:
    """The twist Q = [w; v] with exp(hat_se3(Q)) = T and |w| ≤ π (Eqs. 61, 64)."""
    return _log_se3(check_pose(T))


def _log_se3(T: FloatArray) -> FloatArray:
    w = _log_so3(T[:3, :3])
    th = math.sqrt(float(w @ w))
    W = _hat(w)
    d = T[:3, 3]
    # V⁻¹ = I − W/2 + e W², e = (1 − θ sin θ / (2 (1 − cos θ))) / θ² = (1 − (θ/2) cot(θ/2)) / θ²;
    # the half-angle form avoids the cancellation in 1 − cos θ.
    if th < SMALL_ANGLE:
        e = 1.0 / 12.0 + th * th / 720.0
    else:
        half = 0.5 * th
        e = (1.0 - half * math.cos(half) / math.sin(half)) / (th * th)
    v = d - 0.5 * (W @ d) + e * (W @ (W @ d))
    return np.concatenate([w, v])


def rotation_vector(R: Any) -> FloatArray:
    """The rotation vector h of R (Sec. 2.2): same as :func:`log_so3`."""
    return log_so3(R)


def rotation_from_vector(h: Any) -> FloatArray:
    """The rotation R with rotation vector h: same as :func:`exp_so3`."""
    return exp_so3(h)


def pose_to_x(T: Any) -> FloatArray:
    """The paper's pose vector x = [h; d] of a transform T (Eq. 40)."""
    T = check_pose(T)
    return np.concatenate([_log_so3(T[:3, :3]), T[:3, 3]])


def x_to_pose(x: Any) -> FloatArray:
    """The transform T of a pose vector x = [h; d] (inverse of :func:`pose_to_x`)."""
    x = as_finite_array(x, "x", (6,))
    T = np.eye(4)
    T[:3, :3] = _exp_so3(x[:3])
    T[:3, 3] = x[3:]
    return T


def inverse_pose(T: Any) -> FloatArray:
    """T⁻¹ = [[Rᵀ, −Rᵀd], [0, 1]] without a general matrix inverse; T (4, 4) or batched."""
    T = _poses(T, "T")
    out = np.zeros_like(T)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    result: FloatArray = out
    return result


def adjoint(T: Any) -> FloatArray:
    """The 6×6 adjoint of T for twists [w; v]: Ad_T = [[R, 0], [hat(d) R, R]].

    It maps a twist Q to T hat(Q) T⁻¹: ``hat_se3(adjoint(T) @ Q) == T @ hat_se3(Q) @ inv(T)``.
    """
    T = _poses(T, "T")
    R, d = T[..., :3, :3], T[..., :3, 3]
    out = np.zeros((*T.shape[:-2], 6, 6))
    out[..., :3, :3] = R
    out[..., 3:, 3:] = R
    out[..., 3:, :3] = _hat(d) @ R
    return out
