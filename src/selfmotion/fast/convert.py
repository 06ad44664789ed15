"""The fast step's buffers and the reference's objects, each way.

:class:`CompiledStep` holds one robot and options compiled for the kernels (the model buffer,
its layout and the slot of every value); the functions convert between the kernel's step
buffer [state | goal | out] and the reference's ``ControllerState``, ``JointCommand`` and
``StepInfo``.  Everything reference-side comes through published names: the stage functions
of :mod:`selfmotion.control` (``idle_step``, ``step_status``), ``Chain.fk_and_jacobian``,
``null_space_unchecked`` and ``align_null_basis``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import FloatArray
from ..control import ArmGoal, ControllerOptions, ControllerState, JointCommand, StepInfo
from ..control.codes import ModeCode, StatusCode
from ..control.finish import idle_step, step_status
from ..control.law import damped_detail
from ..control.limits import unbraked_detail
from ..control.progress import p_deviation, pose_error, yield_status
from ..coordinates import AnchorChain, SelfMotionTracker, align_null_basis
from ..kinematics import Chain
from ..nullspace import NullSpace, null_space_unchecked
from .model import build_model

#: Status names by code (``step_arrays`` returns a :class:`~selfmotion.control.codes.StatusCode`).
STATUS_NAMES = tuple(code.label for code in StatusCode)
#: Command modes by code (:class:`~selfmotion.control.codes.ModeCode`).
MODE_NAMES = tuple(code.label for code in ModeCode)
#: How a step ran (:attr:`StepArrays.path` is a sum of these): the QR of Jᵀ only; with
#: LAPACK's SVD of J (the damped band, σ_min < singular_threshold σ_max); with the reference's
#: joint-limit re-solve; the reference step itself (J near rank deficient).
PATH_QR, PATH_SVD, PATH_LIMITS, PATH_REFERENCE = 0, 1, 2, 4


@dataclass(frozen=True, eq=False)
class CompiledStep:
    """One robot and its controller options packed for the step kernel.

    ``kernels`` the compiled kernel module, ``model`` its model buffer, ``layout`` the buffer
    layout (``layout.slots[key]`` = (offset, size) within a key's part: state, goal or out),
    ``at[key]`` the slice of every state (S_), goal (G_) and out (O_) slot in the whole step
    buffer [state | goal | out].
    """

    robot: Chain
    options: ControllerOptions
    kernels: Any
    model: FloatArray
    layout: Any
    at: dict[int, slice]

    @classmethod
    def build(cls, robot: Chain, options: ControllerOptions, kernels: Any) -> CompiledStep:
        """Pack ``robot`` and ``options`` for ``kernels`` (:func:`~.model.build_model`)."""
        model, layout = build_model(robot, options, kernels)
        part = {"S": 0, "G": layout.state_size, "O": layout.state_size + layout.goal_size}
        at: dict[int, slice] = {}
        for name in dir(kernels):
            if name[:2] in ("S_", "G_", "O_") and isinstance(getattr(kernels, name), int):
                key = getattr(kernels, name)
                offset, size = layout.slots[key]
                start = part[name[0]] + offset
                at[key] = slice(start, start + size)
        return cls(robot, options, kernels, model, layout, at)

    def parts(self, buffer: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The state, goal and out views of a step buffer."""
        s = self.layout.state_size
        g = s + self.layout.goal_size
        return buffer[:s], buffer[s:g], buffer[g:]

    def slot(self, key: int) -> slice:
        """The slice of slot ``key`` within its own part (state, goal or out)."""
        offset, size = self.layout.slots[key]
        return slice(offset, offset + size)

    def index(self, key: int) -> int:
        """The index of a one-value slot within its own part."""
        return int(self.layout.slots[key][0])


def state_to_buffer(cs: CompiledStep, state: ControllerState, buffer: FloatArray) -> FloatArray:
    """Pack a reference ``ControllerState`` into a state buffer (in place; returned)."""
    k = cs.kernels
    k0 = cs.layout.k0
    tr = state.tracker
    sl = cs.slot
    buffer[sl(k.S_THETA)] = tr.theta
    buffer[sl(k.S_B0)] = tr.B[:k0].ravel()
    buffer[sl(k.S_C)] = tr.C.ravel()
    buffer[sl(k.S_THETA_ANCHOR)] = tr.theta_anchor
    buffer[sl(k.S_P_ANCHOR)] = tr.p_anchor
    buffer[sl(k.S_P)] = tr.p
    buffer[sl(k.S_Q)] = tr.q
    buffer[sl(k.S_ANCHORS)] = tr.anchors
    buffer[sl(k.S_STEPS)] = state.steps
    buffer[sl(k.S_BEST)] = state.best_error
    buffer[sl(k.S_STALE)] = state.steps_without_progress
    buffer[sl(k.S_RATE)] = state.rate
    buffer[sl(k.S_POSE_FIRST)] = 1.0 if state.pose_first else 0.0
    buffer[sl(k.S_ESCAPE)] = state.escape_steps
    key_size = 8 * (17 + k0)
    if len(state.goal_key) == key_size:
        buffer[sl(k.S_HAS_KEY)] = 1.0
        buffer[sl(k.S_KEY)] = np.frombuffer(state.goal_key, dtype=np.float64)
    else:
        buffer[sl(k.S_HAS_KEY)] = 0.0
    return buffer


def buffer_to_state(
    cs: CompiledStep, state_part: FloatArray, chain: AnchorChain | None = None
) -> ControllerState:
    """The reference state equivalent to a state buffer (T, J and the SVD recomputed at θ) and
    the anchor chain kept beside it (not in the state buffer; the kernel's unwind test reads the
    anchor below the active one from the out part, :func:`chain_to_out`)."""
    k = cs.kernels
    n, k0 = cs.layout.n, cs.layout.k0

    def s(key: int) -> FloatArray:
        return state_part[cs.slot(key)].copy()

    robot = cs.robot
    options = cs.options
    theta = s(k.S_THETA)
    C = s(k.S_C).reshape(k0, n)
    T, Js = robot.fk_and_jacobian(theta)
    J = robot.task.jacobian(Js[None], T[None])[0]
    ns = null_space_unchecked(J, options.tracker.rank_rtol)
    _, eig = align_null_basis(ns.V, C)
    tracker = SelfMotionTracker(
        robot=robot,
        options=options.tracker,
        theta=theta,
        T=T,
        J=J,
        null=ns,
        B=s(k.S_B0).reshape(k0, n),
        C=C,
        theta_anchor=s(k.S_THETA_ANCHOR),
        p_anchor=s(k.S_P_ANCHOR),
        p=s(k.S_P),
        q=s(k.S_Q),
        alignment=eig,
        anchors=int(state_part[cs.index(k.S_ANCHORS)]),
        chain=AnchorChain() if chain is None else chain,
    )
    has_key = state_part[cs.index(k.S_HAS_KEY)] != 0.0
    return ControllerState(
        tracker=tracker,
        options=options,
        steps=int(state_part[cs.index(k.S_STEPS)]),
        goal_key=s(k.S_KEY).tobytes() if has_key else b"",
        best_error=float(state_part[cs.index(k.S_BEST)]),
        steps_without_progress=int(state_part[cs.index(k.S_STALE)]),
        last_rate=s(k.S_RATE),
        pose_first=bool(state_part[cs.index(k.S_POSE_FIRST)] != 0.0),
        escape_steps=int(state_part[cs.index(k.S_ESCAPE)]),
    )


def chain_to_out(cs: CompiledStep, chain: AnchorChain, out: FloatArray) -> bool:
    """Write what the kernel's unwind test needs of the anchor chain into the out part of a
    step buffer: the anchor just below the active one (``chain.passed[-1]``: C, θ*, p*), the
    active anchor's ``chain.toward`` and the flag "an anchor lies below" (cleared for an empty
    chain).  False, writing nothing, where the kernel cannot take the chain (anchors below the
    active one for k₀ ≠ 1: the reference steps)."""
    k = cs.kernels
    index = cs.index
    if not chain.passed:
        out[index(k.O_BELOW)] = 0.0
        return True
    if cs.layout.k0 != 1:
        return False
    below = chain.passed[-1]
    sl = cs.slot
    out[sl(k.O_BELOW_C)] = below.C.ravel()
    out[sl(k.O_BELOW_THETA)] = below.theta
    out[sl(k.O_BELOW_P)] = below.p
    out[sl(k.O_TOWARD)] = chain.toward
    out[index(k.O_BELOW)] = 1.0
    return True


def priority_facts(cs: CompiledStep, out: FloatArray) -> tuple[bool, str, str]:
    """(the priority stage ran, ``null_task``, ``p_yield``) of a kernel step, from the codes
    the kernel's ``_pose_first`` wrote (the texts of ``control.priority.pose_first_rates``)."""
    k = cs.kernels
    code = int(out[cs.index(k.O_NULL_TASK)])
    null_task = {k.NULL_P: "p", k.NULL_JOINT_RANGE: "joint_range"}.get(code, "")
    joints = [int(i) + 1 for i in np.flatnonzero(out[cs.slot(k.O_YIELD_JOINTS)])]
    why = int(out[cs.index(k.O_P_YIELD)])
    p_yield = ""
    if why == k.YIELD_JOINT_RANGE:
        p_yield = (
            f"joints {joints} at or near their limits on the way to the pose: "
            "the null space moves them into their range"
        )
    elif why == k.YIELD_LIMITS:
        p_yield = f"limits on joints {joints} hold p back"
    return code != k.NULL_NONE, null_task, p_yield


def _joint_mask(n: int, joints: tuple[int, ...]) -> FloatArray:
    """1.0 at the (0-based) ``joints``, 0.0 elsewhere: a joint set as the kernel's out slots
    hold it (O_LIMITED, O_UNBRAKED)."""
    mask = np.zeros(n)
    mask[list(joints)] = 1.0
    return mask


def reference_to_out(
    cs: CompiledStep,
    command: JointCommand,
    state: ControllerState,
    info: StepInfo,
    out: FloatArray,
) -> None:
    """Write a reference step's results into the out part of a step buffer."""
    k = cs.kernels
    tracker = state.tracker
    k0 = cs.layout.k0
    sl = cs.slot
    out[sl(k.O_VALUES)] = command.values
    out[sl(k.O_THETA_DOT)] = info.theta_dot
    out[sl(k.O_CORRECTION)] = info.joint_correction
    out[sl(k.O_T)] = tracker.T.ravel()
    out[sl(k.O_J)] = tracker.J.ravel()
    out[sl(k.O_B)] = tracker.B[:k0].ravel()
    out[sl(k.O_X)] = info.x
    out[sl(k.O_Q)] = info.task_error
    out[sl(k.O_DP)] = info.p_error
    out[sl(k.O_ALIGNMENT)] = tracker.alignment[:k0]
    out[sl(k.O_SV)] = tracker.null.singular_values
    out[sl(k.O_EPSILON)] = info.epsilon
    out[sl(k.O_SV_VALID)] = 1.0
    out[sl(k.O_RANK)] = info.rank
    out[sl(k.O_GOAL_TIME)] = info.goal_time
    out[sl(k.O_SCALE)] = info.scale
    out[sl(k.O_TRANS_ERR)] = info.translation_error
    out[sl(k.O_ROT_ERR)] = info.orientation_error
    out[sl(k.O_FRACTION)] = info.step_fraction
    out[sl(k.O_ACCEL_SCALE)] = info.acceleration_scale
    out[sl(k.O_CHORD)] = info.chord_fraction
    out[sl(k.O_UNBRAKED)] = _joint_mask(cs.layout.n, info.unbraked_joints)
    out[sl(k.O_NULL_FACTOR)] = info.null_speed_factor
    out[sl(k.O_MODE)] = MODE_NAMES.index(info.mode)
    out[sl(k.O_STATUS)] = STATUS_NAMES.index(info.status)
    out[sl(k.O_LIMITED)] = _joint_mask(cs.layout.n, info.limited_joints)
    out[sl(k.O_DAMPED)] = 0.0
    # The reference's own texts stand (StepArrays.reference_info): no codes.
    out[sl(k.O_NULL_TASK)] = k.NULL_NONE
    out[sl(k.O_P_YIELD)] = k.YIELD_NONE
    out[sl(k.O_PATH)] = PATH_REFERENCE


def buffer_to_objects(
    cs: CompiledStep,
    state: ControllerState,
    goal: ArmGoal | None,
    th: FloatArray,
    b: FloatArray,
    limited: tuple[int, ...],
    dt: float | None = None,
) -> tuple[JointCommand, ControllerState, StepInfo]:
    """The reference's (command, new state, info) from a step buffer the kernel filled from
    ``state`` toward ``goal`` at θ with period dt [s] (the object API: the buffer must not be
    reused)."""
    k = cs.kernels
    at = cs.at
    lay = cs.layout
    n, m, k0 = lay.n, lay.m, lay.k0
    old = state.tracker

    def scalar(key: int) -> float:
        return float(b[at[key].start])

    sv = b[at[k.O_SV]]
    eps = float(sv[m - 1])
    null = NullSpace(
        V=b[at[k.O_V]].reshape(n, k0),
        rank=m,
        singular_values=sv,
        epsilon=eps,
        pinv=b[at[k.O_PINV]].reshape(n, m),
        row_basis=b[at[k.O_ROW_BASIS]].reshape(n, m),
        left=b[at[k.O_LEFT]].reshape(m, m),
    )
    anchors = int(scalar(k.S_ANCHORS))
    moved = anchors != old.anchors
    tracker = SelfMotionTracker(
        robot=old.robot,
        options=old.options,
        theta=th.copy(),
        T=b[at[k.O_T]].reshape(4, 4),
        J=b[at[k.O_J]].reshape(m, n),
        null=null,
        B=b[at[k.O_B]].reshape(k0, n),
        C=b[at[k.S_C]].reshape(k0, n) if moved else old.C,
        theta_anchor=b[at[k.S_THETA_ANCHOR]] if moved else old.theta_anchor,
        p_anchor=b[at[k.S_P_ANCHOR]] if moved else old.p_anchor,
        p=b[at[k.S_P]],
        q=b[at[k.S_Q]],
        alignment=b[at[k.O_ALIGNMENT]],
        anchors=anchors,
        chain=old.chain,
    )
    if goal is None:
        return idle_step(state, tracker, dt)
    err = scalar(k.O_ERR)
    stale = int(scalar(k.S_STALE))
    damped = int(scalar(k.O_DAMPED))
    if damped:
        tracker = tracker.with_branch_lost(damped_detail(sv, cs.options.singular_threshold))
    out = cs.parts(b)[2]
    prio, null_task, p_yield = priority_facts(cs, out)
    if prio:
        limited = tuple(int(i) for i in np.flatnonzero(b[at[k.O_LIMITED]]))
    status, detail = step_status(err, stale, limited, damped, tracker, cs.options)
    pose_err = pose_error(scalar(k.O_TRANS_ERR), scalar(k.O_ROT_ERR), cs.options)
    status, detail = yield_status(status, detail, pose_err, b[at[k.O_DP]], p_yield)
    unbraked = tuple(int(i) for i in np.flatnonzero(b[at[k.O_UNBRAKED]]))
    detail = unbraked_detail(detail, unbraked)
    dev = p_deviation(status, b[at[k.O_DP]], None)
    if p_yield and b[at[k.O_DP]].size:
        dev = float(np.max(np.abs(b[at[k.O_DP]])))
    new_state = ControllerState(
        tracker=tracker,
        options=state.options,
        steps=state.steps + 1,
        goal_key=b[at[k.S_KEY]].tobytes(),
        best_error=scalar(k.S_BEST),
        steps_without_progress=stale,
        last_rate=b[at[k.S_RATE]].copy(),
        pose_first=bool(scalar(k.S_POSE_FIRST) != 0.0),
        escape_steps=int(scalar(k.S_ESCAPE)),
    )
    mode = MODE_NAMES[int(scalar(k.O_MODE))]
    info = StepInfo(
        x=b[at[k.O_X]],
        p=tracker.p,
        q=tracker.q,
        cos_mu=tracker.cos_mu,
        mu=tracker.mu,
        epsilon=eps,
        rank=m,
        k=k0,
        anchors=anchors,
        task_error=b[at[k.O_Q]],
        p_error=b[at[k.O_DP]],
        translation_error=scalar(k.O_TRANS_ERR),
        orientation_error=scalar(k.O_ROT_ERR),
        joint_correction=b[at[k.O_CORRECTION]],
        theta_dot=b[at[k.O_THETA_DOT]],
        goal_time=scalar(k.O_GOAL_TIME),
        scale=scalar(k.O_SCALE),
        mode=mode,
        status=status,
        p_deviation=dev,
        detail=detail,
        limited_joints=limited,
        step_fraction=scalar(k.O_FRACTION),
        acceleration_scale=scalar(k.O_ACCEL_SCALE),
        unbraked_joints=unbraked,
        null_speed_factor=scalar(k.O_NULL_FACTOR),
        anchor_depth=tracker.chain.depth,
        branch_kept=tracker.chain.kept,
        branch_detail=tracker.chain.reason,
        null_task=null_task,
        p_yield=p_yield,
    )
    return JointCommand(mode, b[at[k.O_VALUES]]), new_state, info


__all__ = [
    "MODE_NAMES",
    "PATH_LIMITS",
    "PATH_QR",
    "PATH_REFERENCE",
    "PATH_SVD",
    "STATUS_NAMES",
    "CompiledStep",
    "buffer_to_objects",
    "buffer_to_state",
    "chain_to_out",
    "priority_facts",
    "reference_to_out",
    "state_to_buffer",
]
