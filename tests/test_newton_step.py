"""The batched Newton iteration on K = [J; C] (selfmotion.plan.newton_step): the compiled
kernel equals the NumPy reference for spatial, planar and point tasks."""

from __future__ import annotations

import numpy as np
import pytest

import selfmotion as sm
from _kw4r import kazerounian_wang_4r
from selfmotion.plan.manifold import task_residual
from selfmotion.plan.newton_step import _numpy_step, newton_step


@pytest.mark.parametrize("name", ["panda", "gen3", "kw4r", "prismatic_revolute"])
def test_compiled_newton_iteration_equals_the_numpy_reference(name: str) -> None:
    """err, the scaled step and the Hadamard-ratio flag of 400 random rows agree to 1e-12
    (relative to their size) and exactly for the flag, including near-singular K rows."""
    pytest.importorskip("numba")
    robot = kazerounian_wang_4r() if name == "kw4r" else getattr(sm.models, name)()
    rng = np.random.default_rng(5)
    theta = robot.random_configurations(400, rng)
    theta[:20] = 0.0  # stretched or folded: K near singular for several arms
    goal = robot.fk(robot.random_configurations(1, rng)[0])
    k = robot.n - robot.m
    C = np.linalg.qr(rng.normal(size=(robot.n, k)))[0].T
    p = rng.normal(size=(400, k))
    err, step, ok = newton_step(robot, goal, C, theta[0], p, theta, 0.3, 1e-10, task_residual)
    err0, step0, ok0 = _numpy_step(robot, goal, C, theta[0], p, theta, 0.3, 1e-10, task_residual)
    de = float(np.max(np.abs(err - err0) / np.maximum(1.0, np.abs(err0))))
    ds = float(np.max(np.abs(step - step0)))
    print(f"{name}: err {de:.1e}, step {ds:.1e} rad, flags differ {int(np.sum(ok != ok0))}")
    assert de <= 1e-12 and ds <= 1e-12
    np.testing.assert_array_equal(ok, ok0)
