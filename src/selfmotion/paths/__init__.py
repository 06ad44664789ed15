"""Trajectories of the hand pose and the self-motion coordinates p, with feed-forward.

Build one with :func:`line`, :func:`arc`, :func:`hold` (pure self-motion) or :func:`waypoints`,
chain them with :meth:`Trajectory.then`, and ask it for the setpoint at a time:
``traj.sample(t)`` (pose, twist [w; v], p, ṗ) or ``traj.goal_at(t)`` (an :class:`ArmGoal`).
Timing laws (quintic, trapezoidal, under hand and p limits) are in :mod:`.timing`.
"""

from .geometry import arc, hold, line, waypoints
from .timing import HandLimits, Quintic, Trapezoidal
from .trajectory import Segment, Sequence, Setpoint, Trajectory

__all__ = [
    "HandLimits",
    "Quintic",
    "Segment",
    "Sequence",
    "Setpoint",
    "Trajectory",
    "Trapezoidal",
    "arc",
    "hold",
    "line",
    "waypoints",
]
