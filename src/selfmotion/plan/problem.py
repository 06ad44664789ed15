"""Path-following problems in the TORM / CppFlow format (:func:`load_problem`).

A problem directory (``root``) holds ``problems/NAME.yaml``, ``paths/PATH.csv``, the robots'
URDFs and capsules under ``robots/`` and ``fetch-ignored-pairs.txt``.  The YAML gives ``robot``
(``panda``, ``fetch_arm``, ``fetch``), ``path_name``, the path offset (``path_offset_frame``,
``path_xyz_offset``, ``path_R_offset``) and, optionally, ``obstacles`` with
``obstacle_xyz_offset``.

Waypoint i of the CSV (a header line; then an ignored first column, x, y, z [m] and the unit
quaternion qw, qx, qy, qz) becomes the pose in the robot's base frame

    p_i = (x, y, z) + path_xyz_offset + o(path_offset_frame),   R_i = R(q_i) · path_R_offset,

o(frame) the origin of that link at zero joints ("world" or the base link: 0; the frame is not
rotated against the base), the offset rotation multiplying on the right.  Quaternions are
normalised; one further than 1e-3 from unit length is an error.

Obstacles are axis-aligned boxes (centre x, y, z [m], roll = pitch = yaw = 0, full edge lengths
size_x, size_y, size_z [m]) shifted by ``obstacle_xyz_offset``.  The robots
(:data:`ROBOTS`): the Panda (``panda_link0`` → ``panda_hand``, capsules ``linkI.txt`` →
``panda_linkI``, ``hand.txt`` → ``panda_hand``); the Fetch arm (``base_link`` →
``gripper_link``, ``torso_lift_joint`` locked at 0: 7 joints) and the Fetch (the torso kept: 8
joints, one prismatic), each with the head joints locked at 0 so the head's capsules have a
pose, capsules ``LINK_collision.txt`` → ``LINK`` (all of them, or jrl's set without the head
pan's: ``capsule_set``).  The base link is not checked against the
obstacles (it stands in the scene); the self-collision pairs left out are the benchmark's
(:data:`PANDA_IGNORED_PAIRS`, ``fetch-ignored-pairs.txt``) besides adjacent links.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .._validate import FloatArray
from ..collision import Box, RobotBody, Scene
from ..errors import ProblemError, SelfMotionError
from ..kinematics import Chain
from ..lie import check_rotation

CapsuleSet = Literal["all", "jrl"]


@dataclass(frozen=True)
class ValidityThresholds:
    """When a joint path counts as valid (the benchmark's thresholds): hand position error
    ≤ ``position_error`` [m] (0.1 mm) and rotation error ≤ ``rotation_error`` [rad] (0.1°) at
    every waypoint; every revolute joint step ≤ ``revolute_step`` [rad] (7°) and prismatic step
    ≤ ``prismatic_step`` [m] (2 cm) between waypoints; signed distances to the environment and
    between checked links > ``clearance`` [m] (0: no intersection)."""

    position_error: float = 1e-4
    rotation_error: float = math.radians(0.1)
    revolute_step: float = math.radians(7.0)
    prismatic_step: float = 0.02
    clearance: float = 0.0

    def __post_init__(self) -> None:
        for name in ("position_error", "rotation_error", "revolute_step", "prismatic_step"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise ProblemError(f"ValidityThresholds.{name} must be > 0, got {value!r}")
        if not (isinstance(self.clearance, int | float) and math.isfinite(self.clearance)):
            raise ProblemError(f"ValidityThresholds.clearance must be finite, got {self.clearance}")


@dataclass(frozen=True)
class RobotSpec:
    """How a benchmark robot name is built: the URDF (relative to the root), base and tip links,
    locked joints {name: value}, the capsule directory, the ignored pairs, and the links whose
    capsules jrl (the benchmark's reference code) checks where that is fewer than the files
    (``capsule_set="jrl"`` of :func:`load_problem`)."""

    urdf: str
    base_link: str
    tip_link: str
    locked_joints: Mapping[str, float]
    capsules: str
    ignored_pairs: str  # "panda" (the README's list) or a file relative to the root
    jrl_links: tuple[str, ...] | None = None  # the links jrl checks, when fewer than the files


#: The self pairs the Panda's benchmark leaves out (besides adjacent links), all ``panda_``.
PANDA_IGNORED_PAIRS: tuple[tuple[str, str], ...] = tuple(
    (f"panda_{a}", f"panda_{b}")
    for a, b in [
        ("hand", "link7"),
        ("link7", "link5"),
        ("link0", "link2"),
        ("link0", "link3"),
        ("link0", "link4"),
        ("link1", "link3"),
        ("link1", "link4"),
        ("link2", "link4"),
        ("link3", "link5"),
        ("link3", "link6"),
        ("link3", "link7"),
        ("link4", "link6"),
        ("link4", "link7"),
    ]
)

_HEAD = {"head_pan_joint": 0.0, "head_tilt_joint": 0.0}
#: The Fetch links jrl gives capsules (its ``collision_capsules_by_link``): every capsule file
#: but ``head_pan_link_collision.txt``.
FETCH_JRL_LINKS = (
    "base_link",
    "torso_lift_link",
    "shoulder_pan_link",
    "shoulder_lift_link",
    "upperarm_roll_link",
    "elbow_flex_link",
    "forearm_roll_link",
    "wrist_flex_link",
    "wrist_roll_link",
    "gripper_link",
    "head_tilt_link",
)
_FETCH_URDF = "robots/fetch/fetch_formatted.urdf"
#: The benchmark's robots by the name a problem file gives.
ROBOTS: Mapping[str, RobotSpec] = {
    "panda": RobotSpec(
        "robots/panda/panda_arm_hand_formatted.urdf",
        "panda_link0",
        "panda_hand",
        {},
        "robots/panda/capsules",
        "panda",
    ),
    "fetch_arm": RobotSpec(
        _FETCH_URDF,
        "base_link",
        "gripper_link",
        {"torso_lift_joint": 0.0, **_HEAD},
        "robots/fetch/capsules",
        "fetch-ignored-pairs.txt",
        FETCH_JRL_LINKS,
    ),
    "fetch": RobotSpec(
        _FETCH_URDF,
        "base_link",
        "gripper_link",
        dict(_HEAD),
        "robots/fetch/capsules",
        "fetch-ignored-pairs.txt",
        FETCH_JRL_LINKS,
    ),
}


@dataclass(frozen=True, eq=False)
class PathProblem:
    """A loaded path-following problem: the ``robot`` chain, the waypoint ``poses`` (N, 4, 4)
    in its base frame, the obstacle ``scene``, the collision ``body``, the validity
    ``thresholds``; ``name`` (the YAML's stem), ``robot_name``, ``path_name``, ``urdf`` (the
    robot's URDF path, for an independent FK), the ``spec`` it was built from and the
    ``capsule_set`` ("all" or "jrl", :func:`load_problem`)."""

    name: str
    robot: Chain
    poses: FloatArray = field(repr=False)
    scene: Scene
    body: RobotBody
    robot_name: str
    path_name: str
    urdf: Path
    spec: RobotSpec
    thresholds: ValidityThresholds = field(default_factory=ValidityThresholds)
    capsule_set: str = "all"


def _yaml_load(path: Path) -> Any:
    try:
        import yaml
    except ImportError as exc:
        raise ProblemError(
            "reading a problem file needs pyyaml: pip install 'selfmotion[plan]' (or pyyaml)"
        ) from exc
    try:
        return yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ProblemError(f"cannot read problem file {str(path)!r}: {exc}") from exc
    except yaml.YAMLError as exc:
        raise ProblemError(f"{path}: not valid YAML: {exc}") from exc


def _vector(value: Any, length: int, where: str) -> FloatArray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ProblemError(f"{where}: expected {length} numbers, got {value!r}") from exc
    if arr.shape != (length,) or not np.all(np.isfinite(arr)):
        raise ProblemError(f"{where}: expected {length} finite numbers, got {value!r}")
    return arr


def _read_path(path: Path) -> FloatArray:
    """The (N, 7) waypoints x, y, z, qw, qx, qy, qz of a path CSV (first column dropped)."""
    try:
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except OSError as exc:
        raise ProblemError(f"cannot read path file {str(path)!r}: {exc}") from exc
    except ValueError as exc:
        raise ProblemError(f"{path}: not a table of numbers: {exc}") from exc
    if table.shape[1] != 8 or table.shape[0] < 1:
        raise ProblemError(
            f"{path}: expected rows of 8 columns (ignored, x, y, z, qw, qx, qy, qz), got "
            f"shape {table.shape}"
        )
    if not np.all(np.isfinite(table)):
        raise ProblemError(f"{path}: contains NaN or infinite values")
    return np.asarray(table[:, 1:], dtype=np.float64)


def quaternion_matrices(q: FloatArray, where: str = "quaternion") -> FloatArray:
    """R(qw, qx, qy, qz) for (N, 4) quaternions (normalised; ‖q‖ more than 1e-3 from 1 is an
    error): the rotation matrices (N, 3, 3)."""
    norm = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(np.abs(norm - 1.0) > 1e-3)
    if bad.size:
        raise ProblemError(
            f"{where}: row {int(bad[0])} is not a unit quaternion (norm {norm[bad[0]]:.6f})"
        )
    w, x, y, z = (q / norm[:, None]).T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def _obstacle(entry: Any, offset: FloatArray, where: str) -> Box:
    """One box from a mapping, or from a list of one-key mappings (the files' flow style)."""
    fields: dict[str, Any] = {}
    if isinstance(entry, Mapping):
        fields = dict(entry)
    elif isinstance(entry, list) and all(isinstance(e, Mapping) for e in entry):
        for e in entry:
            fields.update(e)
    else:
        raise ProblemError(f"{where}: expected the fields of a box, got {entry!r}")
    keys = ("x", "y", "z", "size_x", "size_y", "size_z")
    missing = [k for k in keys if k not in fields]
    if missing:
        raise ProblemError(f"{where}: missing {missing}")
    values = _vector([fields[k] for k in keys], 6, where)
    angles = _vector([fields.get(k, 0.0) for k in ("roll", "pitch", "yaw")], 3, where)
    if np.any(angles != 0.0):
        raise ProblemError(
            f"{where}: roll, pitch, yaw = {angles.tolist()}; the format's obstacles are "
            "axis-aligned boxes (all zero)"
        )
    if np.any(values[3:] <= 0.0):
        raise ProblemError(f"{where}: box sizes must be > 0 [m], got {values[3:].tolist()}")
    pose = np.eye(4)
    pose[:3, 3] = values[:3] + offset
    return Box(size=values[3:], pose=pose)


def _capsules(spec: RobotSpec, root: Path, capsule_set: str) -> dict[str, list[list[float]]]:
    folder = root / spec.capsules
    if not folder.is_dir():
        raise ProblemError(f"capsule directory {str(folder)!r} does not exist")
    out: dict[str, list[list[float]]] = {}
    for file in sorted(folder.glob("*.txt")):
        if spec.ignored_pairs == "panda":
            if file.stem == "finger":
                continue
            link = "panda_hand" if file.stem == "hand" else f"panda_{file.stem}"
        else:
            if not file.stem.endswith("_collision"):
                continue
            link = file.stem.removesuffix("_collision")
            if capsule_set == "jrl" and spec.jrl_links is not None and link not in spec.jrl_links:
                continue
        try:
            row = [float(v) for v in file.read_text(encoding="utf-8").replace(",", " ").split()]
        except ValueError as exc:
            raise ProblemError(f"{file}: not numbers: {exc}") from exc
        if len(row) != 7:
            raise ProblemError(f"{file}: expected 7 numbers (x0, y0, z0, x1, y1, z1, r)")
        out[link] = [row]
    return out


def _ignored_pairs(spec: RobotSpec, root: Path) -> list[tuple[str, str]]:
    if spec.ignored_pairs == "panda":
        return list(PANDA_IGNORED_PAIRS)
    file = root / spec.ignored_pairs
    try:
        lines = file.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise ProblemError(f"cannot read {str(file)!r}: {exc}") from exc
    pairs = []
    for k, line in enumerate(lines):
        words = line.split("#", 1)[0].split()
        if not words:
            continue
        if len(words) != 2:
            raise ProblemError(f"{file}:{k + 1}: expected two link names, got {line!r}")
        pairs.append((words[0], words[1]))
    return pairs


def load_problem(
    yaml_path: str | os.PathLike[str],
    root: str | os.PathLike[str] | None = None,
    *,
    thresholds: ValidityThresholds | None = None,
    capsule_set: CapsuleSet = "all",
) -> PathProblem:
    """The :class:`PathProblem` of a TORM / CppFlow problem file (module docstring for the
    format and the pose construction).  ``root``: the benchmark directory (``paths/``,
    ``robots/``, ...); by default the YAML's grandparent (``root/problems/NAME.yaml``).

    ``capsule_set``: "all" (every capsule file, as the benchmark's README lists them) or "jrl"
    (the links jrl, the benchmark's reference code, checks: for the Fetch every file but
    ``head_pan_link``'s, a 0.157 m capsule about the head's pan axis; the same for the Panda).
    "all" checks a superset of jrl's pairs, so a path valid with it is valid with "jrl".
    Malformed files, unknown robots or frames, missing files: :class:`ProblemError`."""
    if capsule_set not in ("all", "jrl"):
        raise ProblemError(f"capsule_set must be 'all' or 'jrl', got {capsule_set!r}")
    path = Path(yaml_path)
    base = path.resolve().parent.parent if root is None else Path(root)
    data = _yaml_load(path)
    if not isinstance(data, Mapping):
        raise ProblemError(f"{path}: expected a mapping of fields, got {type(data).__name__}")
    for key in ("robot", "path_name", "path_offset_frame", "path_xyz_offset", "path_R_offset"):
        if key not in data:
            raise ProblemError(f"{path}: missing field {key!r}")
    robot_name = data["robot"]
    if robot_name not in ROBOTS:
        raise ProblemError(f"{path}: unknown robot {robot_name!r}; known: {sorted(ROBOTS)}")
    spec = ROBOTS[robot_name]
    urdf = base / spec.urdf
    try:
        robot = Chain.from_urdf(
            urdf, spec.base_link, spec.tip_link, locked_joints=spec.locked_joints, name=robot_name
        )
    except SelfMotionError as exc:
        raise ProblemError(f"{path}: cannot build robot {robot_name!r}: {exc}") from exc

    waypoints = _read_path(base / "paths" / f"{data['path_name']}.csv")
    frame = data["path_offset_frame"]
    if frame in ("world", spec.base_link):
        origin = np.zeros(3)
    elif isinstance(frame, str) and frame in robot.link_names:
        origin = robot.link_poses(np.zeros(robot.n))[frame][0, :3, 3]
    else:
        raise ProblemError(
            f"{path}: path_offset_frame {frame!r} is not 'world' or a link of {robot_name!r} "
            f"(links: {list(robot.link_names)})"
        )
    xyz_offset = _vector(data["path_xyz_offset"], 3, f"{path}: path_xyz_offset")
    try:
        R_offset = check_rotation(np.array(data["path_R_offset"], dtype=np.float64))
    except (SelfMotionError, TypeError, ValueError) as exc:
        raise ProblemError(f"{path}: path_R_offset is not a rotation matrix: {exc}") from exc
    poses = np.tile(np.eye(4), (waypoints.shape[0], 1, 1))
    poses[:, :3, :3] = quaternion_matrices(waypoints[:, 3:], f"{path}: path quaternions") @ R_offset
    poses[:, :3, 3] = waypoints[:, :3] + xyz_offset + origin
    poses.flags.writeable = False

    obstacles = data.get("obstacles") or []
    if not isinstance(obstacles, list):
        raise ProblemError(f"{path}: obstacles: expected a list, got {obstacles!r}")
    offset = _vector(data.get("obstacle_xyz_offset", [0, 0, 0]), 3, f"{path}: obstacle offset")
    scene = Scene(
        boxes=[_obstacle(e, offset, f"{path}: obstacle {k}") for k, e in enumerate(obstacles)]
    )
    try:
        body = RobotBody.from_capsules(
            robot,
            _capsules(spec, base, capsule_set),
            ignore=_ignored_pairs(spec, base),
            ignore_environment=[spec.base_link],
        )
    except SelfMotionError as exc:
        raise ProblemError(f"{path}: cannot build the collision body: {exc}") from exc
    return PathProblem(
        name=path.stem,
        robot=robot,
        poses=poses,
        scene=scene,
        body=body,
        robot_name=robot_name,
        path_name=str(data["path_name"]),
        urdf=urdf,
        spec=spec,
        thresholds=thresholds or ValidityThresholds(),
        capsule_set=capsule_set,
    )


__all__ = [
    "FETCH_JRL_LINKS",
    "PANDA_IGNORED_PAIRS",
    "ROBOTS",
    "CapsuleSet",
    "PathProblem",
    "RobotSpec",
    "ValidityThresholds",
    "load_problem",
    "quaternion_matrices",
]
