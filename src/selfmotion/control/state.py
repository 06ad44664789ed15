"""What a step carries to the next (:class:`ControllerState`, the paper's aState with the
tracker) and what it reports (:class:`StepInfo`), and the check that a state is this
controller's (:func:`check_state`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import FloatArray
from ..coordinates import SelfMotionTracker
from ..errors import InvalidStateError
from ..kinematics import Chain
from .codes import StatusName
from .options import ControllerOptions
from .records import CommandMode
from .recovery import Recovery


@dataclass(frozen=True, eq=False)
class ControllerState:
    """What the controller carries between steps (the paper's aState, with the tracker).

    ``options`` are the options of the controller that made the state (with ``tracker.robot``
    they identify it: a step refuses a state of another robot or other options);
    ``goal_key``, ``best_error`` and ``steps_without_progress`` are the progress record of the
    stall rule (:func:`selfmotion.control.progress.track_progress`); ``last_rate`` (n,)
    [rad/s] the rate the next velocity command's acceleration is counted from (the last
    velocity command, else the last measured rate; None: at rest); ``pose_first`` true once
    the paper's step stalled toward this goal: the pose-first step
    (:mod:`selfmotion.control.priority`) then runs until the goal changes (no chatter between
    the two at the edge of a limit); ``escape_steps`` how many of its steps toward this goal
    p yielded the null space to an objective (:func:`~.priority.may_escape` bounds them);
    ``recovery`` the recovery toward this goal where the pose-first step got stuck
    (:mod:`selfmotion.control.recovery`: the IK solution moved to, the searches made).
    """

    tracker: SelfMotionTracker
    options: ControllerOptions
    steps: int = 0
    goal_key: bytes = b""
    best_error: float = math.inf
    steps_without_progress: int = 0
    last_rate: FloatArray | None = None
    pose_first: bool = False
    escape_steps: int = 0
    recovery: Recovery | None = None

    @property
    def rate(self) -> FloatArray:
        """``last_rate``, zeros when None (at rest) [rad/s]."""
        if self.last_rate is None:
            return np.zeros(self.tracker.theta.size)
        return self.last_rate

    @property
    def p(self) -> FloatArray:
        """Self-motion coordinates p (Eq. 28)."""
        return self.tracker.p

    @property
    def q(self) -> FloatArray:
        """Self-motion parameters q (Eq. 26)."""
        return self.tracker.q

    @property
    def theta(self) -> FloatArray:
        """The joints of the last step."""
        return self.tracker.theta


@dataclass(frozen=True, eq=False)
class StepInfo:
    """Diagnostics of one step (units: rad, m, s; :mod:`selfmotion.control.controller`).

    ``task_error`` Q (Eq. 64), ``p_error`` p^G − p (Eq. 65), ``joint_correction`` Δθ = E Q + F q̇
    (Eq. 25), ``theta_dot`` the commanded rate after scaling, limits and the descent check,
    ``goal_time`` [s], ``scale`` the speed-limit factor, ``limited_joints`` 0-based indices of
    joints stopped at a position limit, ``step_fraction`` the descent check's factor,
    ``chord_fraction`` the share s of a position step kept so that its straight joint chord
    stays within the tolerances (:func:`~selfmotion.control.finish.position_target`),
    ``acceleration_scale`` the factor α on the change of a velocity command that the
    acceleration limits allowed (:func:`~selfmotion.control.limits.limit_acceleration`),
    ``unbraked_joints`` the joints (0-based) whose velocity command breaks its acceleration
    limit because no rate within a_i dt of the last keeps the step's position bound — the arm
    arrived faster than they can brake (after a position command or a stop, or from a given
    state): the position limit wins, and ``detail`` says so too; () on every other step,
    ``anchor_depth`` how many anchors lie below the active one (0: p is the start's
    C₀(θ − θ₀)), ``branch_kept`` false once p could not be kept a single-valued coordinate
    (then ``branch_detail`` says why; :mod:`selfmotion.coordinates`, "The anchor chain").
    Pose first (:mod:`selfmotion.control.priority`): ``null_task`` what the null space did in
    a pose-first step ("p", "joint_range", "manipulability"; "" for the paper's step),
    ``p_yield`` why p yields ("" when it does not), ``p_deviation`` max|p^G − p| [rad] where it
    yields (0 otherwise).  ``null_speed_factor`` the factor c ≤ 1 on the null rate of a
    velocity step where the self-motion manifold turns faster than the acceleration limits
    allow (:mod:`selfmotion.control.null_bound`; 1: not slowed).  ``recovery`` what the
    recovery stage did and why where the pose-first step got stuck ("" where it did not run;
    :mod:`selfmotion.control.recovery`).
    """

    x: FloatArray
    p: FloatArray
    q: FloatArray
    cos_mu: float
    mu: float
    epsilon: float
    rank: int
    k: int
    anchors: int
    task_error: FloatArray
    p_error: FloatArray
    translation_error: float
    orientation_error: float
    joint_correction: FloatArray
    theta_dot: FloatArray
    goal_time: float
    scale: float
    mode: CommandMode
    status: StatusName
    detail: str
    limited_joints: tuple[int, ...]
    step_fraction: float = 1.0
    chord_fraction: float = 1.0
    acceleration_scale: float = 1.0
    unbraked_joints: tuple[int, ...] = ()
    anchor_depth: int = 0
    branch_kept: bool = True
    branch_detail: str = ""
    null_task: str = ""
    p_yield: str = ""
    p_deviation: float = 0.0
    null_speed_factor: float = 1.0
    recovery: str = ""


def tracker_facts(tracker: SelfMotionTracker) -> dict[str, Any]:
    """The StepInfo fields that come straight from the tracker (the paper's aState)."""
    return {
        "x": tracker.x,
        "p": tracker.p,
        "q": tracker.q,
        "cos_mu": tracker.cos_mu,
        "mu": tracker.mu,
        "epsilon": tracker.epsilon,
        "rank": tracker.rank,
        "k": tracker.k,
        "anchors": tracker.anchors,
        "anchor_depth": tracker.chain.depth,
        "branch_kept": tracker.chain.kept,
        "branch_detail": tracker.chain.reason,
    }


def check_state(state: object, robot: Chain, options: ControllerOptions) -> ControllerState:
    """``state`` if it is a :class:`ControllerState` of this robot (the same ``Chain``) and
    these options, else :class:`~selfmotion.errors.InvalidStateError` saying which differs.

    A state computes with the kinematics of the robot it was started on: stepping it on
    another controller would command one arm with another arm's Jacobian.
    """
    if not isinstance(state, ControllerState):
        raise InvalidStateError(
            f"state: expected a ControllerState (from Controller.start), got {type(state).__name__}"
        )
    tracker = state.tracker
    if not isinstance(tracker, SelfMotionTracker):
        raise InvalidStateError(
            f"state.tracker: expected a SelfMotionTracker, got {type(tracker).__name__}"
        )
    if tracker.robot is not robot:
        other = tracker.robot
        same = " (another Chain object of that name)" if other.name == robot.name else ""
        raise InvalidStateError(
            f"state: made for robot {other.name!r} ({other.n} joints){same}, not for this "
            f"controller's {robot.name!r} ({robot.n} joints); start the state with this "
            "controller"
        )
    if state.options is not options and state.options != options:
        raise InvalidStateError(
            f"state: made with other controller options ({state.options}) than this "
            f"controller's ({options})"
        )
    if tracker.options is not options.tracker and tracker.options != options.tracker:
        raise InvalidStateError(
            f"state: its tracker has other options ({tracker.options}) than this controller's "
            f"({options.tracker})"
        )
    return state


__all__ = ["ControllerState", "StepInfo", "check_state", "tracker_facts"]
