"""What the view draws, as numbers: joint origins, link segments, quaternions, the camera.

No viser here: these functions take a :class:`~selfmotion.kinematics.Chain` and joint values
and return arrays, so they are tested without a browser.

The arm is drawn as cylinders between consecutive points of ``arm_points``: the world origin
(the base frame's origin before the chain's base transform), the joint origins, which are the
origins of the partial products U_i = A_1 ⋯ A_i (Eqs. 56–57), and the hand T(θ) (Eq. 54).
The scene is turned so that the first joint's axis points up (+z in the browser): the
K-1207's first joint is a roll joint along its base x, the Panda's a yaw joint along z; both
then stand on the floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import FloatArray
from ..kinematics import Chain


def arm_points(robot: Chain, theta: FloatArray) -> FloatArray:
    """World origin, the n joint origins (origins of U_i), the hand: (n + 2, 3), or
    (N, n + 2, 3) for θ of shape (N, n)."""
    th = robot.check_joints(theta)
    batch = np.atleast_2d(th)
    U = robot.partial_products(batch)
    T = U[:, -1] @ robot.tool
    points = np.concatenate(
        [np.zeros((batch.shape[0], 1, 3)), U[:, :, :3, 3], T[:, None, :3, 3]], axis=1
    )
    return points[0] if th.ndim == 1 else points


def first_axis(robot: Chain) -> FloatArray:
    """The first joint's axis in the world frame (the direction the view draws as up)."""
    joint = robot.joints[0]
    axis = joint.origin[:3, :3] @ joint.axis
    return np.asarray(axis / np.linalg.norm(axis))


def rotation_between(a: FloatArray, b: FloatArray) -> FloatArray:
    """The smallest rotation R (3×3) with R a = b for unit vectors a, b (about a × b;
    a half turn about an axis normal to a when a = −b)."""
    a = np.asarray(a, dtype=np.float64) / np.linalg.norm(a)
    b = np.asarray(b, dtype=np.float64) / np.linalg.norm(b)
    c = float(a @ b)
    w = np.cross(a, b)
    s = float(np.linalg.norm(w))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        normal = np.cross(a, np.eye(3)[int(np.argmin(np.abs(a)))])
        normal /= np.linalg.norm(normal)
        flip: FloatArray = 2.0 * np.outer(normal, normal) - np.eye(3)
        return flip
    k = w / s
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    R: FloatArray = np.eye(3) + s * K + (1.0 - c) * (K @ K)
    return R


def up_rotation(robot: Chain) -> FloatArray:
    """R (3×3) turning the robot's world frame so that its first joint axis becomes +z."""
    return rotation_between(first_axis(robot), np.array([0.0, 0.0, 1.0]))


def quaternion_wxyz(R: FloatArray) -> FloatArray:
    """The unit quaternion (w, x, y, z), w ≥ 0, of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=np.float64)
    trace = float(np.trace(R))
    diag = np.diag(R)
    i = int(np.argmax(np.concatenate([[trace], diag])))
    if i == 0:
        w = math.sqrt(max(1.0 + trace, 0.0)) / 2.0
        q = np.array(
            [
                w,
                (R[2, 1] - R[1, 2]) / (4 * w),
                (R[0, 2] - R[2, 0]) / (4 * w),
                (R[1, 0] - R[0, 1]) / (4 * w),
            ]
        )
    else:
        j = i - 1
        k, m = (j + 1) % 3, (j + 2) % 3
        s = math.sqrt(max(1.0 + R[j, j] - R[k, k] - R[m, m], 0.0)) * 2.0
        q = np.empty(4)
        q[0] = (R[m, k] - R[k, m]) / s
        q[1 + j] = s / 4.0
        q[1 + k] = (R[k, j] + R[j, k]) / s
        q[1 + m] = (R[m, j] + R[j, m]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def rotation_of_wxyz(wxyz: FloatArray) -> FloatArray:
    """The rotation matrix of a quaternion (w, x, y, z) (normalised first)."""
    q = np.asarray(wxyz, dtype=np.float64)
    w, x, y, z = (float(v) for v in q / np.linalg.norm(q))
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass(frozen=True, eq=False)
class Segment:
    """A cylinder from ``start`` to ``end`` as viser draws one: centred at ``center``, its
    local z axis turned onto the segment by ``wxyz``, ``length`` [m] long."""

    center: FloatArray
    wxyz: FloatArray
    length: float


def segment(start: FloatArray, end: FloatArray) -> Segment:
    """The cylinder pose of the segment start → end (any orientation if it has no length)."""
    start = np.asarray(start, dtype=np.float64)
    end = np.asarray(end, dtype=np.float64)
    d = end - start
    length = float(np.linalg.norm(d))
    R = rotation_between(np.array([0.0, 0.0, 1.0]), d) if length > 1e-12 else np.eye(3)
    return Segment((start + end) / 2.0, quaternion_wxyz(R), length)


@dataclass(frozen=True, eq=False)
class CameraView:
    """Where the camera starts: ``position`` and ``look_at`` [m] in the (turned) scene, z up."""

    position: FloatArray
    look_at: FloatArray


def camera_for(points: FloatArray, fov_rad: float = math.radians(75.0)) -> CameraView:
    """A camera that sees every point of ``points`` ((N, P, 3) or (P, 3), z up), the hand in
    front.

    It looks from 25° above the horizon, horizontally at 45° to the direction in which the
    points spread most (over time for a run: the elbow's swing; over the links for one
    configuration: the arm's reach), from the side of the last point (the hand), so the swing
    is seen across the screen, the arm is not edge-on, and the hand is not behind the arm.
    At 1.5 bounding-sphere radii / sin(fov/2) the sphere fills about two thirds of the field
    of view ``fov_rad`` (viser's default, 75°).
    """
    pts = np.asarray(points, dtype=np.float64)
    flat = pts.reshape(-1, 3)
    lo, hi = flat.min(axis=0), flat.max(axis=0)
    center = (lo + hi) / 2.0
    radius = max(float(np.linalg.norm(hi - lo)) / 2.0, 0.1)
    if pts.ndim == 3 and pts.shape[0] > 1:
        spread = (pts - pts.mean(axis=0)).reshape(-1, 3)
    else:
        spread = flat - flat.mean(axis=0)
    horizontal = spread[:, :2]
    cov = horizontal.T @ horizontal
    _, vecs = np.linalg.eigh(cov)
    main = np.array([vecs[0, -1], vecs[1, -1], 0.0])
    across = np.array([-main[1], main[0], 0.0])
    hand = flat[-1] if pts.ndim == 2 else pts[0, -1]
    if float((hand - center) @ across) < 0:
        across = -across
    if float((hand - center) @ main) < 0:
        main = -main
    # Half-way between across and along the spread: the swing and the arm's plane both show.
    side = (across + main) / math.sqrt(2.0)
    elevation = math.radians(25.0)
    direction = math.cos(elevation) * side + np.array([0.0, 0.0, math.sin(elevation)])
    distance = 1.5 * radius / math.sin(fov_rad / 2.0)
    return CameraView(center + distance * direction, center)
