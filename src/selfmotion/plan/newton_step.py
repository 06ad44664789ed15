"""One Newton iteration on the self-motion manifold for a batch of rows (the inner step of
:func:`selfmotion.plan.manifold.newton_on_manifold`).

For rows θ (G, n), goal poses T_g and grid values p (G, k): the residual
F(θ) = [e(T_g, T(θ)); p − C (θ − θ_ref)] (e the task error of :func:`.manifold.task_residual`),
its largest |entry| ``err``, the Newton step K Δθ = F with K = [J; C] (Eq. 20) scaled so that
max_i |Δθ_i| ≤ ``max_step``, and ``ok`` where the Hadamard ratio |det K| / Π_i ‖K_i‖ (K_i the
rows of K) exceeds ``min_ratio`` (else K is near singular and the step is not to be taken).

With numba (the ``fast`` extra) and the compiled kinematics switched on, the whole iteration
runs in :func:`selfmotion.kinematics._compiled.newton_rows` (fk, J, e, K, LU); otherwise in
NumPy (the reference; the two agree to 1e-12, tested).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .._validate import FloatArray
from ..kinematics import Chain, _compiled

_KINDS = {"spatial": 0, "planar": 1, "point": 2}


def newton_step(
    robot: Chain,
    goals: FloatArray,
    C: FloatArray,
    theta_ref: FloatArray,
    p: FloatArray,
    theta: FloatArray,
    max_step: float,
    min_ratio: float,
    residual: Callable[[Chain, FloatArray, FloatArray], FloatArray],
) -> tuple[FloatArray, FloatArray, np.ndarray]:
    """(err (G,), step (G, n), ok (G,)) of the module docstring; ``goals`` (4, 4) for every
    row or (G, 4, 4); ``residual`` (robot, goals, T) → e, the NumPy task error
    (:func:`.manifold.task_residual`) the reference uses."""
    G = theta.shape[0]
    kernel = _compiled.newton_kernel() if G >= 8 else None
    if kernel is not None:
        err = np.empty(G)
        step = np.empty((G, robot.n))
        ok = np.empty(G, dtype=bool)

        def arg(a: FloatArray) -> FloatArray:
            return np.require(a, np.float64, ["C", "W"])  # the kernel takes writable C arrays

        kernel(
            robot._fk_data,
            _KINDS[robot.task.kind],
            np.array(robot.task.components or (0,), dtype=np.int64),
            arg(theta),
            arg(np.broadcast_to(goals, (G, 4, 4))),
            arg(C),
            arg(theta_ref),
            arg(p),
            err,
            step,
            ok,
            float(max_step),
            float(min_ratio),
        )
        return err, step, ok
    return _numpy_step(robot, goals, C, theta_ref, p, theta, max_step, min_ratio, residual)


def _numpy_step(
    robot: Chain,
    goals: FloatArray,
    C: FloatArray,
    theta_ref: FloatArray,
    p: FloatArray,
    theta: FloatArray,
    max_step: float,
    min_ratio: float,
    residual: Callable[[Chain, FloatArray, FloatArray], FloatArray],
) -> tuple[FloatArray, FloatArray, np.ndarray]:
    k = C.shape[0]
    T, J6 = robot._fk_and_jacobian(theta)
    J = robot.task.jacobian(J6, T)
    e = residual(robot, goals, T)
    dp = p - (theta - theta_ref) @ C.T
    err = np.maximum(np.max(np.abs(e), axis=1), np.max(np.abs(dp), axis=1, initial=0.0))
    G = theta.shape[0]
    K = np.concatenate([J, np.broadcast_to(C, (G, k, C.shape[1]))], axis=1)
    rhs = np.concatenate([e, dp], axis=1)
    rows_norm = np.prod(np.sqrt(np.einsum("gij,gij->gi", K, K)), axis=1)
    ratio = np.abs(np.linalg.det(K)) / np.maximum(rows_norm, 1e-300)
    ok = ratio > min_ratio
    K[~ok] = np.eye(K.shape[1])
    step = np.linalg.solve(K, rhs[..., None])[..., 0]
    big = np.max(np.abs(step), axis=1)
    step *= np.minimum(1.0, max_step / np.maximum(big, 1e-300))[:, None]
    step[~ok] = 0.0
    return err, step, np.asarray(ok)


__all__ = ["newton_step"]
