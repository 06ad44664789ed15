"""The obstacles of ``selfmotion view --scene FILE``: a :class:`~selfmotion.collision.Scene`
read from a small TOML or JSON file (by its suffix: ``.toml``, ``.json``).

Every length is in metres, every angle in radians, all in the robot's world frame (the
frame of T(θ), before any base transform folded into the chain)::

    [[box]]
    size = [0.2, 0.3, 0.4]        # full edge lengths [m]
    position = [0.5, 0.0, 0.2]    # centre [m]
    rpy = [0.0, 0.0, 0.3]         # optional: URDF roll, pitch, yaw [rad] (default 0 0 0)

    [[sphere]]
    radius = 0.1
    center = [0.4, 0.3, 0.5]

    [[capsule]]                   # the points within radius of the segment p0–p1
    p0 = [0.3, -0.4, 0.0]
    p1 = [0.3, -0.4, 0.6]
    radius = 0.05

The same in JSON: ``{"box": [{"size": [...], "position": [...]}], "sphere": [...], ...}``.
Unknown keys, missing ones and bad values raise :class:`SceneFileError` naming the entry
(``box[2].size: ...``).
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..collision import Box, Capsule, Scene, Sphere
from ..errors import SelfMotionError
from ..kinematics.urdf import rpy_matrix
from .errors import ViewerError

#: The keys of each kind of entry: required, then optional.
SHAPE_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "box": (("size", "position"), ("rpy",)),
    "sphere": (("radius", "center"), ()),
    "capsule": (("p0", "p1", "radius"), ()),
}


class SceneFileError(ViewerError):
    """A scene file cannot be read, or an entry of it is not a valid shape."""


def _document(file: Path) -> Mapping[str, Any]:
    suffix = file.suffix.lower()
    if suffix not in (".toml", ".json"):
        raise SceneFileError(f"{file}: a scene file ends in .toml or .json, not {suffix!r}")
    try:
        text = file.read_text(encoding="utf-8")
        doc = tomllib.loads(text) if suffix == ".toml" else json.loads(text)
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneFileError(f"cannot read scene file {str(file)!r}: {exc}") from exc
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise SceneFileError(f"{file}: not valid {suffix[1:].upper()}: {exc}") from exc
    if not isinstance(doc, Mapping):
        raise SceneFileError(f"{file}: expected a table of box, sphere, capsule lists")
    unknown = sorted(set(doc) - set(SHAPE_KEYS))
    if unknown:
        raise SceneFileError(f"{file}: unknown key(s) {unknown}; known: {sorted(SHAPE_KEYS)}")
    return doc


def _shape(kind: str, entry: Any, where: str) -> Box | Sphere | Capsule:
    required, optional = SHAPE_KEYS[kind]
    if not isinstance(entry, Mapping):
        raise SceneFileError(f"{where}: expected a table with {list(required)}, got {entry!r}")
    missing = [key for key in required if key not in entry]
    unknown = sorted(set(entry) - set(required) - set(optional))
    if missing or unknown:
        wrong = "; ".join(
            f"{label} {keys}"
            for label, keys in (("missing", missing), ("unknown", unknown))
            if keys
        )
        raise SceneFileError(
            f"{where}: {wrong} (keys: {list(required)}"
            + (f", optionally {list(optional)})" if optional else ")")
        )
    values = {key: _value(key, entry[key], f"{where}.{key}") for key in entry}
    try:
        if kind == "box":
            pose = np.eye(4)
            pose[:3, :3] = rpy_matrix(values.get("rpy", np.zeros(3)))
            pose[:3, 3] = values["position"]
            return Box(values["size"], pose)
        if kind == "sphere":
            return Sphere(values["radius"], values["center"])
        return Capsule(values["p0"], values["p1"], values["radius"])
    except SelfMotionError as exc:
        raise SceneFileError(f"{where}: {exc}") from exc


def _value(key: str, value: Any, where: str) -> Any:
    """``radius``: a number [m]; every other key: a list of 3 numbers."""

    def number(v: Any) -> bool:
        return isinstance(v, int | float) and not isinstance(v, bool)

    if key == "radius":
        if not number(value):
            raise SceneFileError(f"{where}: expected a number [m], got {value!r}")
        return float(value)
    if not (isinstance(value, list) and len(value) == 3 and all(number(v) for v in value)):
        raise SceneFileError(f"{where}: expected a list of 3 numbers, got {value!r}")
    return np.array(value, dtype=np.float64)


def load_scene_file(path: str | Path) -> Scene:
    """The :class:`~selfmotion.collision.Scene` of the scene file ``path`` (module docstring)."""
    file = Path(path)
    doc = _document(file)
    shapes: dict[str, list[Any]] = {kind: [] for kind in SHAPE_KEYS}
    for kind, entries in doc.items():
        if not isinstance(entries, list):
            raise SceneFileError(f"{file}: {kind}: expected a list of tables, got {entries!r}")
        for i, entry in enumerate(entries):
            shapes[kind].append(_shape(kind, entry, f"{file}: {kind}[{i}]"))
    return Scene(boxes=shapes["box"], spheres=shapes["sphere"], capsules=shapes["capsule"])
