"""A URDF's ``<visual>`` geometry, moved by a chain's joint angles (yourdfpy and trimesh).

:func:`load_urdf_visual` reads the URDF with yourdfpy, which loads the meshes (STL, OBJ; DAE
through pycollada) and makes the primitives (box, cylinder, sphere) with trimesh, each with
its ``<material>`` colour.  The chain's joint i is the URDF joint of the same name, at the
URDF position q = θ_i + offset_i (A_i = L_i · M(θ_i + offset_i), Eq. 54); the URDF's other
movable joints (fingers, joints above the chain's base) stay at 0.

The URDF's root link sits in the chain's world frame at W = U_1(θ) · R_1(θ)⁻¹, where U_1 is
the chain's first partial product (Eq. 56) and R_1 the pose of the first joint's child link
relative to the URDF root: a chain from ``Chain.from_urdf`` puts its world frame at
``base_link`` (with any base transform folded into its first joint), so W does not depend on
θ.  Loading checks that every U_i equals W · R_i at two configurations (1e-6); if not, the
URDF is not the chain's, and the view says so and draws capsules.

The arm is drawn as n + 1 rigid bodies: body 0 before the first joint, body i after joint i
(the links carried by joint i and by the fixed joints below it).  The capsule fallback draws
segment i (joint origin i to i + 1, :func:`~selfmotion.viewer.geometry.arm_points`) for each
body without a loaded visual.  Mesh files that cannot be found or read are named in a
:class:`~selfmotion.viewer.errors.ViewerWarning`, and their bodies fall back; nothing here
raises for a missing mesh.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import os
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import FloatArray
from ..kinematics import Chain
from .errors import ViewerError, ViewerUnavailableError, ViewerWarning

#: Largest gap [m, rad-ish: entries of 4×4 poses] between the chain's U_i and the URDF's
#: link poses before the URDF is taken for another robot's.
FRAME_TOLERANCE = 1e-6


@dataclass(frozen=True, eq=False)
class UrdfVisual:
    """The visual model of one URDF for one chain (see the module docstring).

    ``urdf`` is the yourdfpy model with its visual scene (``urdf.scene``: trimesh geometry
    hung under the link frames); views set its configuration, so one view uses it at a time.
    ``root_pose`` is W (4×4, the URDF root in the chain's world frame), ``slots[i]`` the
    index of chain joint i among ``urdf.actuated_joint_names``, ``offsets`` the chain's joint
    offsets [rad or m], ``bodies[i]`` whether body i (i = 0…n) has a loaded visual, and
    ``missing`` the mesh files that did not load (not found or unreadable; as the URDF
    names them).
    """

    path: Path
    urdf: Any
    root_pose: FloatArray
    slots: tuple[int, ...]
    offsets: FloatArray
    bodies: tuple[bool, ...]
    missing: tuple[str, ...]

    @property
    def has_meshes(self) -> bool:
        """Whether any body is drawn from the URDF's visuals."""
        return any(self.bodies)

    def configuration(self, theta: FloatArray) -> FloatArray:
        """The URDF's actuated joint positions q (yourdfpy's order) for chain joints θ."""
        q = np.zeros(len(self.urdf.actuated_joint_names))
        q[list(self.slots)] = np.asarray(theta, dtype=np.float64) + self.offsets
        return q

    def link_poses(self, theta: FloatArray) -> dict[str, FloatArray]:
        """Every URDF link's pose (4×4) in the chain's world frame at joints θ."""
        self.urdf.update_cfg(self.configuration(theta))
        root = self.urdf.base_link
        return {
            name: self.root_pose @ np.asarray(self.urdf.get_transform(name, root))
            for name in self.urdf.link_map
        }


def _yourdfpy() -> Any:
    try:
        return importlib.import_module("yourdfpy")
    except ImportError as exc:
        raise ViewerUnavailableError(
            "URDF meshes need yourdfpy and trimesh: pip install 'selfmotion[viewer]'"
        ) from exc


@contextlib.contextmanager
def _quiet_yourdfpy() -> Iterator[None]:
    """yourdfpy logs each file it cannot find; :func:`load_urdf_visual` warns once instead."""
    logger = logging.getLogger("yourdfpy")
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        logger.setLevel(level)


def _body_of_links(urdf: Any, chain_joints: set[str]) -> dict[str, int]:
    """Each link's body: the number of chain joints between the URDF root and the link."""
    parent_joint = {j.child: j for j in urdf.robot.joints}
    body: dict[str, int] = {}
    for link in urdf.link_map:
        count, name = 0, link
        while name in parent_joint:
            joint = parent_joint[name]
            count += joint.name in chain_joints
            name = joint.parent
        body[link] = count
    return body


def _mesh_files(urdf: Any, directory: Path) -> dict[str, list[tuple[str, bool]]]:
    """link → (file name as the URDF gives it, whether it resolves to a file) of each
    ``<visual>`` mesh."""
    yourdfpy = _yourdfpy()
    resolve = partial(yourdfpy.filename_handler_magic, dir=str(directory))
    found: dict[str, list[tuple[str, bool]]] = {}
    for link in urdf.robot.links:
        for visual in link.visuals:
            mesh = None if visual.geometry is None else visual.geometry.mesh
            if mesh is not None:
                exists = os.path.isfile(resolve(mesh.filename))
                found.setdefault(str(link.name), []).append((str(mesh.filename), exists))
    return found


def _fallback(path: Path, robot: Chain, urdf: Any, reason: str) -> UrdfVisual:
    warnings.warn(f"{path}: {reason}; the arm is drawn as capsules", ViewerWarning, stacklevel=3)
    return UrdfVisual(path, urdf, np.eye(4), (), np.zeros(0), (False,) * (robot.n + 1), ())


def load_urdf_visual(path: str | Path, robot: Chain) -> UrdfVisual:
    """The visual model of the URDF at ``path`` for ``robot`` (a chain built from it).

    Raises :class:`ViewerError` when the file cannot be read as a URDF or lacks one of the
    chain's joints (by name); missing or unreadable meshes, and a URDF whose links do not
    follow the chain, give a :class:`ViewerWarning` and capsules instead (module docstring).
    """
    file = Path(path)
    yourdfpy = _yourdfpy()
    try:
        with _quiet_yourdfpy():
            urdf = yourdfpy.URDF.load(
                str(file),
                build_scene_graph=False,
                load_meshes=False,
                filename_handler=partial(yourdfpy.filename_handler_magic, dir=str(file.parent)),
            )
    except Exception as exc:  # yourdfpy raises what lxml, its parser or numpy raise
        raise ViewerError(f"cannot read URDF {str(file)!r}: {exc}") from exc
    actuated = [str(name) for name in urdf.actuated_joint_names]
    absent = [name for name in robot.joint_names if name not in actuated]
    if absent:
        raise ViewerError(
            f"{file}: the chain's joints {absent} are not movable joints of this URDF "
            f"(its movable joints: {actuated}); give the URDF the chain was built from"
        )
    with _quiet_yourdfpy():
        meshes = _mesh_files(urdf, file.parent)
    try:
        with _quiet_yourdfpy():
            urdf = yourdfpy.URDF.load(
                str(file),
                build_scene_graph=True,
                load_meshes=True,
                filename_handler=partial(yourdfpy.filename_handler_magic, dir=str(file.parent)),
            )
    except Exception as exc:  # a mesh file trimesh cannot parse, whatever it raises
        return _fallback(file, robot, urdf, f"cannot load its visual meshes ({exc})")
    slots = tuple(actuated.index(name) for name in robot.joint_names)
    offsets = np.array([j.offset for j in robot.joints])
    visual = UrdfVisual(file, urdf, np.eye(4), slots, offsets, (False,) * (robot.n + 1), ())
    root_pose = _root_pose(visual, robot)
    if root_pose is None:
        return _fallback(
            file,
            robot,
            urdf,
            "its links do not move like the chain's joints (is it the chain's URDF, with the "
            "same base link?)",
        )
    body = _body_of_links(urdf, set(robot.joint_names))
    graph = urdf.scene.graph
    drawn = {str(graph.transforms.parents[name]) for name in urdf.scene.geometry}
    covered = [False] * (robot.n + 1)
    for link in drawn:
        covered[body[link]] = True
    # yourdfpy skips a file it cannot find, and trimesh one it cannot parse (ignore_broken):
    # a link with mesh visuals of which none was drawn lost them.
    lost = {link: files for link, files in meshes.items() if link not in drawn}
    not_found = sorted({name for files in lost.values() for name, ok in files if not ok})
    unreadable = sorted({name for files in lost.values() for name, ok in files if ok})
    if lost:
        lacking = [i for i, c in enumerate(covered) if not c]
        what = "; ".join(
            f"{label}: {', '.join(names)}"
            for label, names in (("not found", not_found), ("unreadable", unreadable))
            if names
        )
        warnings.warn(
            f"{file}: the visual meshes of {len(lost)} link(s) did not load ({what}); bodies "
            f"{lacking} (0 = base, i = after joint i) are drawn as capsules",
            ViewerWarning,
            stacklevel=2,
        )
    return UrdfVisual(
        file,
        urdf,
        root_pose,
        slots,
        offsets,
        tuple(covered),
        tuple(not_found + unreadable),
    )


def _root_pose(visual: UrdfVisual, robot: Chain) -> FloatArray | None:
    """W (module docstring), or None when the URDF's links do not follow the chain's U_i."""
    urdf = visual.urdf
    children = {str(j.name): str(j.child) for j in urdf.robot.joints}
    lim = robot.position_limits
    lo = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -np.pi)
    hi = np.where(np.isfinite(lim[:, 1]), lim[:, 1], np.pi)
    # Inside the limits, every joint at a different fraction of its range: an axis or an
    # order that differs shows at the second probe if not at the first.
    fractions = 0.3 + 0.4 * ((0.618 * np.arange(1, robot.n + 1)) % 1.0)
    probes = [np.zeros(robot.n), lo + fractions * (hi - lo)]
    W: FloatArray | None = None
    for theta in probes:
        U = robot.partial_products(theta)
        poses = visual.link_poses(theta)  # root_pose = I here: poses relative to the root
        R = [poses[children[name]] for name in robot.joint_names]
        if W is None:
            W = U[0] @ np.linalg.inv(R[0])
        if max(float(np.abs(U[i] - W @ R[i]).max()) for i in range(robot.n)) > FRAME_TOLERANCE:
            return None
    return W


def chain_ends(
    path: str | Path, base_link: str | None = None, tip_link: str | None = None
) -> tuple[str, str]:
    """``(base_link, tip_link)`` for ``Chain.from_urdf`` when not both are given.

    The base defaults to the URDF's root link (the one no joint has as child).  The tip
    defaults to where the walk down from the base stops: at a link with no child joint, with
    two or more (a branch: a gripper's fingers, a robot's other limbs), or whose one child
    joint is a gripper joint (:data:`selfmotion.kinematics.urdf.GRIPPER_WORDS`).  For the
    Panda with its hand, ``panda_link0`` → ``panda_hand``.  Raises :class:`ViewerError` when
    the file is not a URDF, or the walk meets no movable joint (name the links yourself).
    """
    import xml.etree.ElementTree as ET

    from ..kinematics.urdf import GRIPPER_WORDS

    file = Path(path)
    try:
        root = ET.parse(file).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ViewerError(f"cannot read URDF {str(file)!r}: {exc}") from exc
    links = [str(link.get("name")) for link in root.findall("link")]
    children: dict[str, list[ET.Element]] = {}
    has_parent: set[str] = set()
    for joint in root.findall("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None:
            continue
        children.setdefault(str(parent.get("link")), []).append(joint)
        has_parent.add(str(child.get("link")))
    if base_link is None:
        roots = [name for name in links if name not in has_parent]
        if len(roots) != 1:
            raise ViewerError(f"{file}: {len(roots)} root links {roots}; give --base LINK")
        base_link = roots[0]
    if tip_link is not None:
        return base_link, tip_link
    link, movable, seen = base_link, 0, {base_link}
    while len(children.get(link, [])) == 1:
        joint = children[link][0]
        child = joint.find("child")
        name = "" if child is None else str(child.get("link"))
        words = f"{joint.get('name', '')} {name}".lower()
        if any(w in words for w in GRIPPER_WORDS) or name in seen:
            break
        movable += joint.get("type") != "fixed"
        link = name
        seen.add(link)
    if movable == 0:
        below = [str(j.get("name")) for j in children.get(link, [])]
        raise ViewerError(
            f"{file}: no serial chain of movable joints starts at {base_link!r} (at {link!r} the "
            f"joints {below} branch off); give --base LINK and --tip LINK (links: {links})"
        )
    return base_link, link
