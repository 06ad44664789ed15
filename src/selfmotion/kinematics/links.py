"""The frames of a chain's links, and the data a URDF attaches to them (inertias, collision
primitives).

A link's frame rides on one partial product of the chain (Eqs. 56–57):

    T_link(θ) = U_k(θ) · F_link        (k = ``joint_index``; for k = −1, T_link = F_link),

with a constant ``offset`` F_link: the fixed (and locked) joints between the k-th joint's frame
and the link.  :meth:`Chain.link_poses` evaluates every kept link this way for a batch of θ.

Each link also keeps its place in the URDF tree (``parent`` and whether the joint to it is
movable in the URDF, locked or not), which is what "adjacent links" means for collision
checking (:func:`adjacent_pairs`), and, for a URDF, its ``<inertial>`` (:class:`Inertial`)
and its ``<collision>`` primitives (:class:`CollisionGeometry`).

This module sits below :mod:`.urdf` and :mod:`.chain`, which both import it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .._validate import FloatArray
from ..errors import InvalidInputError, ModelError
from ..lie import check_pose

GeometryKind = Literal["box", "cylinder", "capsule", "sphere", "mesh"]


def _readonly(value: object, shape: tuple[int, ...], where: str) -> FloatArray:
    arr = np.array(value, dtype=np.float64)
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise ModelError(f"{where}: expected finite numbers of shape {shape}, got {arr.shape}")
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class Inertial:
    """A link's mass properties, in the link's frame: ``mass`` [kg], ``com`` (3,) the centre of
    mass [m], ``inertia`` (3, 3) the inertia tensor about the centre of mass with the link
    frame's axes [kg m²] (a URDF ``<inertial>``'s tensor, given in its ``<origin>``'s axes R,
    becomes R I Rᵀ)."""

    mass: float
    com: FloatArray
    inertia: FloatArray

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mass) and self.mass >= 0.0):
            raise ModelError(f"inertial: mass must be finite and >= 0 [kg], got {self.mass}")
        object.__setattr__(self, "com", _readonly(self.com, (3,), "inertial com"))
        inertia = _readonly(self.inertia, (3, 3), "inertial inertia")
        if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-12 * (1 + np.abs(inertia).max())):
            raise ModelError(f"inertial: the inertia tensor must be symmetric, got {inertia}")
        object.__setattr__(self, "inertia", inertia)


@dataclass(frozen=True, eq=False)
class CollisionGeometry:
    """One URDF ``<collision>`` element of a link: ``kind``, its ``origin`` (4, 4) in the link
    frame, and ``size`` [m]: box (x, y, z) full edge lengths, cylinder (radius, length) along the
    origin's z, capsule (radius, length of the axis between the two sphere centres) along z,
    sphere (radius,), mesh () with ``filename``."""

    kind: GeometryKind
    origin: FloatArray
    size: tuple[float, ...]
    filename: str = ""

    def __post_init__(self) -> None:
        counts = {"box": 3, "cylinder": 2, "capsule": 2, "sphere": 1, "mesh": 0}
        if self.kind not in counts:
            raise ModelError(f"collision geometry: unknown kind {self.kind!r}")
        if len(self.size) != counts[self.kind] or not all(
            np.isfinite(s) and s >= 0.0 for s in self.size
        ):
            raise ModelError(
                f"collision {self.kind}: expected {counts[self.kind]} finite sizes >= 0 [m], "
                f"got {self.size}"
            )
        try:
            origin = check_pose(self.origin, "collision origin")
        except InvalidInputError as exc:
            raise ModelError(str(exc)) from exc
        origin.flags.writeable = False
        object.__setattr__(self, "origin", origin)


@dataclass(frozen=True, eq=False)
class LinkFrame:
    """One link of a chain: T_link(θ) = U_k(θ) · ``offset`` with k = ``joint_index`` (0-based; −1
    for a link fixed to the base, T_link = ``offset``).

    ``parent``: the link above it (None for the chain's base link; a link and its parent are
    *adjacent*, :func:`adjacent_pairs`); ``movable_parent_joint``: True when the URDF joint
    from the parent is revolute, continuous or prismatic (also when it is locked).
    ``inertial``: the URDF ``<inertial>`` (None when the link has none or the chain was not read
    from a URDF); ``collisions``: the URDF ``<collision>`` elements.
    """

    name: str
    joint_index: int
    offset: FloatArray = field(default_factory=lambda: np.eye(4))
    parent: str | None = None
    movable_parent_joint: bool = True
    inertial: Inertial | None = None
    collisions: tuple[CollisionGeometry, ...] = ()

    def __post_init__(self) -> None:
        try:
            offset = check_pose(self.offset, f"link {self.name!r} offset")
        except InvalidInputError as exc:
            raise ModelError(str(exc)) from exc
        offset.flags.writeable = False
        object.__setattr__(self, "offset", offset)


def check_links(links: Sequence[LinkFrame], n: int, where: str) -> None:
    """Refuse repeated names, joint indices outside [−1, n − 1] and parents that are not links
    listed before (:class:`ModelError`)."""
    seen: set[str] = set()
    for link in links:
        if not isinstance(link, LinkFrame):
            raise ModelError(f"{where}: links must be LinkFrame objects, got {type(link).__name__}")
        if link.name in seen:
            raise ModelError(f"{where}: link {link.name!r} is listed twice")
        if not -1 <= link.joint_index < n:
            raise ModelError(
                f"{where}: link {link.name!r} rides on joint index {link.joint_index}, "
                f"outside [-1, {n - 1}]"
            )
        if link.parent is not None and link.parent not in seen:
            raise ModelError(
                f"{where}: link {link.name!r} has parent {link.parent!r}, which is not a link "
                "listed before it"
            )
        seen.add(link.name)


def default_links(n: int, tool: FloatArray) -> tuple[LinkFrame, ...]:
    """The links of a chain not read from a URDF: ``base`` (the base frame), ``link1`` …
    ``linkn`` (the frames U_i) and ``tool`` (U_n · T_tool, rigid with ``linkn``)."""
    links = [LinkFrame("base", -1, np.eye(4), None, False)]
    for i in range(n):
        links.append(LinkFrame(f"link{i + 1}", i, np.eye(4), links[-1].name, True))
    links.append(LinkFrame("tool", n - 1, tool, f"link{n}", False))
    return tuple(links)


def adjacent_pairs(links: Sequence[LinkFrame]) -> set[frozenset[str]]:
    """The pairs of links joined by one URDF joint (parent and child, whatever the joint's
    type): the links "adjacent in the chain" that collision checking leaves out."""
    return {frozenset((link.name, link.parent)) for link in links if link.parent is not None}


__all__ = [
    "CollisionGeometry",
    "GeometryKind",
    "Inertial",
    "LinkFrame",
    "adjacent_pairs",
    "check_links",
    "default_links",
]
