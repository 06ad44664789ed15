"""Collision geometry for the planner: boxes, spheres, capsules, scenes, exact signed distances
(batched).  See :mod:`.distance` for the algorithms, :mod:`.shapes` for the shapes and
:mod:`.body` for a robot's capsules (:class:`RobotBody`)."""

from .body import BodyDistances, RobotBody
from .distance import point_box_distance, segment_box_distance, segment_segment_distance
from .shapes import Box, Capsule, Scene, Sphere

__all__ = [
    "BodyDistances",
    "Box",
    "Capsule",
    "RobotBody",
    "Scene",
    "Sphere",
    "point_box_distance",
    "segment_box_distance",
    "segment_segment_distance",
]
