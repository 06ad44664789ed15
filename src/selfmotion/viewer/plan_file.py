"""The planned path of ``selfmotion view --plan PATH``: the joint path of a ``plan.csv``, as
``selfmotion plan PROBLEM --out DIR`` writes it (:mod:`selfmotion.plan`).

``plan.csv`` has a header row and one row per waypoint::

    waypoint,panda_joint1,...,panda_joint7,p1,branch
    0,0.1,...,0.3,0.25,0

The joint columns are named by the chain's joint names [rad or m]; the other columns
(``waypoint``, ``p1`` … ``pk``, ``branch``) are not needed to draw the path.  The view draws
the hand poses T(θ) along it (:func:`~selfmotion.viewer.obstacles.path_poses`).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from .._validate import FloatArray
from ..kinematics import Chain
from .errors import ViewerError

#: The file name looked for when ``--plan`` names a folder.
PLAN_FILE = "plan.csv"


class PlanFileError(ViewerError):
    """A plan file cannot be read, or its joint columns do not fit the robot."""


def read_plan_joints(path: str | Path, robot: Chain) -> FloatArray:
    """The joint path θ (N, n) of the plan file ``path`` (or ``path/plan.csv``) for ``robot``,
    its columns picked by ``robot.joint_names``."""
    file = Path(path)
    if file.is_dir():
        file = file / PLAN_FILE
    try:
        with file.open(encoding="utf-8", newline="") as handle:
            rows = list(csv.reader(handle))
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanFileError(f"cannot read plan file {str(file)!r}: {exc}") from exc
    if len(rows) < 2:
        raise PlanFileError(f"{file}: expected a header row and at least one waypoint")
    header = [name.strip() for name in rows[0]]
    missing = [name for name in robot.joint_names if name not in header]
    if missing:
        raise PlanFileError(
            f"{file}: no column for the joints {missing} of {robot.name!r} (columns: {header})"
        )
    columns = [header.index(name) for name in robot.joint_names]
    theta = np.empty((len(rows) - 1, robot.n))
    for i, row in enumerate(rows[1:]):
        if len(row) != len(header):
            raise PlanFileError(f"{file}: row {i + 2} has {len(row)} values, not {len(header)}")
        try:
            theta[i] = [float(row[c]) for c in columns]
        except ValueError as exc:
            raise PlanFileError(f"{file}: row {i + 2}: {exc}") from exc
    if not np.all(np.isfinite(theta)):
        raise PlanFileError(f"{file}: joint values must be finite numbers")
    return theta
