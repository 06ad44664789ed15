"""Collision geometry for the planner: boxes, spheres, capsules, scenes, exact signed distances
(batched).  See :mod:`.distance` for the algorithms and :mod:`.shapes` for the shapes."""

from .distance import point_box_distance, segment_box_distance, segment_segment_distance
from .shapes import Box, Capsule, Scene, Sphere

__all__ = [
    "Box",
    "Capsule",
    "Scene",
    "Sphere",
    "point_box_distance",
    "segment_box_distance",
    "segment_segment_distance",
]
