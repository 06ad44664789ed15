"""The fast path: the controller step as one compiled kernel, and batched self-motion facts.

Needs numba (``pip install 'selfmotion[fast]'``); this package imports without it and raises
:class:`FastPathUnavailableError` on first use.  See :mod:`selfmotion.fast.controller` for the
step (and its switch rule to the reference), :mod:`selfmotion.fast.arrays` for its workspace,
:mod:`selfmotion.fast.convert` for buffers ↔ the reference's objects,
:mod:`selfmotion.fast.batched` for the batched API, :mod:`selfmotion.fast._numba` for
compilation (lazily, one group of kernels per entry point) and the on-disk cache, and
:mod:`selfmotion.fast.warmup` for :func:`warm_up` (also ``python -m selfmotion.fast``, to fill
the cache once after installing).

**The step, stage by stage.**  ``Controller.step`` (``selfmotion.control``) and the kernel's
``_step`` (``fast/_kernels.py``) run the same stages in the same order; each kernel section
is headed ``# ---- <stage>: ...``.  Each pair is checked on random inputs at 1e-10 by one test
in ``tests/test_stage_pairs.py``:

==========  =================================================  ==============================
stage       reference (``selfmotion.control``)                 kernel (``fast/_kernels.py``)
==========  =================================================  ==============================
tracker     ``SelfMotionTracker.update``                       section ``tracker`` of ``_step``
unwind      ``coordinates._unwound``'s first test              ``_unwind_due`` (tracker
            (k₀ = 1, the anchor chain;                         section); where it may hold,
            tests/test_fast_chain_steps.py)                    and for k₀ ≠ 1: the reference
idle        ``finish.idle_step``                               section ``idle`` of ``_step``
law         ``law.control_law``                                section ``law`` of ``_step``
law (E)     ``law.resolved_rate_matrix``                       ``_damped_solve`` (damped band)
null bound  ``null_bound.null_speed_factor``,                  ``_null_speed_factor`` (in the
            ``null_bound.bounded_null_law``                    tracker section), section ``law``
                                                               (tests/test_null_bound.py)
limits      ``limits.resolve_with_limits`` (speed scaling,     ``_limits_bind``; where a limit
            the binding check)                                 binds Python runs the reference
progress    ``progress.pose_errors``                           ``_pose_errors``
progress    ``progress.goal_error``                            ``_goal_error``
progress    ``progress.track_progress`` (the stall rule)       ``_track_progress``
status      ``finish.step_status``                             ``_status``
descent     ``descent.merit``                                  ``_merit``
descent     ``descent.descent_fraction``                       ``_descent_fraction``
progress    ``progress.progress_error``, ``same_goal``         ``_progress_error``,
                                                               ``_same_goal``
priority    ``priority.needs_priority`` (the hand-over)        ``_needs_priority``
priority    ``Controller._pose_first``                         ``_pose_first``
priority    ``priority.rate_box``, ``limit_zone``,             ``_rate_box``,
            ``may_escape``, ``pose_weight``,                   ``_limit_zone``, ``_may_escape``,
            ``_bound_joints``                                  ``_pose_weight``,
                                                               ``_bound_joints``
priority    ``priority.pose_first_rates``                      ``_pose_first_rates``; where
            (``_p_lowers``, the manipulability objective)      the null space would climb the
                                                               manipulability: the reference
priority    ``bounded_ls.pose_level``, ``null_level``,         ``_pose_level``,
            ``bounded_lsq``                                    ``_null_level``,
                                                               ``_bounded_lsq``
status      ``progress.yield_status`` (p yields)               ``_yield_status``
descent     ``descent.pose_first_fractions`` (the null         ``_pose_first_fractions``; where
            share cut first)                                   it cuts the null share (g < 1):
                                                               the reference
recovery    ``recovery.should_recover`` (the trigger)          ``_may_recover``: the reference;
                                                               a recorded recovery: Python
                                                               runs the reference
accel.      ``limits.limit_acceleration``                      ``_acceleration``
command     ``finish.joint_command``                           ``_command``
command     ``finish.position_target`` (the chord rule),       ``_position_target``,
            ``second_order_error``, ``hand_error_sizes``       ``_second_order_error``,
                                                               ``_hand_error_sizes``
==========  =================================================  ==============================

Steps with ``prediction_s`` > 0 and a goal (the law at the predicted θ̂) are the reference's
(``benchmarks/bench_step.py`` prints the share: all of experiment 3's as shipped).

The kernel takes the reference's constants from published names only: ``Chain.packed()``,
``control.limits.JointBounds``, ``control.descent.MAX_HALVINGS``,
``control.null_bound.MIN_STEP``, ``lie.SMALL_ANGLE`` and ``lie.NEAR_PI`` (see
:mod:`selfmotion.fast.model`).
"""

from ..errors import FastPathUnavailableError
from .arrays import StepArrays
from .batched import (
    NullVectors,
    SelfMotionSamples,
    jacobians_and_null_vectors,
    null_spaces,
    self_motion_samples,
)
from .controller import FastController
from .convert import MODE_NAMES, PATH_LIMITS, PATH_QR, PATH_REFERENCE, PATH_SVD, STATUS_NAMES
from .model import FAST_PATH_MIN_RATIO
from .warmup import WarmUp, warm_up

__all__ = [
    "FAST_PATH_MIN_RATIO",
    "MODE_NAMES",
    "PATH_LIMITS",
    "PATH_QR",
    "PATH_REFERENCE",
    "PATH_SVD",
    "STATUS_NAMES",
    "FastController",
    "FastPathUnavailableError",
    "NullVectors",
    "SelfMotionSamples",
    "StepArrays",
    "WarmUp",
    "jacobians_and_null_vectors",
    "null_spaces",
    "self_motion_samples",
    "warm_up",
]
