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
(``PATH_REFERENCE``); so it does for a goal with feed-forward (``ArmGoal.moving``: the
tracking law of :mod:`selfmotion.control.law`), where a re-anchoring is due (cos μ below
the threshold or B turning back) and where an anchor below the active one may unwind.  The
anchor chain of :mod:`selfmotion.coordinates` lives in the ``ControllerState`` and beside the
workspace's buffer (``StepArrays.chain``), not in the state buffer; for k₀ = 1 the wrapper
writes the anchor just below the active one and the active anchor's side into the out part
whenever the chain changes (``convert.chain_to_out``), and the kernel evaluates the unwind
test of ``coordinates._unwound`` at θ (``_kernels._unwind_due``, with a margin toward the
reference): where it fails nothing happens to the chain and the step is the one-anchor step.
For k₀ ≠ 1 every step with anchors below the active one is the reference's.  Where a position
limit binds, the kernel hands θ̇ to the reference's own
:func:`~selfmotion.control.limits.resolve_with_limits` and finishes the step after it
(``PATH_LIMITS``).  The stages of the two steps and their pairs are listed in
:mod:`selfmotion.fast`.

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
from dataclasses import replace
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
from ..control.law import damped_detail
from ..control.limits import resolve_with_limits
from ..control.progress import joint_jump
from ..control.state import check_state
from ..errors import InvalidInputError
from ..kinematics import Chain
from ._numba import STEP, load_kernels
from .arrays import StepArrays
from .convert import (
    PATH_LIMITS,
    STATUS_NAMES,
    CompiledStep,
    buffer_to_objects,
    buffer_to_state,
    chain_to_out,
    reference_to_out,
    state_to_buffer,
)
from .model import build_model


class FastController:
    """Reister's controller (Sec. 2.4) compiled: the results of :class:`selfmotion.Controller`.

    Constructing one loads the step kernels (compiled on a cold cache; see
    :func:`selfmotion.fast.warm_up`): do it at start-up, not in the loop.  ``reference`` is the
    equivalent :class:`~selfmotion.Controller` (it runs the steps outside the kernel's domain),
    ``compiled`` the robot and options packed for the kernel
    (:class:`~selfmotion.fast.convert.CompiledStep`).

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
        self.compiled = CompiledStep.build(robot, self.options, load_kernels(STEP))
        cs = self.compiled
        self._k = cs.kernels
        self._model = cs.model
        self._kernel = cs.kernels.step_kernel
        self._finish = cs.kernels.finish_kernel
        self._i_dt = cs.index(cs.kernels.O_DT)
        self._i_chord = cs.layout.state_size + cs.layout.goal_size + cs.index(cs.kernels.O_CHORD)
        # The kernel's dt is only its velocity-mode look-ahead: pass max(dt, command_hold_s)
        # as the reference does (a non-positive or NaN dt still reaches its BAD_DT check).
        self._hold = float(self.options.command_hold_s)
        self._k0 = cs.layout.k0
        # Goal-mode velocity laws at the predicted θ̂ are the reference's (no kernel section).
        self._predicts = self.options.prediction_s > 0.0
        self._cache: tuple[ControllerState | None, FloatArray] = (None, np.zeros(0))
        self._exercise()

    def _exercise(self) -> None:
        """One step at a configuration inside the limits (touches every branch's code)."""
        theta = self.robot.random_configurations(1, np.random.default_rng(0), margin=0.1)[0]
        ws = self.start_arrays(theta)
        ws.set_goal(ArmGoal(pose=self.robot.fk(theta), p=np.zeros(self.compiled.layout.k0)))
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
        if type(dt) not in (float, np.float64) or not (0.0 < dt < math.inf):
            return ref.step(state, goal, theta, dt)
        check_state(state, self.robot, self.options)
        chain = state.tracker.chain
        if (
            (chain.passed and self._k0 != 1)
            or state.recovery is not None
            or (isinstance(goal, ArmGoal) and (goal.moving or self._predicts))
        ):
            # Anchors below the active one for k₀ ≠ 1 (the reference unwinds them,
            # coordinates.py), a recovery under way or done toward this goal
            # (control/recovery.py), a goal with feed-forward (the reference's tracking law) or
            # a law evaluated at the predicted θ̂ (prediction_s > 0): the reference steps.
            return ref.step(state, goal, theta, dt)
        # The reference's joint check (the same errors, the same accepted values).
        th = np.ascontiguousarray(self.robot.check_joints(theta))
        if th.ndim != 1 or (
            state.tracker.chain.branch_kept
            and joint_jump(state.theta, th, ref.bounds.speed, dt, ref.options)
        ):
            return ref.step(state, goal, theta, dt)
        cs = self.compiled
        at = cs.at
        k = cs.kernels
        lay = cs.layout
        buffer = np.zeros(lay.buffer_size)
        if goal is not None:
            if not isinstance(goal, ArmGoal):
                return ref.step(state, goal, theta, dt)
            try:
                goal.check_for(self.robot)
                T_goal = goal.target_pose(self.robot)
            except InvalidInputError:
                return ref.step(state, goal, theta, dt)
            buffer[at[k.G_T]] = T_goal.ravel()
            buffer[at[k.G_P]] = goal.p
            buffer[at[k.G_ACTIVE]] = 1.0
        cached = self._cache
        if cached[0] is state:
            buffer[: lay.state_size] = cached[1]
        else:
            state_to_buffer(cs, state, buffer[: lay.state_size])
        if chain.passed:
            chain_to_out(cs, chain, cs.parts(buffer)[2])
        buffer[at[k.O_FULL]] = 1.0
        buffer[at[k.O_DT]] = dt
        dt_k = float(dt)
        code = self._kernel(cs.model, buffer, th, self._hold if dt_k < self._hold else dt_k)
        if code == k.OUTSIDE or code == k.BAD_THETA or code == k.BAD_DT or code == k.PRIORITY:
            return ref.step(state, goal, theta, dt)
        limited: tuple[int, ...] = ()
        if code == k.LIMITS_BIND:
            limited, code = self._resolve_limits(buffer, th)
            if code == k.PRIORITY:
                return ref.step(state, goal, theta, dt)
        chord = self._chord(buffer)
        result = buffer_to_objects(cs, state, goal, th, buffer, limited, float(dt))
        if chord < 1.0:
            result = (result[0], result[1], replace(result[2], chord_fraction=chord))
        self._cache = (result[1], buffer[: lay.state_size].copy())
        return result

    # ================================================================== lean API
    def start_arrays(self, theta0: Any, C: Any | None = None) -> StepArrays:
        """A workspace anchored at θ₀ like :meth:`start` (its goal: none, i.e. stop)."""
        return self.arrays_from_state(self.start(theta0, C))

    def arrays_from_state(self, state: ControllerState) -> StepArrays:
        """A workspace holding a reference ``ControllerState`` (its goal: none, i.e. stop);
        :class:`~selfmotion.errors.InvalidStateError` for a state of another robot or other
        options."""
        check_state(state, self.robot, self.options)
        ws = StepArrays(self.compiled)
        state_to_buffer(self.compiled, state, ws.state)
        ws.chain = state.tracker.chain
        ws.recovery = state.recovery
        return ws

    def step_arrays(self, arrays: StepArrays, theta: FloatArray, dt: float) -> int:
        """One step at measured joints θ (float64, shape (n,)) with period dt [s], in place.

        Returns the status code (:data:`STATUS_NAMES`); the command is ``arrays.command`` in
        ``arrays.mode``.  Same results as ``Controller.step`` on ``arrays.to_state()``.
        """
        if (
            (arrays.chain is not arrays.chain_written and not self._write_chain(arrays))
            or arrays.recovery is not None
            or arrays.goal_moving
            or (self._predicts and arrays.goal_active)
            or self._jumped(arrays, theta, dt)
        ):
            return self._complete(arrays, self.compiled.kernels.OUTSIDE, theta, dt)
        hold = self._hold
        # The state before the step: a PRIORITY step is the reference's from there.
        np.copyto(arrays.saved_state, arrays.state)
        arrays.out[self._i_dt] = dt
        try:
            code: int = self._kernel(
                self._model, arrays.buffer, theta, hold if 0.0 < dt < hold else dt
            )
        except TypeError:
            theta, dt = self._coerce(theta, dt)
            code = self._kernel(self._model, arrays.buffer, theta, hold if dt < hold else dt)
        if code < 10:
            arrays.reference_detail = None
            arrays.reference_priority = None
            self._note_damping(arrays)
            arrays.chord_fraction = self._chord(arrays.buffer)
            return code
        return self._complete(arrays, code, theta, dt)

    def _write_chain(self, arrays: StepArrays) -> bool:
        """The anchor below the active one into the workspace's out part for the kernel's
        unwind test (:func:`~selfmotion.fast.convert.chain_to_out`); False where the kernel
        cannot take the chain (k₀ ≠ 1 with anchors below: the reference steps)."""
        if not chain_to_out(self.compiled, arrays.chain, arrays.out):
            return False
        arrays.chain_written = arrays.chain
        return True

    def _jumped(self, arrays: StepArrays, theta: Any, dt: Any) -> bool:
        """θ moved more since the last step than any command allows (``progress.joint_jump``):
        the reference step reports the branch lost."""
        if not arrays.chain.branch_kept:
            return False
        try:
            prev = arrays.state[self.compiled.slot(self.compiled.kernels.S_THETA)]
            if np.iscomplexobj(theta):
                return False  # the kernel's joint check refuses it
            with np.errstate(invalid="ignore", over="ignore"):
                moved = np.abs(np.asarray(theta, dtype=np.float64) - prev)
                return bool(np.any(moved > self._jump_bound(float(dt))))
        except (TypeError, ValueError):
            return False

    def _jump_bound(self, dt: float) -> FloatArray:
        opts = self.options
        h = max(dt, opts.command_hold_s, 1.0 / opts.gain)
        bound: FloatArray = self.reference.bounds.speed * h * (1.0 + 1e-9) + 1e-12
        return bound

    def _note_damping(self, arrays: StepArrays) -> None:
        """A damped kernel step costs the branch guarantee, as in ``Controller.step``."""
        if arrays.damped and arrays.chain.branch_kept:
            detail = damped_detail(arrays.singular_values, self.options.singular_threshold)
            arrays.chain = arrays.chain.lost(detail)

    def _coerce(self, theta: Any, dt: Any) -> tuple[FloatArray, float]:
        """θ as a C-contiguous float64 vector and dt as a float, or the reference's errors."""
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0.0):
            raise InvalidInputError(f"dt must be a finite period > 0 [s], got {dt!r}")
        th = self.robot.check_joints(theta)
        if th.ndim != 1:
            raise InvalidInputError(f"theta: expected shape ({self.robot.n},), got {th.shape}")
        return np.ascontiguousarray(th), float(dt)

    def _complete(self, arrays: StepArrays, code: int, theta: Any, dt: Any) -> int:
        k = self.compiled.kernels
        arrays.reference_detail = None
        arrays.reference_priority = None
        if code == k.BAD_THETA or code == k.BAD_DT:
            self._coerce(theta, dt)
            raise InvalidInputError(f"theta: expected a finite ({self.robot.n},) vector")
        if code == k.LIMITS_BIND:
            _, code = self._resolve_limits(arrays.buffer, theta)
            if code != k.PRIORITY:
                self._note_damping(arrays)
                arrays.chord_fraction = self._chord(arrays.buffer)
                return arrays.status_code
        if code == k.PRIORITY:
            np.copyto(arrays.state, arrays.saved_state)
            arrays.priority_fallbacks += 1
        # OUTSIDE or PRIORITY: the reference step on the equivalent reference state.
        state = buffer_to_state(self.compiled, arrays.state, arrays.chain)
        if arrays.recovery is not None:
            state = replace(state, recovery=arrays.recovery)
        command, new_state, info = self.reference.step(state, arrays.goal_object, theta, dt)
        state_to_buffer(self.compiled, new_state, arrays.state)
        arrays.chain = new_state.tracker.chain
        arrays.recovery = new_state.recovery
        arrays.reference_steps += 1
        reference_to_out(self.compiled, command, new_state, info, arrays.out)
        arrays.reference_detail = info.detail
        arrays.reference_priority = (info.null_task, info.p_yield, info.p_deviation)
        arrays.chord_fraction = info.chord_fraction
        return STATUS_NAMES.index(info.status)

    def _chord(self, buffer: FloatArray) -> float:
        """The chord fraction s of the kernel's finished command (1: not a position step, or
        the step kept).  The kernel's ``_position_target`` ran the command stage's chord rule
        (the reference's :func:`~selfmotion.control.finish.position_target`) and, where s < 1,
        wrote the cut target and θ̇ = (target − θ) / h."""
        return float(buffer[self._i_chord])

    def _resolve_limits(self, buffer: FloatArray, th: FloatArray) -> tuple[tuple[int, ...], int]:
        """The limits stage's re-solve (the reference's ``resolve_with_limits``) on the
        kernel's θ̇, then the kernel's finish (status, descent, command): the locked joints
        and the finish's code (PRIORITY: the reference runs the step)."""
        cs = self.compiled
        k = cs.kernels
        out = cs.parts(buffer)[2]
        sl = cs.slot
        n, m = cs.layout.n, cs.layout.m
        opts = self.options
        bounds = self.reference.bounds
        theta_dot, limited = resolve_with_limits(
            th,
            out[sl(k.O_J)].reshape(m, n),
            opts.gain * out[sl(k.O_Q)],
            out[sl(k.O_NULL_MOTION)].copy(),
            out[sl(k.O_FIRST)].copy(),
            out[sl(k.O_LOWER_STEP)].copy(),  # the step's bounds (JointBounds.braking)
            out[sl(k.O_UPPER_STEP)].copy(),
            bounds.speed,
            float(out[cs.index(k.O_HORIZON)]),
            opts.tracker.rank_rtol,
            opts.singular_threshold,
        )
        out[sl(k.O_THETA_DOT)] = theta_dot
        out[cs.index(k.O_PATH)] += PATH_LIMITS
        mask = out[sl(k.O_LIMITED)]
        mask[:] = 0.0
        mask[list(limited)] = 1.0
        code = int(self._finish(cs.model, buffer, th))
        return limited, code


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


__all__ = ["FastController"]
