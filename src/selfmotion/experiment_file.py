"""Experiment files: plain TOML describing a robot, its start, rates and a timed goal list.

```toml
name = "experiment3"
description = "A cycle in the self-motion coordinate p: 0 → 1 → −1 → 0 (paper Sec. 3)."
robot = "rrc_k1207"              # a function of selfmotion.models
robot_base_rpy = [0.0, 0.0, 0.0] # optional constant base rotation [rad], see below
theta0 = [0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3]   # [rad]
duration_s = 8.0

[rates]
controller_hz = 60.0             # Control_x
record_hz = 20.0                 # Capture

[controller]                     # fields of ControllerOptions (optional)
gain = 1.0

[arm]                            # fields of ArmOptions (optional)
host_rate_hz = 27.78

[[goals]]
t = 0.0                          # [s] when the goal is written
dx = [0, 0, 0, 0, 0, 0]          # one of: x (absolute task vector), dx (added to x at theta0),
p = [1.0]                        #         pose (4x4 rows); p is the self-motion goal [rad]
```

Streamed segments — a line, an arc or a hold of the pose while p moves, sent at the controller's
rate with feed-forward — are ``[[segments]]`` entries (:mod:`selfmotion.experiment_segments`)::

    [[segments]]
    t = 1.0                      # [s]
    dx = [0, 0, 0, 0, 0.2, 0]    # the end pose, as for goals; p = [...] the end p
    path = "line"                # "line", "arc" (center = [...], axis = [...]) or "hold"
    timing = "trapezoidal"       # or "quintic"; duration = T [s] or limits = { ... }
    limits = { speed_m_s = 0.2, acceleration_m_s2 = 0.5 }

``robot_base_rpy = [r, p, y]`` (optional) mounts the robot under a constant base rotation: roll,
pitch and yaw [rad] about the fixed x, y and z axes (the URDF ``rpy`` convention),
R = Rz(y) Ry(p) Rx(r), passed as ``models.<robot>(base=T)`` with T = [[R, 0], [0, 1]].  The
task vector x = [h; d] (Eq. 40), and so every goal, is expressed in that rotated base frame.
The paper's K-1207 experiments need it: their printed x values (Tables 1–2) fix the base frame
only together with θ₀ (see ``experiments/data/experiment1.toml``).

A URDF robot instead of a model name (paths relative to the experiment file)::

    robot = { urdf = "arm.urdf", base_link = "link0", tip_link = "link7" }
    robot = { urdf = "arm.urdf", base_link = "link0", tip_link = "link7",
              with_limits = { speed_limits = [2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0] } }

builds :meth:`Chain.from_urdf`.  The speed limits come from the URDF's ``<limit velocity>``;
a joint without one is refused unless ``with_limits`` gives ``speed_limits`` [rad/s or m/s]
(and optionally ``position_limits``, n pairs [lower, upper]), as :meth:`Chain.with_limits`.
The mounting belongs in the URDF, so ``robot_base_rpy`` is refused with a URDF robot.

Limits (:data:`LIMITS`).  A file is refused with an :class:`ExperimentError` naming the file and
the key, before anything runs, when a value is outside these ranges (they bound the work of a
run: at most one hour simulated, at most :data:`MAX_CONTROLLER_TICKS` controller steps and
:data:`MAX_SERVO_STEPS` servo steps):

| key | accepted |
|---|---|
| ``duration_s`` | (0, 3600] s |
| ``[rates] controller_hz`` | [1, 10 000] Hz |
| ``[rates] record_hz`` | [0.1, 1000] Hz |
| ``[arm] host_rate_hz`` | [1, 10 000] Hz |
| ``[arm] servo_rate_hz`` | [1, 100 000] Hz |
| ``[arm] noise_std_rad`` | [0, 0.1] rad |
| ``[arm] velocity_time_constant_s`` | [1e-4, 10] s |
| ``[arm] position_gain_per_s`` | (0, 1000] 1/s |
| ``[controller] gain`` | (0, 100] 1/s |
| ``[controller] self_motion_gain`` | [0, 100] 1/s |
| ``[controller] position_mode_time`` | [0, 60] s |
| ``[controller] command_hold_s`` | [0, 10] s |
| ``[[goals]] t`` | [0, duration_s] s, not decreasing |
| ``[[segments]] t`` | [0, duration_s) s, increasing; each ends by duration_s |
| ``[[segments]] duration`` | (0, 3600] s |
| ``theta0`` | within the robot's position limits |

Numbers are TOML integers or floats (booleans and strings are refused, also inside arrays);
``name`` and ``description`` are strings; arrays nest at most :data:`MAX_ARRAY_DEPTH` deep.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from . import models
from ._validate import FloatArray, check_number
from .arm import ArmOptions
from .control import ControllerOptions
from .coordinates import TrackerOptions
from .errors import ExperimentError, SelfMotionError
from .experiment_segments import entry_goal, parse_segments
from .experiment_values import known_keys as _known_keys
from .experiment_values import number as _number
from .experiment_values import table as _table
from .experiment_values import vector as _vector
from .kinematics import Chain
from .lockstep import MAX_CONTROLLER_TICKS, MAX_SERVO_STEPS, GoalEvent
from .setpoints import SegmentEvent

#: Names of the experiment files shipped with the package.
BUILTIN = ("experiment1", "experiment2", "experiment3", "experiment4", "experiment5")

#: The top-level keys an experiment file may hold.
TOP_KEYS = (
    "name",
    "description",
    "robot",
    "robot_base_rpy",
    "theta0",
    "duration_s",
    "rates",
    "controller",
    "arm",
    "arm_backend",
    "goals",
    "segments",
)
#: The arm host interfaces an experiment can run on (``arm_backend``): the kinematic
#: :class:`~selfmotion.arm.SimulatedArm` or the physics :class:`~selfmotion.mujoco_arm.MujocoArm`.
ARM_BACKENDS = ("simulated", "mujoco")
#: The keys of its ``[rates]`` table.
RATE_KEYS = ("controller_hz", "record_hz")
#: The keys of one ``[[goals]]`` entry.
GOAL_KEYS = ("t", "x", "dx", "pose", "p")
#: The keys of a URDF robot table and of its ``with_limits`` table.
URDF_KEYS = ("urdf", "base_link", "tip_link", "with_limits")
WITH_LIMITS_KEYS = ("position_limits", "speed_limits")
#: Deepest nesting of arrays a file may hold (a pose is 2 deep).
MAX_ARRAY_DEPTH = 4

#: (section, key) → (low, high, low_open) bounds, inclusive unless low_open (module docstring).
LIMITS: dict[tuple[str, str], tuple[float, float, bool]] = {
    ("", "duration_s"): (0.0, 3600.0, True),
    ("rates", "controller_hz"): (1.0, 10_000.0, False),
    ("rates", "record_hz"): (0.1, 1000.0, False),
    ("arm", "host_rate_hz"): (1.0, 10_000.0, False),
    ("arm", "servo_rate_hz"): (1.0, 100_000.0, False),
    ("arm", "noise_std_rad"): (0.0, 0.1, False),
    ("arm", "velocity_time_constant_s"): (1e-4, 10.0, False),
    ("arm", "position_gain_per_s"): (0.0, 1000.0, True),
    ("controller", "gain"): (0.0, 100.0, True),
    ("controller", "self_motion_gain"): (0.0, 100.0, False),
    ("controller", "position_mode_time"): (0.0, 60.0, False),
    ("controller", "command_hold_s"): (0.0, 10.0, False),
}


@dataclass(frozen=True, eq=False)
class ExperimentSpec:
    """A parsed experiment file.  ``robot_name`` is the model's name (``rrc_k1207``) or, for
    a URDF robot, ``urdf:<path> (<base_link> → <tip_link>)``.  ``schedule`` holds the step
    goals (``[[goals]]``), ``segments`` the streamed segments (``[[segments]]``,
    :mod:`selfmotion.experiment_segments`)."""

    name: str
    description: str
    robot_name: str
    robot: Chain
    theta0: FloatArray
    duration_s: float
    controller_rate_hz: float
    record_rate_hz: float
    controller_options: ControllerOptions
    arm_options: ArmOptions
    schedule: tuple[GoalEvent, ...]
    source: str
    robot_base_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    arm_backend: str = "simulated"
    segments: tuple[SegmentEvent, ...] = ()


def builtin_path(name: str) -> Path:
    """The path of a shipped experiment file (``experiment1`` … ``experiment5``)."""
    if name not in BUILTIN:
        raise ExperimentError(f"unknown built-in experiment {name!r}; known: {', '.join(BUILTIN)}")
    return Path(str(resources.files("selfmotion") / "experiments" / "data" / f"{name}.toml"))


def builtin_number(spec: ExperimentSpec) -> int | None:
    """1–5 if ``spec`` was loaded from the shipped ``experiment1`` … ``experiment5`` file, else
    None.  Only the packaged files get the paper's tables and figures: a user's copy that keeps
    ``name = "experiment3"`` but may change anything else is a custom experiment."""
    if spec.name not in BUILTIN:
        return None
    try:
        same = Path(spec.source).resolve() == builtin_path(spec.name).resolve()
    except (OSError, ValueError):
        return None
    return BUILTIN.index(spec.name) + 1 if same else None


def resolve(name_or_path: str | Path | int) -> Path:
    """A built-in experiment's name, its number (3 or "3"), or a path to a TOML file → a path."""
    text = str(name_or_path)
    if text.isdigit():
        text = f"experiment{text}"
    if text in BUILTIN:
        return builtin_path(text)
    path = Path(text)
    if not path.is_file():
        raise ExperimentError(
            f"no experiment file {str(path)!r} (and not one of {', '.join(BUILTIN)})"
        )
    return path


def base_rotation(rpy: FloatArray) -> FloatArray:
    """The 4×4 base transform of ``robot_base_rpy`` = (r, p, y) [rad]: R = Rz(y) Ry(p) Rx(r)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    T = np.eye(4)
    T[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    return T


def _robot(robot_name: str, base_rpy: FloatArray | None, source: str) -> Chain:
    if robot_name not in models.__all__:
        raise ExperimentError(
            f"{source}: robot: unknown robot {robot_name!r}; known: {', '.join(models.__all__)}"
        )
    factory: Callable[..., Chain] = getattr(models, robot_name)
    if base_rpy is None:
        return factory()
    try:
        robot = factory(base=base_rotation(base_rpy))
    except TypeError as exc:
        raise ExperimentError(
            f"{source}: robot {robot_name!r} takes no base transform (robot_base_rpy)"
        ) from exc
    return robot


def _urdf_robot(table: Mapping[str, Any], source: str) -> tuple[str, Chain]:
    where = f"{source}: robot"
    _known_keys(table, URDF_KEYS, where)
    names = {}
    for key in ("urdf", "base_link", "tip_link"):
        if key not in table:
            raise ExperimentError(
                f"{where}: a URDF robot needs {key!r} (keys: {', '.join(URDF_KEYS)})"
            )
        if not isinstance(table[key], str) or not table[key]:
            raise ExperimentError(f"{where}.{key}: expected a non-empty string, got {table[key]!r}")
        names[key] = table[key]
    path = Path(names["urdf"])
    if not path.is_absolute() and source != "<string>":
        path = Path(source).parent / path
    if not path.is_file():
        raise ExperimentError(f"{where}.urdf: no URDF file {str(path)!r}")
    try:
        robot = Chain.from_urdf(path, names["base_link"], names["tip_link"])
    except SelfMotionError as exc:
        raise ExperimentError(f"{where}: {exc}") from exc
    if "with_limits" in table:
        limits = _table(table["with_limits"], f"{where}.with_limits")
        _known_keys(limits, WITH_LIMITS_KEYS, f"{where}.with_limits")
        given = {k: _vector(v, f"{where}.with_limits.{k}") for k, v in limits.items()}
        if "speed_limits" in given and not np.all(given["speed_limits"] > 0):
            raise ExperimentError(
                f"{where}.with_limits.speed_limits: expected values > 0, "
                f"got {given['speed_limits']}"
            )
        try:
            robot = robot.with_limits(**given)
        except SelfMotionError as exc:
            raise ExperimentError(f"{where}.with_limits: {exc}") from exc
    missing = [
        name
        for name, s in zip(robot.joint_names, robot.speed_limits, strict=True)
        if not math.isfinite(s)
    ]
    if missing:
        raise ExperimentError(
            f"{where}: joints {missing} of {str(path)!r} have no <limit velocity=...>; give "
            "robot.with_limits.speed_limits = [...] (one per joint, [rad/s] or [m/s])"
        )
    label = f"urdf:{names['urdf']} ({names['base_link']} → {names['tip_link']})"
    return label, robot


def _options(cls: type[Any], table: Mapping[str, Any], where: str) -> Any:
    known = {f.name for f in fields(cls)}
    unknown = set(table) - known
    if unknown:
        raise ExperimentError(
            f"{where}: unknown option(s) {sorted(unknown)}; known: {sorted(known)}"
        )
    values = dict(table)
    section = {ControllerOptions: "controller", ArmOptions: "arm"}.get(cls, "")
    for key, value in values.items():
        if (section, key) in LIMITS:
            _bounded(value, section, key, where)
    if cls is ControllerOptions and "tracker" in values:
        values["tracker"] = _options(
            TrackerOptions, _table(values["tracker"], f"{where}.tracker"), f"{where}.tracker"
        )
    try:
        return cls(**values)
    except (SelfMotionError, TypeError, ValueError) as exc:
        raise ExperimentError(f"{where}: {exc}") from exc


def _bounded(value: Any, section: str, key: str, where: str) -> float:
    """``value`` checked against :data:`LIMITS` [section, key]; ``where`` names file and table."""
    low, high, low_open = LIMITS[section, key]
    return check_number(
        value, f"{where} {key}", low=low, high=high, low_open=low_open, error=ExperimentError
    )


def _check_nesting(doc: Mapping[str, Any], source: str) -> None:
    """Refuse arrays nested deeper than :data:`MAX_ARRAY_DEPTH`, naming the key (iterative: a
    hostile file must not exhaust the stack)."""
    stack: list[tuple[Any, str, int]] = [(v, str(k), 0) for k, v in doc.items()]
    while stack:
        value, key, depth = stack.pop()
        if isinstance(value, list):
            if depth + 1 > MAX_ARRAY_DEPTH:
                raise ExperimentError(
                    f"{source}: {key}: arrays nested more than {MAX_ARRAY_DEPTH} deep"
                )
            stack += [(v, key, depth + 1) for v in value]
        elif isinstance(value, Mapping):
            stack += [(v, f"{key}.{k}", depth) for k, v in value.items()]


def _nested_key(text: str) -> str:
    """The key of the first line that opens many arrays at once (for a RecursionError)."""
    for line in text.splitlines():
        key, eq, rest = line.partition("=")
        if eq and rest.replace(" ", "").startswith("[" * 8):
            return key.strip()
    return "a value"


def parse_experiment(text: str, source: str = "<string>") -> ExperimentSpec:
    """Parse an experiment file's text (see the module docstring)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ExperimentError(f"{source}: not valid TOML: {exc}") from exc
    except RecursionError:
        raise ExperimentError(
            f"{source}: {_nested_key(text)}: arrays nested too deeply to read "
            f"(at most {MAX_ARRAY_DEPTH} levels)"
        ) from None
    _known_keys(doc, TOP_KEYS, source)
    for key in ("name", "robot", "theta0", "duration_s"):
        if key not in doc:
            raise ExperimentError(f"{source}: missing required key {key!r}")
    if "goals" not in doc and "segments" not in doc:
        raise ExperimentError(f"{source}: missing required key 'goals' (or 'segments')")
    _check_nesting(doc, source)
    for key in ("name", "description"):
        if key in doc and not isinstance(doc[key], str):
            raise ExperimentError(f"{source}: {key}: expected a string, got {doc[key]!r}")
    if not doc["name"].strip():
        raise ExperimentError(f"{source}: name: expected a non-empty string")
    if isinstance(doc["robot"], Mapping):
        if "robot_base_rpy" in doc:
            raise ExperimentError(
                f"{source}: robot_base_rpy: a URDF robot takes no base rotation (put the "
                "mounting in the URDF)"
            )
        robot_name, robot = _urdf_robot(doc["robot"], source)
    elif not isinstance(doc["robot"], str):
        raise ExperimentError(
            f"{source}: robot: expected a model name or a table {{ urdf = ..., base_link = ..., "
            f"tip_link = ... }}, got {doc['robot']!r}"
        )
    else:
        robot_name, robot = doc["robot"], None
    base_rpy = None
    if "robot_base_rpy" in doc:
        base_rpy = _vector(doc["robot_base_rpy"], f"{source}: robot_base_rpy")
        if base_rpy.shape != (3,):
            raise ExperimentError(
                f"{source}: robot_base_rpy must be [roll, pitch, yaw] [rad], "
                f"got {doc['robot_base_rpy']!r}"
            )
    if robot is None:
        robot = _robot(robot_name, base_rpy, source)
    theta0_values = _vector(doc["theta0"], f"{source}: theta0")
    try:
        theta0 = robot.check_joints(theta0_values, "theta0")
    except SelfMotionError as exc:
        raise ExperimentError(f"{source}: {exc}") from exc
    if theta0.ndim != 1:
        raise ExperimentError(f"{source}: theta0 must be a list of {robot.n} joint values")
    limits = robot.position_limits
    outside = np.flatnonzero((theta0 < limits[:, 0]) | (theta0 > limits[:, 1]))
    if outside.size:
        i = int(outside[0])
        raise ExperimentError(
            f"{source}: theta0: joint {i + 1} = {theta0[i]:g} is outside its position limits "
            f"[{limits[i, 0]:g}, {limits[i, 1]:g}] "
            f"(joints outside: {[int(j) + 1 for j in outside]})"
        )
    _number(doc["duration_s"], f"{source}: duration_s")
    duration = _bounded(doc["duration_s"], "", "duration_s", f"{source}:")
    rates = _table(doc.get("rates", {}), f"{source}: [rates]")
    _known_keys(rates, RATE_KEYS, f"{source}: [rates]")
    ctrl_hz = _number(rates.get("controller_hz", 60.0), f"{source}: [rates] controller_hz")
    rec_hz = _number(rates.get("record_hz", 20.0), f"{source}: [rates] record_hz")
    _bounded(ctrl_hz, "rates", "controller_hz", f"{source}: [rates]")
    _bounded(rec_hz, "rates", "record_hz", f"{source}: [rates]")
    copts = _options(
        ControllerOptions,
        _table(doc.get("controller", {}), f"{source}: [controller]"),
        f"{source}: [controller]",
    )
    aopts = _options(ArmOptions, _table(doc.get("arm", {}), f"{source}: [arm]"), f"{source}: [arm]")
    ticks = duration * ctrl_hz
    if ticks > MAX_CONTROLLER_TICKS:
        raise ExperimentError(
            f"{source}: duration_s × [rates] controller_hz = {ticks:.3g} controller steps, more "
            f"than the {MAX_CONTROLLER_TICKS:.0e} a run may take"
        )
    servo = duration * aopts.servo_rate_hz
    if servo > MAX_SERVO_STEPS:
        raise ExperimentError(
            f"{source}: duration_s × [arm] servo_rate_hz = {servo:.3g} servo steps, more than "
            f"the {MAX_SERVO_STEPS:.0e} a run may take"
        )
    x0 = robot.task.coordinates(robot.fk(theta0))
    goals = doc.get("goals", [])
    if not isinstance(goals, list) or not all(isinstance(g, Mapping) for g in goals):
        raise ExperimentError(
            f"{source}: goals: expected a list of tables ([[goals]] entries), got {goals!r}"
        )
    events = []
    last_t = -math.inf
    for i, g in enumerate(goals):
        where = f"{source}: goals[{i}]"
        _known_keys(g, GOAL_KEYS, where)
        if "t" not in g:
            raise ExperimentError(f"{where}: missing 't' [s]")
        t = _number(g["t"], f"{where}.t")
        if not 0.0 <= t <= duration:
            raise ExperimentError(
                f"{where}.t: a goal must be written between 0 and duration_s = {duration:g} s, "
                f"got {t:g}"
            )
        if t < last_t:
            raise ExperimentError(f"{where}: goal times must not decrease ({t} < {last_t})")
        last_t = t
        given = [k for k in ("x", "dx", "pose") if k in g]
        if len(given) != 1:
            raise ExperimentError(f"{where}: give exactly one of x, dx or pose, got {given}")
        p = _vector(g.get("p", np.zeros(max(robot.n - robot.m, 0))), f"{where}.p")
        events.append(GoalEvent(t, entry_goal(g, robot, x0, p, where)))
    segments: tuple[SegmentEvent, ...] = ()
    if "segments" in doc:
        segments = parse_segments(doc["segments"], robot, theta0, x0, events, duration, source)
    if not events and not segments:
        raise ExperimentError(f"{source}: the goal list is empty (no [[goals]] or [[segments]])")
    return ExperimentSpec(
        name=doc["name"],
        description=doc.get("description", ""),
        robot_name=robot_name,
        robot=robot,
        theta0=theta0,
        duration_s=duration,
        controller_rate_hz=ctrl_hz,
        record_rate_hz=rec_hz,
        controller_options=copts,
        arm_options=aopts,
        schedule=tuple(events),
        source=source,
        robot_base_rpy=(0.0, 0.0, 0.0)
        if base_rpy is None
        else (float(base_rpy[0]), float(base_rpy[1]), float(base_rpy[2])),
        arm_backend=_arm_backend(doc.get("arm_backend", "simulated"), source),
        segments=segments,
    )


def _arm_backend(value: Any, source: str) -> str:
    if value not in ARM_BACKENDS:
        raise ExperimentError(
            f"{source}: arm_backend: expected one of {list(ARM_BACKENDS)}, got {value!r}"
        )
    return str(value)


def load_experiment(name_or_path: str | Path | int) -> ExperimentSpec:
    """Load a built-in experiment (name or number) or a TOML file."""
    path = resolve(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ExperimentError(f"{path}: not a UTF-8 text file ({exc.reason})") from exc
    except OSError as exc:
        raise ExperimentError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    return parse_experiment(text, str(path))
