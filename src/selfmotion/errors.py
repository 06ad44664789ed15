"""The project's exceptions: every error raised on purpose derives from :class:`SelfMotionError`."""

from __future__ import annotations


class SelfMotionError(Exception):
    """Base class of every exception this package raises on purpose."""


class InvalidInputError(SelfMotionError, ValueError):
    """An argument has the wrong shape, a non-finite value, or is outside its domain."""


class InvalidRotationError(InvalidInputError):
    """A matrix given as a rotation (or a pose's rotation block) is not in SO(3)."""


class ModelError(SelfMotionError):
    """A kinematic model cannot be built from the description given (DH rows, URDF, ...)."""


class InvalidGoalError(InvalidInputError):
    """A goal (pose, x or p) is malformed: not finite, wrong size, or not a rotation."""


class InvalidStateError(InvalidInputError):
    """A controller state handed to a step is not this controller's: not a ``ControllerState``,
    or made for another robot (another ``Chain``) or with other options."""


class JointLimitError(SelfMotionError):
    """A joint position or speed is outside its limit where that is not allowed."""


class OptionsError(InvalidInputError):
    """A field of an ``*Options`` dataclass is invalid."""


class ProblemError(InvalidInputError):
    """A path problem (TORM / CppFlow format: YAML, path CSV, capsules) is malformed, or names
    a robot, frame or file that does not exist."""


class ExperimentError(SelfMotionError):
    """An experiment file is malformed or an experiment run failed."""


class RuntimeSystemError(SelfMotionError):
    """The multi-process runtime failed: a module crashed, a layout did not match, ..."""


class SingularConfigurationError(SelfMotionError):
    """A law is undefined at this configuration: J has lost rank where the law needs full
    rank, the elbow angle is undefined, or an extended Jacobian is exactly singular."""


class FastPathUnavailableError(SelfMotionError, ImportError):
    """numba, which the fast path (``selfmotion.fast``, the ``fast`` extra) needs, is not
    installed (or too old)."""
