"""URDF reading with the standard library's XML parser: the serial path between two links.

:func:`describe_urdf` reads a URDF (a path, or the XML text itself) and returns the
:class:`~selfmotion.kinematics.builders.ChainDescription` of the path from ``base_link`` down
to ``tip_link``; ``Chain.from_urdf`` builds the chain from it.

What the reader refuses (:class:`ModelError`, naming what was wrong):

* a file over :data:`MAX_URDF_BYTES` or with more than :data:`~.joint.MAX_JOINTS` ``<joint>``
  elements (the work stays bounded whatever file it is handed);
* a file that is not a tree: a link with two parent joints, a joint whose parent is its child,
  a loop of joints (the loop is named);
* joint types other than revolute, continuous, prismatic and fixed; mimic joints on the path
  (unless locked); bad ``locked_joints`` (unknown or fixed joints, values outside the limits);
  non-finite numbers, an axis that cannot be normalised (zero, or overflowing);
* **gripper joints on the path**: a movable joint whose name or child link contains "finger",
  "gripper", "jaw" or "knuckle", or that another joint mimics, would become an arm joint the
  controller moves in its null space.  The error names the joints and suggests the link above
  them as ``tip_link``; ``allow_gripper_joints=True`` keeps them as ordinary joints, and
  locking them (``locked_joints``) holds them fixed.

Every link below ``base_link`` keeps its frame (:class:`~.links.LinkFrame`: the partial
product it rides on and a constant offset), its ``<inertial>`` and ``<collision>`` elements;
links behind a movable joint that is neither on the path nor locked have no defined pose and are
left out.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypedDict, Unpack

import numpy as np

from .._validate import FloatArray
from ..errors import ModelError
from .builders import ChainDescription, check_options, pose_or_identity, translation
from .joint import MAX_JOINTS, Joint, unit_axis
from .links import CollisionGeometry, Inertial, LinkFrame
from .task import TaskSpace

#: Largest URDF accepted [bytes] (a 1000-joint file with inertias is well under 2 MB).
MAX_URDF_BYTES = 32 * 1024 * 1024
#: Substrings (lower case) of a joint's or its child link's name that mark a gripper joint.
GRIPPER_WORDS = ("finger", "gripper", "jaw", "knuckle")


class UrdfOptions(TypedDict, total=False):
    """The keyword-only options of :meth:`Chain.from_urdf` / :func:`describe_urdf`.

    ``task``: the :class:`TaskSpace` (spatial by default).
    ``tool``: a (4, 4) transform [m] applied after ``tip_link`` (identity by default).
    ``name``: the chain's name (the URDF's robot name by default).
    ``allow_gripper_joints``: keep gripper finger joints on the path as arm joints instead of
    refusing them (False by default; see the module docstring).
    ``locked_joints``: {joint name: value [rad or m]}: movable URDF joints held fixed at the
    value (a torso, a gripper, a head).  On the path a locked joint folds into the constant
    transforms like a fixed joint; off the path it places the links below it (see
    :meth:`Chain.link_poses`).  Unknown names, fixed joints, joints not below the base and
    values outside the joint's limits raise :class:`ModelError`.
    """

    task: TaskSpace | None
    tool: Any
    name: str
    allow_gripper_joints: bool
    locked_joints: Mapping[str, float]


_URDF_OPTIONS = UrdfOptions.__optional_keys__


def rpy_matrix(rpy: FloatArray) -> FloatArray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _floats(text: str | None, count: int, default: float, where: str) -> FloatArray:
    if text is None:
        return np.full(count, default)
    try:
        values = np.array([float(t) for t in text.split()])
    except ValueError as exc:
        raise ModelError(f"{where}: not numbers: {text!r}") from exc
    if values.shape != (count,) or not np.all(np.isfinite(values)):
        raise ModelError(f"{where}: expected {count} finite numbers, got {text!r}")
    return values


def _origin(elem: ET.Element, where: str) -> FloatArray:
    node = elem.find("origin")
    T = np.eye(4)
    if node is None:
        return T
    T[:3, :3] = rpy_matrix(_floats(node.get("rpy"), 3, 0.0, f"{where} origin rpy"))
    T[:3, 3] = _floats(node.get("xyz"), 3, 0.0, f"{where} origin xyz")
    return T


def _is_text(source: str | bytes | os.PathLike[str]) -> bool:
    if isinstance(source, bytes):
        return True
    return isinstance(source, str) and source.lstrip().startswith("<")


def _read(source: str | bytes | os.PathLike[str]) -> tuple[ET.Element, str]:
    """The parsed root and a label for messages (the path, or "URDF text")."""
    if isinstance(source, bytes) or _is_text(source):
        label = "URDF text"
        data = source if isinstance(source, bytes) else str(source).encode()
        if len(data) > MAX_URDF_BYTES:
            raise ModelError(f"{label}: {len(data)} bytes, more than {MAX_URDF_BYTES} accepted")
    else:
        path = Path(source)
        label = str(path)
        try:
            size = path.stat().st_size
            if size > MAX_URDF_BYTES:
                raise ModelError(f"{label}: {size} bytes, more than {MAX_URDF_BYTES} accepted")
            data = path.read_bytes()
        except OSError as exc:
            raise ModelError(f"cannot read URDF {label!r}: {exc}") from exc
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise ModelError(f"cannot read URDF {label!r}: {exc}") from exc
    return root, label


def _parent_joints(joints: list[ET.Element], label: str) -> dict[str, ET.Element]:
    """child link → the joint above it, checking that the joints form a forest (no link with
    two parents, no joint from a link to itself, no loop)."""
    parent_joint: dict[str, ET.Element] = {}
    parent_of: dict[str, str] = {}
    for joint in joints:
        child = joint.find("child")
        parent = joint.find("parent")
        if child is None or parent is None:
            raise ModelError(f"{label}: joint {joint.get('name')!r} lacks a parent or child")
        cname = child.get("link")
        pname = parent.get("link")
        if cname is None or pname is None:
            raise ModelError(
                f"{label}: joint {joint.get('name')!r} has a parent or child without a link name"
            )
        if cname == pname:
            raise ModelError(
                f"{label}: joint {joint.get('name')!r} has link {cname!r} as both parent and "
                "child; URDF must be a tree"
            )
        if cname in parent_joint:
            raise ModelError(f"{label}: link {cname!r} has two parent joints; URDF must be a tree")
        parent_joint[cname] = joint
        parent_of[cname] = pname
    # Every link has at most one parent, so a loop is a walk upward that meets itself.
    done: set[str] = set()
    for start in parent_of:
        walk: list[str] = []
        on_walk: set[str] = set()
        link: str | None = start
        while link is not None and link not in done:
            if link in on_walk:
                loop = [*walk[walk.index(link) :], link]
                names = [str(parent_joint[k].get("name")) for k in loop[:-1]]
                raise ModelError(
                    f"{label}: the joints {names} form a loop through the links "
                    f"{' <- '.join(loop)}; URDF must be a tree"
                )
            walk.append(link)
            on_walk.add(link)
            link = parent_of.get(link)
        done.update(walk)
    return parent_joint


def _gripper_joints(path_joints: list[ET.Element], root: ET.Element) -> list[ET.Element]:
    """The movable joints of the path that look like gripper fingers (module docstring)."""
    mimicked = {str(m.get("joint")) for m in root.iter("mimic") if m.get("joint") is not None}
    found = []
    for joint in path_joints:
        if joint.get("type") == "fixed":
            continue
        child = joint.find("child")
        words = f"{joint.get('name', '')} {'' if child is None else child.get('link', '')}"
        if any(w in words.lower() for w in GRIPPER_WORDS) or joint.get("name") in mimicked:
            found.append(joint)
    return found


def describe_urdf(
    source: str | bytes | os.PathLike[str],
    base_link: str,
    tip_link: str,
    **options: Unpack[UrdfOptions],
) -> ChainDescription:
    """The serial chain from ``base_link`` down to ``tip_link`` of a URDF: ``source`` is a path
    or the XML text itself (a str starting with "<", or bytes).

    Fixed joints are folded into the constant transforms (Eq. 54); ``continuous`` joints get no
    position limits; URDF ``velocity`` limits become speed limits [rad/s or m/s].  ``options``:
    :class:`UrdfOptions`.  What is refused: see the module docstring.
    """
    check_options(dict(options), _URDF_OPTIONS, "from_urdf")
    root, label = _read(source)
    if root.tag != "robot":
        raise ModelError(f"{label}: root element is <{root.tag}>, expected <robot>")
    elements = root.findall("joint")
    if len(elements) > MAX_JOINTS:
        raise ModelError(
            f"{label}: {len(elements)} <joint> elements; at most {MAX_JOINTS} are accepted"
        )
    links = {link.get("name") for link in root.findall("link")}
    if len(links) > MAX_JOINTS + 1:
        raise ModelError(
            f"{label}: {len(links)} <link> elements; at most {MAX_JOINTS + 1} are accepted"
        )
    for name, role in ((base_link, "base_link"), (tip_link, "tip_link")):
        if name not in links:
            raise ModelError(
                f"{label}: {role} {name!r} is not a link of the URDF "
                f"(links: {sorted(map(str, links))})"
            )
    parent_joint = _parent_joints(elements, label)

    # Walk up from the tip; the base must be met on the way, otherwise the path is not serial.
    # The joints form a forest (checked above), so the walk ends.
    path_joints: list[ET.Element] = []
    link = tip_link
    while link != base_link:
        found = parent_joint.get(link)
        if found is None:
            raise ModelError(
                f"{label}: {tip_link!r} is not below {base_link!r}; the path between them is "
                "not a serial chain from base to tip"
            )
        path_joints.append(found)
        parent = found.find("parent")
        if parent is None:  # pragma: no cover - _parent_joints checked every joint's parent
            raise ModelError(f"{label}: joint {found.get('name')!r} lacks a parent")
        link = str(parent.get("link"))
    path_joints.reverse()

    locked = _locked_values(
        options.get("locked_joints") or {}, elements, parent_joint, base_link, label
    )

    if not options.get("allow_gripper_joints", False):
        grippers = [g for g in _gripper_joints(path_joints, root) if g.get("name") not in locked]
        if grippers:
            above = grippers[0].find("parent")
            suggestion = "?" if above is None else str(above.get("link"))
            raise ModelError(
                f"{label}: the path from {base_link!r} to {tip_link!r} passes the gripper "
                f"joints {[str(g.get('name')) for g in grippers]}, which a controller would move "
                f"as arm joints; choose tip_link={suggestion!r} (the link above them) or a frame "
                "fixed to it, lock them (locked_joints={name: value}), or pass "
                "allow_gripper_joints=True to keep them"
            )

    joints: list[Joint] = []
    chain_index: dict[str, int] = {}
    carry = np.eye(4)
    for joint in path_joints:
        jname = str(joint.get("name"))
        kind = joint.get("type")
        where = f"{label}: joint {jname!r}"
        carry = carry @ _origin(joint, where)
        if kind == "fixed":
            continue
        _check_kind(kind, where)
        if jname in locked:
            carry = carry @ _motion(joint, locked[jname], where)
            continue
        lower, upper, speed = _limits(joint, where)
        if joint.find("mimic") is not None:
            raise ModelError(f"{where}: mimic joints are not supported (lock it instead)")
        chain_index[jname] = len(joints)
        joints.append(
            Joint(
                name=jname,
                kind="prismatic" if kind == "prismatic" else "revolute",
                axis=_axis(joint, where),
                origin=carry,
                lower=lower,
                upper=upper,
                speed_limit=speed,
            )
        )
        carry = np.eye(4)
    if not joints:
        raise ModelError(f"{label}: no movable joint between {base_link!r} and {tip_link!r}")
    tool = carry @ pose_or_identity(options.get("tool"), "tool")
    name = options.get("name", str(root.get("name", "urdf-robot")))
    frames = _link_frames(root, elements, base_link, chain_index, locked, label)
    return ChainDescription(tuple(joints), tool, options.get("task") or TaskSpace(), name, frames)


def _check_kind(kind: str | None, where: str) -> None:
    if kind not in ("revolute", "continuous", "prismatic"):
        raise ModelError(
            f"{where}: type {kind!r} is not supported (revolute, continuous, prismatic, fixed)"
        )


def _axis(joint: ET.Element, where: str) -> FloatArray:
    """The joint's unit axis (x when the URDF gives none, as the format states)."""
    node = joint.find("axis")
    if node is None:
        return np.array([1.0, 0.0, 0.0])
    return unit_axis(_floats(node.get("xyz"), 3, 0.0, f"{where} axis"), where)


def _limits(joint: ET.Element, where: str) -> tuple[float, float, float]:
    """(lower, upper, speed) [rad or m, rad/s or m/s]; ±inf / inf where there are none."""
    kind = joint.get("type")
    limit = joint.find("limit")
    lower, upper, speed = -np.inf, np.inf, np.inf
    if limit is not None:
        if kind != "continuous":
            lower = float(_floats(limit.get("lower", "0"), 1, 0.0, f"{where} limit lower")[0])
            upper = float(_floats(limit.get("upper", "0"), 1, 0.0, f"{where} limit upper")[0])
        if limit.get("velocity") is not None:
            speed = float(_floats(limit.get("velocity"), 1, 0.0, f"{where} limit velocity")[0])
    elif kind != "continuous":
        raise ModelError(f"{where}: a {kind} joint needs a <limit> element")
    return lower, upper, speed


def _motion(joint: ET.Element, value: float, where: str) -> FloatArray:
    """M(value): the joint's own motion, a rotation [rad] about or a slide [m] along its axis."""
    a = _axis(joint, where)
    M = np.eye(4)
    if joint.get("type") == "prismatic":
        M[:3, 3] = value * a
    else:
        K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
        M[:3, :3] = np.eye(3) + np.sin(value) * K + (1.0 - np.cos(value)) * (K @ K)
    return M


def _locked_values(
    locked: Mapping[str, float],
    elements: list[ET.Element],
    parent_joint: dict[str, ET.Element],
    base_link: str,
    label: str,
) -> dict[str, float]:
    """``locked_joints`` checked: names of movable joints below ``base_link``, finite values
    within the joint's limits [rad or m] (:class:`ModelError` otherwise)."""
    if not isinstance(locked, Mapping):
        raise ModelError(
            f"locked_joints: expected a mapping joint name -> value, got {type(locked).__name__}"
        )
    by_name = {str(j.get("name")): j for j in elements}
    movable = sorted(n for n, j in by_name.items() if j.get("type") != "fixed")
    out: dict[str, float] = {}
    for jname, value in locked.items():
        joint = by_name.get(jname)
        if joint is None:
            raise ModelError(
                f"{label}: locked_joints names {jname!r}, which is not a joint of the URDF "
                f"(movable joints: {movable})"
            )
        where = f"{label}: locked joint {jname!r}"
        kind = joint.get("type")
        if kind == "fixed":
            raise ModelError(f"{where} is a fixed joint; only movable joints can be locked")
        _check_kind(kind, where)
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
            raise ModelError(f"{where}: the value must be a number [rad or m], got {value!r}")
        v = float(value)
        lower, upper, _ = _limits(joint, where)
        if not (np.isfinite(v) and lower <= v <= upper):
            raise ModelError(
                f"{where}: value {v} is outside the joint's limits [{lower}, {upper}] [rad or m]"
            )
        # The joint must hang below the base: walk up from its child link.
        link: str | None = str(joint.find("child").get("link"))  # type: ignore[union-attr]
        while link is not None and link != base_link:
            above = parent_joint.get(link)
            link = None if above is None else str(above.find("parent").get("link"))  # type: ignore[union-attr]
        if link is None:
            raise ModelError(f"{where} is not below the base link {base_link!r}")
        out[jname] = v
    return out


def _inertial(link: ET.Element, where: str) -> Inertial | None:
    node = link.find("inertial")
    if node is None:
        return None
    T = _origin(node, f"{where} inertial")
    mass_node = node.find("mass")
    if mass_node is None:
        raise ModelError(f"{where}: <inertial> lacks <mass>")
    mass = float(_floats(mass_node.get("value"), 1, 0.0, f"{where} mass")[0])
    tensor = np.zeros((3, 3))
    inertia = node.find("inertia")
    if inertia is not None:
        keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        vals = {k: float(_floats(inertia.get(k, "0"), 1, 0.0, f"{where} {k}")[0]) for k in keys}
        tensor = np.array(
            [
                [vals["ixx"], vals["ixy"], vals["ixz"]],
                [vals["ixy"], vals["iyy"], vals["iyz"]],
                [vals["ixz"], vals["iyz"], vals["izz"]],
            ]
        )
    R = T[:3, :3]
    return Inertial(mass=mass, com=T[:3, 3].copy(), inertia=R @ tensor @ R.T)


def _collisions(link: ET.Element, where: str) -> tuple[CollisionGeometry, ...]:
    out = []
    for node in link.findall("collision"):
        origin = _origin(node, f"{where} collision")
        geometry = node.find("geometry")
        shape = None if geometry is None or len(geometry) == 0 else geometry[0]
        if shape is None:
            raise ModelError(f"{where}: <collision> without a <geometry> shape")
        tag = shape.tag
        w = f"{where} collision {tag}"
        if tag == "box":
            size = tuple(float(v) for v in _floats(shape.get("size"), 3, 0.0, f"{w} size"))
            out.append(CollisionGeometry("box", origin, size))
        elif tag in ("cylinder", "capsule"):
            r = float(_floats(shape.get("radius"), 1, 0.0, f"{w} radius")[0])
            length = float(_floats(shape.get("length"), 1, 0.0, f"{w} length")[0])
            out.append(CollisionGeometry(tag, origin, (r, length)))  # type: ignore[arg-type]
        elif tag == "sphere":
            r = float(_floats(shape.get("radius"), 1, 0.0, f"{w} radius")[0])
            out.append(CollisionGeometry("sphere", origin, (r,)))
        elif tag == "mesh":
            out.append(CollisionGeometry("mesh", origin, (), str(shape.get("filename", ""))))
        else:
            raise ModelError(f"{where}: unknown collision geometry <{tag}>")
    return tuple(out)


def _link_frames(
    root: ET.Element,
    elements: list[ET.Element],
    base_link: str,
    chain_index: dict[str, int],
    locked: dict[str, float],
    label: str,
) -> tuple[LinkFrame, ...]:
    """The frames of the links below ``base_link``: T_link = U_k · F (see :mod:`.links`).

    Walking down from the base, a chain joint starts a new frame U_k; a fixed or locked joint
    multiplies the constant F by its origin (and its motion at the locked value).  A link below
    a movable joint that is neither a chain joint nor locked has no defined pose and is left out
    (with everything below it): lock such a joint (a head, a gripper) to keep its links.
    """
    link_elements = {str(link.get("name")): link for link in root.findall("link")}
    children: dict[str, list[ET.Element]] = {}
    for joint in elements:
        children.setdefault(str(joint.find("parent").get("link")), []).append(joint)  # type: ignore[union-attr]
    frames: list[LinkFrame] = []

    def add(name: str, k: int, F: FloatArray, parent: str | None, movable: bool) -> None:
        element = link_elements.get(name)
        where = f"{label}: link {name!r}"
        frames.append(
            LinkFrame(
                name=name,
                joint_index=k,
                offset=F,
                parent=parent,
                movable_parent_joint=movable,
                inertial=None if element is None else _inertial(element, where),
                collisions=() if element is None else _collisions(element, where),
            )
        )

    add(base_link, -1, np.eye(4), None, False)
    queue = [(base_link, -1, np.eye(4))]
    while queue:
        pname, k, F = queue.pop(0)
        for joint in children.get(pname, []):
            jname = str(joint.get("name"))
            cname = str(joint.find("child").get("link"))  # type: ignore[union-attr]
            where = f"{label}: joint {jname!r}"
            kind = joint.get("type")
            if jname in chain_index:
                state = (chain_index[jname], np.eye(4))
            elif kind == "fixed":
                state = (k, F @ _origin(joint, where))
            elif jname in locked:
                state = (k, F @ _origin(joint, where) @ _motion(joint, locked[jname], where))
            else:
                continue
            add(cname, state[0], state[1], pname, kind != "fixed")
            queue.append((cname, *state))
    return tuple(frames)


__all__ = ["MAX_URDF_BYTES", "UrdfOptions", "describe_urdf", "rpy_matrix", "translation"]
