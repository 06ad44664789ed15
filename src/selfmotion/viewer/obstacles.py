"""Drawing what the arm moves among: a :class:`~selfmotion.collision.Scene`'s boxes, spheres
and capsules, and a planned path of hand poses (a polyline through the hand positions with a
small frame at some of the poses).

Both are drawn under a node of the arm's ``/robot`` frame, in the robot's world frame (the
frame the scene's shapes and T(θ) are given in).  :func:`path_poses` turns what the API
accepts as a path (an (N, 4, 4) array of poses, or a :class:`~selfmotion.plan.PathPlan`,
whose hand poses are T(θ) of its joint path) into poses.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .._validate import FloatArray, as_finite_array
from ..collision import Scene
from ..errors import InvalidInputError
from ..kinematics import Chain
from ..lie import check_pose
from ..plan import PathPlan
from .geometry import quaternion_wxyz, segment

if TYPE_CHECKING:
    import viser

#: Colours (RGB 0–255) and opacity of the obstacles and of the planned path; the tests look
#: for the obstacles' blue in screenshots.
OBSTACLE_RGB = (40, 110, 220)
OBSTACLE_OPACITY = 0.8
PATH_RGB = (110, 50, 190)
PATH_THICKNESS_M = 0.01
#: Frames drawn along a path at most (evenly spaced, first and last kept).
PATH_FRAMES = 12


def path_poses(robot: Chain, path: Any) -> FloatArray:
    """The hand poses (N, 4, 4) of ``path``: a :class:`PathPlan` (T(θ) along its ``theta``)
    or an array of N ≥ 1 poses; :class:`InvalidInputError` for anything else."""
    if isinstance(path, PathPlan):
        poses = np.asarray(robot.fk(robot.check_joints(path.theta, "path.theta")))
        return poses.reshape(-1, 4, 4)
    arr = as_finite_array(path, "path", (None, 4, 4))
    if arr.shape[0] == 0:
        raise InvalidInputError("path: expected at least one pose, got none")
    for i, T in enumerate(arr):
        check_pose(T, f"path[{i}]")
    return arr


def draw_obstacles(server: viser.ViserServer, scene: Scene, root: str) -> list[Any]:
    """Add ``scene``'s shapes under ``root``; their handles, the root's first (removing it
    removes them all)."""
    add = server.scene
    style: dict[str, Any] = {"color": OBSTACLE_RGB, "opacity": OBSTACLE_OPACITY}
    handles: list[Any] = [add.add_frame(root, show_axes=False)]
    for i, box in enumerate(scene.boxes):
        handles.append(
            add.add_box(
                f"{root}/box{i}",
                dimensions=np.array(box.size, dtype=np.float64),
                wxyz=quaternion_wxyz(box.pose[:3, :3]),
                position=box.pose[:3, 3],
                **style,
            )
        )
    for i, sphere in enumerate(scene.spheres):
        handles.append(
            add.add_icosphere(
                f"{root}/sphere{i}", radius=sphere.radius, position=sphere.center, **style
            )
        )
    for i, capsule in enumerate(scene.capsules):
        seg = segment(capsule.p0, capsule.p1)
        if seg.length > 1e-9:
            handles.append(
                add.add_cylinder(
                    f"{root}/capsule{i}/axis",
                    radius=capsule.radius,
                    height=seg.length,
                    wxyz=seg.wxyz,
                    position=seg.center,
                    **style,
                )
            )
        for end, point in (("p0", capsule.p0), ("p1", capsule.p1)):
            handles.append(
                add.add_icosphere(
                    f"{root}/capsule{i}/{end}", radius=capsule.radius, position=point, **style
                )
            )
    return handles


def draw_path(server: viser.ViserServer, poses: FloatArray, root: str) -> list[Any]:
    """Add the polyline through the positions of ``poses`` (N, 4, 4) and frames at up to
    :data:`PATH_FRAMES` of them under ``root``; their handles, the root's first."""
    add = server.scene
    handles: list[Any] = [add.add_frame(root, show_axes=False)]
    points = poses[:, :3, 3]
    if len(points) >= 2:
        segments = np.stack([points[:-1], points[1:]], axis=1).astype(np.float32)
        handles.append(
            add.add_line_segments(
                f"{root}/line", points=segments, colors=PATH_RGB, thickness=PATH_THICKNESS_M
            )
        )
    keep = np.unique(np.linspace(0, len(poses) - 1, min(PATH_FRAMES, len(poses))).round())
    for j, i in enumerate(keep.astype(int)):
        handles.append(
            add.add_frame(
                f"{root}/pose{j}",
                axes_length=0.05,
                axes_radius=0.003,
                origin_radius=0.008,
                origin_color=PATH_RGB,
                wxyz=quaternion_wxyz(poses[i][:3, :3]),
                position=poses[i][:3, 3],
            )
        )
    return handles
