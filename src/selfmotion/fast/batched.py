"""Batched null spaces, self-motion coordinates and manifold samples over (N, n) configurations.

Each configuration θ_i is independent, so a batch of at least :data:`SERIAL_BELOW` rows is split
in ``threads`` blocks of rows (2 by default, the machine this was tuned on), each run by the
same compiled kernel from its own thread (the kernels release the GIL).  Smaller batches, and
``threads=1``, run in the calling thread: handing work to threads costs tens of µs on idle
cores and milliseconds on busy ones, more than a small batch takes (N = 10: ≈ 15 µs).  Every
row is computed alone by the same code, so results do not depend on the split (tested
bit-identical).  Per configuration:
fk + J (Eqs. 51–58), Jᵀ = Q R by Householder reflections, and from it

* the null basis V = the last k₀ columns of Q (Eqs. 29–30) — for k₀ = 1 the unit generalized
  cross product, c_j = (−1)^(n+j) det J₍₋ⱼ₎ / |c|, smooth in θ;
* Yoshikawa's manipulability w = √det(J Jᵀ) = |det R| = |c|;
* the singular values (√ of the eigenvalues of RᵀR = J Jᵀ), for ε and the rank;
* B aligned to an anchor C with the eigenvalues of ½(C Bᵀ + B Cᵀ) (cos μ for k₀ = 1), and
  p = p* + C (θ − θ*) (Eq. 28): the self-motion coordinates of every sample.

Rows where J is near rank deficient (σ_min ≤ max(1e-4, rtol) σ_max, the fast step's switch
rule) are recomputed with the reference SVD (:func:`selfmotion.null_space`), so ``rank``, the
bases and B there are the reference's.  :func:`jacobians_and_null_vectors` skips that check
(and the singular values): it is the raw throughput path, to be read with its ``manipulability``.
"""

from __future__ import annotations

import os
import threading
import weakref
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import FloatArray, as_finite_array
from ..control import ControllerOptions
from ..coordinates import align_null_basis
from ..errors import InvalidInputError
from ..kinematics import Chain
from ..models import panda
from ..nullspace import RANK_RTOL, BatchedNullSpace, _null_space
from ._numba import BATCHED, load_kernels
from .model import FAST_PATH_MIN_RATIO, build_model

_models: weakref.WeakKeyDictionary[Chain, FloatArray] = weakref.WeakKeyDictionary()
#: Batches of fewer configurations run serially in the calling thread (module docstring).
SERIAL_BELOW = 256


@dataclass(frozen=True, eq=False)
class NullVectors:
    """Task Jacobians J (N, m, n), null bases V (N, n, k₀) with J V = 0, Vᵀ V = I (for k₀ = 1
    the unit generalized cross product), and the manipulability √det(J Jᵀ) (N,)."""

    J: FloatArray
    V: FloatArray
    manipulability: FloatArray


@dataclass(frozen=True, eq=False)
class SelfMotionSamples:
    """The self-motion manifold's local facts at N configurations (units rad, m).

    ``T`` (N, 4, 4) hand poses; ``x`` (N, m) task vectors (x = [h; d], Eq. 40, for a spatial
    task); ``J`` (N, m, n); ``B`` (N, k₀, n) null rows aligned to the anchor C (Eq. 37);
    ``alignment`` (N, k₀) eigenvalues of ½(C Bᵀ + B Cᵀ), ascending; ``p`` (N, k₀) self-motion
    coordinates p = p* + C (θ − θ*) (Eq. 28); ``null`` the null spaces (rank, ε, σ, bases).
    """

    T: FloatArray
    x: FloatArray
    J: FloatArray
    B: FloatArray
    alignment: FloatArray
    p: FloatArray
    null: BatchedNullSpace

    @property
    def cos_mu(self) -> FloatArray:
        """(N,) smallest alignment eigenvalue (cos μ for k₀ = 1; ones when k₀ = 0)."""
        if self.alignment.shape[1] == 0:
            return np.ones(self.alignment.shape[0])
        return self.alignment[:, 0].copy()

    @property
    def epsilon(self) -> FloatArray:
        """(N,) ε = σ_min(J) (Fig. 14)."""
        return self.null.epsilon


def _model(robot: Chain) -> FloatArray:
    model = _models.get(robot)
    if model is None:
        model, _ = build_model(robot, ControllerOptions(), load_kernels(BATCHED))
        _models[robot] = model
    return model


_pool: ThreadPoolExecutor | None = None
_pool_lock = threading.Lock()
_CPUS = os.cpu_count() or 1


def _blocks(threads: int | None, count: int) -> int:
    """How many blocks of rows to run ``count`` rows in (1: the calling thread alone)."""
    available = _CPUS
    t = min(2, available) if threads is None else threads
    if not (isinstance(t, int) and not isinstance(t, bool) and 1 <= t <= available):
        raise InvalidInputError(f"threads must be an integer in [1, {available}], got {threads!r}")
    return 1 if count < SERIAL_BELOW else t


def _run(kernel: Any, rows: tuple[FloatArray, ...], shared: tuple[Any, ...], blocks: int) -> None:
    """kernel(model, *row-blocks, *shared) over the rows, in ``blocks`` blocks: the first in
    this thread, the others in the pool's threads (``shared[0]`` is the model)."""
    model, rest = shared[0], shared[1:]
    if blocks == 1:
        kernel(model, *rows, *rest)
        return
    global _pool
    with _pool_lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(max_workers=_CPUS, thread_name_prefix="fast")
    N = rows[0].shape[0]
    edges = [N * b // blocks for b in range(blocks + 1)]
    parts = [tuple(r[edges[b] : edges[b + 1]] for r in rows) for b in range(blocks)]
    futures = [_pool.submit(kernel, model, *part, *rest) for part in parts[1:]]
    kernel(model, *parts[0], *rest)
    for future in futures:
        future.result()


def _configurations(robot: Chain, theta: Any) -> FloatArray:
    th = robot.check_joints(theta)
    if th.ndim != 2:
        raise InvalidInputError(f"theta: expected a batch of shape (N, {robot.n}), got {th.shape}")
    return np.ascontiguousarray(th)


def jacobians_and_null_vectors(robot: Chain, theta: Any, threads: int | None = None) -> NullVectors:
    """J, the null basis V and √det(J Jᵀ) at each row of theta (N, n), on ``threads`` threads.

    No rank check: where J loses rank V is still orthonormal and J V ≈ 0 but spans only part
    of the null space; the manipulability (→ 0) says where.  Use :func:`null_spaces` for ranks.
    """
    kernels = load_kernels(BATCHED)
    th = _configurations(robot, theta)
    N, n, m = th.shape[0], robot.n, robot.m
    k0 = n - m
    J = np.empty((N, m * n))
    V = np.empty((N, n * k0))
    w = np.empty(N)
    blocks = _blocks(threads, N)
    _run(kernels.jacobians_null_vectors_kernel, (th, J, V, w), (_model(robot),), blocks)
    return NullVectors(J.reshape(N, m, n), V.reshape(N, n, k0), w)


def _samples(
    robot: Chain,
    th: FloatArray,
    C: FloatArray,
    theta_anchor: FloatArray,
    p_anchor: FloatArray,
    rtol: float,
    threads: int | None,
) -> SelfMotionSamples:
    kernels = load_kernels(BATCHED)
    N, n, m = th.shape[0], robot.n, robot.m
    k0 = n - m
    T = np.empty((N, 16))
    X = np.empty((N, m))
    J = np.empty((N, m * n))
    basis = np.empty((N, n * n))
    sv = np.empty((N, m))
    B = np.empty((N, k0 * n))
    alignment = np.empty((N, k0))
    P = np.empty((N, k0))
    blocks = _blocks(threads, N)
    _run(
        kernels.self_motion_kernel,
        (th, T, X, J, basis, sv, B, alignment, P),
        (_model(robot), np.ascontiguousarray(C.ravel()), theta_anchor, p_anchor),
        blocks,
    )
    J3 = J.reshape(N, m, n)
    basis3 = basis.reshape(N, n, n)
    B3 = B.reshape(N, k0, n)
    rank = np.full(N, m, dtype=np.intp)
    ratio = max(FAST_PATH_MIN_RATIO, rtol) * (1.0 + 1e-6)
    for i in np.flatnonzero(~(sv[:, -1] > ratio * sv[:, 0])):
        ns = _null_space(J3[i], rtol)
        basis3[i] = np.hstack([ns.row_basis, ns.V])
        sv[i] = ns.singular_values
        rank[i] = ns.rank
        b, eig = align_null_basis(ns.V, C)
        B3[i] = b[:k0]
        alignment[i] = eig[:k0]
    null = BatchedNullSpace(basis=basis3, rank=rank, singular_values=sv, epsilon=sv[:, -1].copy())
    return SelfMotionSamples(
        T=T.reshape(N, 4, 4), x=X, J=J3, B=B3, alignment=alignment, p=P, null=null
    )


def null_spaces(
    robot: Chain, theta: Any, rtol: float = RANK_RTOL, threads: int | None = None
) -> BatchedNullSpace:
    """The null spaces of J at each row of theta (N, n) (``selfmotion.null_spaces`` of the
    Jacobians, Eqs. 29–30), on ``threads`` threads.

    ``basis`` (N, n, n) is orthonormal with the rank's row-space columns first and the null
    columns last; at full rank the row-space block is the QR's Q₁, not the SVD's right singular
    vectors (an orthogonal factor apart), and the null block is :func:`jacobians_and_null_vectors`'
    V.  ``rank``, ``singular_values`` and ``epsilon`` are the reference's (to 1e-12).
    """
    th = _configurations(robot, theta)
    k0 = robot.n - robot.m
    zeros_c = np.zeros((k0, robot.n))
    return _samples(robot, th, zeros_c, np.zeros(robot.n), np.zeros(k0), rtol, threads).null


def self_motion_samples(
    robot: Chain,
    theta: Any,
    C: Any,
    theta_anchor: Any,
    p_anchor: Any | None = None,
    rtol: float = RANK_RTOL,
    threads: int | None = None,
) -> SelfMotionSamples:
    """Evaluate the self-motion manifold at each row of theta (N, n) against the anchor
    (C (k₀, n), θ* (n,), p* (k₀,), zeros by default): T, x, J, B aligned to C, cos μ and
    p = p* + C (θ − θ*) (Eqs. 27–28, 37), on ``threads`` threads.

    A tracker's anchor is ``tracker.C, tracker.theta_anchor, tracker.p_anchor``; B and cos μ
    are what the tracker would report at θ_i without re-anchoring.
    """
    th = _configurations(robot, theta)
    n, k0 = robot.n, robot.n - robot.m
    Cm = as_finite_array(C, "C", (k0, n))
    ta = as_finite_array(theta_anchor, "theta_anchor", (n,))
    pa = np.zeros(k0) if p_anchor is None else as_finite_array(p_anchor, "p_anchor", (k0,))
    return _samples(
        robot, th, np.ascontiguousarray(Cm), np.ascontiguousarray(ta), np.ascontiguousarray(pa),
        rtol, threads,
    )  # fmt: skip


def _exercise_batched() -> None:
    """One call of each batched kernel on a built-in arm (for :func:`selfmotion.fast.warm_up`)."""
    kernels = load_kernels(BATCHED)
    robot = panda()
    model, _ = build_model(robot, ControllerOptions(), kernels)
    th = robot.random_configurations(4, np.random.default_rng(0))
    n, m = robot.n, robot.m
    k0 = n - m
    kernels.jacobians_null_vectors_kernel(
        model, th, np.empty((4, m * n)), np.empty((4, n * k0)), np.empty(4)
    )
    kernels.self_motion_kernel(
        model, th, np.empty((4, 16)), np.empty((4, m)), np.empty((4, m * n)),
        np.empty((4, n * n)), np.empty((4, m)), np.empty((4, k0 * n)), np.empty((4, k0)),
        np.empty((4, k0)), np.zeros(k0 * n), np.zeros(n), np.zeros(k0),
    )  # fmt: skip
