"""The values the controller exchanges: goals in, joint commands out (the paper's aGoal, rrGoal)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validate import FloatArray, as_finite_array
from ..errors import InvalidGoalError, InvalidInputError
from ..kinematics import Chain
from ..lie import check_pose, x_to_pose
from .codes import ModeName

CommandMode = ModeName

#: Largest out-of-plane rotation component accepted in a goal pose for a planar task.
PLANAR_TOLERANCE = 1e-9


#: Largest magnitude of any goal value (pose translation [m], x, p [rad], rates): a goal 10⁶
#: m or rad away is a slip, and past it the errors and commands would overflow.
MAX_GOAL_VALUE = 1e6


def _goal_array(value: Any, name: str) -> FloatArray:
    arr = as_finite_array(value, name, error=InvalidGoalError)
    if arr.size and float(np.max(np.abs(arr))) > MAX_GOAL_VALUE:
        raise InvalidGoalError(
            f"{name}: values beyond ±{MAX_GOAL_VALUE:g} (m, rad or per second), got "
            f"{float(np.max(np.abs(arr))):.3g}"
        )
    return arr


def _read_only(arr: FloatArray) -> FloatArray:
    """A read-only copy: a value keeps what it was built with, whatever the caller's array
    does afterwards, and cannot be edited in place."""
    out = np.array(arr, dtype=np.float64, copy=True)
    out.flags.writeable = False
    return out


def has_feed_forward(twist: FloatArray | None, p_rate: FloatArray | None) -> bool:
    """True when a goal's feed-forward (twist, ṗ) is present and not all zero."""
    return bool(
        (twist is not None and np.any(twist != 0.0))
        or (p_rate is not None and np.any(p_rate != 0.0))
    )


@dataclass(frozen=True, eq=False, init=False)
class ArmGoal:
    """A goal for the hand and the self-motion (the paper's aGoal, Sec. 3; Fig. 1).

    Give exactly one of ``pose`` (4×4 T^G) or ``x`` (task vector x^G; [h; d] with h the
    rotation vector [rad] and d [m] for a spatial task, Eq. 40), and the self-motion goal
    ``p`` (p^G [rad], k₀ = n − m values).  Any array-like is accepted and stored as a
    read-only float array copy (``goal.pose[:3, :3] *= 2`` raises ``ValueError``: build a new
    goal instead).  Invalid input raises :class:`InvalidGoalError` naming the field.

    Feed-forward (tracking a moving setpoint, :mod:`selfmotion.paths`): ``twist`` the
    setpoint's rate in the task's rows — for a spatial task the 6-vector [w; v] [rad/s, m/s]
    in the Jacobian's convention (Eq. 44: v the velocity of the point at the base origin), for
    a planar task (w_z, v_x, v_y), for a point task ḋ on its components — and ``p_rate`` ṗ^G
    [rad/s] (k₀,).  Either may be None (no feed-forward); the controller then uses
    θ̇ = E (twist + gain Q) + F (p_rate + self_motion_gain (p^G − p)).
    """

    pose: FloatArray | None
    x: FloatArray | None
    p: FloatArray
    twist: FloatArray | None
    p_rate: FloatArray | None

    def __init__(
        self,
        pose: ArrayLike | None = None,
        x: ArrayLike | None = None,
        p: ArrayLike = (),
        twist: ArrayLike | None = None,
        p_rate: ArrayLike | None = None,
    ) -> None:
        if (pose is None) == (x is None):
            raise InvalidGoalError("give exactly one of pose (4x4) or x (task vector)")
        pose_arr = None
        if pose is not None:
            try:
                pose_arr = check_pose(_goal_array(pose, "pose"), "pose")
            except InvalidGoalError:
                raise
            except InvalidInputError as exc:
                raise InvalidGoalError(str(exc)) from exc
        x_arr = None
        if x is not None:
            x_arr = _goal_array(x, "x")
            if x_arr.ndim != 1 or not 1 <= x_arr.size <= 6:
                raise InvalidGoalError(
                    f"x: expected a vector of 1 to 6 values, got shape {x_arr.shape}"
                )
        p_arr = _goal_array(p, "p")
        if p_arr.ndim != 1:
            raise InvalidGoalError(
                f"p: expected a 1-D vector of self-motion coordinates, got shape {p_arr.shape}"
            )
        twist_arr = None
        if twist is not None:
            twist_arr = _goal_array(twist, "twist")
            if twist_arr.ndim != 1 or not 1 <= twist_arr.size <= 6:
                raise InvalidGoalError(
                    f"twist: expected a vector of 1 to 6 task rates, got shape {twist_arr.shape}"
                )
        p_rate_arr = None
        if p_rate is not None:
            p_rate_arr = _goal_array(p_rate, "p_rate")
            if p_rate_arr.shape != p_arr.shape:
                raise InvalidGoalError(
                    f"p_rate: expected one rate per self-motion coordinate ({p_arr.size}), "
                    f"got shape {p_rate_arr.shape}"
                )
        object.__setattr__(self, "pose", None if pose_arr is None else _read_only(pose_arr))
        object.__setattr__(self, "x", None if x_arr is None else _read_only(x_arr))
        object.__setattr__(self, "p", _read_only(p_arr))
        object.__setattr__(self, "twist", None if twist_arr is None else _read_only(twist_arr))
        object.__setattr__(self, "p_rate", None if p_rate_arr is None else _read_only(p_rate_arr))

    @property
    def moving(self) -> bool:
        """True when the goal carries a nonzero feed-forward (a moving setpoint)."""
        return has_feed_forward(self.twist, self.p_rate)

    def target_pose(self, robot: Chain) -> FloatArray:
        """T^G for ``robot``: the pose, or the pose of x in the robot's task space."""
        if self.pose is not None:
            if robot.task.kind == "planar":
                R = self.pose[:3, :3]
                tilt = float(max(abs(R[2, 0]), abs(R[2, 1]), abs(R[0, 2]), abs(R[1, 2])))
                if tilt > PLANAR_TOLERANCE:
                    raise InvalidGoalError(
                        f"pose: {robot.name!r} has a planar task, so a goal pose may only rotate "
                        f"about the base z axis; its rotation tilts out of the x-y plane by "
                        f"{tilt:.3g} (> {PLANAR_TOLERANCE:g})"
                    )
            return self.pose
        assert self.x is not None
        if self.x.size != robot.m:
            raise InvalidGoalError(
                f"x: expected {robot.m} task values for {robot.name!r}, got {self.x.size}"
            )
        if robot.task.kind == "spatial":
            return x_to_pose(self.x)
        return robot.task.pose(self.x)

    def check_for(self, robot: Chain) -> None:
        """Raise :class:`InvalidGoalError` unless the goal's sizes fit ``robot``."""
        k0 = max(robot.n - robot.m, 0)
        if self.p.size != k0:
            raise InvalidGoalError(
                f"p: expected {k0} self-motion values for {robot.name!r}, got {self.p.size}"
            )
        if self.twist is not None and self.twist.size != robot.m:
            raise InvalidGoalError(
                f"twist: expected {robot.m} task rates for {robot.name!r}, got {self.twist.size}"
            )
        self.target_pose(robot)


@dataclass(frozen=True, eq=False)
class JointCommand:
    """A joint goal (the paper's rrGoal): ``mode`` and ``values`` (n,).

    velocity: θ̇ [rad/s]; position: θ [rad]; stop: zero velocity (values are zeros).
    ``values`` is a read-only float copy of what was given.
    """

    mode: CommandMode
    values: FloatArray

    def __post_init__(self) -> None:
        if self.mode not in ("velocity", "position", "stop"):
            raise InvalidInputError(f"mode: expected velocity, position or stop, got {self.mode!r}")
        values = as_finite_array(self.values, "values")
        if values.ndim != 1:
            raise InvalidInputError(f"values: expected a finite 1-D joint vector, got {values}")
        object.__setattr__(self, "values", _read_only(values))

    @classmethod
    def stop(cls, n: int) -> JointCommand:
        """Zero velocity on all n joints."""
        return cls("stop", np.zeros(n))
