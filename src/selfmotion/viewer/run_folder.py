"""A recorded run folder read back for replay: the robot rebuilt from ``run.json``, the
samples from ``samples.csv`` (layout of :mod:`selfmotion.recording`).

``run.json`` names the robot (a function of :mod:`selfmotion.models`) and, for experiments
mounted under a base rotation, ``robot_base_rpy`` (see :mod:`selfmotion.experiment_file`);
both the lock-step runner and the multi-process runtime write them under ``parameters``.
A URDF robot is named ``urdf:<path> (<base_link> → <tip_link>)``, the path relative to the
experiment file (``source`` in ``run.json``): it is rebuilt from that URDF with the limits the
run recorded, and the replay draws the URDF's meshes.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import models
from .._validate import FloatArray
from ..errors import SelfMotionError
from ..experiment_file import base_rotation
from ..kinematics import Chain
from ..recording import Samples
from .errors import RunFolderError

SAMPLES_FILE = "samples.csv"
RUN_FILE = "run.json"


@dataclass(frozen=True, eq=False)
class RecordedRun:
    """One run to replay.  Arrays have one row per sample: ``time`` [s] (N,), ``theta`` [rad]
    (N, n), ``hand`` the measured hand pose T(θ) (N, 4, 4), ``goal`` the goal pose in force
    (N, 4, 4; NaN before the first goal or when the task is not the full pose), ``p`` and
    ``goal_p`` [rad] (N, k), ``cos_mu`` and ``epsilon`` (N,); ``urdf``, the URDF file of a
    URDF robot (None for a built-in model)."""

    path: Path
    name: str
    robot: Chain
    base: FloatArray
    samples: Samples
    time: FloatArray
    theta: FloatArray
    hand: FloatArray
    goal: FloatArray
    p: FloatArray
    goal_p: FloatArray
    cos_mu: FloatArray
    epsilon: FloatArray
    urdf: Path | None = None

    @property
    def duration_s(self) -> float:
        """Time of the last sample [s]."""
        return float(self.time[-1])

    def index_at(self, time_s: float) -> int:
        """The sample recorded last at or before ``time_s`` (the first one before it)."""
        i = int(np.searchsorted(self.time, time_s + 1e-9, side="right")) - 1
        return min(max(i, 0), len(self.time) - 1)


#: A URDF robot's name in run.json, as :mod:`selfmotion.experiment_file` writes it.
URDF_LABEL = re.compile(r"^urdf:(?P<path>.+) \((?P<base>[^()]+) → (?P<tip>[^()]+)\)$")


def urdf_of_label(label: str, source: str | None) -> tuple[Path, str, str] | None:
    """(URDF file, base link, tip link) of a robot named ``urdf:<path> (<base> → <tip>)``,
    the path taken relative to the experiment file ``source``; None for another name."""
    found = URDF_LABEL.match(label)
    if found is None:
        return None
    path = Path(found["path"])
    if not path.is_absolute() and source and source != "<string>":
        path = Path(source).parent / path
    return path, found["base"], found["tip"]


def _urdf_robot(
    parameters: dict[str, Any], urdf: tuple[Path, str, str], where: Path
) -> tuple[Chain, FloatArray, Path]:
    path, base, tip = urdf
    if not path.is_file():
        raise RunFolderError(f"{where}: the run's URDF {str(path)!r} is not there any more")
    try:
        robot = Chain.from_urdf(path, base, tip)
        robot = robot.with_limits(
            position_limits=parameters.get("position_limits"),
            speed_limits=parameters.get("speed_limits"),
        )
    except (SelfMotionError, TypeError, ValueError) as exc:
        raise RunFolderError(f"{where}: cannot rebuild the URDF robot of the run: {exc}") from exc
    return robot, np.eye(4), path


def _robot(
    parameters: dict[str, Any], where: Path, source: str | None
) -> tuple[Chain, FloatArray, Path | None]:
    name = parameters.get("robot")
    urdf = urdf_of_label(name, source) if isinstance(name, str) else None
    if urdf is not None:
        return _urdf_robot(parameters, urdf, where)
    if not isinstance(name, str) or name not in models.__all__:
        raise RunFolderError(
            f"{where}: parameters.robot is {name!r}, not one of selfmotion.models: "
            f"{', '.join(models.__all__)}"
        )
    rpy = parameters.get("robot_base_rpy")
    factory = getattr(models, name)
    if rpy is None or all(float(v) == 0.0 for v in rpy):
        return factory(), np.eye(4), None
    try:
        base = base_rotation(np.asarray(rpy, dtype=np.float64))
        return factory(base=base), base, None
    except (TypeError, ValueError) as exc:
        raise RunFolderError(
            f"{where}: robot_base_rpy {rpy!r} does not fit {name!r}: {exc}"
        ) from exc


def load_run(path: str | Path) -> RecordedRun:
    """Read the run folder ``path`` (``samples.csv`` and ``run.json``)."""
    folder = Path(path)
    if not folder.is_dir():
        raise RunFolderError(f"{folder}: not a folder (give the folder a run wrote)")
    run_file, samples_file = folder / RUN_FILE, folder / SAMPLES_FILE
    for file in (run_file, samples_file):
        if not file.is_file():
            raise RunFolderError(f"{folder}: no {file.name} (is this a run folder?)")
    try:
        doc = json.loads(run_file.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunFolderError(f"{run_file}: cannot read it as JSON: {exc}") from exc
    parameters = doc.get("parameters") if isinstance(doc, dict) else None
    if not isinstance(parameters, dict):
        raise RunFolderError(f"{run_file}: no 'parameters' object")
    source = doc.get("source")
    robot, base, urdf = _robot(parameters, run_file, source if isinstance(source, str) else None)
    try:
        samples = Samples.read_csv(samples_file)
    except (OSError, ValueError, StopIteration) as exc:
        raise RunFolderError(f"{samples_file}: cannot read the samples: {exc}") from exc
    if len(samples) == 0:
        raise RunFolderError(f"{samples_file}: no samples")
    try:
        theta = robot.check_joints(samples.vector("theta"), "theta")
    except SelfMotionError as exc:
        raise RunFolderError(
            f"{samples_file}: the θ columns do not fit {robot.name!r}: {exc}"
        ) from exc
    time = samples["time"]
    if not np.all(np.diff(time) >= 0):
        raise RunFolderError(f"{samples_file}: the times go backwards")
    goal = np.full((len(samples), 4, 4), np.nan)
    goal_x = samples.vector("goal_x")
    if robot.task.kind == "spatial" and goal_x.shape[1] == robot.m:
        for i, x in enumerate(goal_x):
            if np.all(np.isfinite(x)):
                goal[i] = robot.task.pose(x)
    p = samples.vector("p")
    return RecordedRun(
        path=folder,
        name=str(doc.get("experiment", folder.name)),
        robot=robot,
        base=base,
        samples=samples,
        time=time,
        theta=theta,
        hand=robot.fk(theta, backend="numpy"),  # a batch; "auto" would load numba first
        goal=goal,
        p=p,
        goal_p=samples.vector("goal_p"),
        cos_mu=_column(samples, "cos_mu"),
        epsilon=_column(samples, "epsilon"),
        urdf=urdf,
    )


def _column(samples: Samples, name: str) -> FloatArray:
    try:
        return samples[name]
    except KeyError:
        return np.full(len(samples), math.nan)
