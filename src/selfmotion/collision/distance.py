"""Exact distances between points, segments and boxes, batched (a leading batch shape).

Capsules are segments with a radius and spheres are points with one, so every distance the
planner needs reduces to three exact ones:

* **segment–segment** (:func:`segment_segment_distance`): the closest points of
  p(s) = a₀ + s (a₁ − a₀) and q(t) = b₀ + t (b₁ − b₀), s, t ∈ [0, 1], by the clamped solution of
  the 2×2 normal equations (the classic closed form, with the parallel and degenerate cases).
* **point–box** (:func:`point_box_distance`): in the box frame the closest point is the point
  clamped to [−h, h] (h the half sizes); inside the box the signed distance is minus the depth
  min_i (h_i − |x_i|).
* **segment–box** (:func:`segment_box_distance`): in the box frame, f(t)² = Σ_i e_i(t)² with
  e_i = max(|x_i(t)| − h_i, 0) is a convex piecewise quadratic in t whose pieces change only
  where x_i(t) = ±h_i (at most six breakpoints).  On each piece every axis is below, inside or
  above its slab, f² is one quadratic, and its minimum on the piece is exact.  A segment that
  enters the box gets the signed distance −max_t depth(x(t)), depth = min_i (h_i − |x_i|)
  (concave and piecewise linear: its maximum lies at an end, a kink x_i = 0, or where two of its
  lines cross, all of which are tried).

Signed distances: positive = the gap [m]; ≤ 0 = touching or penetrating (for segment–segment the
value is 0 when the segments intersect).  Subtract the radii for capsules and spheres.
"""

from __future__ import annotations

import numpy as np

from .._validate import FloatArray

_EPS = 1e-18


def segment_segment_distance(
    a0: FloatArray, a1: FloatArray, b0: FloatArray, b1: FloatArray
) -> FloatArray:
    """Distance [m] between segments a₀a₁ and b₀b₁; arrays (..., 3), broadcast together."""
    a0, a1, b0, b1 = np.broadcast_arrays(a0, a1, b0, b1)
    d1 = a1 - a0
    d2 = b1 - b0
    r = a0 - b0
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    f = np.einsum("...i,...i->...", d2, r)
    c = np.einsum("...i,...i->...", d1, r)
    b = np.einsum("...i,...i->...", d1, d2)
    denom = a * e - b * b
    a_ok = a > _EPS
    e_ok = e > _EPS
    a_safe = np.where(a_ok, a, 1.0)
    e_safe = np.where(e_ok, e, 1.0)
    # s on the infinite lines, clamped (parallel lines: s = 0), then t for that s; a t outside
    # [0, 1] is clamped and s recomputed for it.
    general = denom > 1e-14 * np.maximum(a * e, _EPS)
    s = np.where(general, np.clip((b * f - c * e) / np.where(general, denom, 1.0), 0.0, 1.0), 0.0)
    t = (b * s + f) / e_safe
    t_clamped = np.clip(t, 0.0, 1.0)
    s = np.where(t != t_clamped, np.clip((t_clamped * b - c) / a_safe, 0.0, 1.0), s)
    # Degenerate segments (points): b₀b₁ a point → t = 0; a₀a₁ a point → s = 0; both → 0, 0.
    s = np.where(e_ok, s, np.clip(-c / a_safe, 0.0, 1.0))
    t_clamped = np.where(e_ok, t_clamped, 0.0)
    s = np.where(a_ok, s, 0.0)
    t_clamped = np.where(a_ok, t_clamped, np.where(e_ok, np.clip(f / e_safe, 0.0, 1.0), 0.0))
    p = a0 + s[..., None] * d1
    q = b0 + t_clamped[..., None] * d2
    return np.asarray(np.linalg.norm(p - q, axis=-1), dtype=np.float64)


def _to_box_frame(points: FloatArray, box_pose: FloatArray) -> FloatArray:
    R = box_pose[..., :3, :3]
    d = box_pose[..., :3, 3]
    return np.asarray(np.einsum("...ji,...j->...i", R, points - d), dtype=np.float64)


def point_box_distance(point: FloatArray, box_pose: FloatArray, half: FloatArray) -> FloatArray:
    """Signed distance [m] from points (..., 3) to boxes (pose (..., 4, 4), half sizes (..., 3))."""
    x = _to_box_frame(np.asarray(point, dtype=np.float64), box_pose)
    half = np.asarray(half, dtype=np.float64)
    outside = np.maximum(np.abs(x) - half, 0.0)
    gap = np.linalg.norm(outside, axis=-1)
    depth = np.min(half - np.abs(x), axis=-1)
    return np.asarray(np.where(gap > 0.0, gap, -np.maximum(depth, 0.0)), dtype=np.float64)


def segment_box_distance(
    p0: FloatArray, p1: FloatArray, box_pose: FloatArray, half: FloatArray
) -> FloatArray:
    """Signed distance [m] from segments p₀p₁ (..., 3) to boxes (module docstring)."""
    p0 = np.asarray(p0, dtype=np.float64)
    p1 = np.asarray(p1, dtype=np.float64)
    box_pose = np.asarray(box_pose, dtype=np.float64)
    half = np.asarray(half, dtype=np.float64)
    batch = np.broadcast_shapes(p0.shape[:-1], p1.shape[:-1], box_pose.shape[:-2], half.shape[:-1])
    if box_pose.ndim == 2:  # one box for the whole batch: (p − d) R, no broadcast pose copies
        R, d = box_pose[:3, :3], box_pose[:3, 3]
        x0 = np.broadcast_to((p0 - d) @ R, (*batch, 3))
        x1 = np.broadcast_to((p1 - d) @ R, (*batch, 3))
    else:
        box_pose = np.broadcast_to(box_pose, (*batch, 4, 4))
        x0 = _to_box_frame(np.broadcast_to(p0, (*batch, 3)), box_pose)
        x1 = _to_box_frame(np.broadcast_to(p1, (*batch, 3)), box_pose)
    half = np.broadcast_to(half, (*batch, 3))
    dx = x1 - x0
    shape = x0.shape[:-1]
    # Breakpoints t where x_i(t) = ±h_i, with 0 and 1: (..., 8), sorted.
    moving = np.abs(dx) > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        safe = np.where(moving, dx, 1.0)
        hits = np.concatenate([(half - x0) / safe, (-half - x0) / safe], axis=-1)
        hits = np.where(np.concatenate([moving, moving], axis=-1), hits, 0.0)
    ts = np.empty((*shape, 8))
    ts[..., 0] = 0.0
    ts[..., 1:7] = np.clip(hits, 0.0, 1.0)
    ts[..., 7] = 1.0
    ts.sort(axis=-1)
    lo, hi = ts[..., :-1], ts[..., 1:]
    mid = 0.5 * (lo + hi)
    xm = x0[..., None, :] + mid[..., None] * dx[..., None, :]  # (..., 7, 3)
    # On a piece, axis i is above (s_i = 1), inside (0) or below (−1) its slab, and
    # e_i(t) = s_i x_i(t) − |s_i| h_i = c0_i + t c1_i, minimised in closed form on the piece
    # (f² evaluated from e itself, not from its expanded quadratic, to keep small gaps exact).
    h = half[..., None, :]
    sign = (xm > h).astype(np.float64) - (xm < -h)
    c0 = sign * x0[..., None, :] - np.abs(sign) * h
    c1 = sign * dx[..., None, :]
    A = np.einsum("...i,...i->...", c1, c1)
    B = np.einsum("...i,...i->...", c0, c1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_star = np.where(A > 0.0, -B / np.where(A > 0.0, A, 1.0), lo)
    t_star = np.clip(t_star, lo, hi)
    e = c0 + t_star[..., None] * c1
    gap = np.sqrt(np.min(np.einsum("...i,...i->...", e, e), axis=-1))
    gap = np.asarray(gap, dtype=np.float64)
    # Penetration, only where the segment touches the box (the rare case; see the docstring).
    touching = gap <= 0.0
    out = gap.copy()
    if np.any(touching):
        depth = _deepest(x0[touching], dx[touching], half[touching], safe[touching])
        out[touching] = -np.maximum(depth, 0.0)
    return out


def _deepest(x0: FloatArray, dx: FloatArray, half: FloatArray, safe: FloatArray) -> FloatArray:
    """max over t ∈ [0, 1] of depth(x(t)) = min_i (h_i − |x_i(t)|) for (K, 3) segments in box
    frames: at an end, a kink x_i = 0, or where two of its lines cross (module docstring)."""
    shape = x0.shape[:-1]
    cand = [np.zeros(shape), np.ones(shape)]
    with np.errstate(divide="ignore", invalid="ignore"):
        for i in range(3):
            cand.append(np.where(np.abs(dx[..., i]) > 0, -x0[..., i] / safe[..., i], 0.0))
        for i in range(3):
            for j in range(i + 1, 3):
                for si in (-1.0, 1.0):
                    for sj in (-1.0, 1.0):
                        # h_i − si x_i(t) = h_j − sj x_j(t)
                        num = half[..., i] - half[..., j] - si * x0[..., i] + sj * x0[..., j]
                        den = si * dx[..., i] - sj * dx[..., j]
                        cand.append(
                            np.where(
                                np.abs(den) > 0, num / np.where(np.abs(den) > 0, den, 1.0), 0.0
                            )
                        )
    tc = np.clip(np.stack(cand, axis=-1), 0.0, 1.0)
    xc = x0[..., None, :] + tc[..., None] * dx[..., None, :]
    return np.asarray(np.max(np.min(half[..., None, :] - np.abs(xc), axis=-1), axis=-1))


__all__ = ["point_box_distance", "segment_box_distance", "segment_segment_distance"]
