"""One joint of a serial chain: A(θ) = L · M(θ + offset) (Eq. 54), and the bounds a chain keeps.

This module sits below the builders (DH, POE, URDF) and :class:`~selfmotion.kinematics.Chain`,
which both import it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .._validate import FloatArray
from ..errors import InvalidInputError, ModelError
from ..lie import check_pose

JointKind = Literal["revolute", "prismatic"]

#: Most joints a chain may have (a URDF with more joints is refused before it is walked).
MAX_JOINTS = 1000
#: Smallest length an axis may have before it is normalised (shorter ones count as zero).
MIN_AXIS_NORM = 1e-12


def check_joint_count(n: int, where: str) -> None:
    """Refuse more than :data:`MAX_JOINTS` joints (:class:`ModelError`)."""
    if n > MAX_JOINTS:
        raise ModelError(f"{where} has {n} joints; a chain may have at most {MAX_JOINTS}")


def unit_axis(axis: FloatArray, where: str) -> FloatArray:
    """``axis`` / |axis|, scaled by its largest entry first so that |axis| cannot overflow
    (1e308 entries) or underflow; a non-finite axis or one shorter than
    :data:`MIN_AXIS_NORM` raises :class:`ModelError`."""
    a = np.asarray(axis, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ModelError(f"{where}: axis must be a finite non-zero 3-vector, got {a}")
    scale = float(np.max(np.abs(a)))
    scaled = a / scale if scale > 0.0 else a
    norm = float(np.linalg.norm(scaled))
    if scale == 0.0 or scale * norm < MIN_AXIS_NORM:
        raise ModelError(f"{where}: axis must be a finite non-zero 3-vector, got {a}")
    return scaled / norm


@dataclass(frozen=True)
class Joint:
    """One joint of a chain: A(θ) = origin · M(θ + offset) about/along ``axis`` (unit, local).

    ``lower``/``upper`` are position limits [rad or m] (±inf for none), ``speed_limit`` is the
    largest |θ̇| [rad/s or m/s] (inf for none), ``acceleration_limit`` the largest |θ̈|
    [rad/s² or m/s²] (inf for none).
    """

    name: str
    kind: JointKind
    axis: FloatArray
    origin: FloatArray = field(default_factory=lambda: np.eye(4))
    offset: float = 0.0
    lower: float = -np.inf
    upper: float = np.inf
    speed_limit: float = np.inf
    acceleration_limit: float = np.inf

    def __post_init__(self) -> None:
        if self.kind not in ("revolute", "prismatic"):
            raise ModelError(
                f"joint {self.name!r}: kind must be revolute or prismatic, got {self.kind!r}"
            )
        object.__setattr__(self, "axis", unit_axis(self.axis, f"joint {self.name!r}"))
        try:
            origin = check_pose(self.origin, f"joint {self.name!r} origin")
        except InvalidInputError as exc:
            raise ModelError(str(exc)) from exc
        object.__setattr__(self, "origin", origin)
        if not np.isfinite(self.offset):
            raise ModelError(f"joint {self.name!r}: offset must be finite, got {self.offset}")
        if np.isnan(self.lower) or np.isnan(self.upper) or not self.lower < self.upper:
            raise ModelError(
                f"joint {self.name!r}: need lower < upper position limits, "
                f"got [{self.lower}, {self.upper}]"
            )
        if np.isnan(self.speed_limit) or self.speed_limit <= 0.0:
            raise ModelError(
                f"joint {self.name!r}: speed limit must be > 0, got {self.speed_limit}"
            )
        if np.isnan(self.acceleration_limit) or self.acceleration_limit <= 0.0:
            raise ModelError(
                f"joint {self.name!r}: acceleration limit must be > 0, got "
                f"{self.acceleration_limit}"
            )
