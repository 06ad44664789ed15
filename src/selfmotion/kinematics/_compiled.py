"""Single-configuration FK and spatial Jacobian compiled with numba (when the ``fast`` extra is
installed): the same T(θ) = Π L_i M_i(θ_i) · T_tool (Eq. 54) and columns Q_i = [w_i; v_i]
(Eqs. 51–53, 56–57) as :class:`~selfmotion.kinematics.Chain`'s NumPy code, which stays the
reference (``backend="numpy"``); the two agree to 1e-12 on every built-in model (tested).

**When it runs.**  ``Chain.fk``, ``jacobian``, ``fk_and_jacobian``, ``task_jacobian`` and
``task_coordinates`` on ONE configuration (θ of shape (n,)) with ``backend="auto"`` (the
default) use this kernel when numba imports and the switch below is on; their batches (N, n)
run the NumPy code.  A call costs ≈ 2 µs instead of ≈ 60 µs.

**Batches.**  :func:`fk_batch` runs the same row code over θ (N, n) and can also write the
partial products U_i: the library's own batched paths (``Chain._fk_and_jacobian``, used by the
planner's Newton steps, and ``Chain._frames``, used by ``RobotBody`` to place its capsules)
take it for batches of at least ``chain.BATCH_MIN`` rows, ≈ 12× faster than the NumPy
product (2.5 µs against 30 µs per 7-joint row, benchmarks/bench_kinematics.py); with the
switch off or without numba they run NumPy.

**What the first call costs.**  Importing this module imports nothing heavy.  The first
single-configuration call in a process imports numba (≈ 0.5 s) and loads the kernel from numba's
on-disk cache (next to this file in ``__pycache__``, or under ``NUMBA_CACHE_DIR``; ≈ 0.05 s).  On
a machine where the cache is empty it compiles the kernel once (a few seconds) and says so first
with a :class:`CompilingWarning`.  ``selfmotion.fast.warm_up()`` (or ``python -m
selfmotion.fast``) loads it too, so a service can pay this at start-up, never inside its loop.

**The switch.**  ``SELFMOTION_COMPILED_KINEMATICS=0`` in the environment (read at the first
call) or :func:`set_enabled` (False) keeps every call on the NumPy code; ``backend="compiled"``
asks for the kernel explicitly (raising :class:`FastPathUnavailableError` without numba).
"""

from __future__ import annotations

import importlib
import math
import os
import threading
import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import FloatArray
from ..errors import FastPathUnavailableError

#: The environment variable that turns the compiled single-configuration path off ("0").
ENV_SWITCH = "SELFMOTION_COMPILED_KINEMATICS"
#: Floats per joint in the packed chain data (:func:`pack`): L_i's top 3×4 rows, a_i, the
#: offset, revolute (1.0 / 0.0), the axis kind (0, 1, 2 for exactly x, y, z; 3 otherwise).
JOINT_STRIDE = 18
_SIGNATURE = "int64(float64[::1], float64[::1], float64[:, ::1], float64[:, ::1], boolean, float64)"
_NEWTON_SIGNATURE = (
    "void(float64[::1], int64, int64[::1], float64[:, ::1], float64[:, :, ::1], "
    "float64[:, ::1], float64[::1], float64[:, ::1], float64[::1], float64[:, ::1], "
    "boolean[::1], float64, float64)"
)
_BATCH_SIGNATURE = (
    "int64(float64[::1], float64[:, ::1], float64[:, :, ::1], float64[:, :, ::1], "
    "float64[:, :, :, ::1], boolean, boolean, float64)"
)


class CompilingWarning(UserWarning):
    """The compiled kinematics kernel is being compiled (a cold numba cache): a one-off cost of
    a few seconds on this machine, said before it is paid."""


@dataclass(frozen=True)
class KernelStatus:
    """Where the compiled kernel stands in this process: ``state`` is "unloaded", "ready",
    "off" (switched off) or "unavailable" (no numba); ``seconds`` [s] the load took,
    ``compiled`` whether it was compiled (not read from the cache), ``cache_dir``."""

    state: str
    seconds: float = 0.0
    compiled: bool = False
    cache_dir: str = ""


_lock = threading.Lock()
_kernel: Any = None
_batch: Any = None
_newton: Any = None
_status = KernelStatus("unloaded")
_enabled: bool | None = None


def pack(
    origins: FloatArray, axes: FloatArray, offsets: FloatArray, revolute: Any, tool: FloatArray
) -> FloatArray:
    """The chain as one flat float64 array for :func:`fk_jacobian` (one argument is cheaper
    to pass than six): per joint :data:`JOINT_STRIDE` floats, then T_tool's top 3×4 rows."""
    n = origins.shape[0]
    data = np.zeros(n * JOINT_STRIDE + 12)
    for i in range(n):
        b = i * JOINT_STRIDE
        data[b : b + 12] = origins[i, :3, :].ravel()
        data[b + 12 : b + 15] = axes[i]
        data[b + 15] = offsets[i]
        data[b + 16] = 1.0 if revolute[i] else 0.0
        kind = 3.0
        for k in range(3):
            if np.array_equal(axes[i], np.eye(3)[k]):
                kind = float(k)
        data[b + 17] = kind
    data[n * JOINT_STRIDE :] = tool[:3, :].ravel()
    return data


def fk_jacobian(
    data: FloatArray,
    theta: FloatArray,
    T: FloatArray,
    J: FloatArray,
    with_jacobian: bool,
    bound: float,
) -> int:
    """T (4, 4) = Π L_i M_i(θ_i) · T_tool (Eq. 54) and, if ``with_jacobian``, J (6, n) with
    columns Q_i = [w_i; v_i]: revolute w = R_i a_i, v = d_i × w; prismatic w = 0, v = R_i a_i,
    (R_i, d_i) the partial product U_i (Eqs. 51–53, 56–57).

    Returns 1 (and writes nothing) when some |θ_i| is not ≤ ``bound`` (NaN, ±inf, too large),
    0 otherwise.  Plain Python; numba compiles it (:func:`kernel`).
    """
    return int(_chain_row(data, theta, T, J, T.reshape(1, 4, 4), with_jacobian, False, bound))


def fk_batch(
    data: FloatArray,
    theta: FloatArray,
    T: FloatArray,
    J: FloatArray,
    U: FloatArray,
    with_jacobian: bool,
    with_frames: bool,
    bound: float,
) -> int:
    """:func:`fk_jacobian` for every row of θ (N, n): T (N, 4, 4), J (N, 6, n) if
    ``with_jacobian``, and the partial products U (N, n, 4, 4) (Eqs. 56–57) if
    ``with_frames``.  Returns the number of rows refused (some |θ_i| not ≤ ``bound``; those
    rows are left unwritten)."""
    bad = 0
    for r in range(theta.shape[0]):
        bad += _chain_row(data, theta[r], T[r], J[r], U[r], with_jacobian, with_frames, bound)
    return bad


def chain_row(
    data: FloatArray,
    theta: FloatArray,
    T: FloatArray,
    J: FloatArray,
    U: FloatArray,
    with_jacobian: bool,
    with_frames: bool,
    bound: float,
) -> int:
    """The product of one configuration (:func:`fk_jacobian`), also writing U_i (n, 4, 4) if
    ``with_frames``."""
    n = theta.shape[0]
    for i in range(n):
        if not abs(theta[i]) <= bound:
            return 1
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    d0, d1, d2 = 0.0, 0.0, 0.0
    for i in range(n):
        b = i * JOINT_STRIDE
        # (R, d) ← (R, d) · L_i
        l00, l01, l02, l03 = data[b], data[b + 1], data[b + 2], data[b + 3]
        l10, l11, l12, l13 = data[b + 4], data[b + 5], data[b + 6], data[b + 7]
        l20, l21, l22, l23 = data[b + 8], data[b + 9], data[b + 10], data[b + 11]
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
        a0, a1, a2 = data[b + 12], data[b + 13], data[b + 14]
        q = theta[i] + data[b + 15]
        kind = data[b + 17]
        # R a, the world axis (M_i leaves a fixed).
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
        if data[b + 16] != 0.0:
            s = math.sin(q)
            c = math.cos(q)
            if kind == 2.0:  # R Rot_z(q): columns 0 and 1 turn, column 2 stays.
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
            else:  # Rodrigues: M = c I + s K + (1 − c) a aᵀ for |a| = 1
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
                J[0, i] = w0
                J[1, i] = w1
                J[2, i] = w2
                J[3, i] = d1 * w2 - d2 * w1
                J[4, i] = d2 * w0 - d0 * w2
                J[5, i] = d0 * w1 - d1 * w0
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
                J[0, i] = 0.0
                J[1, i] = 0.0
                J[2, i] = 0.0
                J[3, i] = w0
                J[4, i] = w1
                J[5, i] = w2
        if with_frames:
            U[i, 0, 0], U[i, 0, 1], U[i, 0, 2], U[i, 0, 3] = r00, r01, r02, d0
            U[i, 1, 0], U[i, 1, 1], U[i, 1, 2], U[i, 1, 3] = r10, r11, r12, d1
            U[i, 2, 0], U[i, 2, 1], U[i, 2, 2], U[i, 2, 3] = r20, r21, r22, d2
            U[i, 3, 0], U[i, 3, 1], U[i, 3, 2], U[i, 3, 3] = 0.0, 0.0, 0.0, 1.0
    # T = U_n · T_tool
    tl = n * JOINT_STRIDE
    for rr in range(3):
        if rr == 0:
            u0, u1, u2, ud = r00, r01, r02, d0
        elif rr == 1:
            u0, u1, u2, ud = r10, r11, r12, d1
        else:
            u0, u1, u2, ud = r20, r21, r22, d2
        for cc in range(4):
            T[rr, cc] = u0 * data[tl + cc] + u1 * data[tl + 4 + cc] + u2 * data[tl + 8 + cc]
        T[rr, 3] += ud
    T[3, 0] = 0.0
    T[3, 1] = 0.0
    T[3, 2] = 0.0
    T[3, 3] = 1.0
    return 0


def newton_rows(
    data: FloatArray,
    kind: int,
    components: Any,
    theta: FloatArray,
    goals: FloatArray,
    C: FloatArray,
    theta_ref: FloatArray,
    p: FloatArray,
    err: FloatArray,
    step: FloatArray,
    ok: Any,
    max_step: float,
    min_ratio: float,
) -> None:
    """One Newton iteration on F(θ) = [e(T_g, T(θ)); C (θ − θ_ref) − p] for every row
    (:func:`selfmotion.plan.manifold.newton_on_manifold`, Eq. 20's K = [J; C]): the residual's
    largest |entry| ``err`` (G,), the step Δθ solving K Δθ = [e; p − C (θ − θ_ref)] scaled so
    that max |Δθ_i| ≤ ``max_step`` (G, n), and ``ok`` (G,) where the Hadamard ratio
    |det K| / Π_i ‖K_i‖ exceeds ``min_ratio``.  ``kind``: 0 spatial, 1 planar, 2 point
    (``components`` its rows of d); e as :func:`selfmotion.plan.manifold.task_residual`.
    LU with partial pivoting gives det K and the solve.  Plain Python; numba compiles it."""
    n = theta.shape[1]
    k = C.shape[0]
    m = n - k
    T = np.empty((4, 4))
    J = np.empty((6, n))
    K = np.empty((n, n))
    rhs = np.empty(n)
    e6 = np.empty(6)
    rc = np.empty((3, 3))
    for r in range(theta.shape[0]):
        if _chain_row(data, theta[r], T, J, T.reshape(1, 4, 4), True, False, 1e6):
            err[r] = np.inf
            ok[r] = False
            step[r, :] = 0.0
            continue
        d0, d1, d2 = T[0, 3], T[1, 3], T[2, 3]
        u0, u1, u2 = goals[r, 0, 3] - d0, goals[r, 1, 3] - d1, goals[r, 2, 3] - d2
        if kind == 2:
            for i in range(components.shape[0]):
                c = components[i]
                rhs[i] = u0 if c == 0 else (u1 if c == 1 else u2)
                for j in range(n):
                    if c == 0:
                        K[i, j] = J[3, j] - (-d2 * J[1, j] + d1 * J[2, j])
                    elif c == 1:
                        K[i, j] = J[4, j] - (d2 * J[0, j] - d0 * J[2, j])
                    else:
                        K[i, j] = J[5, j] - (-d1 * J[0, j] + d0 * J[1, j])
        else:
            # Rc = R_g Rᵀ; w = θ/sin θ · vee of its skew part (the log of SO(3)).
            for a in range(3):
                for b in range(3):
                    rc[a, b] = (
                        goals[r, a, 0] * T[b, 0]
                        + goals[r, a, 1] * T[b, 1]
                        + goals[r, a, 2] * T[b, 2]
                    )
            s0 = 0.5 * (rc[2, 1] - rc[1, 2])
            s1 = 0.5 * (rc[0, 2] - rc[2, 0])
            s2 = 0.5 * (rc[1, 0] - rc[0, 1])
            sin_th = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
            cos_th = 0.5 * (rc[0, 0] + rc[1, 1] + rc[2, 2] - 1.0)
            th = math.atan2(sin_th, cos_th)
            scale = th / sin_th if sin_th > 1e-12 else 1.0 + th * th / 6.0
            w0, w1, w2 = s0 * scale, s1 * scale, s2 * scale
            e6[0], e6[1], e6[2] = w0, w1, w2
            e6[3] = u0 - (w1 * d2 - w2 * d1)
            e6[4] = u1 - (w2 * d0 - w0 * d2)
            e6[5] = u2 - (w0 * d1 - w1 * d0)
            first = 2 if kind == 1 else 0
            for i in range(m):
                rhs[i] = e6[first + i]
                for j in range(n):
                    K[i, j] = J[first + i, j]
        worst = 0.0
        for i in range(m):
            worst = max(worst, abs(rhs[i]))
        for i in range(k):
            value = p[r, i]
            for j in range(n):
                value -= C[i, j] * (theta[r, j] - theta_ref[j])
                K[m + i, j] = C[i, j]
            rhs[m + i] = value
            worst = max(worst, abs(value))
        err[r] = worst
        norms = 1.0
        for i in range(n):
            q = 0.0
            for j in range(n):
                q += K[i, j] * K[i, j]
            norms *= math.sqrt(q)
        det = 1.0
        for c in range(n):  # LU with partial pivoting, applied to rhs as it goes
            piv = c
            for i in range(c + 1, n):
                if abs(K[i, c]) > abs(K[piv, c]):
                    piv = i
            if piv != c:
                det = -det
                for j in range(n):
                    K[c, j], K[piv, j] = K[piv, j], K[c, j]
                rhs[c], rhs[piv] = rhs[piv], rhs[c]
            det *= K[c, c]
            if K[c, c] == 0.0:
                break
            for i in range(c + 1, n):
                f = K[i, c] / K[c, c]
                for j in range(c, n):
                    K[i, j] -= f * K[c, j]
                rhs[i] -= f * rhs[c]
        good = abs(det) / max(norms, 1e-300) > min_ratio
        ok[r] = good
        if not good:
            for j in range(n):
                step[r, j] = 0.0
            continue
        big = 0.0
        for i in range(n - 1, -1, -1):
            value = rhs[i]
            for j in range(i + 1, n):
                value -= K[i, j] * step[r, j]
            step[r, i] = value / K[i, i]
            big = max(big, abs(step[r, i]))
        shrink = min(1.0, max_step / max(big, 1e-300))
        for j in range(n):
            step[r, j] *= shrink


#: The row function the two entry points call: :func:`chain_row` in plain Python, its compiled
#: dispatcher once :func:`load` has run (numba resolves the name when it compiles a caller).
_chain_row: Any = chain_row


def set_enabled(enabled: bool) -> None:
    """Turn the compiled single-configuration path on or off for this process (overrides
    ``SELFMOTION_COMPILED_KINEMATICS``); off, every call runs the NumPy code."""
    global _enabled
    _enabled = bool(enabled)


def enabled() -> bool:
    """Whether ``backend="auto"`` calls may use the kernel (the switch, not numba's presence)."""
    if _enabled is None:
        return os.environ.get(ENV_SWITCH, "1").strip().lower() not in ("0", "false", "no", "off")
    return _enabled


def status() -> KernelStatus:
    """The kernel's :class:`KernelStatus` in this process."""
    return _status


def kernel() -> Any:
    """The compiled :func:`fk_jacobian` for ``backend="auto"``, or None (switched off, numba
    missing).  The first call loads it (see the module docstring)."""
    if _kernel is not None:
        return _kernel
    if _status.state in ("unavailable",) or not enabled():
        return None
    try:
        return load()
    except FastPathUnavailableError:
        return None


def batch_kernel() -> Any:
    """The compiled :func:`fk_batch` (loaded with :func:`kernel`), or None: numba missing or
    the switch off (:func:`enabled`, read at every call)."""
    return _batch if enabled() and kernel() is not None else None


def newton_kernel() -> Any:
    """The compiled :func:`newton_rows` (loaded with :func:`kernel`), or None like
    :func:`batch_kernel`."""
    return _newton if enabled() and kernel() is not None else None


def load() -> Any:
    """The compiled :func:`fk_jacobian`: from numba's cache, or compiled (warning first with a
    :class:`CompilingWarning`).  Raises :class:`FastPathUnavailableError` without numba."""
    global _kernel, _batch, _newton, _status, _chain_row
    if _kernel is not None:
        return _kernel
    with _lock:
        if _kernel is not None:
            return _kernel
        start = time.perf_counter()
        try:
            numba = importlib.import_module("numba")
        except ImportError as exc:
            _status = KernelStatus("unavailable")
            raise FastPathUnavailableError(
                "the compiled kinematics kernel needs numba, which is not installed: "
                "pip install 'selfmotion[fast]'"
            ) from exc
        jit = numba.njit(cache=True, nogil=True, error_model="numpy")
        _chain_row = jit(chain_row)
        dispatcher = jit(fk_jacobian)
        batch = jit(fk_batch)
        newton = jit(newton_rows)
        compiled = not (
            _in_cache(dispatcher, _SIGNATURE)
            and _in_cache(batch, _BATCH_SIGNATURE)
            and _in_cache(newton, _NEWTON_SIGNATURE)
        )
        if compiled:
            warnings.warn(
                "selfmotion: compiling the single-configuration fk/Jacobian kernel for this "
                f"machine (once, a few seconds; cached in {dispatcher.stats.cache_path}). "
                f"{ENV_SWITCH}=0 keeps fk on NumPy.",
                CompilingWarning,
                stacklevel=5,
            )
        dispatcher.compile(_SIGNATURE)
        dispatcher.disable_compile()
        batch.compile(_BATCH_SIGNATURE)
        batch.disable_compile()
        newton.compile(_NEWTON_SIGNATURE)
        newton.disable_compile()
        _batch, _newton = batch, newton
        _status = KernelStatus(
            "ready", time.perf_counter() - start, compiled, str(dispatcher.stats.cache_path)
        )
        _kernel = dispatcher
    return _kernel


def _in_cache(dispatcher: Any, signature: str) -> bool:
    """Whether numba's cache holds the kernel for this machine (numba's cache reader; a numba
    whose internals differ counts as "not cached", so the warning errs on the side of saying)."""
    try:
        return dispatcher._cache.load_overload(signature, dispatcher.targetctx) is not None
    except Exception:  # any failure of this private reader means "not known to be cached"
        return False
