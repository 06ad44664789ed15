"""The fast controller: :meth:`selfmotion.Controller.step` as one compiled kernel.

The reference step (``selfmotion.control.Controller.step``) is numpy: fk + J from the partial
products (Eqs. 54–58), the SVD null space (Eqs. 29–30), B aligned to C, p and q (Eqs. 26–28),
Q = vee(log(T^G T⁻¹)) (Eqs. 60–64), Δθ = E Q + F q̇ (Eq. 25), speed scaling, the descent
line search, the command mode.  :class:`FastController` fuses all of it into
``_kernels.step_kernel`` and gives the same results to 1e-10 (``tests/test_fast.py``).

**Switch rule.**  The kernel replaces the SVD by a Householder QR of Jᵀ = Q R: V, E Q = J⁺ Q
and the singular values (from RᵀR = J Jᵀ) equal the reference's wherever J has full rank and is
well conditioned, and the kernel runs exactly there:

    σ_min > max(1e-4, rank_rtol) · (1 + 1e-6) · σ_max       (else: the reference step)

(κ(J) < 10⁴ keeps the two computations within 1e-12 of each other).  Within it:

* σ_min ≥ s · (1 + 1e-6) · σ_max (s = ``singular_threshold``, 0.01 by default): nothing is
  damped, E = J⁺ by two triangular sweeps (``PATH_QR``).  The bound σ_min / σ_max ≥
  1 / (‖R‖_F ‖R⁻¹‖_F) settles this for most configurations; the singular values are then left
  for the workspace to compute when ε is read.
* below it the reference damps directions; the kernel takes LAPACK's SVD of J there, as the
  reference does, and applies the same damping (``PATH_SVD``).

Outside, the kernel returns before touching the state and Python runs ``Controller.step``
(``PATH_REFERENCE``).  Where a position limit binds, the kernel hands θ̇ to the reference's
own ``_resolve_with_limits`` and finishes the step after it (``PATH_LIMITS``).

Two APIs:

* :meth:`FastController.step` — the signature and the types of ``Controller.step``
  (``JointCommand``, ``ControllerState``, ``StepInfo``).  States pass freely between the two
  controllers.  The cost is mostly building those objects in Python.
* :meth:`FastController.step_arrays` — for 1 kHz loops: steps a :class:`StepArrays` workspace in
  place (like Pinocchio's ``Data``) and returns the status code; read the command and the
  diagnostics from the workspace's array views.

The object API's ``state.tracker.null`` is the reference's ``NullSpace``: LAPACK's SVD of J
(``singular_values``, ``left``, ``row_basis`` — computed only for this API, the workspace API
skips it), ``pinv`` = J⁺ and ``V`` the QR's unit null basis, which equals the SVD's up to sign
(k₀ = 1) or an orthogonal factor; B, aligned to C by both, is the same.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._validate import FloatArray
from ..control import (
    ArmGoal,
    Controller,
    ControllerOptions,
    ControllerState,
    JointCommand,
    StepInfo,
)
from ..control import controller as reference
from ..control.codes import ModeCode, StatusCode
from ..control.records import CommandMode
from ..coordinates import SelfMotionTracker, align_null_basis
from ..errors import InvalidGoalError, InvalidInputError
from ..kinematics import Chain
from ..nullspace import NullSpace, _null_space
from ._numba import STEP, load_kernels
from .model import build_model

#: Status names by code (``step_arrays`` returns a :class:`~selfmotion.control.codes.StatusCode`).
STATUS_NAMES: tuple[reference.Status, ...] = tuple(code.label for code in StatusCode)
#: Command modes by code (:class:`~selfmotion.control.codes.ModeCode`).
MODE_NAMES: tuple[CommandMode, ...] = tuple(code.label for code in ModeCode)
#: How a step ran (:attr:`StepArrays.path` is a sum of these): the QR of Jᵀ only; with
#: LAPACK's SVD of J (the damped band, σ_min < singular_threshold σ_max); with the reference's
#: joint-limit re-solve; the reference step itself (J near rank deficient).
PATH_QR, PATH_SVD, PATH_LIMITS, PATH_REFERENCE = 0, 1, 2, 4


class StepArrays:
    """A workspace that :meth:`FastController.step_arrays` advances in place (not a value:
    like Pinocchio's ``Data``, it is reused every step and its views change with it).

    Views (units rad, m, s; refreshed by every step): ``command`` (n,) — joint velocities
    [rad/s] in velocity mode, joint positions [rad] in position mode, zeros for stop;
    ``theta_dot`` (n,), ``joint_correction`` Δθ (n,), ``T`` (4, 4), ``J`` (m, n), ``x`` (m,),
    ``task_error`` Q (m,), ``p_error`` (k₀,), ``B`` (k₀, n), ``alignment`` (k₀,), ``p`` and
    ``q`` (k₀,).  Scalars, names and ``singular_values`` are properties.
    Copy what you keep.
    """

    def __init__(self, controller: FastController) -> None:
        k = controller._k
        lay = controller._layout
        self._controller = controller
        self._slots: dict[int, tuple[int, int]] = lay.slots
        #: [state | goal | out]: what the kernel steps in place.
        self.buffer = np.zeros(lay.buffer_size)
        self.state, self.goal, self.out = controller._parts(self.buffer)
        n, m, k0 = lay.n, lay.m, lay.k0
        self._goal_object: ArmGoal | None = None
        # The status detail of a step the reference ran (None: rebuild it from the buffers).
        self._detail: str | None = None
        o = self._view_out
        self.command = o(k.O_VALUES)
        self.theta_dot = o(k.O_THETA_DOT)
        self.joint_correction = o(k.O_CORRECTION)
        self.T = o(k.O_T).reshape(4, 4)
        self.J = o(k.O_J).reshape(m, n)
        self.x = o(k.O_X)
        self.task_error = o(k.O_Q)
        self.p_error = o(k.O_DP)
        self.B = o(k.O_B).reshape(k0, n)
        self.alignment = o(k.O_ALIGNMENT)
        self._singular_values = o(k.O_SV)
        self.p = self._view_state(k.S_P)
        self.q = self._view_state(k.S_Q)
        self._limited = o(k.O_LIMITED)
        idx = self._index_out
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
        self._i_path = idx(k.O_PATH)
        self._i_anchors = self._slots[k.S_ANCHORS][0]
        self._i_steps = self._slots[k.S_STEPS][0]

    def _view_out(self, key: int) -> FloatArray:
        offset, size = self._slots[key]
        return self.out[offset : offset + size]

    def _view_state(self, key: int) -> FloatArray:
        offset, size = self._slots[key]
        return self.state[offset : offset + size]

    def _view_goal(self, key: int) -> FloatArray:
        offset, size = self._slots[key]
        return self.goal[offset : offset + size]

    def _index_out(self, key: int) -> int:
        return self._slots[key][0]

    # ------------------------------------------------------------------ goal
    def set_goal(self, goal: ArmGoal | None) -> None:
        """Copy the goal (T^G, p^G) into the workspace; ``None`` commands a stop.

        Raises :class:`InvalidGoalError` as ``Controller.step`` would.  The goal's arrays are
        copied: change the goal by calling this again, not by editing the ``ArmGoal``.
        """
        k = self._controller._k
        if goal is None:
            self.goal[self._slots[k.G_ACTIVE][0]] = 0.0
            self._goal_object = None
            return
        if not isinstance(goal, ArmGoal):
            raise InvalidGoalError(f"goal must be an ArmGoal, got {type(goal).__name__}")
        robot = self._controller.robot
        goal.check_for(robot)
        self._view_goal(k.G_T)[:] = goal.target_pose(robot).ravel()
        self._view_goal(k.G_P)[:] = goal.p
        self.goal[self._slots[k.G_ACTIVE][0]] = 1.0
        self._goal_object = goal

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
    def status(self) -> reference.Status:
        """idle | moving | reached | joint_limit | singular | unreachable."""
        return STATUS_NAMES[int(self.out[self._i_status])]

    @property
    def mode(self) -> CommandMode:
        """velocity | position | stop: how to read :attr:`command`."""
        return MODE_NAMES[int(self.out[self._i_mode])]

    @property
    def epsilon(self) -> float:
        """ε = σ_min(J) (Fig. 14); computed on first access after a well-conditioned step."""
        if self.out[self._i_sv_valid] == 0.0:
            self._controller._sv_kernel(self._controller._model, self.buffer)
        return float(self.out[self._i_eps])

    @property
    def singular_values(self) -> FloatArray:
        """(m,) singular values of J, descending (a view; computed on first access after a
        well-conditioned step, whose switch rule needs only a bound on σ_min / σ_max)."""
        if self.out[self._i_sv_valid] == 0.0:
            self._controller._sv_kernel(self._controller._model, self.buffer)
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

    # ------------------------------------------------------------------ conversions
    def to_state(self) -> ControllerState:
        """The reference ``ControllerState`` of this workspace (for ``Controller.step``)."""
        return self._controller._arrays_to_state(self)

    def step_info(self) -> StepInfo:
        """The last step's diagnostics as a ``StepInfo`` (slow: for logging, not the loop)."""
        return self._controller._arrays_to_info(self)


class FastController:
    """Reister's controller (Sec. 2.4) compiled: the results of :class:`selfmotion.Controller`.

    Constructing one loads the step kernels (compiled on a cold cache; see
    :func:`selfmotion.fast.warm_up`): do it at start-up, not in the loop.

    Example::

        >>> import numpy as np, selfmotion as sm
        >>> from selfmotion.fast import FastController
        >>> robot = sm.models.panda()
        >>> fast = FastController(robot)
        >>> theta0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
        >>> goal = sm.ArmGoal(pose=robot.fk(theta0 + 0.3), p=[0.0])
        >>> ws = fast.start_arrays(theta0)
        >>> ws.set_goal(goal)
        >>> fast.step_arrays(ws, theta0, 0.001)  # the status code
        1
        >>> ws.mode, ws.status, ws.command.shape  # command: joint velocities [rad/s]
        ('velocity', 'moving', (7,))
    """

    def __init__(self, robot: Chain, options: ControllerOptions | None = None) -> None:
        self.reference = Controller(robot, options)
        self.robot = robot
        self.options = self.reference.options
        self._k = load_kernels(STEP)
        self._model, self._layout = build_model(robot, self.options, self._k)
        self._kernel = self._k.step_kernel
        # The kernel's dt is only its velocity-mode look-ahead: pass max(dt, command_hold_s)
        # as the reference does (a non-positive or NaN dt still reaches its BAD_DT check).
        self._hold = float(self.options.command_hold_s)
        self._sv_kernel = self._k.singular_values_kernel
        self._finish = self._k.finish_kernel
        self._limit_codes = (
            self._k.LIMITS_BIND,
            self._k.OUTSIDE,
            self._k.BAD_THETA,
            self._k.BAD_DT,
        )
        self._lower = self.reference._lower
        self._upper = self.reference._upper
        self._speed = self.reference._speed
        self._cache: tuple[ControllerState | None, FloatArray] = (None, np.zeros(0))
        lay = self._layout
        self._slot = {key: lay.slots[key] for key in lay.slots}
        # Slices of every slot in the whole step buffer [state | goal | out].
        part = {"S": 0, "G": lay.state_size, "O": lay.state_size + lay.goal_size}
        self._sl: dict[int, slice] = {}
        for name in dir(self._k):
            if name[:2] in ("S_", "G_", "O_") and isinstance(getattr(self._k, name), int):
                key = getattr(self._k, name)
                offset, size = lay.slots[key]
                start = part[name[0]] + offset
                self._sl[key] = slice(start, start + size)
        k = self._k
        first = self._sl[k.O_EPSILON].start
        self._scalar_at = {
            key: self._sl[key].start - first
            for key in (k.O_TRANS_ERR, k.O_ROT_ERR, k.O_GOAL_TIME, k.O_SCALE, k.O_FRACTION)
        }
        self._exercise()

    def _exercise(self) -> None:
        """One step at a configuration inside the limits (touches every branch's code)."""
        theta = self.robot.random_configurations(1, np.random.default_rng(0), margin=0.1)[0]
        ws = self.start_arrays(theta)
        ws.set_goal(ArmGoal(pose=self.robot.fk(theta), p=np.zeros(self._layout.k0)))
        self.step_arrays(ws, theta, 1e-3)

    # ================================================================== object API
    def start(self, theta0: Any, C: Any | None = None) -> ControllerState:
        """The state at θ₀ (``Controller.start``): C = B(0), p = q = 0, or the given C."""
        return self.reference.start(theta0, C)

    def step(
        self, state: ControllerState, goal: ArmGoal | None, theta: Any, dt: float
    ) -> tuple[JointCommand, ControllerState, StepInfo]:
        """``Controller.step`` (same arguments, results, errors and types), compiled."""
        ref = self.reference
        tracker = state.tracker
        if (
            tracker.robot is not self.robot
            or not (
                tracker.options is self.options.tracker or tracker.options == self.options.tracker
            )
            or type(dt) not in (float, np.float64)
        ):
            return ref.step(state, goal, theta, dt)
        th = theta
        if not (isinstance(th, np.ndarray) and th.dtype == np.float64 and th.flags.c_contiguous):
            try:
                th = np.ascontiguousarray(theta, dtype=np.float64)
            except (TypeError, ValueError):
                return ref.step(state, goal, theta, dt)
        if th.ndim != 1:
            return ref.step(state, goal, theta, dt)
        sl = self._sl
        k = self._k
        buffer = np.zeros(self._layout.buffer_size)
        if goal is not None:
            if not isinstance(goal, ArmGoal):
                return ref.step(state, goal, theta, dt)
            try:
                goal.check_for(self.robot)
                T_goal = goal.target_pose(self.robot)
            except InvalidInputError:
                return ref.step(state, goal, theta, dt)
            buffer[sl[k.G_T]] = T_goal.ravel()
            buffer[sl[k.G_P]] = goal.p
            buffer[sl[k.G_ACTIVE]] = 1.0
        cached = self._cache
        if cached[0] is state:
            buffer[: self._layout.state_size] = cached[1]
        else:
            self._state_to_buffer(state, buffer[: self._layout.state_size])
        buffer[sl[k.O_FULL]] = 1.0
        dt_k = float(dt)
        code = self._kernel(
            self._model, buffer, th, self._hold if 0.0 < dt_k < self._hold else dt_k
        )
        if code == k.OUTSIDE or code == k.BAD_THETA or code == k.BAD_DT:
            return ref.step(state, goal, theta, dt)
        limited: tuple[int, ...] = ()
        if code == k.LIMITS_BIND:
            limited = self._resolve_limits(buffer, th)
        return self._objects(state, goal, th, buffer, limited)

    def _objects(
        self,
        state: ControllerState,
        goal: ArmGoal | None,
        th: FloatArray,
        b: FloatArray,
        limited: tuple[int, ...],
    ) -> tuple[JointCommand, ControllerState, StepInfo]:
        """Build the reference's objects from a step buffer the kernel filled."""
        k = self._k
        sl = self._sl
        lay = self._layout
        n, m, k0 = lay.n, lay.m, lay.k0
        old = state.tracker
        sv = b[sl[k.O_SV]]
        eps = float(sv[m - 1])
        null = NullSpace(
            V=b[sl[k.O_V]].reshape(n, k0),
            rank=m,
            singular_values=sv,
            epsilon=eps,
            pinv=b[sl[k.O_PINV]].reshape(n, m),
            row_basis=b[sl[k.O_Q1]].reshape(n, m),
            left=b[sl[k.O_LEFT]].reshape(m, m),
        )
        anchors = int(b[sl[k.S_ANCHORS]][0])
        moved = anchors != old.anchors
        tracker = SelfMotionTracker(
            robot=old.robot,
            options=old.options,
            theta=th.copy(),
            T=b[sl[k.O_T]].reshape(4, 4),
            J=b[sl[k.O_J]].reshape(m, n),
            null=null,
            B=b[sl[k.O_B]].reshape(k0, n),
            C=b[sl[k.S_C]].reshape(k0, n) if moved else old.C,
            theta_anchor=b[sl[k.S_THETA_ANCHOR]] if moved else old.theta_anchor,
            p_anchor=b[sl[k.S_P_ANCHOR]] if moved else old.p_anchor,
            p=b[sl[k.S_P]],
            q=b[sl[k.S_Q]],
            alignment=b[sl[k.O_ALIGNMENT]],
            anchors=anchors,
        )
        state_copy = b[: lay.state_size].copy()
        if goal is None:
            command, new_state, info = self.reference._idle(state, tracker)
            self._cache = (new_state, state_copy)
            return command, new_state, info
        err = float(b[sl[k.O_ERR]][0])
        stale = int(b[sl[k.S_STALE]][0])
        damped = int(b[sl[k.O_DAMPED]][0])
        status, detail = self.reference._status(err, stale, limited, damped, tracker)
        new_state = ControllerState(
            tracker=tracker,
            steps=state.steps + 1,
            goal_key=b[sl[k.S_KEY]].tobytes(),
            best_error=float(b[sl[k.S_BEST]][0]),
            steps_without_progress=stale,
        )
        self._cache = (new_state, state_copy)
        mode = MODE_NAMES[int(b[sl[k.O_MODE]][0])]
        scalars = b[sl[k.O_EPSILON].start : sl[k.O_DAMPED].stop]
        at = self._scalar_at
        info = StepInfo(
            x=b[sl[k.O_X]],
            p=tracker.p,
            q=tracker.q,
            cos_mu=tracker.cos_mu,
            mu=tracker.mu,
            epsilon=eps,
            rank=m,
            k=k0,
            anchors=anchors,
            task_error=b[sl[k.O_Q]],
            p_error=b[sl[k.O_DP]],
            translation_error=float(scalars[at[k.O_TRANS_ERR]]),
            orientation_error=float(scalars[at[k.O_ROT_ERR]]),
            joint_correction=b[sl[k.O_CORRECTION]],
            theta_dot=b[sl[k.O_THETA_DOT]],
            goal_time=float(scalars[at[k.O_GOAL_TIME]]),
            scale=float(scalars[at[k.O_SCALE]]),
            mode=mode,
            status=status,
            detail=detail,
            limited_joints=limited,
            step_fraction=float(scalars[at[k.O_FRACTION]]),
        )
        return JointCommand(mode, b[sl[k.O_VALUES]]), new_state, info

    # ================================================================== lean API
    def start_arrays(self, theta0: Any, C: Any | None = None) -> StepArrays:
        """A workspace anchored at θ₀ like :meth:`start` (its goal: none, i.e. stop)."""
        return self.arrays_from_state(self.start(theta0, C))

    def arrays_from_state(self, state: ControllerState) -> StepArrays:
        """A workspace holding a reference ``ControllerState`` (its goal: none, i.e. stop)."""
        if state.tracker.robot is not self.robot:
            raise InvalidInputError("state: its tracker belongs to another robot")
        if state.tracker.options != self.options.tracker:
            raise InvalidInputError(
                f"state: its tracker options {state.tracker.options} differ from this "
                f"controller's {self.options.tracker}"
            )
        ws = StepArrays(self)
        self._state_to_buffer(state, ws.state)
        return ws

    def _parts(self, buffer: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The state, goal and out views of a step buffer."""
        lay = self._layout
        s, g = lay.state_size, lay.state_size + lay.goal_size
        return buffer[:s], buffer[s:g], buffer[g:]

    def step_arrays(self, arrays: StepArrays, theta: FloatArray, dt: float) -> int:
        """One step at measured joints θ (float64, shape (n,)) with period dt [s], in place.

        Returns the status code (:data:`STATUS_NAMES`); the command is ``arrays.command`` in
        ``arrays.mode``.  Same results as ``Controller.step`` on ``arrays.to_state()``.
        """
        hold = self._hold
        try:
            code: int = self._kernel(
                self._model, arrays.buffer, theta, hold if 0.0 < dt < hold else dt
            )
        except TypeError:
            theta, dt = self._coerce(theta, dt)
            code = self._kernel(self._model, arrays.buffer, theta, hold if dt < hold else dt)
        if code < 10:
            arrays._detail = None
            return code
        return self._complete(arrays, code, theta, dt)

    def _coerce(self, theta: Any, dt: Any) -> tuple[FloatArray, float]:
        """θ as a C-contiguous float64 vector and dt as a float, or the reference's errors."""
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0.0):
            raise InvalidInputError(f"dt must be a finite period > 0 [s], got {dt!r}")
        th = self.robot.check_joints(theta)
        if th.ndim != 1:
            raise InvalidInputError(f"theta: expected shape ({self.robot.n},), got {th.shape}")
        return np.ascontiguousarray(th), float(dt)

    def _complete(self, arrays: StepArrays, code: int, theta: Any, dt: Any) -> int:
        k = self._k
        arrays._detail = None
        if code == k.BAD_THETA or code == k.BAD_DT:
            self._coerce(theta, dt)
            raise InvalidInputError(f"theta: expected a finite ({self.robot.n},) vector")
        if code == k.LIMITS_BIND:
            self._resolve_limits(arrays.buffer, theta)
            return int(arrays.out[arrays._i_status])
        # OUTSIDE: the reference step on the equivalent reference state.
        state = self._arrays_to_state(arrays)
        command, new_state, info = self.reference.step(state, arrays._goal_object, theta, dt)
        self._state_to_buffer(new_state, arrays.state)
        self._info_to_arrays(command, new_state, info, arrays)
        return STATUS_NAMES.index(info.status)

    def _resolve_limits(self, buffer: FloatArray, th: FloatArray) -> tuple[int, ...]:
        """The reference's joint-limit re-solve on the kernel's θ̇, then the kernel's finish."""
        k = self._k
        out = self._parts(buffer)[2]
        lay = self._layout
        n, m = lay.n, lay.m

        def o(key: int) -> FloatArray:
            offset, size = self._slot[key]
            return out[offset : offset + size]

        opts = self.options
        horizon = float(out[self._slot[k.O_HORIZON][0]])
        theta_dot, limited = reference._resolve_with_limits(
            th,
            o(k.O_J).reshape(m, n),
            opts.gain * o(k.O_Q),
            o(k.O_NULL_MOTION).copy(),
            o(k.O_FIRST).copy(),
            self._lower,
            self._upper,
            self._speed,
            horizon,
            opts.tracker.rank_rtol,
            opts.singular_threshold,
        )
        o(k.O_THETA_DOT)[:] = theta_dot
        out[self._slot[k.O_PATH][0]] += PATH_LIMITS
        mask = o(k.O_LIMITED)
        mask[:] = 0.0
        mask[list(limited)] = 1.0
        self._finish(self._model, buffer, th)
        return limited

    # ================================================================== conversions
    def _put(self, buffer: FloatArray, key: int, values: Any) -> None:
        offset, size = self._slot[key]
        buffer[offset : offset + size] = values

    def _state_to_buffer(
        self, state: ControllerState, buffer: FloatArray | None = None
    ) -> FloatArray:
        """Pack a reference ``ControllerState`` into a state buffer."""
        k = self._k
        k0 = self._layout.k0
        buf = np.zeros(self._layout.state_size) if buffer is None else buffer
        tr = state.tracker
        put = self._put
        put(buf, k.S_THETA, tr.theta)
        put(buf, k.S_B0, tr.B[:k0].ravel())
        put(buf, k.S_C, tr.C.ravel())
        put(buf, k.S_THETA_ANCHOR, tr.theta_anchor)
        put(buf, k.S_P_ANCHOR, tr.p_anchor)
        put(buf, k.S_P, tr.p)
        put(buf, k.S_Q, tr.q)
        put(buf, k.S_ANCHORS, tr.anchors)
        put(buf, k.S_STEPS, state.steps)
        put(buf, k.S_BEST, state.best_error)
        put(buf, k.S_STALE, state.steps_without_progress)
        key_size = 8 * (16 + k0)
        if len(state.goal_key) == key_size:
            put(buf, k.S_HAS_KEY, 1.0)
            put(buf, k.S_KEY, np.frombuffer(state.goal_key, dtype=np.float64))
        else:
            put(buf, k.S_HAS_KEY, 0.0)
        return buf

    def _arrays_to_state(self, arrays: StepArrays) -> ControllerState:
        """The reference state equivalent to a workspace (T, J and the SVD recomputed at θ)."""
        k = self._k
        n, k0 = self._layout.n, self._layout.k0

        def s(key: int) -> FloatArray:
            offset, size = self._slot[key]
            return arrays.state[offset : offset + size].copy()

        robot = self.robot
        theta = s(k.S_THETA)
        C = s(k.S_C).reshape(k0, n)
        T, Js = robot._fk_and_jacobian(theta[None])
        J = robot.task.jacobian(Js, T)[0]
        ns = _null_space(J, self.options.tracker.rank_rtol)
        _, eig = align_null_basis(ns.V, C)
        tracker = SelfMotionTracker(
            robot=robot,
            options=self.options.tracker,
            theta=theta,
            T=T[0],
            J=J,
            null=ns,
            B=s(k.S_B0).reshape(k0, n),
            C=C,
            theta_anchor=s(k.S_THETA_ANCHOR),
            p_anchor=s(k.S_P_ANCHOR),
            p=s(k.S_P),
            q=s(k.S_Q),
            alignment=eig,
            anchors=int(arrays.state[self._slot[k.S_ANCHORS][0]]),
        )
        has_key = arrays.state[self._slot[k.S_HAS_KEY][0]] != 0.0
        return ControllerState(
            tracker=tracker,
            steps=int(arrays.state[self._slot[k.S_STEPS][0]]),
            goal_key=s(k.S_KEY).tobytes() if has_key else b"",
            best_error=float(arrays.state[self._slot[k.S_BEST][0]]),
            steps_without_progress=int(arrays.state[self._slot[k.S_STALE][0]]),
        )

    def _info_to_arrays(
        self, command: JointCommand, state: ControllerState, info: StepInfo, arrays: StepArrays
    ) -> None:
        """Write a reference step's results into a workspace's out buffer."""
        k = self._k
        out = arrays.out
        tracker = state.tracker
        k0 = self._layout.k0
        put = self._put
        put(out, k.O_VALUES, command.values)
        put(out, k.O_THETA_DOT, info.theta_dot)
        put(out, k.O_CORRECTION, info.joint_correction)
        put(out, k.O_T, tracker.T.ravel())
        put(out, k.O_J, tracker.J.ravel())
        put(out, k.O_B, tracker.B[:k0].ravel())
        put(out, k.O_X, info.x)
        put(out, k.O_Q, info.task_error)
        put(out, k.O_DP, info.p_error)
        put(out, k.O_ALIGNMENT, tracker.alignment[:k0])
        put(out, k.O_SV, tracker.null.singular_values)
        put(out, k.O_EPSILON, info.epsilon)
        put(out, k.O_SV_VALID, 1.0)
        put(out, k.O_RANK, info.rank)
        put(out, k.O_GOAL_TIME, info.goal_time)
        put(out, k.O_SCALE, info.scale)
        put(out, k.O_TRANS_ERR, info.translation_error)
        put(out, k.O_ROT_ERR, info.orientation_error)
        put(out, k.O_FRACTION, info.step_fraction)
        put(out, k.O_MODE, MODE_NAMES.index(info.mode))
        put(out, k.O_STATUS, STATUS_NAMES.index(info.status))
        mask = np.zeros(self._layout.n)
        mask[list(info.limited_joints)] = 1.0
        put(out, k.O_LIMITED, mask)
        put(out, k.O_DAMPED, 0.0)
        put(out, k.O_PATH, PATH_REFERENCE)
        arrays._detail = info.detail

    def _arrays_to_info(self, arrays: StepArrays) -> StepInfo:
        """A ``StepInfo`` from a workspace (the status detail rebuilt by the reference)."""
        state = self._arrays_to_state(arrays)
        tracker = state.tracker
        status = arrays.status
        if status == "idle":
            detail = "no goal"
        elif arrays._detail is not None:
            detail = arrays._detail
        else:
            err = float(arrays.out[self._slot[self._k.O_ERR][0]])
            damped = int(arrays.out[self._slot[self._k.O_DAMPED][0]])
            _, detail = self.reference._status(
                err, state.steps_without_progress, arrays.limited_joints, damped, tracker
            )
        return StepInfo(
            x=arrays.x.copy(),
            p=arrays.p.copy(),
            q=arrays.q.copy(),
            cos_mu=arrays.cos_mu,
            mu=tracker.mu,
            epsilon=arrays.epsilon,
            rank=arrays.rank,
            k=self.robot.n - arrays.rank,
            anchors=arrays.anchors,
            task_error=arrays.task_error.copy(),
            p_error=arrays.p_error.copy(),
            translation_error=arrays.translation_error,
            orientation_error=arrays.orientation_error,
            joint_correction=arrays.joint_correction.copy(),
            theta_dot=arrays.theta_dot.copy(),
            goal_time=arrays.goal_time,
            scale=arrays.scale,
            mode=arrays.mode,
            status=status,
            detail=detail,
            limited_joints=arrays.limited_joints,
            step_fraction=arrays.step_fraction,
        )


def _exercise_step() -> None:
    """One fast step on a built-in arm (for :func:`warm_up`)."""
    from .. import models

    robot = models.panda()
    theta = robot.random_configurations(1, np.random.default_rng(0), margin=0.2)[0]
    k = load_kernels(STEP)
    # singular_threshold 0.99 sends the step through the damped (LAPACK SVD) branch too.
    for threshold in (0.0, 0.99):
        model, layout = build_model(robot, ControllerOptions(singular_threshold=threshold), k)
        buffer = np.zeros(layout.buffer_size)
        goal = buffer[layout.state_size : layout.state_size + layout.goal_size]
        goal[layout.slots[k.G_ACTIVE][0]] = 1.0
        goal[layout.slots[k.G_T][0] : layout.slots[k.G_T][0] + 16] = np.eye(4).ravel()
        k.step_kernel(model, buffer, theta, 1e-3)
        k.finish_kernel(model, buffer, theta)
        k.singular_values_kernel(model, buffer)
