"""The fast step's workspace: :class:`StepArrays`, a step buffer with named views."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .._validate import FloatArray
from ..control import ArmGoal, ControllerState, StepInfo
from ..control.codes import ModeName, StatusName
from ..control.finish import step_status
from ..control.limits import unbraked_detail
from ..control.progress import p_deviation, yield_status
from ..control.recovery import Recovery
from ..coordinates import AnchorChain
from ..errors import InvalidGoalError
from .convert import MODE_NAMES, STATUS_NAMES, CompiledStep, buffer_to_state, priority_facts


class StepArrays:
    """A workspace that :meth:`FastController.step_arrays` advances in place (not a value:
    like Pinocchio's ``Data``, it is reused every step and its views change with it).

    Views (units rad, m, s; refreshed by every step): ``command`` (n,) — joint velocities
    [rad/s] in velocity mode, joint positions [rad] in position mode, zeros for stop;
    ``theta_dot`` (n,), ``joint_correction`` Δθ (n,), ``T`` (4, 4), ``J`` (m, n), ``x`` (m,),
    ``task_error`` Q (m,), ``p_error`` (k₀,), ``B`` (k₀, n), ``alignment`` (k₀,), ``p`` and
    ``q`` (k₀,).  Scalars, names and ``singular_values`` are properties.
    Copy what you keep.

    ``buffer`` is [state | goal | out] (``state``, ``goal`` and ``out`` are views of it);
    ``reference_detail`` is the status detail of a step the reference ran (None: rebuilt from
    the buffers when :meth:`step_info` is called).
    """

    def __init__(self, compiled: CompiledStep) -> None:
        k = compiled.kernels
        lay = compiled.layout
        self.compiled = compiled
        #: [state | goal | out]: what the kernel steps in place.
        self.buffer = np.zeros(lay.buffer_size)
        self.state, self.goal, self.out = compiled.parts(self.buffer)
        n, m, k0 = lay.n, lay.m, lay.k0
        self._goal_object: ArmGoal | None = None
        self.reference_detail: str | None = None
        #: (null_task, p_yield, p_deviation) of a step the reference ran (None: from codes).
        self.reference_priority: tuple[str, str, float] | None = None
        #: The anchors passed (beside the buffer; for k₀ = 1 the kernel steps while nothing
        #: happens to the chain, reading the anchor below from the out part, and the reference
        #: unwinds and pushes; :mod:`selfmotion.coordinates`, "The anchor chain").
        self.chain = AnchorChain()
        #: The chain whose anchor below the active one is in the out part (``chain_to_out``;
        #: the wrapper rewrites it when ``chain`` is another object).
        self.chain_written: AnchorChain | None = None
        #: The goal carries a nonzero feed-forward: the reference's tracking law steps.
        self.goal_moving = False
        #: The share of the last position step kept (the reference's ``chord_fraction``).
        self.chord_fraction = 1.0
        #: The recovery under way (``ControllerState.recovery``, control/recovery.py); the
        #: pose-first mode and its escape steps sit in the state buffer (``pose_first``).
        self.recovery: Recovery | None = None
        #: The state before the last kernel step (a PRIORITY step restarts from it).
        self.saved_state = np.zeros(lay.state_size)
        #: Steps the reference ran (PATH_REFERENCE), for benchmarks/bench_step.py; of them,
        #: the pose-first steps the kernel handed over (a rule it does not port: PRIORITY).
        self.reference_steps = 0
        self.priority_fallbacks = 0
        out, st, sl = self.out, self.state, compiled.slot
        self.command = out[sl(k.O_VALUES)]
        self.theta_dot = out[sl(k.O_THETA_DOT)]
        self.joint_correction = out[sl(k.O_CORRECTION)]
        self.T = out[sl(k.O_T)].reshape(4, 4)
        self.J = out[sl(k.O_J)].reshape(m, n)
        self.x = out[sl(k.O_X)]
        self.task_error = out[sl(k.O_Q)]
        self.p_error = out[sl(k.O_DP)]
        self.B = out[sl(k.O_B)].reshape(k0, n)
        self.alignment = out[sl(k.O_ALIGNMENT)]
        self._singular_values = out[sl(k.O_SV)]
        self.p = st[sl(k.S_P)]
        self.q = st[sl(k.S_Q)]
        self._limited = out[sl(k.O_LIMITED)]
        self._unbraked = out[sl(k.O_UNBRAKED)]
        idx = compiled.index
        self._i_mode = idx(k.O_MODE)
        self._i_status = idx(k.O_STATUS)
        self._i_eps = idx(k.O_EPSILON)
        self._i_sv_valid = idx(k.O_SV_VALID)
        self._i_rank = idx(k.O_RANK)
        self._i_goal_time = idx(k.O_GOAL_TIME)
        self._i_scale = idx(k.O_SCALE)
        self._i_trans = idx(k.O_TRANS_ERR)
        self._i_rot = idx(k.O_ROT_ERR)
        self._i_fraction = idx(k.O_FRACTION)
        self._i_accel = idx(k.O_ACCEL_SCALE)
        self._i_null_factor = idx(k.O_NULL_FACTOR)
        self._i_path = idx(k.O_PATH)
        self._i_err = idx(k.O_ERR)
        self._i_damped = idx(k.O_DAMPED)
        self._i_anchors = idx(k.S_ANCHORS)
        self._i_steps = idx(k.S_STEPS)
        self._i_active = idx(k.G_ACTIVE)
        self._i_pose_first = idx(k.S_POSE_FIRST)
        self._i_escape = idx(k.S_ESCAPE)
        self._goal_T = self.goal[sl(k.G_T)]
        self._goal_p = self.goal[sl(k.G_P)]

    # ------------------------------------------------------------------ goal
    def set_goal(self, goal: ArmGoal | None) -> None:
        """Copy the goal (T^G, p^G) into the workspace; ``None`` commands a stop.

        Raises :class:`InvalidGoalError` as ``Controller.step`` would.  The goal's arrays are
        copied: change the goal by calling this again.
        """
        if goal is None:
            self.goal[self._i_active] = 0.0
            self._goal_object = None
            self.goal_moving = False
            return
        if not isinstance(goal, ArmGoal):
            raise InvalidGoalError(f"goal must be an ArmGoal, got {type(goal).__name__}")
        robot = self.compiled.robot
        goal.check_for(robot)
        self._goal_T[:] = goal.target_pose(robot).ravel()
        self._goal_p[:] = goal.p
        self.goal[self._i_active] = 1.0
        self._goal_object = goal
        self.goal_moving = goal.moving

    @property
    def goal_active(self) -> bool:
        """A goal is set (not a stop)."""
        return bool(self.goal[self._i_active] != 0.0)

    @property
    def goal_object(self) -> ArmGoal | None:
        """The goal last given to :meth:`set_goal` (None: stop)."""
        return self._goal_object

    # ------------------------------------------------------------------ scalars
    @property
    def status_code(self) -> int:
        """The status as an index of :data:`STATUS_NAMES`."""
        return int(self.out[self._i_status])

    @property
    def status(self) -> StatusName:
        """idle | moving | reached | joint_limit | singular | unreachable."""
        return STATUS_NAMES[int(self.out[self._i_status])]

    @property
    def mode(self) -> ModeName:
        """velocity | position | stop: how to read :attr:`command`."""
        return MODE_NAMES[int(self.out[self._i_mode])]

    def _ensure_singular_values(self) -> None:
        if self.out[self._i_sv_valid] == 0.0:
            self.compiled.kernels.singular_values_kernel(self.compiled.model, self.buffer)

    @property
    def epsilon(self) -> float:
        """ε = σ_min(J) (Fig. 14); computed on first access after a well-conditioned step."""
        self._ensure_singular_values()
        return float(self.out[self._i_eps])

    @property
    def singular_values(self) -> FloatArray:
        """(m,) singular values of J, descending (a view; computed on first access after a
        well-conditioned step, whose switch rule needs only a bound on σ_min / σ_max)."""
        self._ensure_singular_values()
        return self._singular_values

    @property
    def rank(self) -> int:
        """Numerical rank r of J."""
        return int(self.out[self._i_rank])

    @property
    def cos_mu(self) -> float:
        """Smallest eigenvalue of ½(C Bᵀ + B Cᵀ) (cos μ for k₀ = 1; 1 when k₀ = 0)."""
        return float(self.alignment[0]) if self.alignment.size else 1.0

    @property
    def goal_time(self) -> float:
        """max_i |Δθ_i| / θ̇_max,i [s] (Fig. 10)."""
        return float(self.out[self._i_goal_time])

    @property
    def scale(self) -> float:
        """The factor ≥ 1 the velocities were divided by."""
        return float(self.out[self._i_scale])

    @property
    def translation_error(self) -> float:
        """|d^G − d| on the task's components [m]."""
        return float(self.out[self._i_trans])

    @property
    def orientation_error(self) -> float:
        """The rotation angle of the error [rad] (0 for a point task)."""
        return float(self.out[self._i_rot])

    @property
    def goal_error(self) -> float:
        """The goal error in units of the tolerances (≤ 1: reached; 0 without a goal)."""
        return float(self.out[self._i_err])

    @property
    def damped(self) -> int:
        """How many directions of E the last step damped."""
        return int(self.out[self._i_damped])

    @property
    def acceleration_scale(self) -> float:
        """The acceleration stage's factor (the reference's ``acceleration_scale``)."""
        return float(self.out[self._i_accel])

    @property
    def null_speed_factor(self) -> float:
        """The null bound's factor on the null rate (the reference's ``null_speed_factor``)."""
        return float(self.out[self._i_null_factor])

    @property
    def step_fraction(self) -> float:
        """The descent line search's fraction 2⁻ʲ (or 0)."""
        return float(self.out[self._i_fraction])

    @property
    def path(self) -> int:
        """How the last step ran: a sum of the ``PATH_*`` flags."""
        return int(self.out[self._i_path])

    @property
    def anchors(self) -> int:
        """How many re-anchorings so far."""
        return int(self.state[self._i_anchors])

    @property
    def steps(self) -> int:
        """How many steps so far."""
        return int(self.state[self._i_steps])

    @property
    def limited_joints(self) -> tuple[int, ...]:
        """The joints (0-based) stopped at a position limit in the last step."""
        return tuple(int(i) for i in np.flatnonzero(self._limited))

    @property
    def unbraked_joints(self) -> tuple[int, ...]:
        """The joints (0-based) whose velocity command broke its acceleration limit because no
        rate within a dt kept the position bound (the reference's ``unbraked_joints``)."""
        return tuple(int(i) for i in np.flatnonzero(self._unbraked))

    @property
    def pose_first(self) -> bool:
        """The pose-first step runs toward this goal (``ControllerState.pose_first``)."""
        return bool(self.state[self._i_pose_first] != 0.0)

    @property
    def escape_steps(self) -> int:
        """Its steps toward this goal whose null space served an objective
        (``ControllerState.escape_steps``)."""
        return int(self.state[self._i_escape])

    # ------------------------------------------------------------------ conversions
    def to_state(self) -> ControllerState:
        """The reference ``ControllerState`` of this workspace (for ``Controller.step``)."""
        state = buffer_to_state(self.compiled, self.state, self.chain)
        if self.recovery is not None:
            return replace(state, recovery=self.recovery)
        return state

    def step_info(self) -> StepInfo:
        """The last step's diagnostics as a ``StepInfo`` (slow: for logging, not the loop)."""
        state = self.to_state()
        tracker = state.tracker
        status = self.status
        _, null_task, p_yield = priority_facts(self.compiled, self.out)
        if status == "idle":
            detail = "no goal"
        elif self.reference_detail is not None:
            detail = self.reference_detail
        else:
            _, detail = step_status(
                self.goal_error,
                state.steps_without_progress,
                self.limited_joints,
                self.damped,
                tracker,
                self.compiled.options,
            )
            if status == "p_yielded":
                _, detail = yield_status("unreachable", detail, 0.0, self.p_error, p_yield)
            detail = unbraked_detail(detail, self.unbraked_joints)
        dev = p_deviation(status, self.p_error, None)
        if p_yield and self.p_error.size:
            dev = float(np.max(np.abs(self.p_error)))
        if self.reference_priority is not None:
            null_task, p_yield, dev = self.reference_priority
        return StepInfo(
            x=self.x.copy(),
            p=self.p.copy(),
            q=self.q.copy(),
            cos_mu=self.cos_mu,
            mu=tracker.mu,
            epsilon=self.epsilon,
            rank=self.rank,
            k=self.compiled.robot.n - self.rank,
            anchors=self.anchors,
            task_error=self.task_error.copy(),
            p_error=self.p_error.copy(),
            translation_error=self.translation_error,
            orientation_error=self.orientation_error,
            joint_correction=self.joint_correction.copy(),
            theta_dot=self.theta_dot.copy(),
            goal_time=self.goal_time,
            scale=self.scale,
            mode=self.mode,
            status=status,
            p_deviation=dev,
            detail=detail,
            limited_joints=self.limited_joints,
            step_fraction=self.step_fraction,
            chord_fraction=self.chord_fraction,
            acceleration_scale=self.acceleration_scale,
            unbraked_joints=self.unbraked_joints,
            null_speed_factor=self.null_speed_factor,
            anchor_depth=self.chain.depth,
            branch_kept=self.chain.kept,
            branch_detail=self.chain.reason,
            null_task=null_task,
            p_yield=p_yield,
            recovery=self.recovery.detail if self.recovery is not None else "",
        )


__all__ = ["StepArrays"]
