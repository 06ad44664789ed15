"""The integer codes of a step's status and a command's mode: one definition each.

Every place that stores a status or a mode as a number — the recorded samples (CSV), the
runtime's shared-memory records, the fast kernel's buffers — uses these values.  The fast
kernel keeps literal integers (numba caches compiled code by value), and a test compares
them with these enums.

=============  ====  ==========================================================
status         code  meaning (``StepInfo.status``)
=============  ====  ==========================================================
idle           0     no goal: the command is a stop
moving         1     on the way to the goal
reached        2     every tolerance met
joint_limit    3     a position limit binds on some joints
singular       4     J has lost rank or is damped
unreachable    5     no progress for ``stall_steps`` steps: the command is a stop
p_yielded      6     the pose is reached, p^G is not: p is as close as the limits
                     (or a singular J) allow; ``StepInfo.p_yield`` says why and
                     ``StepInfo.p_deviation`` how far (:mod:`~.control.priority`)
=============  ====  ==========================================================

=========  ====  ========================================
mode       code  command values
=========  ====  ========================================
stop       0     zero velocity
velocity   1     θ̇ [rad/s] (or m/s for a prismatic joint)
position   2     θ [rad] (or m)
=========  ====  ========================================
"""

from __future__ import annotations

from enum import IntEnum
from typing import Literal, get_args

from ..errors import InvalidInputError

StatusName = Literal[
    "idle", "moving", "reached", "joint_limit", "singular", "unreachable", "p_yielded"
]
ModeName = Literal["stop", "velocity", "position"]


class StatusCode(IntEnum):
    """A step's status as a number (``StepInfo.status`` is its :attr:`label`)."""

    IDLE = 0
    MOVING = 1
    REACHED = 2
    JOINT_LIMIT = 3
    SINGULAR = 4
    UNREACHABLE = 5
    P_YIELDED = 6

    @property
    def label(self) -> StatusName:
        """The status string of ``StepInfo.status`` (``"joint_limit"`` for JOINT_LIMIT)."""
        return _STATUS_LABELS[self]

    @classmethod
    def of(cls, label: str) -> StatusCode:
        """The code of a status string; :class:`InvalidInputError` for an unknown one."""
        try:
            return cls[label.upper()]
        except (KeyError, AttributeError):
            raise InvalidInputError(
                f"status: expected one of {list(get_args(StatusName))}, got {label!r}"
            ) from None


class ModeCode(IntEnum):
    """A command's mode as a number (``JointCommand.mode`` is its :attr:`label`)."""

    STOP = 0
    VELOCITY = 1
    POSITION = 2

    @property
    def label(self) -> ModeName:
        """The mode string of ``JointCommand.mode``."""
        return _MODE_LABELS[self]

    @classmethod
    def of(cls, label: str) -> ModeCode:
        """The code of a mode string; :class:`InvalidInputError` for an unknown one."""
        try:
            return cls[label.upper()]
        except (KeyError, AttributeError):
            raise InvalidInputError(
                f"mode: expected one of {list(get_args(ModeName))}, got {label!r}"
            ) from None


_STATUS_LABELS: dict[StatusCode, StatusName] = {
    code: label for code, label in zip(StatusCode, get_args(StatusName), strict=True)
}
_MODE_LABELS: dict[ModeCode, ModeName] = {
    code: label for code, label in zip(ModeCode, get_args(ModeName), strict=True)
}

__all__ = ["ModeCode", "ModeName", "StatusCode", "StatusName"]
