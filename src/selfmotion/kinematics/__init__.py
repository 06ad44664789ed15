"""Kinematics: chains as products of A matrices, FK and the spatial Jacobian (Sec. 2.3).

Modules, each importing only those listed before it: :mod:`.task` (task spaces), :mod:`.joint`
(one joint, the bounds), :mod:`.links` (link frames, inertias, collision primitives),
:mod:`.builders` (DH / POE descriptions, :class:`ChainOptions`), :mod:`.urdf` (URDF
descriptions), :mod:`._compiled` (the FK + J kernels, numba: one configuration, batches, and
the planner's batched Newton iteration on K = [J; C]), :mod:`.chain` (:class:`Chain`: FK, U_i,
link frames, J).

Single-configuration ``fk`` / ``jacobian`` calls run a compiled kernel when numba (the ``fast``
extra) is installed: :func:`set_compiled` (False) or ``SELFMOTION_COMPILED_KINEMATICS=0`` keeps
them on NumPy, :func:`load_compiled` loads it ahead of time (see :mod:`._compiled`).
"""

from ._compiled import CompilingWarning, KernelStatus
from ._compiled import load as load_compiled
from ._compiled import set_enabled as set_compiled
from ._compiled import status as compiled_status
from .builders import ChainDescription, ChainOptions, rot_x, rot_z, translation
from .chain import MAX_JOINT_VALUE, Chain, Joint, JointKind
from .joint import MAX_JOINTS
from .links import CollisionGeometry, Inertial, LinkFrame
from .task import TaskKind, TaskSpace
from .urdf import UrdfOptions

__all__ = [
    "MAX_JOINTS",
    "MAX_JOINT_VALUE",
    "Chain",
    "ChainDescription",
    "ChainOptions",
    "CollisionGeometry",
    "CompilingWarning",
    "Inertial",
    "Joint",
    "JointKind",
    "KernelStatus",
    "LinkFrame",
    "TaskKind",
    "TaskSpace",
    "UrdfOptions",
    "compiled_status",
    "load_compiled",
    "rot_x",
    "rot_z",
    "set_compiled",
    "translation",
]
