"""The Kazerounian–Wang planar 4R and its circle (issue 12's benchmark), shared by the planner's
tests and benchmarks/bench_pathwise.py.

The obstacle run: the links are capsules of radius LINK_RADIUS along the segments between the
joint origins and the hand; the obstacle is a sphere of radius OBSTACLE_RADIUS at the circle's
centre (6, 4); d(θ) is the smallest signed distance between them [length units of the arm].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

import selfmotion as sm
from selfmotion.collision import Scene, Sphere
from selfmotion.kinematics import TaskSpace
from selfmotion.kinematics.builders import translation

CENTRE = (6.0, 4.0)
RADIUS = 4.0
LINK_RADIUS = 0.25
OBSTACLE_RADIUS = 0.25


def kazerounian_wang_4r() -> sm.Chain:
    """The planar 4R of Kazerounian and Wang: links 7, 7, 4, 1.5; task (yaw, x, y)."""
    ex, ez = np.eye(3)[0], np.eye(3)[2]
    return sm.Chain.from_poe(
        [ez] * 4,
        [0 * ex, 7.0 * ex, 7.0 * ex, 4.0 * ex],
        tool=translation(1.5 * ex),
        position_limits=[[-2 * np.pi, 2 * np.pi]] * 4,
        speed_limits=np.ones(4),
        task=TaskSpace("planar"),
        name="kw4r",
    )


def circle_poses(waypoints: int) -> np.ndarray:
    """The circle of radius 4 about (6, 4) with the hand yaw held at −60°, closed
    (waypoints + 1 poses, the last equal to the first)."""
    yaw = math.radians(-60.0)
    c, s = math.cos(yaw), math.sin(yaw)
    out = []
    for a in np.linspace(0.0, 2 * np.pi, waypoints + 1):
        T = np.eye(4)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:2, 3] = [CENTRE[0] + RADIUS * math.cos(a), CENTRE[1] + RADIUS * math.sin(a)]
        out.append(T)
    out[-1] = out[0].copy()
    return np.array(out)


@dataclass(frozen=True)
class DistanceRecord:
    environment: np.ndarray
    self_collision: np.ndarray


@dataclass(frozen=True, eq=False)
class PlanarLinks:
    """The 4R's links as capsules (joint origin to joint origin, the last to the hand)."""

    robot: sm.Chain
    link_radius: float = LINK_RADIUS

    @property
    def radius(self) -> np.ndarray:
        return np.full(4, self.link_radius)

    def capsule_axes(self, theta: Any) -> tuple[np.ndarray, np.ndarray]:
        th = np.atleast_2d(np.asarray(theta, dtype=np.float64))
        U = self.robot.partial_products(th)
        pts = np.concatenate([U[:, :, :3, 3], (U[:, -1] @ self.robot.tool)[:, None, :3, 3]], axis=1)
        return pts[:, :-1], pts[:, 1:]

    def distances(self, theta: Any, scene: Any = None) -> DistanceRecord:
        p0, p1 = self.capsule_axes(theta)
        B = p0.shape[0]
        if scene is None:
            env = np.full(B, np.inf)
        else:
            env = np.min(scene.capsule_distances(p0, p1, self.radius), axis=(1, 2))
        return DistanceRecord(env, np.full(B, np.inf))


def centre_obstacle() -> Scene:
    """A sphere of radius OBSTACLE_RADIUS at the circle's centre."""
    return Scene(spheres=[Sphere(OBSTACLE_RADIUS, (CENTRE[0], CENTRE[1], 0.0))])
