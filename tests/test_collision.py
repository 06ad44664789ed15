"""Exact signed distances of selfmotion.collision against independent oracles: dense sampling
(an upper bound that converges to the distance), invariances, and coal (shipped with pin)."""

from __future__ import annotations

import numpy as np
import pytest

import selfmotion as sm
from selfmotion.collision import (
    Box,
    Capsule,
    Scene,
    Sphere,
    point_box_distance,
    segment_box_distance,
    segment_segment_distance,
)
from selfmotion.lie import exp_so3

RNG = np.random.default_rng(11)
SAMPLES = 2001


def _random_pose(rng: np.random.Generator, spread: float = 0.5) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = exp_so3(rng.normal(size=3))
    T[:3, 3] = rng.normal(scale=spread, size=3)
    return T


def _sampled_segment_box(
    p0: np.ndarray, p1: np.ndarray, pose: np.ndarray, half: np.ndarray
) -> float:
    t = np.linspace(0, 1, SAMPLES)[:, None]
    pts = p0 + t * (p1 - p0)
    return float(np.min(point_box_distance(pts, pose, half)))


def test_segment_segment_distance_matches_dense_sampling() -> None:
    """Over 150 random segment pairs (some parallel, some points) the exact distance is at most
    the sampled minimum and within the sampling resolution of it."""
    worst = 0.0
    for k in range(150):
        a0, a1, b0, b1 = RNG.normal(size=(4, 3))
        if k % 10 == 0:
            b1 = b0 + (a1 - a0) * 0.7  # parallel
        if k % 17 == 0:
            a1 = a0.copy()  # a point
        if k % 23 == 0:
            b1 = b0.copy()
        exact = float(segment_segment_distance(a0, a1, b0, b1))
        s = np.linspace(0, 1, 401)[:, None]
        P = a0 + s * (a1 - a0)
        Q = b0 + s * (b1 - b0)
        sampled = float(np.min(np.linalg.norm(P[:, None, :] - Q[None, :, :], axis=-1)))
        assert exact <= sampled + 1e-12
        worst = max(worst, sampled - exact)
    print(f"segment-segment: largest sampled - exact = {worst:.2e} m")
    assert worst < 1e-2


def test_segment_box_distance_matches_dense_sampling_outside_and_inside() -> None:
    """Over 200 random segments and boxes the signed distance equals the sampled minimum of
    the point distance to within the sampling resolution, outside (> 0) and inside (< 0)."""
    worst = 0.0
    for _ in range(200):
        pose = _random_pose(RNG, 0.3)
        half = RNG.uniform(0.05, 0.4, size=3)
        p0, p1 = RNG.normal(scale=0.5, size=(2, 3))
        exact = float(segment_box_distance(p0, p1, pose, half))
        sampled = _sampled_segment_box(p0, p1, pose, half)
        assert exact <= sampled + 1e-12
        worst = max(worst, sampled - exact)
    print(f"segment-box: largest sampled - exact = {worst:.2e} m")
    assert worst < 1e-3


def test_distances_are_batched_equal_to_single_calls() -> None:
    """A batch (N, 3) gives the single-call results element by element."""
    pose = _random_pose(RNG)
    half = np.array([0.1, 0.2, 0.3])
    p0, p1 = RNG.normal(size=(2, 50, 3))
    batch = segment_box_distance(p0, p1, pose, half)
    single = [float(segment_box_distance(p0[i], p1[i], pose, half)) for i in range(50)]
    np.testing.assert_allclose(batch, single, rtol=0, atol=1e-15)
    b0, b1 = RNG.normal(size=(2, 50, 3))
    batch2 = segment_segment_distance(p0, p1, b0, b1)
    single2 = [float(segment_segment_distance(p0[i], p1[i], b0[i], b1[i])) for i in range(50)]
    np.testing.assert_allclose(batch2, single2, rtol=0, atol=1e-15)


def test_distances_are_invariant_under_a_rigid_motion() -> None:
    """Moving segments and box by the same rigid motion leaves the distance unchanged."""
    for _ in range(50):
        pose = _random_pose(RNG)
        half = RNG.uniform(0.05, 0.3, size=3)
        p0, p1 = RNG.normal(size=(2, 3))
        G = _random_pose(RNG)
        d = float(segment_box_distance(p0, p1, pose, half))
        moved = float(
            segment_box_distance(
                G[:3, :3] @ p0 + G[:3, 3], G[:3, :3] @ p1 + G[:3, 3], G @ pose, half
            )
        )
        assert abs(d - moved) < 1e-12


def test_scene_distances_subtract_the_radii_in_order() -> None:
    """Scene.capsule_distances gives (..., obstacles) in the order boxes, spheres, capsules,
    each the axis distance minus both radii."""
    box = Box(size=(0.2, 0.2, 0.2))
    sphere = Sphere(0.1, center=(1.0, 0.0, 0.0))
    cap = Capsule((0, 1, 0), (0, 2, 0), 0.05)
    scene = Scene(boxes=[box], spheres=[sphere], capsules=[cap])
    d = scene.capsule_distances([0.0, 0.0, 0.5], [0.0, 0.0, 1.0], 0.1)
    np.testing.assert_allclose(d, [0.4 - 0.1, np.hypot(1.0, 0.5) - 0.2, np.hypot(1.0, 0.5) - 0.15])
    assert scene.size == 3
    inside = scene.point_distances([0.05, 0.0, 0.0])
    assert inside[0] == pytest.approx(-0.05)


def test_coal_agrees_on_separated_capsule_box_pairs() -> None:
    """coal (pin's collision library) gives the same distance for separated capsule–box pairs
    (1e-6 m; its GJK tolerance)."""
    coal = pytest.importorskip("coal")
    worst = 0.0
    checked = 0
    for _ in range(200):
        pose = _random_pose(RNG, 0.6)
        size = RNG.uniform(0.1, 0.5, size=3)
        p0, p1 = RNG.normal(scale=0.7, size=(2, 3))
        radius = float(RNG.uniform(0.01, 0.1))
        ours = float(segment_box_distance(p0, p1, pose, size / 2)) - radius
        if ours < 0.02:
            continue
        axis = p1 - p0
        length = float(np.linalg.norm(axis))
        z = axis / length
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        R = np.column_stack([x, np.cross(z, x), z])
        cap_tf = coal.Transform3s(R, (p0 + p1) / 2)
        box_tf = coal.Transform3s(pose[:3, :3], pose[:3, 3])
        request, result = coal.DistanceRequest(), coal.DistanceResult()
        theirs = coal.distance(
            coal.Capsule(radius, length), cap_tf, coal.Box(*size), box_tf, request, result
        )
        worst = max(worst, abs(ours - float(theirs)))
        checked += 1
    print(f"coal: {checked} separated pairs, worst difference {worst:.2e} m")
    assert checked > 50
    assert worst < 1e-6


@pytest.mark.parametrize(
    "make",
    [
        lambda: Box(size=(0.1, -0.1, 0.1)),
        lambda: Box(size=(0.1, 0.1)),
        lambda: Box(size=(0.1, 0.1, 0.1), pose=2 * np.eye(4)),
        lambda: Sphere(0.0),
        lambda: Sphere(0.1, center=(np.nan, 0, 0)),
        lambda: Capsule((0, 0, 0), (1, 1, 1), -0.1),
        lambda: Capsule.from_row([0.0] * 6),
        lambda: Scene(boxes=["box"]),  # type: ignore[list-item]
        lambda: Scene().capsule_distances([[0, 0, 0]], [[0, 0]], 0.1),
    ],
)
def test_bad_shapes_raise_named_errors(make: object) -> None:
    """Bad sizes, radii, poses and shapes raise InvalidInputError."""
    with pytest.raises(sm.InvalidInputError):
        make()  # type: ignore[operator]


def test_shapes_are_read_only() -> None:
    """A shape's arrays cannot be changed after construction."""
    box = Box(size=(0.1, 0.2, 0.3))
    with pytest.raises(ValueError, match="read-only"):
        box.size[0] = 1.0
