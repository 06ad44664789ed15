"""Kinematics: chains as products of A matrices, FK and the spatial Jacobian (Sec. 2.3).

Modules, each importing only those listed before it: :mod:`.task` (task spaces), :mod:`.joint`
(one joint, the bounds), :mod:`.builders` (DH / POE descriptions, :class:`ChainOptions`),
:mod:`.urdf` (URDF descriptions), :mod:`.chain` (:class:`Chain`: FK, U_i, J).
"""

from .builders import ChainDescription, ChainOptions, rot_x, rot_z, translation
from .chain import MAX_JOINT_VALUE, Chain, Joint, JointKind
from .joint import MAX_JOINTS
from .task import TaskKind, TaskSpace
from .urdf import UrdfOptions

__all__ = [
    "MAX_JOINTS",
    "MAX_JOINT_VALUE",
    "Chain",
    "ChainDescription",
    "ChainOptions",
    "Joint",
    "JointKind",
    "TaskKind",
    "TaskSpace",
    "UrdfOptions",
    "rot_x",
    "rot_z",
    "translation",
]
