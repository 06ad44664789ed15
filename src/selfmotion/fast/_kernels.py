"""The compiled kernels of the fast path (numba, ``cache=True``) and the buffer layouts they use.

Everything that numba compiles lives in this one file on purpose: numba's on-disk cache is
invalidated by the modification time of the file that defines a cached function, not of the
files its callees or its global constants come from.  Splitting the kernels across modules
would let an edit to a helper leave a stale compiled step on disk.

Buffers.  A kernel takes a few flat float64 arrays instead of many small ones (numba's call
overhead grows by ≈ 50 ns per array argument):

* ``model``: the chain (L_i, a_i, offsets, joint kinds, T_tool; Eq. 54), the limits, the task
  space, the options and every offset into the other buffers (:func:`build_layout`);
* ``state``: what a step carries to the next (θ, B₀, C, θ*, p*, p, q, counters, goal key);
* ``goal``: T^G and p^G;
* ``out``: results (command, θ̇, Δθ, T, J, V, B, x, Q, ...) followed by scratch space;

state, goal and out are the three parts of the one ``buffer`` a step takes.

Numerics (the reference is SVD based, ``selfmotion.nullspace``):

* Jᵀ = Q R by Householder reflections (n×m, m ≤ n).  The last k₀ = n − m columns of Q are an
  orthonormal null basis V (Eqs. 29–30); for k₀ = 1 it is turned to the generalized cross
  product c (c_j = (−1)^(n+j) det J₍₋ⱼ₎, det [J; cᵀ] = |c|² > 0), whose sign is
  sign(det R · det Q): the null vector is smooth along a path.  E Q = J⁺ Q = Q₁ R⁻ᵀ Q (Eq. 38)
  costs two triangular sweeps; its error is O(ε_mach κ(J)), no normal equations.
* The singular values of J are the square roots of the eigenvalues of RᵀR = J Jᵀ (m×m,
  Householder tridiagonalisation and implicit QL).  Their absolute error is O(ε_mach σ_max²/σ):
  under 1e-12 wherever the fast path runs (σ_min ≥ 1e-4 σ_max).  The step needs them only
  where 1 / (‖R‖_F ‖R⁻¹‖_F), a lower bound on σ_min / σ_max, does not settle its switch rule.
* Where the reference damps (σ_min < singular_threshold · σ_max), LAPACK's SVD of J
  (``np.linalg.svd``, gesdd as in numpy) gives E exactly as ``resolved_rate_matrix`` does.
* For the sizes of a 7-joint spatial arm (n = 7, m = 6) the QR, the eigenvalues, the null
  vector and J⁺ Q are called with constant sizes, so LLVM can unroll their loops where it
  inlines them.  They are not inlined in numba's IR (``inline="always"``): that copied each
  helper into every call site and made the step group's cold compile ≈ 1.6× longer for no
  measurable gain in the step's time (``benchmarks/bench_startup.py``).
* The log of SE(3) and SO(3) is a line-by-line port of ``selfmotion.lie`` (same branches,
  same thresholds, read from that module into ``model``).
"""

# mypy: disallow-untyped-decorators=False

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from .._validate import FloatArray

_JIT: dict[str, Any] = {"cache": True, "nogil": True, "error_model": "numpy"}

#: Every entry point: name -> (group, signature).  The entries are compiled lazily, one group at
#: a time (``selfmotion.fast._numba.load_kernels``): a controller process compiles or loads only
#: the "step" group, the batched API only the "batched" one.
ENTRIES: dict[str, tuple[str, str]] = {}


def _entry(group: str, signature: str, **options: Any) -> Any:
    """``njit`` without eager compilation, recording the entry's group and signature."""

    def decorate(func: Any) -> Any:
        ENTRIES[func.__name__] = (group, signature)
        return njit(**_JIT, **options)(func)

    return decorate


# ---------------------------------------------------------------------------- return codes
# A complete step returns its status code (< 10); the codes below ask Python to act.
#: A position limit binds: Python runs the reference re-solve, then :func:`finish_kernel`.
LIMITS_BIND = 10
#: J is near rank deficient (outside the fast path's domain): run the reference step.
OUTSIDE = 11
#: θ has the wrong size or a non-finite value.
BAD_THETA = 12
#: The pose-first step needs a rule the kernel does not port (the manipulability objective,
#: ``control.priority.pose_first_rates``) or its solve fails: the state is advanced, but
#: Python runs the reference step from the state as it was before this step.
PRIORITY = 14
#: dt is not a finite period > 0.
BAD_DT = 13

# ---------------------------------------------------------------------------- status / mode codes
# Literal copies of selfmotion.control.codes (numba caches compiled code by value);
# tests/test_codes.py checks them against ModeCode and StatusCode.
MODE_STOP, MODE_VELOCITY, MODE_POSITION = 0, 1, 2
STATUS_IDLE = 0
STATUS_MOVING = 1
STATUS_REACHED = 2
STATUS_JOINT_LIMIT = 3
STATUS_SINGULAR = 4
STATUS_UNREACHABLE = 5
STATUS_P_YIELDED = 6
TASK_SPATIAL, TASK_PLANAR, TASK_POINT = 0, 1, 2

# ---------------------------------------------------------------------------- model header
# Indices into ``model``'s header: sizes, task, options, and the offset of every slot of the
# model, state, goal and out buffers (written by :func:`write_layout`).
# fmt: off
# Sizes and task (components at 5, 6, 7).
H_N, H_M, H_K0, H_KIND, H_NCOMP, H_COMP0 = 0, 1, 2, 3, 4, 5
# Options: gain, self-motion gain [1/s], position-mode time [s], the position [m], rotation
# [rad] and p [rad] tolerances, stall steps, the re-anchoring threshold, the rank tolerance
# (the tracker's and the controller's, one value), the singular threshold; and the
# reference's own constants (line-search halvings, the fast path's ratio, lie thresholds).
H_GAIN, H_SMG, H_PMT, H_POS_TOL, H_ROT_TOL, H_P_TOL, H_STALL = 8, 9, 10, 11, 12, 13, 14
H_REANCHOR, H_RANK_RTOL, H_SING, H_HALVINGS, H_FAST_RATIO = 15, 16, 17, 18, 19
H_SMALL_ANGLE, H_NEAR_PI = 20, 21
# Model arrays: L_i (n×4×4), T_tool, a_i, offsets, revolute flags, speed and position limits,
# and per joint 0, 1, 2 when its axis is exactly +x, +y, +z, else 3 (any unit axis).
(H_ORIGINS, H_TOOL, H_AXES, H_OFFSETS, H_REVOLUTE, H_SPEED, H_LOWER, H_UPPER,
 H_AXIS_KIND) = range(22, 31)
# State slots.
(S_THETA, S_B0, S_C, S_THETA_ANCHOR, S_P_ANCHOR, S_P, S_Q, S_ANCHORS, S_STEPS, S_BEST,
 S_STALE, S_HAS_KEY, S_KEY) = range(31, 44)
# Goal slots.
G_ACTIVE, G_T, G_P = 44, 45, 46
# Out slots (O_ROW_BASIS: the SVD's row-space basis V_r of Jᵀ, n×m, for the object API).
(O_FULL, O_VALUES, O_THETA_DOT, O_CORRECTION, O_FIRST, O_NULL_MOTION, O_LIMITED, O_T, O_J,
 O_V, O_B, O_X, O_Q, O_DP, O_ALIGNMENT, O_SV, O_PINV, O_ROW_BASIS, O_EPSILON, O_RANK,
 O_GOAL_TIME, O_SCALE, O_TRANS_ERR, O_ROT_ERR, O_ERR, O_HORIZON, O_NEAR, O_MODE, O_STATUS,
 O_FRACTION, O_DAMPED, O_PATH, O_LEFT, O_SV_VALID, O_WORK) = range(47, 82)
# Acceleration limits (model), the last rate (state), the measured rate, the acceleration
# stage's factor and the control period dt (out; dt written by Python before a step: the
# kernel's own dt argument is the velocity-mode look-ahead).
H_ACCEL, S_RATE, O_RATE, O_ACCEL_SCALE, O_DT = 82, 83, 84, 85, 86
# Where state, goal and out sit in the one buffer a step takes (and its size).
H_BUF_STATE, H_BUF_GOAL, H_BUF_OUT, H_BUF_SIZE = 87, 88, 89, 90
# The null bound's share of the acceleration limits and least step [rad] (model), and its
# factor c (out).
H_NULL_SHARE, H_NULL_MIN_STEP, O_NULL_FACTOR = 91, 92, 93
# The priority stage: command_hold_s [s], the joint-range objective's c_i and r_i and the raw
# position limits of the limit zone (model); the pose-first mode and its escape steps (state);
# what the null space did, why p yields and the joints it names (out; codes NULL_*, YIELD_*).
H_HOLD, H_JR_CENTRE, H_JR_HALF, H_ZONE_LO, H_ZONE_HI = 94, 95, 96, 97, 98
S_POSE_FIRST, S_ESCAPE, O_NULL_TASK, O_P_YIELD, O_YIELD_JOINTS = 99, 100, 101, 102, 103
# The pose-first step's level-1 rate θ̇₁ (out; control.descent.pose_first_fractions).
O_POSE_RATE = 104
# The step's position bounds: a velocity step's drawn in for braking (out;
# control.limits.JointBounds.braking), a position step's the limits themselves.
O_LOWER_STEP, O_UPPER_STEP = 105, 106
# The chord fraction s of a position step (control.finish.position_target; 1: the step kept)
# and the chord rule's scratch space (out).
O_CHORD, O_CHORD_WORK = 107, 108
# 1 per joint whose velocity command breaks its acceleration limit because no rate within
# a dt of the last keeps the step's position bound (limits.limit_acceleration's third result).
O_UNBRAKED = 109
# The anchor just below the active one (out; written by Python from ``AnchorChain.passed[-1]``
# whenever the chain changes, for k₀ = 1 only): its C (k₀·n), θ* (n), p* (k₀); the active
# anchor's side vector ``toward`` (k₀); 1 where an anchor lies below (0: the chain is empty);
# and 1 where the step returned OUTSIDE because the anchor below may unwind
# (``coordinates._unwound``; written by the kernel).
O_BELOW_C, O_BELOW_THETA, O_BELOW_P, O_TOWARD, O_BELOW, O_UNWIND = 110, 111, 112, 113, 114, 115
HEADER_SIZE = 116
# fmt: on

# ---------------------------------------------------------------------------- how a step ran
#: QR of Jᵀ only (J well conditioned).
PATH_QR = 0
#: QR and LAPACK's SVD of J (the reference damps a direction there).
PATH_SVD = 1
#: As the kernel's path, plus the reference's joint-limit re-solve in Python (added by Python).
PATH_LIMITS = 2
#: The reference step in Python (J near rank deficient, or input the kernel does not take).
PATH_REFERENCE = 4


@dataclass(frozen=True)
class Layout:
    """Offsets and sizes of the model, state, goal and out buffers for one (n, m, k₀)."""

    n: int
    m: int
    k0: int
    model_size: int
    state_size: int
    goal_size: int
    out_size: int
    slots: dict[int, tuple[int, int]]  # header index -> (offset, size) in its buffer

    @property
    def buffer_size(self) -> int:
        """Size of the step buffer [state | goal | out]."""
        return self.state_size + self.goal_size + self.out_size


def build_layout(n: int, m: int, k0: int) -> Layout:
    """The buffer layout for a chain of n joints with an m-dimensional task (k₀ = n − m)."""
    slots: dict[int, tuple[int, int]] = {}

    def carve(table: list[tuple[int, int]], start: int) -> int:
        offset = start
        for key, size in table:
            slots[key] = (offset, size)
            offset += size
        return offset

    # fmt: off
    model_size = carve(
        [(H_ORIGINS, 16 * n), (H_TOOL, 16), (H_AXES, 3 * n), (H_OFFSETS, n), (H_REVOLUTE, n),
         (H_SPEED, n), (H_LOWER, n), (H_UPPER, n), (H_AXIS_KIND, n), (H_ACCEL, n),
         (H_HOLD, 1), (H_JR_CENTRE, n), (H_JR_HALF, n), (H_ZONE_LO, n), (H_ZONE_HI, n)],
        HEADER_SIZE,
    )
    state_size = carve(
        [(S_THETA, n), (S_B0, k0 * n), (S_C, k0 * n), (S_THETA_ANCHOR, n), (S_P_ANCHOR, k0),
         (S_P, k0), (S_Q, k0), (S_ANCHORS, 1), (S_STEPS, 1), (S_BEST, 1), (S_STALE, 1),
         (S_HAS_KEY, 1), (S_KEY, 17 + k0), (S_RATE, n), (S_POSE_FIRST, 1), (S_ESCAPE, 1)],
        0,
    )
    goal_size = carve([(G_ACTIVE, 1), (G_T, 16), (G_P, k0)], 0)
    work = 6 * n + 3 * n * m + 6 * m + 2 * m * m + 4 * n + 32 + k0 * k0 + k0 * n
    out_size = carve(
        [(O_FULL, 1), (O_VALUES, n), (O_THETA_DOT, n), (O_CORRECTION, n), (O_FIRST, n),
         (O_NULL_MOTION, n), (O_LIMITED, n), (O_T, 16), (O_J, m * n), (O_V, n * k0),
         (O_B, k0 * n), (O_X, m), (O_Q, m), (O_DP, k0), (O_ALIGNMENT, k0), (O_SV, m),
         (O_PINV, n * m), (O_ROW_BASIS, n * m), (O_EPSILON, 1), (O_RANK, 1), (O_GOAL_TIME, 1),
         (O_SCALE, 1), (O_TRANS_ERR, 1), (O_ROT_ERR, 1), (O_ERR, 1), (O_HORIZON, 1),
         (O_NEAR, 1), (O_MODE, 1), (O_STATUS, 1), (O_FRACTION, 1), (O_DAMPED, 1), (O_PATH, 1),
         (O_LEFT, m * m), (O_SV_VALID, 1), (O_WORK, work), (O_RATE, n), (O_ACCEL_SCALE, 1),
         (O_DT, 1), (O_NULL_FACTOR, 1), (O_NULL_TASK, 1), (O_P_YIELD, 1), (O_YIELD_JOINTS, n),
         (O_POSE_RATE, n), (O_LOWER_STEP, n), (O_UPPER_STEP, n), (O_CHORD, 1),
         (O_CHORD_WORK, 3 * n + 32 + 5 * m + n * m), (O_UNBRAKED, n), (O_BELOW_C, k0 * n),
         (O_BELOW_THETA, n), (O_BELOW_P, k0), (O_TOWARD, k0), (O_BELOW, 1), (O_UNWIND, 1)],
        0,
    )
    # fmt: on
    return Layout(n, m, k0, model_size, state_size, goal_size, out_size, slots)


def write_layout(model: FloatArray, layout: Layout) -> None:
    """Store every slot's offset at its header index of ``model`` (the kernels read them there)."""
    for key, (offset, _) in layout.slots.items():
        model[key] = offset
    model[H_BUF_STATE] = 0
    model[H_BUF_GOAL] = layout.state_size
    model[H_BUF_OUT] = layout.state_size + layout.goal_size
    model[H_BUF_SIZE] = layout.buffer_size


# ============================================================================ small linear algebra
@njit(**_JIT)
def _fk_jacobian(
    model: FloatArray, theta: FloatArray, T: FloatArray, J6: FloatArray, with_jacobian: bool
) -> None:
    """T (16, row-major) = Π L_i M_i(θ_i) · T_tool (Eq. 54); J6 (6·n, row-major 6×n) spatial J.

    Columns Q_i = [w_i; v_i] (Eqs. 51–53): revolute w = R_i a_i, v = d_i × w; prismatic
    w = 0, v = R_i a_i, with (R_i, d_i) the partial product U_i (Eqs. 56–57).
    """
    n = int(model[H_N])
    og = int(model[H_ORIGINS])
    ax = int(model[H_AXES])
    off = int(model[H_OFFSETS])
    rv = int(model[H_REVOLUTE])
    tl = int(model[H_TOOL])
    ak = int(model[H_AXIS_KIND])
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    d0, d1, d2 = 0.0, 0.0, 0.0
    for i in range(n):
        b = og + 16 * i
        # (R, d) ← (R, d) · L_i
        l00, l01, l02, l03 = model[b], model[b + 1], model[b + 2], model[b + 3]
        l10, l11, l12, l13 = model[b + 4], model[b + 5], model[b + 6], model[b + 7]
        l20, l21, l22, l23 = model[b + 8], model[b + 9], model[b + 10], model[b + 11]
        n00 = r00 * l00 + r01 * l10 + r02 * l20
        n01 = r00 * l01 + r01 * l11 + r02 * l21
        n02 = r00 * l02 + r01 * l12 + r02 * l22
        n10 = r10 * l00 + r11 * l10 + r12 * l20
        n11 = r10 * l01 + r11 * l11 + r12 * l21
        n12 = r10 * l02 + r11 * l12 + r12 * l22
        n20 = r20 * l00 + r21 * l10 + r22 * l20
        n21 = r20 * l01 + r21 * l11 + r22 * l21
        n22 = r20 * l02 + r21 * l12 + r22 * l22
        d0, d1, d2 = (
            r00 * l03 + r01 * l13 + r02 * l23 + d0,
            r10 * l03 + r11 * l13 + r12 * l23 + d1,
            r20 * l03 + r21 * l13 + r22 * l23 + d2,
        )
        a0, a1, a2 = model[ax + 3 * i], model[ax + 3 * i + 1], model[ax + 3 * i + 2]
        q = theta[i] + model[off + i]
        kind = model[ak + i]
        # R a (the world axis; M_i leaves a fixed)
        if kind == 2.0:
            w0, w1, w2 = n02, n12, n22
        elif kind == 0.0:
            w0, w1, w2 = n00, n10, n20
        elif kind == 1.0:
            w0, w1, w2 = n01, n11, n21
        else:
            w0 = n00 * a0 + n01 * a1 + n02 * a2
            w1 = n10 * a0 + n11 * a1 + n12 * a2
            w2 = n20 * a0 + n21 * a1 + n22 * a2
        if model[rv + i] != 0.0:
            s = math.sin(q)
            c = math.cos(q)
            if kind == 2.0:
                # R Rot_z(q): columns 0 and 1 turn, column 2 stays.
                r00, r01, r02 = c * n00 + s * n01, c * n01 - s * n00, n02
                r10, r11, r12 = c * n10 + s * n11, c * n11 - s * n10, n12
                r20, r21, r22 = c * n20 + s * n21, c * n21 - s * n20, n22
            elif kind == 0.0:
                r00, r01, r02 = n00, c * n01 + s * n02, c * n02 - s * n01
                r10, r11, r12 = n10, c * n11 + s * n12, c * n12 - s * n11
                r20, r21, r22 = n20, c * n21 + s * n22, c * n22 - s * n21
            elif kind == 1.0:
                r00, r01, r02 = c * n00 - s * n02, n01, c * n02 + s * n00
                r10, r11, r12 = c * n10 - s * n12, n11, c * n12 + s * n10
                r20, r21, r22 = c * n20 - s * n22, n21, c * n22 + s * n20
            else:
                # M = c I + s K + (1 − c) a aᵀ  (Rodrigues, = I + s K + (1 − c) K² for |a| = 1)
                t = 1.0 - c
                m00 = c + t * a0 * a0
                m01 = t * a0 * a1 - s * a2
                m02 = t * a0 * a2 + s * a1
                m10 = t * a1 * a0 + s * a2
                m11 = c + t * a1 * a1
                m12 = t * a1 * a2 - s * a0
                m20 = t * a2 * a0 - s * a1
                m21 = t * a2 * a1 + s * a0
                m22 = c + t * a2 * a2
                r00 = n00 * m00 + n01 * m10 + n02 * m20
                r01 = n00 * m01 + n01 * m11 + n02 * m21
                r02 = n00 * m02 + n01 * m12 + n02 * m22
                r10 = n10 * m00 + n11 * m10 + n12 * m20
                r11 = n10 * m01 + n11 * m11 + n12 * m21
                r12 = n10 * m02 + n11 * m12 + n12 * m22
                r20 = n20 * m00 + n21 * m10 + n22 * m20
                r21 = n20 * m01 + n21 * m11 + n22 * m21
                r22 = n20 * m02 + n21 * m12 + n22 * m22
            if with_jacobian:
                J6[i] = w0
                J6[n + i] = w1
                J6[2 * n + i] = w2
                J6[3 * n + i] = d1 * w2 - d2 * w1
                J6[4 * n + i] = d2 * w0 - d0 * w2
                J6[5 * n + i] = d0 * w1 - d1 * w0
        else:
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
                n00,
                n01,
                n02,
                n10,
                n11,
                n12,
                n20,
                n21,
                n22,
            )
            d0 += q * w0
            d1 += q * w1
            d2 += q * w2
            if with_jacobian:
                J6[i] = 0.0
                J6[n + i] = 0.0
                J6[2 * n + i] = 0.0
                J6[3 * n + i] = w0
                J6[4 * n + i] = w1
                J6[5 * n + i] = w2
    # T = U_n · T_tool
    for rr in range(3):
        if rr == 0:
            u0, u1, u2, ud = r00, r01, r02, d0
        elif rr == 1:
            u0, u1, u2, ud = r10, r11, r12, d1
        else:
            u0, u1, u2, ud = r20, r21, r22, d2
        for cc in range(4):
            T[4 * rr + cc] = (
                u0 * model[tl + cc]
                + u1 * model[tl + 4 + cc]
                + u2 * model[tl + 8 + cc]
                + ud * model[tl + 12 + cc]
            )
    T[12] = 0.0
    T[13] = 0.0
    T[14] = 0.0
    T[15] = 1.0


@njit(**_JIT)
def _task_jacobian(model: FloatArray, J6: FloatArray, T: FloatArray, Jt: FloatArray) -> None:
    """The m×n task Jacobian (row-major) from the spatial J6 (``TaskSpace.jacobian``).

    spatial: J; planar: rows (w_z, v_x, v_y); point: rows of J_v − hat(d) J_w (ḋ = v + w × d).
    """
    n = int(model[H_N])
    kind = int(model[H_KIND])
    if kind == TASK_SPATIAL:
        for k in range(6 * n):
            Jt[k] = J6[k]
    elif kind == TASK_PLANAR:
        for r in range(3):
            for j in range(n):
                Jt[r * n + j] = J6[(2 + r) * n + j]
    else:
        dx, dy, dz = T[3], T[7], T[11]
        for r in range(int(model[H_NCOMP])):
            c = int(model[H_COMP0 + r])
            for j in range(n):
                wx, wy, wz = J6[j], J6[n + j], J6[2 * n + j]
                if c == 0:
                    val = J6[3 * n + j] - (dy * wz - dz * wy)
                elif c == 1:
                    val = J6[4 * n + j] - (dz * wx - dx * wz)
                else:
                    val = J6[5 * n + j] - (dx * wy - dy * wx)
                Jt[r * n + j] = val


@njit(**_JIT)
def _householder_qr(A: FloatArray, n: int, m: int, tau: FloatArray) -> int:
    """In place: A (n×m, row-major) = Q R with R in the upper triangle and the reflectors
    H_j = I − τ_j v_j v_jᵀ (v_j = [0…0, 1, A[j+1:, j]]) below it.  Returns how many H_j ≠ I
    (each has determinant −1)."""
    reflections = 0
    for j in range(m):
        sub = 0.0
        for i in range(j + 1, n):
            sub += A[i * m + j] * A[i * m + j]
        alpha = A[j * m + j]
        if sub == 0.0:
            tau[j] = 0.0
            continue
        norm = math.sqrt(alpha * alpha + sub)
        beta = -norm if alpha >= 0.0 else norm
        scale = 1.0 / (alpha - beta)
        for i in range(j + 1, n):
            A[i * m + j] *= scale
        t = (beta - alpha) / beta
        tau[j] = t
        A[j * m + j] = beta
        reflections += 1
        for c in range(j + 1, m):
            w = A[j * m + c]
            for i in range(j + 1, n):
                w += A[i * m + j] * A[i * m + c]
            w *= t
            A[j * m + c] -= w
            for i in range(j + 1, n):
                A[i * m + c] -= w * A[i * m + j]
    return reflections


@njit(**_JIT)
def _apply_q(A: FloatArray, n: int, m: int, tau: FloatArray, x: FloatArray) -> None:
    """x ← Q x = H_0 H_1 ⋯ H_{m−1} x (in place, n-vector)."""
    for j in range(m - 1, -1, -1):
        t = tau[j]
        if t == 0.0:
            continue
        w = x[j]
        for i in range(j + 1, n):
            w += A[i * m + j] * x[i]
        w *= t
        x[j] -= w
        for i in range(j + 1, n):
            x[i] -= w * A[i * m + j]


@njit(**_JIT)
def _min_norm_solve(
    A: FloatArray, n: int, m: int, tau: FloatArray, rhs: FloatArray, y: FloatArray, x: FloatArray
) -> None:
    """x = J⁺ rhs = Q₁ R⁻ᵀ rhs for J = Rᵀ Q₁ᵀ of full rank (Eq. 38): Rᵀ y = rhs, x = Q [y; 0]."""
    for i in range(m):
        acc = rhs[i]
        for j in range(i):
            acc -= A[j * m + i] * y[j]
        y[i] = acc / A[i * m + i]
    for i in range(n):
        x[i] = y[i] if i < m else 0.0
    _apply_q(A, n, m, tau, x)


@njit(**_JIT)
def _symmetric_eigenvalues(G: FloatArray, m: int, d: FloatArray, e: FloatArray) -> None:
    """Eigenvalues of the symmetric m×m G (row-major, destroyed) into d, descending.

    Householder tridiagonalisation, then the implicit QL iteration with Wilkinson shifts.
    """
    for k in range(m - 2):
        alpha = 0.0
        for i in range(k + 1, m):
            alpha += G[i * m + k] * G[i * m + k]
        alpha = math.sqrt(alpha)
        if alpha == 0.0:
            continue
        if G[(k + 1) * m + k] > 0.0:
            alpha = -alpha
        # v = x − alpha e₁ stored in column k below the diagonal
        G[(k + 1) * m + k] -= alpha
        vv = 0.0
        for i in range(k + 1, m):
            vv += G[i * m + k] * G[i * m + k]
        if vv == 0.0:
            continue
        beta = 2.0 / vv
        # p = beta A22 v, stored in e (scratch)
        for i in range(k + 1, m):
            acc = 0.0
            for j in range(k + 1, m):
                acc += G[i * m + j] * G[j * m + k]
            e[i] = beta * acc
        kk = 0.0
        for i in range(k + 1, m):
            kk += G[i * m + k] * e[i]
        kk *= 0.5 * beta
        for i in range(k + 1, m):
            e[i] -= kk * G[i * m + k]
        for i in range(k + 1, m):
            for j in range(k + 1, m):
                G[i * m + j] -= G[i * m + k] * e[j] + e[i] * G[j * m + k]
        G[(k + 1) * m + k] = alpha
        G[k * m + k + 1] = alpha
    for i in range(m):
        d[i] = G[i * m + i]
        e[i] = G[(i + 1) * m + i] if i + 1 < m else 0.0
    eps = 2.220446049250313e-16
    for ll in range(m):
        it = 0
        while True:
            mm = ll
            while mm < m - 1:
                dd = abs(d[mm]) + abs(d[mm + 1])
                if abs(e[mm]) <= eps * dd:
                    break
                mm += 1
            if mm == ll or it >= 60:
                break
            it += 1
            g = (d[ll + 1] - d[ll]) / (2.0 * e[ll])
            r = math.sqrt(g * g + 1.0)
            g = d[mm] - d[ll] + e[ll] / (g + (r if g >= 0.0 else -r))
            s = 1.0
            c = 1.0
            p = 0.0
            deflated = False
            i = mm - 1
            while i >= ll:
                f = s * e[i]
                b = c * e[i]
                r = math.sqrt(f * f + g * g)
                e[i + 1] = r
                if r == 0.0:
                    d[i + 1] -= p
                    e[mm] = 0.0
                    deflated = True
                    break
                s = f / r
                c = g / r
                g = d[i + 1] - p
                r = (d[i] - g) * s + 2.0 * c * b
                p = s * r
                d[i + 1] = g + p
                g = c * r - b
                i -= 1
            if deflated:
                continue
            d[ll] -= p
            e[ll] = g
            e[mm] = 0.0
    # insertion sort, descending
    for i in range(1, m):
        v = d[i]
        j = i - 1
        while j >= 0 and d[j] < v:
            d[j + 1] = d[j]
            j -= 1
        d[j + 1] = v


@njit(**_JIT)
def _singular_values(A: FloatArray, m: int, G: FloatArray, sv: FloatArray, e: FloatArray) -> None:
    """σ (descending) of J = Rᵀ Q₁ᵀ: √ of the eigenvalues of RᵀR = J Jᵀ (R in A's upper part)."""
    for i in range(m):
        for j in range(i, m):
            acc = 0.0
            for k in range(i + 1):
                acc += A[k * m + i] * A[k * m + j]
            G[i * m + j] = acc
            G[j * m + i] = acc
    _symmetric_eigenvalues(G, m, sv, e)
    for i in range(m):
        sv[i] = math.sqrt(sv[i]) if sv[i] > 0.0 else 0.0


@njit(**_JIT)
def _conditioning_bound(A: FloatArray, m: int, X: FloatArray) -> float:
    """A lower bound on σ_min / σ_max of J = Rᵀ Q₁ᵀ: 1 / (‖R‖_F ‖R⁻¹‖_F) (0 if R is singular),
    since σ_max ≤ ‖R‖_F and 1 / σ_min = ‖R⁻¹‖₂ ≤ ‖R⁻¹‖_F.  X (m×m) is scratch for R⁻¹."""
    norm_r = 0.0
    norm_x = 0.0
    for j in range(m):
        rjj = A[j * m + j]
        if rjj == 0.0:
            return 0.0
        X[j * m + j] = 1.0 / rjj
        norm_r += rjj * rjj
        norm_x += X[j * m + j] * X[j * m + j]
        for i in range(j - 1, -1, -1):
            acc = 0.0
            for k in range(i + 1, j + 1):
                acc += A[i * m + k] * X[k * m + j]
            x = -acc / A[i * m + i]
            X[i * m + j] = x
            norm_x += x * x
            norm_r += A[i * m + j] * A[i * m + j]
    return 1.0 / math.sqrt(norm_r * norm_x)


@njit(**_JIT)
def _null_basis(
    A: FloatArray, n: int, m: int, tau: FloatArray, reflections: int, V: FloatArray, x: FloatArray
) -> None:
    """V (n×k₀, row-major) = the last k₀ columns of Q (Eqs. 29–30).  For k₀ = 1 oriented as
    the generalized cross product: sign(det R · det Q), det Q = (−1)^reflections."""
    k0 = n - m
    for c in range(k0):
        for i in range(n):
            x[i] = 1.0 if i == m + c else 0.0
        _apply_q(A, n, m, tau, x)
        for i in range(n):
            V[i * k0 + c] = x[i]
    if k0 == 1:
        negative = reflections % 2 == 1
        for j in range(m):
            if A[j * m + j] < 0.0:
                negative = not negative
        if negative:
            for i in range(n):
                V[i] = -V[i]


@njit(**_JIT)
def _log_so3(R: FloatArray, small: float, near_pi: float, h: FloatArray) -> None:
    """h = log R (|h| ≤ π), R a 9-vector (row-major): the branches of ``lie._log_so3``."""
    s0 = 0.5 * (R[7] - R[5])
    s1 = 0.5 * (R[2] - R[6])
    s2 = 0.5 * (R[3] - R[1])
    sin_th = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    cos_th = 0.5 * (R[0] + R[4] + R[8] - 1.0)
    th = math.atan2(sin_th, cos_th)
    if th < small:
        f = 1.0 + th * th / 6.0 + 7.0 * th**4 / 360.0
        h[0], h[1], h[2] = s0 * f, s1 * f, s2 * f
        return
    if th < math.pi - near_pi:
        f = th / sin_th
        h[0], h[1], h[2] = s0 * f, s1 * f, s2 * f
        return
    # Near π: R + Rᵀ = 2 cos θ I + 2 (1 − cos θ) a aᵀ.
    inv = 1.0 / (1.0 - cos_th)
    best = 0
    best_val = -math.inf
    for i in range(3):
        mii = (R[4 * i] - cos_th) * inv
        if mii > best_val:
            best_val = mii
            best = i
    root = math.sqrt(max(best_val, 1e-300))
    a = np.empty(3)
    for r in range(3):
        sym = 0.5 * (R[3 * r + best] + R[3 * best + r])
        if r == best:
            sym -= cos_th
        a[r] = sym * inv / root
    dot = a[0] * s0 + a[1] * s1 + a[2] * s2
    flip = dot < 0.0
    if dot == 0.0:
        big = 0
        for r in range(1, 3):
            if abs(a[r]) > abs(a[big]):
                big = r
        flip = a[big] < 0.0
    sign = -1.0 if flip else 1.0
    h[0], h[1], h[2] = sign * a[0] * th, sign * a[1] * th, sign * a[2] * th


@njit(**_JIT)
def _task_error(
    model: FloatArray, T_goal: FloatArray, T: FloatArray, R9: FloatArray, Q: FloatArray
) -> None:
    """The task correction (``TaskSpace.error``): Q = vee(log(T^G T⁻¹)) (Eqs. 60–64) for a
    spatial task, its rows (w_z, v_x, v_y) for a planar one, d^G − d on a point task's rows."""
    kind = int(model[H_KIND])
    if kind == TASK_POINT:
        for r in range(int(model[H_NCOMP])):
            c = int(model[H_COMP0 + r])
            Q[r] = T_goal[4 * c + 3] - T[4 * c + 3]
        return
    # T^C = T^G T⁻¹: R^C = R^G Rᵀ, d^C = d^G − R^C d
    for i in range(3):
        for j in range(3):
            R9[3 * i + j] = (
                T_goal[4 * i] * T[4 * j]
                + T_goal[4 * i + 1] * T[4 * j + 1]
                + T_goal[4 * i + 2] * T[4 * j + 2]
            )
    dc0 = T_goal[3] - (R9[0] * T[3] + R9[1] * T[7] + R9[2] * T[11])
    dc1 = T_goal[7] - (R9[3] * T[3] + R9[4] * T[7] + R9[5] * T[11])
    dc2 = T_goal[11] - (R9[6] * T[3] + R9[7] * T[7] + R9[8] * T[11])
    w = R9[9:12]
    _log_so3(R9, model[H_SMALL_ANGLE], model[H_NEAR_PI], w)
    th = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    # V⁻¹ = I − W/2 + e W², e = (1 − (θ/2) cot(θ/2)) / θ²  (lie._log_se3)
    if th < model[H_SMALL_ANGLE]:
        ee = 1.0 / 12.0 + th * th / 720.0
    else:
        half = 0.5 * th
        ee = (1.0 - half * math.cos(half) / math.sin(half)) / (th * th)
    c0 = w[1] * dc2 - w[2] * dc1
    c1 = w[2] * dc0 - w[0] * dc2
    c2 = w[0] * dc1 - w[1] * dc0
    cc0 = w[1] * c2 - w[2] * c1
    cc1 = w[2] * c0 - w[0] * c2
    cc2 = w[0] * c1 - w[1] * c0
    v0 = dc0 - 0.5 * c0 + ee * cc0
    v1 = dc1 - 0.5 * c1 + ee * cc1
    v2 = dc2 - 0.5 * c2 + ee * cc2
    if kind == TASK_SPATIAL:
        Q[0], Q[1], Q[2], Q[3], Q[4], Q[5] = w[0], w[1], w[2], v0, v1, v2
    else:
        Q[0], Q[1], Q[2] = w[2], v0, v1


@njit(**_JIT)
def _task_coordinates(model: FloatArray, T: FloatArray, R9: FloatArray, x: FloatArray) -> None:
    """x of the pose T (``TaskSpace.coordinates``): [h; d] (Eq. 40), (φ_z, d_x, d_y) or d[comps]."""
    kind = int(model[H_KIND])
    if kind == TASK_POINT:
        for r in range(int(model[H_NCOMP])):
            x[r] = T[4 * int(model[H_COMP0 + r]) + 3]
        return
    for i in range(3):
        for j in range(3):
            R9[3 * i + j] = T[4 * i + j]
    h = R9[9:12]
    _log_so3(R9, model[H_SMALL_ANGLE], model[H_NEAR_PI], h)
    if kind == TASK_SPATIAL:
        x[0], x[1], x[2], x[3], x[4], x[5] = h[0], h[1], h[2], T[3], T[7], T[11]
    else:
        x[0], x[1], x[2] = h[2], T[3], T[7]


@njit(**_JIT)
def _align(V: FloatArray, C: FloatArray, n: int, k0: int, B: FloatArray, eig: FloatArray) -> None:
    """B (k₀×n) = the null rows aligned to C and the ascending eigenvalues of ½(C Bᵀ + B Cᵀ)
    (``coordinates.align_null_basis`` at full rank: k = k₀).  k₀ = 1: the sign with C·B ≥ 0;
    k₀ ≥ 2: orthogonal Procrustes, Vᵀ Cᵀ = P Σ Wᵀ, B = (V P Wᵀ)ᵀ."""
    if k0 == 0:
        return
    if k0 == 1:
        dot = 0.0
        for i in range(n):
            dot += V[i] * C[i]
        sign = 1.0 if dot >= 0.0 else -1.0
        for i in range(n):
            B[i] = sign * V[i]
        eig[0] = abs(dot)
        return
    M = np.zeros((k0, k0))
    for a in range(k0):
        for b in range(k0):
            acc = 0.0
            for i in range(n):
                acc += V[i * k0 + a] * C[b * n + i]
            M[a, b] = acc
    P, sigma, Wt = np.linalg.svd(M)
    R = P @ Wt
    for b in range(k0):
        for i in range(n):
            acc = 0.0
            for a in range(k0):
                acc += V[i * k0 + a] * R[a, b]
            B[b * n + i] = acc
    for a in range(k0):
        eig[a] = sigma[k0 - 1 - a]


@njit(**_JIT)
def _turned_back(B_prev: FloatArray, B: FloatArray, n: int, k0: int) -> bool:
    """½(B_prev Bᵀ + B B_prevᵀ) is not positive definite (``coordinates._turned_back``):
    for k₀ = 1, B_prev·B ≤ 0."""
    if k0 == 1:
        dot = 0.0
        for i in range(n):
            dot += B_prev[i] * B[i]
        return dot <= 0.0
    S = np.empty(k0 * k0)
    for a in range(k0):
        for b in range(k0):
            acc_ab = 0.0
            acc_ba = 0.0
            for i in range(n):
                acc_ab += B_prev[a * n + i] * B[b * n + i]
                acc_ba += B_prev[b * n + i] * B[a * n + i]
            S[a * k0 + b] = 0.5 * (acc_ab + acc_ba)
    lam = np.empty(k0)
    sub = np.empty(k0)
    _symmetric_eigenvalues(S, k0, lam, sub)
    return bool(lam[k0 - 1] <= 0.0)


#: [rad] and [-]: the kernel runs a step with an anchor below the active one only where the
#: unwind test of ``coordinates._unwound`` fails by more than this margin (the crease value, the
#: side of p − p* and the two cosines are the reference's to O(ε_mach κ(J)), far below it), so
#: its decision can never differ from the reference's: near a tie the reference steps.
_UNWIND_MARGIN = 1e-9


@njit(**_JIT)
def _unwind_due(
    model: FloatArray,
    state: FloatArray,
    theta: FloatArray,
    V: FloatArray,
    cos_mu: float,
    out: FloatArray,
) -> bool:
    """The first unwind of ``coordinates._unwound`` at θ may happen (k₀ = 1; True for k₀ ≠ 1):
    with the step C_a (θ − θ*_a) on the active anchor and the anchor a − 1 below it (O_BELOW_*),

        s_a d_a(θ) = toward · (p*_a + C_a (θ − θ*_a) − (p*_{a−1} + C_{a−1} (θ − θ*_{a−1}))) < 0

    (θ behind the crease), or toward · C_a (θ − θ*_a) < 0 and |V·C_{a−1}| ≥ |V·C_a| = cos μ
    (the crease missed: ``_missed_crease``), and the unwind does not wait (B aligned to
    C_{a−1} would not turn back from the previous step's B).  Each inequality is taken with
    the margin ``_UNWIND_MARGIN`` toward "may unwind": a step the kernel runs is one on which
    the reference does not unwind; the unwind itself is the reference's."""
    k0 = int(model[H_K0])
    if k0 != 1:
        return True
    n = int(model[H_N])
    sc = int(model[S_C])
    sta = int(model[S_THETA_ANCHOR])
    obc = int(model[O_BELOW_C])
    obt = int(model[O_BELOW_THETA])
    step = 0.0
    below = 0.0
    cos_below = 0.0
    for i in range(n):
        step += state[sc + i] * (theta[i] - state[sta + i])
        below += out[obc + i] * (theta[i] - out[obt + i])
        cos_below += V[i] * out[obc + i]
    toward = out[int(model[O_TOWARD])]
    p_below = out[int(model[O_BELOW_P])] + below
    crease = toward * (state[int(model[S_P_ANCHOR])] + step - p_below)
    if crease >= _UNWIND_MARGIN and not (
        toward * step < _UNWIND_MARGIN and abs(cos_below) >= cos_mu - _UNWIND_MARGIN
    ):
        return False
    # The test may hold.  The unwind waits where B aligned to C_{a−1}, sign(V·C_{a−1}) V,
    # would turn back from the previous step's B (B_prev · B ≤ 0, ``_turned_back``): then
    # nothing happens to the chain either.  Taken only where both signs are clear of 0.
    if abs(cos_below) <= _UNWIND_MARGIN:
        return True
    sb = int(model[S_B0])
    turn = 0.0
    for i in range(n):
        turn += state[sb + i] * V[i]
    if cos_below < 0.0:
        turn = -turn
    return not turn < -_UNWIND_MARGIN


@njit(**_JIT)
def _damped_solve(
    model: FloatArray,
    U: FloatArray,
    S: FloatArray,
    Vt: FloatArray,
    m: int,
    n: int,
    rhs: FloatArray,
    y: FloatArray,
    x: FloatArray,
) -> int:
    """x = E rhs with E = Σ_i g(σ_i) v_i u_iᵀ over σ_i > rank_rtol σ_max, g = 1/σ above
    σ₀ = singular_threshold σ_max and σ/σ₀² below (``control.law.resolved_rate_matrix``);
    returns how many directions were damped.  J = U Σ Vᵀ (row-major U m×m, Vᵀ m×n)."""
    s_max = S[0]
    s0 = model[H_SING] * s_max
    damped = 0
    for i in range(m):
        if not S[i] > model[H_RANK_RTOL] * s_max:
            y[i] = 0.0
            continue
        if S[i] < s0:
            g = S[i] / (s0 * s0)
            damped += 1
        else:
            g = 1.0 / S[i]
        acc = 0.0
        for j in range(m):
            acc += U[j * m + i] * rhs[j]
        y[i] = g * acc
    for j in range(n):
        acc = 0.0
        for i in range(m):
            acc += Vt[i * n + j] * y[i]
        x[j] = acc
    return damped


# ============================================================================ the step
@njit(**_JIT)
def _key_matches(
    state: FloatArray, goal: FloatArray, k0: int, sk: int, gt: int, gp: int, phase: float
) -> bool:
    """The goal and phase equal the last step's bit for bit (``control.progress.goal_key``:
    T^G.tobytes() + p^G.tobytes() + the phase)."""
    for i in range(17 + k0):
        a = state[sk + i]
        b = goal[gt + i] if i < 16 else (goal[gp + i - 16] if i < 16 + k0 else phase)
        if a != b or math.copysign(1.0, a) != math.copysign(1.0, b):
            return False
    return True


@njit(**_JIT)
def _merit(
    model: FloatArray, trans_err: float, rot_err: float, dp: FloatArray, k0: int, with_p: bool
) -> float:
    """Φ = (|Δd|/tol_d)² + (|Δφ|/tol_φ)² + |p^G − p|²/tol_p², the p term only when ``with_p``
    and p is controlled (``control.descent.merit``)."""
    a = trans_err / model[H_POS_TOL]
    b = rot_err / model[H_ROT_TOL]
    phi = a * a + b * b
    if with_p and model[H_SMG] > 0.0:
        acc = 0.0
        for i in range(k0):
            acc += dp[i] * dp[i]
        phi += acc / (model[H_P_TOL] * model[H_P_TOL])
    return float(phi)


@njit(**_JIT)
def _descent_fraction(
    model: FloatArray,
    state: FloatArray,
    goal: FloatArray,
    theta: FloatArray,
    out: FloatArray,
    with_p: bool,
) -> float:
    """The largest 2⁻ʲ (j ≤ MAX_HALVINGS) for which θ + 2⁻ʲ θ̇ h keeps Φ ≤ Φ₀ (1 + rtol),
    else 0 (``control.descent.descent_fraction``); p(θ') = p + C (θ' − θ) exactly (Eq. 28);
    ``with_p`` false judges the pose alone (pose first)."""
    n = int(model[H_N])
    m = int(model[H_M])
    k0 = int(model[H_K0])
    o_td = int(model[O_THETA_DOT])
    o_w = int(model[O_WORK])
    horizon = out[int(model[O_HORIZON])]
    Q = out[int(model[O_Q]) : int(model[O_Q]) + m]
    dp = out[int(model[O_DP]) : int(model[O_DP]) + k0]
    T = out[int(model[O_T]) : int(model[O_T]) + 16]
    T_goal = goal[int(model[G_T]) : int(model[G_T]) + 16]
    p_goal = goal[int(model[G_P]) : int(model[G_P]) + k0]
    p = state[int(model[S_P]) : int(model[S_P]) + k0]
    sc = int(model[S_C])
    trial = out[o_w : o_w + n]
    T1 = out[o_w + n : o_w + n + 16]
    R9 = out[o_w + n + 16 : o_w + n + 32]
    Q1 = out[o_w + n + 32 : o_w + n + 32 + m]
    dp1 = out[o_w + n + 32 + m : o_w + n + 32 + m + k0]
    trans0, rot0 = _pose_errors(model, T_goal, T, Q)
    # control.descent.DESCENT_RTOL (tests/test_stage_pairs.py)
    bound = _merit(model, trans0, rot0, dp, k0, with_p) * (1.0 + 1e-9)
    fraction = 1.0
    for _ in range(int(model[H_HALVINGS]) + 1):
        for i in range(n):
            trial[i] = theta[i] + fraction * (out[o_td + i] * horizon)
        _fk_jacobian(model, trial, T1, R9, False)
        _task_error(model, T_goal, T1, R9, Q1)
        for a in range(k0):
            acc = 0.0
            for i in range(n):
                acc += state[sc + a * n + i] * (trial[i] - theta[i])
            dp1[a] = p_goal[a] - (p[a] + acc)
        trans1, rot1 = _pose_errors(model, T_goal, T1, Q1)
        if _merit(model, trans1, rot1, dp1, k0, with_p) <= bound:
            return fraction
        fraction *= 0.5
    return 0.0


@njit(**_JIT)
def _status(model: FloatArray, state: FloatArray, out: FloatArray) -> int:
    """The status rule (``control.finish.step_status``): reached when the goal error is
    ≤ 1, unreachable after ``stall_steps`` steps without progress, else joint_limit where a
    joint was stopped at a limit, singular where E was damped, else moving."""
    n = int(model[H_N])
    err = out[int(model[O_ERR])]
    stale = state[int(model[S_STALE])]
    limited = False
    for i in range(n):
        if out[int(model[O_LIMITED]) + i] != 0.0:
            limited = True
    if err <= 1.0:
        return STATUS_REACHED
    if stale >= model[H_STALL]:
        # Pose first (control.progress.yield_status): the pose reached, p stalled.
        pose_err = max(
            out[int(model[O_TRANS_ERR])] / model[H_POS_TOL],
            out[int(model[O_ROT_ERR])] / model[H_ROT_TOL],
        )
        return STATUS_P_YIELDED if pose_err <= 1.0 else STATUS_UNREACHABLE
    if limited:
        return STATUS_JOINT_LIMIT
    if out[int(model[O_DAMPED])] != 0.0:
        return STATUS_SINGULAR
    return STATUS_MOVING


@njit(**_JIT)
def _command(
    model: FloatArray, theta: FloatArray, out: FloatArray, status: int, fraction: float
) -> None:
    """The command (``control.finish.joint_command``): stop once unreachable; else θ̇ (already
    scaled by the descent fraction and the acceleration stage) sent as θ + θ̇ h (position mode)
    or θ̇ (velocity mode); the descent fraction is reported."""
    n = int(model[H_N])
    o_td = int(model[O_THETA_DOT])
    o_val = int(model[O_VALUES])
    if status == STATUS_UNREACHABLE:
        # Given up: hold where the arm came to rather than hunt around the closest point.
        out[int(model[O_FRACTION])] = 0.0
        out[int(model[O_MODE])] = MODE_STOP
        for i in range(n):
            out[o_td + i] = 0.0
            out[o_val + i] = 0.0
        return
    out[int(model[O_FRACTION])] = fraction
    near = out[int(model[O_NEAR])] != 0.0
    horizon = out[int(model[O_HORIZON])]
    lo = int(model[H_LOWER])
    up = int(model[H_UPPER])
    for i in range(n):
        td = out[o_td + i]
        if near:
            # θ + θ̇·h can round one ulp past a limit a locked joint was stopped at.
            out[o_val + i] = min(max(theta[i] + td * horizon, model[lo + i]), model[up + i])
        else:
            out[o_val + i] = td


#: Literal copy of ``control.finish.CHORD_SHARE`` (tests/test_fast_chord.py holds it there).
_CHORD_SHARE = 0.1


@njit(**_JIT)
def _second_order_error(
    model: FloatArray,
    T_goal: FloatArray,
    theta: FloatArray,
    step: FloatArray,
    out: FloatArray,
    work: FloatArray,
    r: FloatArray,
) -> None:
    """r = Q(θ + Δθ) − (Q − J Δθ) (``finish.second_order_error``); T(θ + Δθ) (Eq. 54) left in
    work[n : n + 16] (the hand point d at its entries 3, 7, 11)."""
    n = int(model[H_N])
    m = int(model[H_M])
    trial = work[0:n]
    T1 = work[n : n + 16]
    R9 = work[n + 16 : n + 32]
    Q1 = work[n + 32 : n + 32 + m]
    for i in range(n):
        trial[i] = theta[i] + step[i]
    _fk_jacobian(model, trial, T1, R9, False)
    _task_error(model, T_goal, T1, R9, Q1)
    o_q = int(model[O_Q])
    o_j = int(model[O_J])
    for a in range(m):
        acc = 0.0
        for i in range(n):
            acc += out[o_j + a * n + i] * step[i]
        r[a] = Q1[a] - (out[o_q + a] - acc)


@njit(**_JIT)
def _hand_error_sizes(
    model: FloatArray, r: FloatArray, d0: float, d1: float, d2: float
) -> tuple[float, float]:
    """(translation [m], rotation [rad]) of a small task-space error r at the hand point d
    (``finish.hand_error_sizes``): a spatial or planar r is a twist [w; v], the hand moves by
    v + w × d; a point task's r is the hand's translation."""
    kind = int(model[H_KIND])
    if kind == TASK_POINT:
        acc = 0.0
        for a in range(int(model[H_M])):
            acc += r[a] * r[a]
        return math.sqrt(acc), 0.0
    if kind == TASK_PLANAR:
        w = r[0]
        return math.hypot(r[1] - w * d1, r[2] + w * d0), abs(w)
    t0 = r[3] + (r[1] * d2 - r[2] * d1)
    t1 = r[4] + (r[2] * d0 - r[0] * d2)
    t2 = r[5] + (r[0] * d1 - r[1] * d0)
    return (
        math.sqrt(t0 * t0 + t1 * t1 + t2 * t2),
        math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]),
    )


@njit(**_JIT)
def _position_target(
    model: FloatArray, goal: FloatArray, theta: FloatArray, out: FloatArray
) -> None:
    """The chord rule on a position command (``finish.position_target`` and the end of
    ``finish.joint_command``); s into O_CHORD (1: the command of :func:`_command` stands).

    With r the second-order error of Δθ = θ̇ h (Sec. 3: the servo moves straight in joint
    space), s = min √(4 τ / |r|) over the parts (translation, rotation) with |r| > 4 τ,
    τ = tolerance + CHORD_SHARE × the part's motion |J Δθ|; where s < 1, Δθ' = s Δθ + E r_s
    (Eqs. 17, 25, 38; E = J⁺ by a QR of Jᵀ, or damped from LAPACK's SVD as in the step's
    damped band: ``_damped_solve``), scaled by one factor to the speed limits × h, the target
    θ + Δθ' clipped to the position limits and θ̇ = (target − θ) / h.
    """
    o_ch = int(model[O_CHORD])
    out[o_ch] = 1.0
    if out[int(model[O_MODE])] != MODE_POSITION:
        return
    n = int(model[H_N])
    m = int(model[H_M])
    o_td = int(model[O_THETA_DOT])
    o_j = int(model[O_J])
    horizon = out[int(model[O_HORIZON])]
    gt = int(model[G_T])
    T_goal = goal[gt : gt + 16]
    w0 = int(model[O_CHORD_WORK])
    work = out[w0 : w0 + 2 * n + 32 + m]  # trial θ, T, R9, Q(θ + Δθ); then the step Δθ
    step = work[n + 32 + m : 2 * n + 32 + m]
    w = w0 + 2 * n + 32 + m
    r = out[w : w + m]
    moved = out[w + m : w + 2 * m]
    A = out[w + 2 * m : w + 2 * m + n * m]
    w += 2 * m + n * m
    tau = out[w : w + m]
    y = out[w + m : w + 2 * m]
    x = out[w + 2 * m : w + 2 * m + n]
    for i in range(n):
        step[i] = out[o_td + i] * horizon
    _second_order_error(model, T_goal, theta, step, out, work, r)
    d0, d1, d2 = work[n + 3], work[n + 7], work[n + 11]
    translation, rotation = _hand_error_sizes(model, r, d0, d1, d2)
    for a in range(m):
        acc = 0.0
        for i in range(n):
            acc += out[o_j + a * n + i] * step[i]
        moved[a] = acc
    moved_t, moved_r = _hand_error_sizes(model, moved, d0, d1, d2)
    s = 1.0
    tol = model[H_POS_TOL] + _CHORD_SHARE * moved_t
    if translation > 4.0 * tol:
        s = min(s, math.sqrt(4.0 * tol / translation))
    tol = model[H_ROT_TOL] + _CHORD_SHARE * moved_r
    if rotation > 4.0 * tol:
        s = min(s, math.sqrt(4.0 * tol / rotation))
    if s == 1.0:
        return
    for i in range(n):
        step[i] = s * step[i]
    _second_order_error(model, T_goal, theta, step, out, work, r)
    Jt = out[o_j : o_j + m * n]
    if int(out[int(model[O_PATH])]) & PATH_SVD:
        # The damped band: E of the step's own SVD of J (the same LAPACK call on the same J).
        U, S, Vt = np.linalg.svd(Jt.reshape((m, n)), full_matrices=False)
        _damped_solve(model, U.ravel(), S, Vt.ravel(), m, n, r, y, x)
    else:
        for i in range(n):
            for a in range(m):
                A[i * m + a] = Jt[a * n + i]
        _householder_qr(A, n, m, tau)
        _min_norm_solve(A, n, m, tau, r, y, x)
    ss = int(model[H_SPEED])
    over = 0.0
    for i in range(n):
        step[i] += x[i]
        over = max(over, abs(step[i]) / (model[ss + i] * horizon))
    lo = int(model[H_LOWER])
    up = int(model[H_UPPER])
    o_val = int(model[O_VALUES])
    for i in range(n):
        if over > 1.0:
            step[i] = step[i] / over
        target = min(max(theta[i] + step[i], model[lo + i]), model[up + i])
        out[o_val + i] = target
        out[o_td + i] = (target - theta[i]) / horizon
    out[o_ch] = s


@njit(**_JIT)
def _needs_priority(
    model: FloatArray, state: FloatArray, theta: FloatArray, out: FloatArray, fraction: float
) -> bool:
    """``control.priority.needs_priority`` on the kernel's step: a joint stopped at a limit,
    far from the pose (> FAR_POSE = 100 tolerances) a joint driven further into its limit
    zone (LIMIT_ZONE = 0.1 of its half-range), the line search cut the step, or no progress
    for stall_steps // STALL_SHARE (3) steps (tests/test_stage_pairs.py holds the constants
    to the reference's)."""
    n = int(model[H_N])
    o_lim = int(model[O_LIMITED])
    for i in range(n):
        if out[o_lim + i] != 0.0:
            return True
    pose_err = max(
        out[int(model[O_TRANS_ERR])] / model[H_POS_TOL],
        out[int(model[O_ROT_ERR])] / model[H_ROT_TOL],
    )
    if pose_err > 100.0:
        o_td = int(model[O_THETA_DOT])
        lo = int(model[H_LOWER])
        up = int(model[H_UPPER])
        for i in range(n):
            a = model[lo + i]
            b = model[up + i]
            if not (math.isfinite(a) and math.isfinite(b)):
                continue
            z = (theta[i] - 0.5 * (a + b)) / (0.5 * (b - a))
            if abs(z) > 1.0 - 0.1 and out[o_td + i] * z > 0.0:
                return True
    share = max(1.0, float(int(model[H_STALL]) // 3))
    return fraction < 1.0 or state[int(model[S_STALE])] >= share


# ============================================================================ priority
# The pose-first stage (``control.priority`` and ``Controller._pose_first``), one helper per
# reference function, in the same order.  Literal copies of control.priority's and
# control.bounded_ls's constants (tests/test_stage_pairs.py holds them to the reference's).
_REGULARISATION = 1e-10
_SHORTFALL = 0.05
_NULL_GAIN = 1.0
_FAR_POSE = 100.0
_LIMIT_ZONE = 0.1
_BOX_TOLERANCE = 1e-6
_STALL_SHARE = 3
_MULTIPLIER_RTOL = 1e-12
_MAX_ITERATIONS_PER_ROW = 4
_ZERO_ROW_RTOL = 1e-12
_STEP_RTOL = 1e-9
# control.descent.POSE_BALL and control.recovery.STUCK_SHARE (the same test).
_POSE_BALL = 0.5
_STUCK_SHARE = 2
# The hand-over of _free_columns_ill_conditioned (the kernel's own: no reference constant).
_FREE_RATIO = 1e-2
#: O_NULL_TASK: no priority stage in this step; the stage ran with "" (no null space), "p",
#: "joint_range" (the kernel hands "manipulability" steps to the reference).
NULL_NONE, NULL_EMPTY, NULL_P, NULL_JOINT_RANGE = -1, 0, 1, 2
#: O_P_YIELD: p keeps the null space; yields to the joint range (joints at or near their
#: limits, O_YIELD_JOINTS); the limits hold p back (the bound joints, O_YIELD_JOINTS).
YIELD_NONE, YIELD_JOINT_RANGE, YIELD_LIMITS = 0, 1, 2


@njit(**_JIT)
def _bl_null_basis(G: FloatArray, rows: FloatArray, w: int, k: int, box: bool) -> FloatArray:
    """``bounded_ls._null_basis`` of the rows ``rows[:w]`` of G."""
    if box:
        Z = np.zeros((k, k - w))
        col = 0
        for i in range(k):
            held = False
            for a in range(w):
                if int(rows[a]) == i:
                    held = True
            if not held:
                Z[i, col] = 1.0
                col += 1
        return Z
    if w == 0:
        return np.eye(k)
    Gw = np.empty((w, k))
    for a in range(w):
        Gw[a, :] = G[int(rows[a]), :]
    _, _, Vt = np.linalg.svd(Gw, full_matrices=True)
    return np.ascontiguousarray(Vt[w:].T)


@njit(**_JIT)
def _bounded_lsq(
    M: FloatArray,
    d: FloatArray,
    G: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    start: FloatArray,
) -> tuple[FloatArray, bool]:
    """``control.bounded_ls.bounded_lsq`` line for line: (z*, True), or (start, False) where the
    reference raises (an infeasible start, no end)."""
    k = M.shape[1]
    c = G.shape[0]
    z = start.copy()
    Gz = G @ z
    for i in range(c):
        slack = 1e-9 * (1.0 + abs(Gz[i]))
        if Gz[i] < lower[i] - slack or Gz[i] > upper[i] + slack:
            return z, False
    box = c == k
    if box:
        for i in range(c):
            for j in range(k):
                if G[i, j] != (1.0 if i == j else 0.0):
                    box = False
    row_norms = np.sqrt(np.sum(G * G, axis=1))
    largest = 0.0
    for i in range(c):
        largest = max(largest, row_norms[i])
    rows = np.empty(c + 1)
    sides = np.empty(c + 1)
    w = 0
    scale_m = math.sqrt(np.sum(M * M))
    norm_d = math.sqrt(np.sum(d * d))
    limit = _MAX_ITERATIONS_PER_ROW * (c + k) + 10
    left = -1  # the row that has just left the working set, and the bound it left: these do
    left_side = 0  # not block the next step (bounded_ls, "The row that has just left")
    for _ in range(limit):
        Z = _bl_null_basis(G, rows, w, k, box)
        if Z.shape[1] > 0:
            y = np.linalg.lstsq(np.ascontiguousarray(M @ Z), d - M @ z, rcond=-1.0)[0]
            p = Z @ y
        else:
            p = np.zeros(k)
        alpha = 1.0
        block = -1
        block_side = 0
        Gp = G @ p
        norm_p = math.sqrt(np.sum(p * p))
        for i in range(c):
            small = _STEP_RTOL * row_norms[i] * norm_p
            held = not row_norms[i] > _ZERO_ROW_RTOL * largest
            for a in range(w):
                if int(rows[a]) == i:
                    held = True
            if held:
                continue
            if Gp[i] < -small and math.isfinite(lower[i]):
                ratio = (lower[i] - Gz[i]) / Gp[i]
                side = -1
            elif Gp[i] > small and math.isfinite(upper[i]):
                ratio = (upper[i] - Gz[i]) / Gp[i]
                side = 1
            else:
                continue
            if i == left and side == left_side:
                continue
            ratio = max(ratio, 0.0)
            if ratio < alpha:
                alpha, block, block_side = ratio, i, side
        z = z + alpha * p
        Gz = G @ z
        left = -1
        left_side = 0
        if block >= 0:
            rows[w] = block
            sides[w] = block_side
            w += 1
            continue
        if w == 0:
            return z, True
        grad = M.T @ (M @ z - d)
        Gw = np.empty((k, w))
        for a in range(w):
            Gw[:, a] = G[int(rows[a]), :]
        if box:
            lam = np.empty(w)
            for a in range(w):
                lam[a] = grad[int(rows[a])]
        else:
            lam = np.linalg.lstsq(Gw, grad, rcond=-1.0)[0]
        tol = _MULTIPLIER_RTOL * scale_m * (scale_m * math.sqrt(np.sum(z * z)) + norm_d)
        worst = -tol
        leave = -1
        for j in range(w):
            signed = lam[j] if sides[j] < 0 else -lam[j]
            if signed < worst:
                worst, leave = signed, j
        if leave < 0:
            return z, True
        left = int(rows[leave])
        left_side = int(sides[leave])
        for j in range(leave, w - 1):
            rows[j] = rows[j + 1]
            sides[j] = sides[j + 1]
        w -= 1
    return z, False


@njit(**_JIT)
def _pose_level(
    WJ: FloatArray,
    Wv: FloatArray,
    Vr: FloatArray,
    lam2: FloatArray,
    mu: float,
    lo: FloatArray,
    hi: FloatArray,
) -> tuple[FloatArray, bool]:
    """``control.bounded_ls.pose_level``: level 1 on M₁ = [W J; Λ V_rᵀ; √μ I]."""
    m, n = WJ.shape
    r = lam2.size
    M = np.zeros((m + r + n, n))
    M[:m, :] = WJ
    for a in range(r):
        M[m + a, :] = math.sqrt(lam2[a]) * Vr[:, a]
    for i in range(n):
        M[m + r + i, i] = math.sqrt(mu)
    d = np.zeros(m + r + n)
    d[:m] = Wv
    start = np.minimum(np.maximum(0.0, lo), hi)
    z, ok = _bounded_lsq(M, d, np.eye(n), lo, hi, start)
    return np.minimum(np.maximum(z, lo), hi), ok


@njit(**_JIT)
def _null_level(
    M: FloatArray, d: FloatArray, N: FloatArray, rate1: FloatArray, lo: FloatArray, hi: FloatArray
) -> tuple[FloatArray, bool]:
    """``control.bounded_ls.null_level``: θ̇₁ + N z*, lo ≤ θ̇₁ + N z ≤ hi."""
    z, ok = _bounded_lsq(M, d, N, lo - rate1, hi - rate1, np.zeros(N.shape[1]))
    return rate1 + N @ z, ok


@njit(**_JIT)
def _limit_zone(theta: FloatArray, lower: FloatArray, upper: FloatArray) -> FloatArray:
    """``control.priority.limit_zone``: the sign of the limit a joint is within LIMIT_ZONE
    of its half-range from, else 0."""
    n = theta.size
    zone = np.zeros(n)
    for i in range(n):
        if not (math.isfinite(lower[i]) and math.isfinite(upper[i])):
            continue
        z = (theta[i] - 0.5 * (lower[i] + upper[i])) / (0.5 * (upper[i] - lower[i]))
        if abs(z) > 1.0 - _LIMIT_ZONE:
            zone[i] = 1.0 if z > 0.0 else -1.0
    return zone


@njit(**_JIT)
def _may_escape(steps_without_progress: float, stall_steps: float, escape_steps: float) -> bool:
    """``control.priority.may_escape``."""
    share = max(1.0, float(int(stall_steps) // _STALL_SHARE))
    return escape_steps < share and share <= steps_without_progress < 2.0 * share


@njit(**_JIT)
def _rate_box(
    theta: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    speed: FloatArray,
    horizon: float,
    has_box: bool,
    box_lo: FloatArray,
    box_hi: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """``control.priority.rate_box``: the rates within the speed limits that keep θ within
    [lower, upper] over the horizon, intersected with the box where given."""
    n = theta.size
    lo = np.empty(n)
    hi = np.empty(n)
    for i in range(n):
        a = max(-speed[i], (lower[i] - theta[i]) / horizon)
        b = min(speed[i], (upper[i] - theta[i]) / horizon)
        a = min(a, speed[i])
        b = max(b, -speed[i])
        if a > b:
            a = b
        if has_box:
            ba = max(a, box_lo[i])
            bb = min(b, box_hi[i])
            if ba <= bb:
                a, b = ba, bb
        lo[i] = a
        hi[i] = b
    return lo, hi


@njit(**_JIT)
def _pose_weight(
    T: FloatArray, position_tolerance: float, orientation_tolerance: float
) -> FloatArray:
    """``control.priority.pose_weight`` for a spatial task: W = diag((tol_d / tol_φ) I₃, I₃)
    · [[I₃, 0], [−hat(d), I₃]] (T row-major 4×4)."""
    d0, d1, d2 = T[3], T[7], T[11]
    W = np.eye(6)
    W[3, 1], W[3, 2] = d2, -d1
    W[4, 0], W[4, 2] = -d2, d0
    W[5, 0], W[5, 1] = d1, -d0
    ratio = position_tolerance / orientation_tolerance
    for a in range(3):
        for b in range(6):
            W[a, b] *= ratio
    return W


@njit(**_JIT)
def _bound_joints(rate: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """``control.priority._bound_joints`` as a mask (1: at a bound of the box)."""
    n = rate.size
    at = np.zeros(n)
    for i in range(n):
        tol = 1e-9 * max(1.0, abs(hi[i]) + abs(lo[i]))
        if rate[i] >= hi[i] - tol or rate[i] <= lo[i] + tol:
            at[i] = 1.0
    return at


@njit(**_JIT)
def _free_columns_ill_conditioned(
    WJ: FloatArray, rate1: FloatArray, lo: FloatArray, hi: FloatArray
) -> bool:
    """True where level 1 holds joints at a bound and the free joints' columns of W J have
    σ_min < _FREE_RATIO σ_max(W J): θ̇₁ is then fixed in those directions by the tiny
    regularisation μ alone, and the two paths' θ̇₁ (and level 2 over it) agree only to ~1e-9
    — the reference runs the step (a hand-over, no rule of the reference)."""
    m, n = WJ.shape
    held = _bound_joints(rate1, lo, hi)
    count = 0
    for i in range(n):
        if held[i] == 0.0:
            count += 1
    if count == n or count == 0:
        # Nothing held, or every joint held at a bound of the box (a vertex: θ̇₁ is the
        # bounds themselves, μ fixes nothing — common where the acceleration budget a·dt
        # makes the box tiny).
        return False
    WF = np.empty((m, count))
    c = 0
    for i in range(n):
        if held[i] == 0.0:
            WF[:, c] = WJ[:, i]
            c += 1
    _, s_full, _ = np.linalg.svd(np.ascontiguousarray(WJ), full_matrices=False)
    _, s_free, _ = np.linalg.svd(WF, full_matrices=False)
    rank = min(m, count)
    smallest = s_free[rank - 1] if s_free.size >= rank else 0.0
    ill: bool = smallest < _FREE_RATIO * s_full[0]
    return ill


@njit(**_JIT)
def _pose_first_rates(
    model: FloatArray,
    theta: FloatArray,
    J: FloatArray,
    N: FloatArray,
    B: FloatArray,
    task_rate: FloatArray,
    p_rate: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    pose_err: float,
    objective_scale: float,
    escape: bool,
    T: FloatArray,
) -> tuple[FloatArray, int, int, FloatArray, FloatArray, bool, FloatArray]:
    """``control.priority.pose_first_rates``: (θ̇, null-task code, p-yield code, the joints the
    yield names, the bound joints, ok, θ̇₁ level 1's rate — ``PriorityStep.pose_rate``).  ok
    false: the reference runs the step — where the null space would climb the manipulability
    (``_p_lowers`` and that objective are not ported: their central differences of J agree
    between the paths only to ~1e-9) or where the reference raises."""
    m, n = J.shape
    _, s, Vt = np.linalg.svd(J, full_matrices=False)
    r = m
    s_max = s[0] if s[0] > 0.0 else 1.0
    mu = _REGULARISATION * s_max * s_max
    singular_threshold = model[H_SING]
    s0 = singular_threshold * s_max
    Vr = np.ascontiguousarray(Vt[:r].T)
    lam2 = np.maximum(0.0, s0 * s0 - s[:r] ** 2)
    damped = False
    for a in range(r):
        if lam2[a] > 0.0:
            damped = True
    # ---- level 1: the pose
    if int(model[H_KIND]) == TASK_SPATIAL:
        W = _pose_weight(T, model[H_POS_TOL], model[H_ROT_TOL])
        WJ = W @ J
        Wv = W @ task_rate
        _, sw, Vwt = np.linalg.svd(WJ, full_matrices=False)
        Vr = np.ascontiguousarray(Vwt[:r].T)
        lam2 = np.maximum(0.0, (singular_threshold * sw[0]) ** 2 - sw[:r] ** 2)
    else:
        WJ = J.copy()
        Wv = task_rate.copy()
    rate1, ok = _pose_level(WJ, Wv, Vr, lam2, mu, lo, hi)
    none = np.zeros(n)
    if not ok or _free_columns_ill_conditioned(WJ, rate1, lo, hi):
        return rate1, NULL_EMPTY, YIELD_NONE, none, none, False, rate1
    k = N.shape[1]
    if k == 0:
        return rate1, NULL_EMPTY, YIELD_NONE, none, _bound_joints(rate1, lo, hi), True, rate1
    v_norm = math.sqrt(np.sum(task_rate * task_rate))
    res = J @ rate1 - task_rate
    short = math.sqrt(np.sum(res * res)) > _SHORTFALL * v_norm
    held = _bound_joints(rate1, lo, hi)
    any_held = np.sum(held) > 0.0
    zlo = int(model[H_ZONE_LO])
    zhi = int(model[H_ZONE_HI])
    zone = _limit_zone(theta, model[zlo : zlo + n], model[zhi : zhi + n])
    any_near = False
    for i in range(n):
        if zone[i] != 0.0:
            any_near = True
    p_controlled = model[H_SMG] > 0.0
    null_task = NULL_P
    p_yield = YIELD_NONE
    which = none
    far = pose_err > _FAR_POSE
    if damped and (not p_controlled or (pose_err > 1.0 and escape)):
        # The manipulability rules (the objective, or _p_lowers deciding it): the reference.
        return rate1, NULL_EMPTY, YIELD_NONE, none, none, False, rate1
    if not p_controlled:
        null_task = NULL_JOINT_RANGE
    elif far and escape and ((short and any_held) or any_near):
        null_task = NULL_JOINT_RANGE
        p_yield = YIELD_JOINT_RANGE
        if short and any_held:
            which = held
        else:
            which = np.zeros(n)
            for i in range(n):
                if zone[i] != 0.0:
                    which[i] = 1.0
    objective_scale *= min(1.0, max(0.0, pose_err - 1.0) / _FAR_POSE)
    # ---- level 2: the null space, over θ̇ = θ̇₁ + N z
    if null_task == NULL_P:
        k0 = B.shape[0]
        M2 = np.zeros((k0 + k, k))
        M2[:k0, :] = B @ N
        for a in range(k):
            M2[k0 + a, a] = math.sqrt(mu)
        d2 = np.zeros(k0 + k)
        d2[:k0] = p_rate - B @ rate1
    else:
        jc = int(model[H_JR_CENTRE])
        jh = int(model[H_JR_HALF])
        target = np.empty(n)
        for i in range(n):
            half = model[jh + i]
            target[i] = _NULL_GAIN * (-(theta[i] - model[jc + i]) / (half * half))
        M2 = N.copy()
        d2 = objective_scale * target
    rate, ok = _null_level(M2, d2, N, rate1, lo, hi)
    if not ok:
        return rate, NULL_EMPTY, YIELD_NONE, none, none, False, rate1
    over = -math.inf
    for i in range(n):
        over = max(over, max(rate[i] - hi[i], lo[i] - rate[i]))
    if over > _BOX_TOLERANCE:
        return rate, NULL_EMPTY, YIELD_NONE, none, none, False, rate1
    rate = np.minimum(np.maximum(rate, lo), hi)
    bound = _bound_joints(rate, lo, hi)
    if null_task == NULL_P and p_rate.size > 0:
        want = math.sqrt(np.sum(p_rate * p_rate))
        miss = B @ rate - p_rate
        got = math.sqrt(np.sum(miss * miss))
        if want > 0.0 and got > _SHORTFALL * want and np.sum(bound) > 0.0:
            p_yield = YIELD_LIMITS
            which = bound
    return rate, null_task, p_yield, which, bound, True, rate1


@njit(**_JIT)
def _pose_first(
    model: FloatArray, state: FloatArray, theta: FloatArray, out: FloatArray, escape: bool
) -> bool:
    """``Controller._pose_first``: the priority stage's rate into O_THETA_DOT, the joints its
    box holds at a position limit into O_LIMITED, its codes into O_NULL_TASK, O_P_YIELD and
    O_YIELD_JOINTS; false where the reference runs the step."""
    n = int(model[H_N])
    m = int(model[H_M])
    k0 = int(model[H_K0])
    h = out[int(model[O_HORIZON])]
    dt = out[int(model[O_DT])]
    lo_b = model[int(model[H_LOWER]) : int(model[H_LOWER]) + n]
    up_b = model[int(model[H_UPPER]) : int(model[H_UPPER]) + n]
    speed = model[int(model[H_SPEED]) : int(model[H_SPEED]) + n]
    accel = model[int(model[H_ACCEL]) : int(model[H_ACCEL]) + n]
    last = state[int(model[S_RATE]) : int(model[S_RATE]) + n]
    velocity = out[int(model[O_NEAR])] == 0.0
    budget = accel * dt
    lo_s = out[int(model[O_LOWER_STEP]) : int(model[O_LOWER_STEP]) + n]
    up_s = out[int(model[O_UPPER_STEP]) : int(model[O_UPPER_STEP]) + n]
    lo, hi = _rate_box(theta, lo_s, up_s, speed, h, velocity, last - budget, last + budget)
    o_j = int(model[O_J])
    J = out[o_j : o_j + m * n].copy().reshape((m, n))
    o_v = int(model[O_V])
    N = out[o_v : o_v + n * k0].copy().reshape((n, k0))
    o_b = int(model[O_B])
    B = out[o_b : o_b + k0 * n].copy().reshape((k0, n))
    scale = out[int(model[O_SCALE])]
    o_q = int(model[O_Q])
    task_rate = (model[H_GAIN] * out[o_q : o_q + m]) / scale
    o_nm = int(model[O_NULL_MOTION])
    p_rate = (B @ out[o_nm : o_nm + n]) / scale
    pose_err = max(
        out[int(model[O_TRANS_ERR])] / model[H_POS_TOL],
        out[int(model[O_ROT_ERR])] / model[H_ROT_TOL],
    )
    o_t = int(model[O_T])
    rate, null_task, p_yield, which, bound, ok, rate1 = _pose_first_rates(
        model,
        theta,
        J,
        N,
        B,
        task_rate,
        p_rate,
        lo,
        hi,
        pose_err,
        min(1.0, max(dt, model[int(model[H_HOLD])]) / h),
        escape,
        out[o_t : o_t + 16],
    )
    if not ok:
        return False
    o_td = int(model[O_THETA_DOT])
    o_lim = int(model[O_LIMITED])
    o_yj = int(model[O_YIELD_JOINTS])
    o_pr = int(model[O_POSE_RATE])
    for i in range(n):
        out[o_td + i] = rate[i]
        out[o_pr + i] = rate1[i]
        reach = theta[i] + rate[i] * h
        at_limit = reach >= up_b[i] - 1e-9 or reach <= lo_b[i] + 1e-9
        out[o_lim + i] = 1.0 if (bound[i] != 0.0 and at_limit) else 0.0
        out[o_yj + i] = which[i]
    out[int(model[O_NULL_TASK])] = null_task
    out[int(model[O_P_YIELD])] = p_yield
    return True


@njit(**_JIT)
def _may_recover(model: FloatArray, out: FloatArray, stale: float) -> bool:
    """``control.recovery.should_recover`` without the recovery record (the controller hands
    every step with one to the reference): the pose not reached and no progress for
    STUCK_SHARE shares of ``stall_steps``."""
    share = max(1.0, float(int(model[H_STALL]) // _STALL_SHARE))
    pose_err = max(
        out[int(model[O_TRANS_ERR])] / model[H_POS_TOL],
        out[int(model[O_ROT_ERR])] / model[H_ROT_TOL],
    )
    return pose_err > 1.0 and stale >= _STUCK_SHARE * share


@njit(**_JIT)
def _pose_first_fractions(
    model: FloatArray, state: FloatArray, goal: FloatArray, theta: FloatArray, out: FloatArray
) -> tuple[float, float]:
    """``control.descent.pose_first_fractions`` on the pose-first step (θ̇ in O_THETA_DOT,
    θ̇₁ in O_POSE_RATE): g the largest 2⁻ʲ (j ≤ MAX_HALVINGS) for which θ + θ̇₁ h + g (θ̇ − θ̇₁) h
    keeps the pose merit Φ_x ≤ max(Φ_x0, POSE_BALL) (1 + rtol), and f = 1; else g = 0 and f
    the descent fraction of θ̇₁ h alone.  Writes θ̇₁ + g (θ̇ − θ̇₁) into O_THETA_DOT, returns
    (f, g).

    Where g < 1 the command depends on θ̇₁ itself, not only on θ̇: θ̇₁'s part in the null space
    of J is fixed by level 1's tiny regularisation μ alone, so the two paths' θ̇₁ agree only to
    ~1e-9 where J is damped (level 2 absorbs that part: θ̇ agrees to 1e-15).  ``_finish``
    therefore runs only g = 1 steps in the kernel and hands the others to the reference."""
    n = int(model[H_N])
    m = int(model[H_M])
    k0 = int(model[H_K0])
    o_td = int(model[O_THETA_DOT])
    o_pr = int(model[O_POSE_RATE])
    o_w = int(model[O_WORK])
    horizon = out[int(model[O_HORIZON])]
    Q = out[int(model[O_Q]) : int(model[O_Q]) + m]
    dp = out[int(model[O_DP]) : int(model[O_DP]) + k0]
    T = out[int(model[O_T]) : int(model[O_T]) + 16]
    T_goal = goal[int(model[G_T]) : int(model[G_T]) + 16]
    trial = out[o_w : o_w + n]
    T1 = out[o_w + n : o_w + n + 16]
    R9 = out[o_w + n + 16 : o_w + n + 32]
    Q1 = out[o_w + n + 32 : o_w + n + 32 + m]
    trans0, rot0 = _pose_errors(model, T_goal, T, Q)
    # control.descent.DESCENT_RTOL (tests/test_stage_pairs.py)
    bound = max(_merit(model, trans0, rot0, dp, k0, False), _POSE_BALL) * (1.0 + 1e-9)
    pose_step = np.empty(n)
    null_step = np.empty(n)
    null_rate = np.empty(n)
    for i in range(n):
        null_rate[i] = out[o_td + i] - out[o_pr + i]
        pose_step[i] = out[o_pr + i] * horizon
        null_step[i] = null_rate[i] * horizon
    g = 1.0
    for _ in range(int(model[H_HALVINGS]) + 1):
        for i in range(n):
            trial[i] = (theta[i] + pose_step[i]) + g * null_step[i]
        _fk_jacobian(model, trial, T1, R9, False)
        _task_error(model, T_goal, T1, R9, Q1)
        trans1, rot1 = _pose_errors(model, T_goal, T1, Q1)
        if _merit(model, trans1, rot1, dp, k0, False) <= bound:
            for i in range(n):
                out[o_td + i] = out[o_pr + i] + g * null_rate[i]
            return 1.0, g
        g *= 0.5
    for i in range(n):
        out[o_td + i] = out[o_pr + i] + 0.0 * null_rate[i]
    f: float = _descent_fraction(model, state, goal, theta, out, False)
    return f, 0.0


@njit(**_JIT)
def _yield_status(model: FloatArray, out: FloatArray, status: int) -> int:
    """``control.progress.yield_status`` after the priority stage: p_yielded where the hand
    is at its pose but p yields in this step (O_P_YIELD); the stall case is ``_status``'s."""
    pose_err = max(
        out[int(model[O_TRANS_ERR])] / model[H_POS_TOL],
        out[int(model[O_ROT_ERR])] / model[H_ROT_TOL],
    )
    if status != STATUS_REACHED and pose_err <= 1.0 and out[int(model[O_P_YIELD])] != 0.0:
        return STATUS_P_YIELDED
    return status


@njit(**_JIT)
def _finish(
    model: FloatArray, state: FloatArray, goal: FloatArray, theta: FloatArray, out: FloatArray
) -> int:
    """After θ̇ is known: the status (returned), the descent fraction, the priority stage
    where the paper's step stalls (PRIORITY where the reference must run it) and the command."""
    # ---- status: reached, unreachable, joint_limit, singular or moving
    status = int(_status(model, state, out))
    out[int(model[O_STATUS])] = status
    out[int(model[O_NULL_TASK])] = NULL_NONE
    out[int(model[O_P_YIELD])] = YIELD_NONE
    # ---- descent: halve θ̇ until Φ does not rise (skipped once reached or given up)
    fraction = 1.0
    prio = False
    if status != STATUS_REACHED and status != STATUS_UNREACHABLE:
        pose_first = state[int(model[S_POSE_FIRST])] != 0.0
        limited = False
        for i in range(int(model[H_N])):
            if out[int(model[O_LIMITED]) + i] != 0.0:
                limited = True
        # (With a joint locked the priority stage runs and its own line search stands: the
        # paper's step's fraction would be discarded.)
        if not pose_first and not limited and status != STATUS_P_YIELDED:
            fraction = _descent_fraction(model, state, goal, theta, out, True)
        if pose_first or _needs_priority(model, state, theta, out, fraction):
            # ---- priority: the paper's step stalls; the pose first, p yields (priority.py)
            stale = state[int(model[S_STALE])]
            if _may_recover(model, out, stale):
                # ---- recovery (control/recovery.py) could start: the reference runs it
                return PRIORITY
            escape = _may_escape(stale, model[H_STALL], state[int(model[S_ESCAPE])])
            if not _pose_first(model, state, theta, out, escape):
                return PRIORITY
            prio = True
            state[int(model[S_POSE_FIRST])] = 1.0
            if out[int(model[O_NULL_TASK])] == NULL_JOINT_RANGE:
                state[int(model[S_ESCAPE])] += 1.0
            status = _yield_status(model, out, int(_status(model, state, out)))
            out[int(model[O_STATUS])] = status
            fraction, share = _pose_first_fractions(model, state, goal, theta, out)
            if share < 1.0:
                # The null share cut: the command follows θ̇₁, whose null-space part the paths
                # agree on only to ~1e-9 (_pose_first_fractions) — the reference runs the step.
                return PRIORITY
    o_td = int(model[O_THETA_DOT])
    for i in range(int(model[H_N])):
        out[o_td + i] *= fraction
    # ---- acceleration: a velocity command changes by at most a dt per joint
    _acceleration(model, state, theta, out, status, fraction, prio)
    # ---- command: stop, position θ + θ̇ h (the chord rule may cut it) or velocity θ̇
    _command(model, theta, out, status, fraction)
    _position_target(model, goal, theta, out)
    return status


@njit(**_JIT)
def _interval(lo: float, hi: float, c: float, low: float, high: float) -> tuple[float, float]:
    """[low, high] intersected with {β : lo ≤ β c ≤ hi} (``control.limits._interval``)."""
    if c > 0.0:
        return max(low, lo / c), min(high, hi / c)
    if c < 0.0:
        return max(low, hi / c), min(high, lo / c)
    if not (lo <= 0.0 <= hi):
        return math.inf, -math.inf
    return low, high


@njit(**_JIT)
def _acceleration(
    model: FloatArray,
    state: FloatArray,
    theta: FloatArray,
    out: FloatArray,
    status: int,
    fraction: float,
    prio: bool,
) -> None:
    """The acceleration stage (``control.limits.limit_acceleration``) on a velocity command's
    θ̇ in O_THETA_DOT; its factor into O_ACCEL_SCALE, the joints whose rate breaks the
    acceleration limit because no rate within a dt keeps the position bound into O_UNBRAKED,
    and the next step's last rate (θ̇, or the measured rate) into S_RATE.  After the priority
    stage (``prio``) the whole rate scales (no self-motion share: its box already keeps the
    acceleration bound)."""
    n = int(model[H_N])
    o_td = int(model[O_THETA_DOT])
    o_rate = int(model[O_RATE])
    o_lim = int(model[O_LIMITED])
    s_rate = int(model[S_RATE])
    acc = int(model[H_ACCEL])
    ss = int(model[H_SPEED])
    lo = int(model[O_LOWER_STEP])  # the step's (braking) bounds, in out
    up = int(model[O_UPPER_STEP])
    dt = out[int(model[O_DT])]
    horizon = out[int(model[O_HORIZON])]
    velocity = out[int(model[O_NEAR])] == 0.0 and status != STATUS_UNREACHABLE
    out[int(model[O_ACCEL_SCALE])] = 1.0
    o_unbraked = int(model[O_UNBRAKED])
    for i in range(n):
        out[o_unbraked + i] = 0.0
    if not velocity:
        for i in range(n):
            state[s_rate + i] = out[o_rate + i]
        return
    need = 0.0
    for i in range(n):
        need = max(need, abs(out[o_td + i] - state[s_rate + i]) / (model[acc + i] * dt))
    if need > 1.0:
        limited = False
        for i in range(n):
            if out[o_lim + i] != 0.0:
                limited = True
        beta = math.nan
        if not limited and not prio:
            o_first = int(model[O_FIRST])
            o_nm = int(model[O_NULL_MOTION])
            vscale = 1.0
            for i in range(n):
                vscale = max(vscale, abs(out[o_first + i]) / model[ss + i])
            low, high = -math.inf, math.inf
            for i in range(n):
                c = (fraction / vscale) * out[o_nm + i]
                task = out[o_td + i] - c
                budget = model[acc + i] * dt
                centre = state[s_rate + i] - task
                low, high = _interval(centre - budget, centre + budget, c, low, high)
                low, high = _interval(-task - model[ss + i], -task + model[ss + i], c, low, high)
                low, high = _interval(
                    (out[lo + i] - theta[i]) / horizon - task,
                    (out[up + i] - theta[i]) / horizon - task,
                    c,
                    low,
                    high,
                )
            if low <= high:
                beta = min(max(1.0, low), high)
                for i in range(n):
                    c = (fraction / vscale) * out[o_nm + i]
                    out[o_td + i] = out[o_td + i] - c + beta * c
                out[int(model[O_ACCEL_SCALE])] = beta
        if math.isnan(beta):
            alpha = 1.0 / need
            for i in range(n):
                td = out[o_td + i]
                v = state[s_rate + i] + alpha * (td - state[s_rate + i])
                reach = theta[i] + v * horizon
                if not (reach > out[up + i] or reach < out[lo + i]):
                    out[o_td + i] = v
                    continue
                # Past its bound: the rate of [bound] ∩ [last ± a dt] nearest v, or where they
                # miss each other, of [bound] (the position limit wins).
                budget = model[acc + i] * dt
                pos_low = (out[lo + i] - theta[i]) / horizon
                pos_high = (out[up + i] - theta[i]) / horizon
                low = max(pos_low, state[s_rate + i] - budget)
                high = min(pos_high, state[s_rate + i] + budget)
                if not low <= high:
                    low, high = pos_low, pos_high
                    out[o_unbraked + i] = 1.0
                out[o_td + i] = min(max(v, low), high)
            out[int(model[O_ACCEL_SCALE])] = alpha
    for i in range(n):
        state[s_rate + i] = out[o_td + i]


@njit(**_JIT)
def _limits_bind(model: FloatArray, theta: FloatArray, out: FloatArray) -> bool:
    """θ̇ = θ̇_first / max(1, s), s = max_i |θ̇_first,i| / θ̇_max,i (the speed scaling of
    ``control.limits.resolve_with_limits``), into O_THETA_DOT; True when θ + θ̇ h leaves
    [lower, upper] for some joint (Python then runs ``resolve_with_limits`` itself)."""
    n = int(model[H_N])
    o_first = int(model[O_FIRST])
    o_td = int(model[O_THETA_DOT])
    ss = int(model[H_SPEED])
    lo = int(model[O_LOWER_STEP])  # the step's (braking) bounds, in out
    up = int(model[O_UPPER_STEP])
    horizon = out[int(model[O_HORIZON])]
    vscale = 1.0
    for i in range(n):
        vscale = max(vscale, abs(out[o_first + i]) / model[ss + i])
    binds = False
    for i in range(n):
        v = out[o_first + i] / vscale
        out[o_td + i] = v
        reach = theta[i] + v * horizon
        if reach > out[up + i] or reach < out[lo + i]:
            binds = True
    return binds


# control.limits.BRAKING_SLACK (tests/test_stage_pairs.py holds it to the reference's).
_BRAKING_SLACK = 1e-9


@njit(**_JIT)
def _step_bounds(model: FloatArray, state: FloatArray, theta: FloatArray, out: FloatArray) -> None:
    """``control.limits.JointBounds.braking`` (with the last rate S_RATE) into O_LOWER_STEP /
    O_UPPER_STEP for a velocity step (look-ahead O_HORIZON, control period O_DT); the position
    limits for a position step.  Each room is :func:`_braking_room`'s, T = max_j |θ̇_prev,j| /
    a_j (``uniform_stop_time``)."""
    n = int(model[H_N])
    lo = int(model[H_LOWER])
    up = int(model[H_UPPER])
    acc = int(model[H_ACCEL])
    o_lo = int(model[O_LOWER_STEP])
    o_up = int(model[O_UPPER_STEP])
    near = out[int(model[O_NEAR])] != 0.0
    horizon = out[int(model[O_HORIZON])]
    dt = out[int(model[O_DT])]
    s_rate = int(model[S_RATE])
    stop = 0.0
    for j in range(n):
        if math.isfinite(model[acc + j]):
            stop = max(stop, abs(state[s_rate + j]) / model[acc + j])
    for i in range(n):
        lower = model[lo + i]
        upper = model[up + i]
        a = model[acc + i]
        out[o_lo + i] = lower
        out[o_up + i] = upper
        if near:
            continue
        last = state[s_rate + i]
        v_up = _braking_room(max(upper - theta[i], 0.0), a, dt, horizon, stop, last)
        v_down = _braking_room(max(theta[i] - lower, 0.0), a, dt, horizon, stop, -last)
        out[o_up + i] = min(upper, theta[i] + horizon * v_up)
        out[o_lo + i] = max(lower, theta[i] - horizon * v_down)


@njit(**_JIT)
def _braking_room(
    d: float, a: float, dt: float, horizon: float, stop: float, toward: float
) -> float:
    """The rate [rad/s] toward a limit d ≥ 0 away, ``toward`` the last rate in its direction:
    min(v_b(d), max(d / (T/2 + dt), toward − a dt)) of ``JointBounds.braking`` (a less
    ``_BRAKING_SLACK``), v_b
    ``control.limits.braking_speed`` with look-ahead h (d/h without an acceleration limit;
    inf where d is)."""
    if not math.isfinite(d):
        return math.inf
    v = d / horizon
    if math.isfinite(a):
        a_s = a * (1.0 - _BRAKING_SLACK)
        if d > a_s * horizon * (horizon - 0.5 * dt):
            r = 2.0 * a_s * d - a_s * a_s * horizon * (horizon - dt)
            v = max(math.sqrt(max(r, 0.0)) - 0.5 * a_s * dt, 0.0)
    return min(v, max(d / (0.5 * stop + dt), toward - a * (1.0 - _BRAKING_SLACK) * dt))


@njit(**_JIT)
def _pose_errors(
    model: FloatArray, T_goal: FloatArray, T: FloatArray, Q: FloatArray
) -> tuple[float, float]:
    """(translation error [m], rotation angle error [rad]) on the task's components
    (``control.progress.pose_errors``)."""
    m = int(model[H_M])
    if int(model[H_KIND]) == TASK_POINT:
        acc = 0.0
        for i in range(m):
            acc += Q[i] * Q[i]
        return math.sqrt(acc), 0.0
    t0 = T_goal[3] - T[3]
    t1 = T_goal[7] - T[7]
    t2 = T_goal[11] - T[11]
    if int(model[H_KIND]) == TASK_PLANAR:
        return math.sqrt(t0 * t0 + t1 * t1), abs(Q[0])
    rot = math.sqrt(Q[0] * Q[0] + Q[1] * Q[1] + Q[2] * Q[2])
    return math.sqrt(t0 * t0 + t1 * t1 + t2 * t2), rot


@njit(**_JIT)
def _goal_error(
    model: FloatArray, trans_err: float, rot_err: float, dp: FloatArray, k0: int
) -> float:
    """The goal error in units of the tolerances (``control.progress.goal_error``)."""
    p_err = 0.0
    if k0 > 0 and model[H_SMG] > 0.0:
        for a in range(k0):
            p_err = max(p_err, abs(dp[a]))
    return float(
        max(trans_err / model[H_POS_TOL], rot_err / model[H_ROT_TOL], p_err / model[H_P_TOL])
    )


@njit(**_JIT)
def _same_goal(model: FloatArray, state: FloatArray, goal: FloatArray) -> bool:
    """``control.progress.same_goal``: the last step's key names this goal, whatever its
    phase."""
    if state[int(model[S_HAS_KEY])] == 0.0:
        return False
    k0 = int(model[H_K0])
    sk = int(model[S_KEY])
    phase = state[sk + 16 + k0]
    return bool(_key_matches(state, goal, k0, sk, int(model[G_T]), int(model[G_P]), phase))


@njit(**_JIT)
def _progress_error(
    model: FloatArray, err: float, trans_err: float, rot_err: float, pose_first: bool
) -> float:
    """``control.progress.progress_error``: the goal error, or in the pose-first mode while
    the pose is not reached the root of the pose merit."""
    a = trans_err / model[H_POS_TOL]
    b = rot_err / model[H_ROT_TOL]
    if not pose_first or max(a, b) <= 1.0:
        return err
    return math.sqrt(a * a + b * b)


@njit(**_JIT)
def _track_progress(
    model: FloatArray, state: FloatArray, goal: FloatArray, err: float, phase: float
) -> None:
    """The stall rule (``control.progress.track_progress`` with the key of ``goal_key``): the
    best error and the steps without a 1 % improvement toward the same goal and phase (1 in
    the pose-first mode while the pose is not reached, else 0), and the goal's key, into
    ``state``; ``err`` is ``progress_error``'s."""
    k0 = int(model[H_K0])
    gt = int(model[G_T])
    gp = int(model[G_P])
    sk = int(model[S_KEY])
    if state[int(model[S_HAS_KEY])] != 0.0 and _key_matches(state, goal, k0, sk, gt, gp, phase):
        best = state[int(model[S_BEST])]
        stale = state[int(model[S_STALE])]
    else:
        best = math.inf
        stale = 0.0
    if err < 0.99 * best:  # control.progress.PROGRESS_FACTOR (tests/test_stage_pairs.py)
        best = err
        stale = 0.0
    else:
        stale += 1.0
    state[int(model[S_BEST])] = best
    state[int(model[S_STALE])] = stale
    state[int(model[S_HAS_KEY])] = 1.0
    for i in range(16):
        state[sk + i] = goal[gt + i]
    for a in range(k0):
        state[sk + 16 + a] = goal[gp + a]
    state[sk + 16 + k0] = phase


@njit(**_JIT)
def _null_speed_factor(
    model: FloatArray, state: FloatArray, goal: FloatArray, theta: FloatArray, B: FloatArray
) -> float:
    """c of ``control.null_bound.null_speed_factor``: from the last step's θ and B (state) to
    θ and B, with u = self_motion_gain (p^G − p) (p already updated in ``state``)."""
    n = int(model[H_N])
    k0 = int(model[H_K0])
    share = model[H_NULL_SHARE]
    if share <= 0.0 or k0 == 0:
        return 1.0
    st = int(model[S_THETA])
    sb = int(model[S_B0])
    sp = int(model[S_P])
    gp = int(model[G_P])
    acc = int(model[H_ACCEL])
    ds = 0.0
    for i in range(n):
        d = theta[i] - state[st + i]
        ds += d * d
    ds = math.sqrt(ds)
    if not ds > model[H_NULL_MIN_STEP]:
        return 1.0
    speed = 0.0
    for a in range(k0):
        u = model[H_SMG] * (goal[gp + a] - state[sp + a])
        speed += u * u
    speed = math.sqrt(speed)
    worst = 0.0
    for i in range(n):
        g = 0.0
        for a in range(k0):
            u = model[H_SMG] * (goal[gp + a] - state[sp + a])
            g += (B[a * n + i] - state[sb + a * n + i]) * u
        worst = max(worst, abs(g) * (speed / ds) / (share * model[acc + i]))
    if not worst > 1.0:
        return 1.0
    return 1.0 / math.sqrt(worst)


@njit(**_JIT)
def _step(
    model: FloatArray,
    state: FloatArray,
    goal: FloatArray,
    theta: FloatArray,
    dt: float,
    out: FloatArray,
) -> int:
    """One controller step (``Controller.step``), fused; advances ``state`` and fills ``out``.

    Returns the status code when the step is complete, else LIMITS_BIND (state advanced, θ̇
    still to re-solve in Python), OUTSIDE (state untouched: J is near rank deficient or a
    re-anchoring is due, run the reference) or BAD_THETA / BAD_DT.
    """
    n = int(model[H_N])
    m = int(model[H_M])
    k0 = int(model[H_K0])
    if theta.size != n:
        return BAD_THETA
    for i in range(n):
        if not math.isfinite(theta[i]):
            return BAD_THETA
    if not (math.isfinite(dt) and dt > 0.0):
        return BAD_DT
    if not out[int(model[O_DT])] > 0.0:
        # No control period given (Python writes it): the look-ahead stands in.
        out[int(model[O_DT])] = dt
    out[int(model[O_UNWIND])] = 0.0
    o_w = int(model[O_WORK])
    J6 = out[o_w : o_w + 6 * n]
    w = o_w + 6 * n
    A = out[w : w + n * m]
    w += n * m
    tau = out[w : w + m]
    w += m
    G = out[w : w + m * m]
    w += m * m
    e = out[w : w + m]
    w += m
    y = out[w : w + m]
    w += m
    xv = out[w : w + n]
    w += n
    R9 = out[w : w + 16]
    w += 16
    Us = out[w : w + m * m]  # the SVD J = U Σ Vᵀ where J is near singular (damped band)
    w += m * m
    Ss = out[w : w + m]
    w += m
    Vts = out[w : w + m * n]
    w += m * n
    T = out[int(model[O_T]) : int(model[O_T]) + 16]
    Jt = out[int(model[O_J]) : int(model[O_J]) + m * n]
    V = out[int(model[O_V]) : int(model[O_V]) + n * k0]
    B = out[int(model[O_B]) : int(model[O_B]) + k0 * n]
    sv = out[int(model[O_SV]) : int(model[O_SV]) + m]
    eig = out[int(model[O_ALIGNMENT]) : int(model[O_ALIGNMENT]) + k0]

    # ---- tracker: T, J, null space, B aligned to C, q, p, re-anchoring (Eqs. 26–30, 37)
    _fk_jacobian(model, theta, T, J6, True)
    _task_jacobian(model, J6, T, Jt)
    for i in range(n):
        for j in range(m):
            A[i * m + j] = Jt[j * n + i]
    # The sizes of every 7-joint spatial arm as constants: LLVM unrolls these loops (-20 %).
    if n == 7 and m == 6:
        reflections = _householder_qr(A, 7, 6, tau)
    else:
        reflections = _householder_qr(A, n, m, tau)
    # Switch rule: the QR path equals the SVD reference where J is well conditioned,
    # σ_min > ratio σ_max, and the reference damps no direction where σ_min ≥ s σ_max
    # (s = singular_threshold).  The bound σ_min / σ_max ≥ 1 / (‖R‖_F ‖R⁻¹‖_F) settles both
    # for most configurations without the singular values (O_SV_VALID = 0: computed on request).
    ratio = max(model[H_FAST_RATIO], model[H_RANK_RTOL])
    guard = max(ratio, model[H_SING]) * (1.0 + 1e-6)
    full = out[int(model[O_FULL])] != 0.0
    damped_band = False
    if _conditioning_bound(A, m, G) > guard and not full:
        out[int(model[O_SV_VALID])] = 0.0
        out[int(model[O_EPSILON])] = math.nan
    else:
        if n == 7 and m == 6:
            _singular_values(A, 6, G, sv, e)
        else:
            _singular_values(A, m, G, sv, e)
        out[int(model[O_SV_VALID])] = 1.0
        if not (sv[m - 1] > ratio * (1.0 + 1e-6) * sv[0]):
            return OUTSIDE
        # Where the reference damps (σ_min < s σ_max) E needs J's singular vectors: take
        # LAPACK's SVD as the reference does, and its singular values.  The object API
        # (O_FULL) reports that SVD as well.
        damped_band = sv[m - 1] < model[H_SING] * (1.0 + 1e-6) * sv[0]
    out[int(model[O_PATH])] = PATH_SVD if damped_band else PATH_QR
    if damped_band or full:
        U, S, Vt = np.linalg.svd(Jt.reshape((m, n)), full_matrices=False)
        for i in range(m):
            sv[i] = S[i]
            Ss[i] = S[i]
            for j in range(m):
                Us[i * m + j] = U[i, j]
            for j in range(n):
                Vts[i * n + j] = Vt[i, j]
    if out[int(model[O_SV_VALID])] != 0.0:
        out[int(model[O_EPSILON])] = sv[m - 1]
    if n == 7 and m == 6:
        _null_basis(A, 7, 6, tau, reflections, V, xv)
    else:
        _null_basis(A, n, m, tau, reflections, V, xv)
    sc = int(model[S_C])
    C = state[sc : sc + k0 * n]
    _align(V, C, n, k0, B, eig)
    if out[int(model[O_BELOW])] != 0.0 and _unwind_due(model, state, theta, V, eig[0], out):
        # An anchor lies below and may unwind at θ (behind its crease or past it, not
        # waiting): the reference unwinds (coordinates._unwound, the anchor chain); state
        # untouched, as for a re-anchoring.
        out[int(model[O_UNWIND])] = 1.0
        return OUTSIDE
    st = int(model[S_THETA])
    sb = int(model[S_B0])
    reanchor = k0 > 0 and eig[0] < model[H_REANCHOR]
    if k0 > 0 and _turned_back(state[sb : sb + k0 * n], B, n, k0):
        # cos μ went through 0 within this step: continue B from the previous step, re-anchor.
        _align(V, state[sb : sb + k0 * n], n, k0, B, xv)
        reanchor = True
    if reanchor:
        # A re-anchoring extends the anchor chain (coordinates.py): the reference step does it.
        return OUTSIDE
    sta = int(model[S_THETA_ANCHOR])
    spa = int(model[S_P_ANCHOR])
    sp = int(model[S_P])
    sq = int(model[S_Q])
    for a in range(k0):
        acc_q = 0.0
        acc_p = 0.0
        for i in range(n):
            acc_q += 0.5 * (state[sb + a * n + i] + B[a * n + i]) * (theta[i] - state[st + i])
            acc_p += state[sc + a * n + i] * (theta[i] - state[sta + i])
        state[sq + a] += acc_q  # Eq. (26), trapezoidal
        state[sp + a] = state[spa + a] + acc_p  # Eq. (28), exact
    # ---- null bound: the turn of B over the last step (before θ_{j−1}, B_{j−1} are replaced)
    out[int(model[O_NULL_FACTOR])] = _null_speed_factor(model, state, goal, theta, B)
    o_rate = int(model[O_RATE])
    ss0 = int(model[H_SPEED])
    dt_real = out[int(model[O_DT])]
    for i in range(n):
        # The measured rate, within the speed limits (``control.limits.measured_rate``).
        rate = (theta[i] - state[st + i]) / dt_real
        out[o_rate + i] = min(max(rate, -model[ss0 + i]), model[ss0 + i])
        state[st + i] = theta[i]
    for k in range(k0 * n):
        state[sb + k] = B[k]
    out[int(model[O_RANK])] = m
    _task_coordinates(model, T, R9, out[int(model[O_X]) : int(model[O_X]) + m])
    if out[int(model[O_FULL])] != 0.0:
        # The object API also reports E = J⁺ (n×m) and the SVD's U (m×m) and V_r (n×m).
        o_pinv = int(model[O_PINV])
        o_rb = int(model[O_ROW_BASIS])
        o_left = int(model[O_LEFT])
        for c in range(m):
            for j in range(m):
                e[j] = 1.0 if j == c else 0.0
            _min_norm_solve(A, n, m, tau, e, y, xv)
            for i in range(n):
                out[o_pinv + i * m + c] = xv[i]
                out[o_rb + i * m + c] = Vts[c * n + i]
        for k in range(m * m):
            out[o_left + k] = Us[k]
    state[int(model[S_STEPS])] += 1.0

    o_td = int(model[O_THETA_DOT])
    o_val = int(model[O_VALUES])
    o_cor = int(model[O_CORRECTION])
    o_first = int(model[O_FIRST])
    o_nm = int(model[O_NULL_MOTION])
    o_lim = int(model[O_LIMITED])
    Qv = out[int(model[O_Q]) : int(model[O_Q]) + m]
    dp = out[int(model[O_DP]) : int(model[O_DP]) + k0]
    out[int(model[O_DAMPED])] = 0.0
    out[int(model[O_CHORD])] = 1.0
    for i in range(n):
        out[o_lim + i] = 0.0
    # ---- idle: no goal (a stop; the progress record forgotten)
    if goal[int(model[G_ACTIVE])] == 0.0:
        for i in range(n):
            out[o_td + i] = 0.0
            out[o_val + i] = 0.0
            out[o_cor + i] = 0.0
            out[o_first + i] = 0.0
            out[o_nm + i] = 0.0
        for i in range(m):
            Qv[i] = 0.0
        for a in range(k0):
            dp[a] = 0.0
        out[int(model[O_GOAL_TIME])] = 0.0
        out[int(model[O_SCALE])] = 1.0
        out[int(model[O_TRANS_ERR])] = 0.0
        out[int(model[O_ROT_ERR])] = 0.0
        out[int(model[O_ERR])] = 0.0
        out[int(model[O_HORIZON])] = dt
        out[int(model[O_NEAR])] = 0.0
        out[int(model[O_MODE])] = MODE_STOP
        out[int(model[O_STATUS])] = STATUS_IDLE
        out[int(model[O_FRACTION])] = 1.0
        # Forget the last goal's progress record, so a goal given again starts afresh.
        state[int(model[S_HAS_KEY])] = 0.0
        state[int(model[S_BEST])] = np.inf
        state[int(model[S_STALE])] = 0.0
        out[int(model[O_ACCEL_SCALE])] = 1.0
        out[int(model[O_NULL_FACTOR])] = 1.0
        for i in range(n):
            state[int(model[S_RATE]) + i] = out[o_rate + i]
            out[int(model[O_UNBRAKED]) + i] = 0.0
        return STATUS_IDLE

    # ---- law: Q, q̇ = p^G − p, Δθ = E Q + F q̇, goal time, scale, mode (Eqs. 25, 59–65)
    gt = int(model[G_T])
    gp = int(model[G_P])
    T_goal = goal[gt : gt + 16]
    _task_error(model, T_goal, T, R9, Qv)
    for a in range(k0):
        dp[a] = goal[gp + a] - state[sp + a]
    smg = model[H_SMG]
    gain = model[H_GAIN]
    for i in range(n):
        acc = 0.0
        for a in range(k0):
            acc += B[a * n + i] * (smg * dp[a])
        out[o_nm + i] = acc
    if damped_band:
        out[int(model[O_DAMPED])] = _damped_solve(model, Us, Ss, Vts, m, n, Qv, y, xv)
    elif n == 7 and m == 6:
        _min_norm_solve(A, 7, 6, tau, Qv, y, xv)
    else:
        _min_norm_solve(A, n, m, tau, Qv, y, xv)
    ss = int(model[H_SPEED])
    goal_time = 0.0
    scale = 1.0
    for i in range(n):
        # The correction at both gains 1 (p only where controlled), as control_law's.
        cor = xv[i]
        if smg > 0.0:
            for a in range(k0):
                cor += B[a * n + i] * dp[a]
        fst = gain * xv[i] + out[o_nm + i]
        out[o_cor + i] = cor
        out[o_first + i] = fst
        goal_time = max(goal_time, abs(cor) / model[ss + i])
        scale = max(scale, abs(fst) / model[ss + i])
    near = goal_time < model[H_PMT]
    if near and smg > 0.0 and smg != gain:
        # Position command θ + θ̇/gain = θ + E Q + F (p^G − p) (as in control_law).
        for i in range(n):
            acc = 0.0
            for a in range(k0):
                acc += B[a * n + i] * (gain * dp[a])
            out[o_nm + i] = acc
            out[o_first + i] = gain * xv[i] + acc
    if near:
        out[int(model[O_NULL_FACTOR])] = 1.0
    elif out[int(model[O_NULL_FACTOR])] < 1.0:
        # The null rate slowed where the manifold turns faster than the accelerations allow
        # (bounded_null_law): first and the speed factor follow, the goal time does not.
        c = out[int(model[O_NULL_FACTOR])]
        scale = 1.0
        for i in range(n):
            nm = out[o_nm + i]
            out[o_nm + i] = c * nm
            out[o_first + i] = (out[o_first + i] - nm) + c * nm
            scale = max(scale, abs(out[o_first + i]) / model[ss + i])
    horizon = 1.0 / gain if near else dt
    out[int(model[O_GOAL_TIME])] = goal_time
    out[int(model[O_SCALE])] = scale
    out[int(model[O_NEAR])] = 1.0 if near else 0.0
    out[int(model[O_HORIZON])] = horizon
    out[int(model[O_MODE])] = MODE_POSITION if near else MODE_VELOCITY

    # ---- limits: speed scaling; does a position limit bind within h (re-solved in Python);
    # a velocity step's limits drawn in to where each joint can still brake
    _step_bounds(model, state, theta, out)
    binds = _limits_bind(model, theta, out)

    # ---- progress: pose and p errors, the stall rule (independent of θ̇)
    trans_err, rot_err = _pose_errors(model, T_goal, T, Qv)
    err = _goal_error(model, trans_err, rot_err, dp, k0)
    out[int(model[O_TRANS_ERR])] = trans_err
    out[int(model[O_ROT_ERR])] = rot_err
    out[int(model[O_ERR])] = err
    was_pose_first = state[int(model[S_POSE_FIRST])] != 0.0 and _same_goal(model, state, goal)
    if not was_pose_first:
        state[int(model[S_POSE_FIRST])] = 0.0
        state[int(model[S_ESCAPE])] = 0.0
    pose_phase = (
        was_pose_first and max(trans_err / model[H_POS_TOL], rot_err / model[H_ROT_TOL]) > 1.0
    )
    perr = _progress_error(model, err, trans_err, rot_err, was_pose_first)
    _track_progress(model, state, goal, perr, 1.0 if pose_phase else 0.0)
    stale = state[int(model[S_STALE])]
    pose_err = max(trans_err / model[H_POS_TOL], rot_err / model[H_ROT_TOL])
    if binds and err > 1.0 and not (stale >= model[H_STALL] and pose_err > 1.0):
        # Neither reached nor given up: the limits stage locks a joint (its first sweep is
        # _limits_bind's test), so the priority stage runs and replaces the re-solved θ̇ and
        # the locked joints — the re-solve in Python would be discarded.
        for i in range(n):
            reach = theta[i] + out[o_td + i] * horizon
            if (
                reach > out[int(model[O_UPPER_STEP]) + i]
                or reach < out[int(model[O_LOWER_STEP]) + i]
            ):
                out[o_lim + i] = 1.0
        binds = False
    if binds:
        # The limits stage is finished in Python (resolve_with_limits), then finish_kernel.
        return LIMITS_BIND
    # ---- status, descent, command
    return int(_finish(model, state, goal, theta, out))


@_entry("step", "int64(float64[::1], float64[::1], float64[::1], float64)")
def step_kernel(model: FloatArray, buffer: FloatArray, theta: FloatArray, dt: float) -> int:
    """One controller step on ``buffer`` = [state | goal | out] (see :func:`_step`)."""
    s0 = int(model[H_BUF_STATE])
    g0 = int(model[H_BUF_GOAL])
    o0 = int(model[H_BUF_OUT])
    end = int(model[H_BUF_SIZE])
    return int(_step(model, buffer[s0:g0], buffer[g0:o0], theta, dt, buffer[o0:end]))


@_entry("step", "void(float64[::1], float64[::1])")
def singular_values_kernel(model: FloatArray, buffer: FloatArray) -> None:
    """The singular values and ε of the last step's J (when the step skipped them)."""
    o0 = int(model[H_BUF_OUT])
    out = buffer[o0 : int(model[H_BUF_SIZE])]
    n = int(model[H_N])
    m = int(model[H_M])
    o_j = int(model[O_J])
    A = np.empty(n * m)
    for i in range(n):
        for j in range(m):
            A[i * m + j] = out[o_j + j * n + i]
    tau = np.empty(m)
    _householder_qr(A, n, m, tau)
    sv = out[int(model[O_SV]) : int(model[O_SV]) + m]
    _singular_values(A, m, np.empty(m * m), sv, np.empty(m))
    out[int(model[O_EPSILON])] = sv[m - 1]
    out[int(model[O_SV_VALID])] = 1.0


@_entry("step", "int64(float64[::1], float64[::1], float64[::1])")
def finish_kernel(model: FloatArray, buffer: FloatArray, theta: FloatArray) -> int:
    """Complete a LIMITS_BIND step once Python has written the re-solved θ̇ and the locked
    joints into its out part: the descent fraction, the command values and the status."""
    s0 = int(model[H_BUF_STATE])
    g0 = int(model[H_BUF_GOAL])
    o0 = int(model[H_BUF_OUT])
    end = int(model[H_BUF_SIZE])
    return int(_finish(model, buffer[s0:g0], buffer[g0:o0], theta, buffer[o0:end]))


# ============================================================================ batched
# Each row is one configuration, computed alone: ``selfmotion.fast.batched`` runs a kernel on
# the whole batch, or on blocks of rows from a few threads (the kernels release the GIL), with
# bit-identical rows either way.  No numba ``parallel`` region: its compilation costs more than
# the rest of the group and its thread start-up more than a small batch takes.
@njit(**_JIT)
def _config_facts(
    model: FloatArray,
    theta: FloatArray,
    T: FloatArray,
    Jt: FloatArray,
    J6: FloatArray,
    A: FloatArray,
    tau: FloatArray,
    xv: FloatArray,
    V: FloatArray,
) -> float:
    """T, task J, the QR of Jᵀ and the (oriented) null basis V at one configuration; returns
    Yoshikawa's manipulability √det(J Jᵀ) = |det R| = |c| (the cross product's length)."""
    n = int(model[H_N])
    m = int(model[H_M])
    _fk_jacobian(model, theta, T, J6, True)
    _task_jacobian(model, J6, T, Jt)
    for i in range(n):
        for j in range(m):
            A[i * m + j] = Jt[j * n + i]
    if n == 7 and m == 6:  # constant sizes: unrolled loops (see _step)
        reflections = _householder_qr(A, 7, 6, tau)
        _null_basis(A, 7, 6, tau, reflections, V, xv)
    else:
        reflections = _householder_qr(A, n, m, tau)
        _null_basis(A, n, m, tau, reflections, V, xv)
    det = 1.0
    for j in range(m):
        det *= A[j * m + j]
    return abs(det)


@_entry(
    "batched", "void(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1])"
)
def jacobians_null_vectors_kernel(
    model: FloatArray, theta: FloatArray, J: FloatArray, V: FloatArray, w: FloatArray
) -> None:
    """Rows i of J (m·n), V (n·k₀) and w (manipulability) for the configurations theta[i]."""
    n = int(model[H_N])
    m = int(model[H_M])
    T = np.empty(16)
    J6 = np.empty(6 * n)
    A = np.empty(n * m)
    tau = np.empty(m)
    xv = np.empty(n)
    for i in range(theta.shape[0]):
        w[i] = _config_facts(model, theta[i], T, J[i], J6, A, tau, xv, V[i])


@_entry(
    "batched",
    "void(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], "
    "float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], "
    "float64[::1], float64[::1], float64[::1])",
)
def self_motion_kernel(
    model: FloatArray,
    theta: FloatArray,
    T: FloatArray,
    X: FloatArray,
    J: FloatArray,
    basis: FloatArray,
    sv: FloatArray,
    B: FloatArray,
    alignment: FloatArray,
    P: FloatArray,
    C: FloatArray,
    theta_anchor: FloatArray,
    p_anchor: FloatArray,
) -> None:
    """Per configuration: T, x, J, the full orthonormal basis [Q₁ V] (n×n), the singular values,
    B aligned to C with the eigenvalues of ½(C Bᵀ + B Cᵀ), and p = p* + C (θ − θ*) (Eq. 28)."""
    n = int(model[H_N])
    m = int(model[H_M])
    k0 = int(model[H_K0])
    J6 = np.empty(6 * n)
    A = np.empty(n * m)
    tau = np.empty(m)
    xv = np.empty(n)
    V = np.empty(n * k0)
    G = np.empty(m * m)
    e = np.empty(m)
    R9 = np.empty(16)
    for i in range(theta.shape[0]):
        th = theta[i]
        _config_facts(model, th, T[i], J[i], J6, A, tau, xv, V)
        _singular_values(A, m, G, sv[i], e)
        for col in range(n):
            if col < m:
                for r in range(n):
                    xv[r] = 1.0 if r == col else 0.0
                _apply_q(A, n, m, tau, xv)
                for r in range(n):
                    basis[i, r * n + col] = xv[r]
            else:
                for r in range(n):
                    basis[i, r * n + col] = V[r * k0 + col - m]
        _task_coordinates(model, T[i], R9, X[i])
        _align(V, C, n, k0, B[i], alignment[i])
        for a in range(k0):
            acc = 0.0
            for r in range(n):
                acc += C[a * n + r] * (th[r] - theta_anchor[r])
            P[i, a] = p_anchor[a] + acc
