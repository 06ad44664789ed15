"""The fast path's flat model buffer: a chain, its limits, its task and the controller's
options packed for the kernels (:func:`build_model`), with the switch threshold they share.

Everything comes through published names: ``Chain.packed()`` (the A-matrix data, Eq. 54),
``JointBounds`` (the limits the reference's commands stay within), ``JointRangeObjective``
(the pose-first step's joint-range objective), ``MAX_HALVINGS`` (the reference's line search),
``null_bound.MIN_STEP`` (the null bound's least step) and ``lie.SMALL_ANGLE`` /
``lie.NEAR_PI`` (the logarithm's branches).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validate import FloatArray
from ..control import ControllerOptions
from ..control.descent import MAX_HALVINGS
from ..control.limits import JointBounds
from ..control.null_bound import MIN_STEP as NULL_MIN_STEP
from ..control.objectives import JointRangeObjective
from ..kinematics import Chain
from ..lie import NEAR_PI, SMALL_ANGLE

#: Smallest σ_min / σ_max the fast path runs at (module docstring, "Switch rule").
FAST_PATH_MIN_RATIO = 1e-4
_TASK_CODES = {"spatial": 0, "planar": 1, "point": 2}


def build_model(robot: Chain, options: ControllerOptions, k: Any) -> tuple[FloatArray, Any]:
    """The flat model buffer (chain, limits, task, options, layout) and its layout."""
    n, m = robot.n, robot.m
    k0 = max(n - m, 0)
    layout = k.build_layout(n, m, k0)
    model = np.zeros(layout.model_size)
    k.write_layout(model, layout)
    task = robot.task
    comps = list(task.components) + [0] * (3 - len(task.components))
    header = {
        k.H_N: n,
        k.H_M: m,
        k.H_K0: k0,
        k.H_KIND: _TASK_CODES[task.kind],
        k.H_NCOMP: len(task.components),
        k.H_COMP0: comps[0],
        k.H_COMP0 + 1: comps[1],
        k.H_COMP0 + 2: comps[2],
        k.H_GAIN: options.gain,
        k.H_SMG: options.self_motion_gain,
        k.H_PMT: options.position_mode_time,
        k.H_POS_TOL: options.position_tolerance,
        k.H_ROT_TOL: options.orientation_tolerance,
        k.H_P_TOL: options.p_tolerance,
        k.H_STALL: options.stall_steps,
        k.H_REANCHOR: options.tracker.reanchor_threshold,
        k.H_RANK_RTOL: options.tracker.rank_rtol,
        k.H_SING: options.singular_threshold,
        k.H_HALVINGS: MAX_HALVINGS,
        k.H_FAST_RATIO: FAST_PATH_MIN_RATIO,
        k.H_SMALL_ANGLE: SMALL_ANGLE,
        k.H_NEAR_PI: NEAR_PI,
        k.H_NULL_SHARE: options.null_acceleration_share,
        k.H_NULL_MIN_STEP: NULL_MIN_STEP,
    }
    for index, value in header.items():
        model[index] = value
    chain = robot.packed()
    bounds = JointBounds.of(robot, options.limit_margin)
    joint_range = JointRangeObjective.from_limits(robot)
    arrays: dict[int, Any] = {
        k.H_ORIGINS: chain.origins,
        k.H_TOOL: chain.tool,
        k.H_AXES: chain.axes,
        k.H_OFFSETS: chain.offsets,
        k.H_REVOLUTE: chain.revolute.astype(np.float64),
        k.H_SPEED: bounds.speed,
        k.H_LOWER: bounds.lower,
        k.H_UPPER: bounds.upper,
        k.H_AXIS_KIND: [axis_kind(axis) for axis in chain.axes],
        k.H_ACCEL: bounds.acceleration,
        k.H_HOLD: options.command_hold_s,
        k.H_JR_CENTRE: joint_range.centre,
        k.H_JR_HALF: joint_range.half_range,
        k.H_ZONE_LO: robot.position_limits[:, 0],
        k.H_ZONE_HI: robot.position_limits[:, 1],
    }
    for key, values in arrays.items():
        offset, size = layout.slots[key]
        model[offset : offset + size] = np.ravel(values)
    return model, layout


def axis_kind(axis: FloatArray) -> int:
    """0, 1, 2 for an axis exactly +x, +y, +z; 3 for any other (the kernels' fk shortcut)."""
    for index in range(3):
        if np.array_equal(axis, np.eye(3)[index]):
            return index
    return 3
