"""selfmotion: self-motion coordinates and control for redundant manipulators.

After D. B. Reister, *An Improved Method for Calculating Self-Motion Coordinates for
Redundant Manipulators*.  Twists are [w; v]; angles in rad, lengths in m, time in s.
"""

from . import baselines, lie, models
from .control import ArmGoal, Controller, ControllerOptions, ControllerState, JointCommand, StepInfo
from .coordinates import SelfMotionTracker, TrackerOptions
from .errors import (
    ExperimentError,
    FastPathUnavailableError,
    InvalidGoalError,
    InvalidInputError,
    InvalidRotationError,
    InvalidStateError,
    JointLimitError,
    ModelError,
    OptionsError,
    RuntimeSystemError,
    SelfMotionError,
    SingularConfigurationError,
)
from .kinematics import Chain, Joint, TaskSpace
from .nullspace import NullSpace, null_space, null_spaces

__version__ = "0.1.0"

__all__ = [
    "ArmGoal",
    "Chain",
    "Controller",
    "ControllerOptions",
    "ControllerState",
    "ExperimentError",
    "FastPathUnavailableError",
    "InvalidGoalError",
    "InvalidInputError",
    "InvalidRotationError",
    "InvalidStateError",
    "Joint",
    "JointCommand",
    "JointLimitError",
    "ModelError",
    "NullSpace",
    "OptionsError",
    "RuntimeSystemError",
    "SelfMotionError",
    "SelfMotionTracker",
    "SingularConfigurationError",
    "StepInfo",
    "TaskSpace",
    "TrackerOptions",
    "__version__",
    "baselines",
    "lie",
    "models",
    "null_space",
    "null_spaces",
]


def __getattr__(name: str) -> object:
    """Import the heavier subpackages on first use: ``sm.experiments``, ``sm.runtime``."""
    if name in ("experiments", "runtime", "fast"):
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
