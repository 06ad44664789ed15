"""Timing a planned joint path: time-optimal path parametrisation by reachability (TOPP-RA).

The plan's joints θ_0 … θ_{N−1} are joined by a cubic spline θ(s) in the chord-length
parameter s (s_0 = 0, s_{i+1} = s_i + ‖θ_{i+1} − θ_i‖, so the spline does not overshoot between
close knots); ``toppra`` then finds the fastest ṡ(s) with |θ̇_i| = |θ_i'(s) ṡ| ≤ θ̇_max,i and
|θ̈_i| = |θ_i'' ṡ² + θ_i' s̈| ≤ θ̈_max,i, at rest at both ends (imposed at toppra's grid points
at 0.9 of the limits, so that they hold between grid points too).  :class:`TimedPlan` is a
:class:`~selfmotion.paths.Trajectory`: at t the setpoint is the hand pose T(θ(t)), its spatial
twist J(θ) θ̇ ([w; v], Eqs. 51–53), and the self-motion coordinate p(t) the controller would
measure along θ(t) — :class:`~selfmotion.coordinates.SelfMotionTracker` anchored at θ(0)
(C = B(θ(0)), Eqs. 26–28) and updated along the trajectory sampled every ``p_sample_s`` —
with ṗ its slope.  So :func:`selfmotion.tracking.track` executes the plan on an arm in the
tracking mode.  ``toppra`` is imported only here (extra ``toppra``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validate import FloatArray, as_finite_array, check_number
from ..coordinates import SelfMotionTracker
from ..errors import InvalidInputError
from ..kinematics import Chain
from ..paths import Setpoint, Trajectory

#: toppra enforces the limits at its grid points; between them the spline's θ̇, θ̈ can exceed
#: them by a few per cent, so it is given this share of the limits.
LIMIT_MARGIN = 0.9


def _limits(value: ArrayLike, n: int, name: str) -> FloatArray:
    arr = as_finite_array(value, name)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,) or np.any(arr <= 0.0):
        raise InvalidInputError(f"{name}: expected {n} limits > 0 (or one), got {arr}")
    return arr


class TimedPlan(Trajectory):
    """A planned joint path in time (module docstring): ``duration`` [s], ``sample(t)``,
    ``joints(t)`` → (θ, θ̇, θ̈)."""

    def __init__(
        self,
        robot: Chain,
        theta: FloatArray,
        speed_limits: ArrayLike,
        acceleration_limits: ArrayLike,
        p_sample_s: float = 1.0 / 240.0,
    ) -> None:
        try:
            import toppra as ta
            import toppra.algorithm as algo
            import toppra.constraint as constraint
        except ImportError as exc:  # pragma: no cover - the extra is installed in CI
            raise InvalidInputError(
                "PathPlan.timed needs the toppra package (pip install selfmotion[toppra])"
            ) from exc
        n = robot.n
        th = np.asarray(theta, dtype=np.float64)
        if th.ndim != 2 or th.shape[1] != n or th.shape[0] < 2:
            raise InvalidInputError(f"theta: expected (N >= 2, {n}) joints, got {th.shape}")
        vmax = _limits(speed_limits, n, "speed_limits")
        amax = _limits(acceleration_limits, n, "acceleration_limits")
        dt = check_number(p_sample_s, "p_sample_s", low=1e-5, high=1.0, error=InvalidInputError)
        gaps = np.linalg.norm(np.diff(th, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(np.maximum(gaps, 1e-9))])
        path = ta.SplineInterpolator(s, th)
        instance = algo.TOPPRA(
            [
                constraint.JointVelocityConstraint(LIMIT_MARGIN * np.stack([-vmax, vmax], 1)),
                constraint.JointAccelerationConstraint(LIMIT_MARGIN * np.stack([-amax, amax], 1)),
            ],
            path,
            parametrizer="ParametrizeConstAccel",
        )
        traj = instance.compute_trajectory(0.0, 0.0)
        if traj is None:
            raise InvalidInputError("toppra found no time parametrisation within the limits")
        self.robot = robot
        self.theta = th
        self.speed_limits = vmax
        self.acceleration_limits = amax
        self._traj: Any = traj
        self._duration = float(traj.duration)
        count = max(2, int(np.ceil(self._duration / dt)) + 1)
        self._t = np.linspace(0.0, self._duration, count)
        joints = np.asarray(traj(self._t))
        tracker = SelfMotionTracker.start(robot, joints[0])
        p = np.empty((count, tracker.k))
        for i, q in enumerate(joints):
            tracker = tracker.update(q)
            p[i] = tracker.p
        self._p = p

    @property
    def duration(self) -> float:
        return self._duration

    def joints(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(θ, θ̇, θ̈) at t [s] (held at the ends outside [0, duration])."""
        tc = min(max(float(t), 0.0), self._duration)
        q = np.asarray(self._traj(tc), dtype=np.float64)
        if t < 0.0 or t > self._duration:
            return q, np.zeros_like(q), np.zeros_like(q)
        qd = np.asarray(self._traj(tc, 1), dtype=np.float64)
        qdd = np.asarray(self._traj(tc, 2), dtype=np.float64)
        return q, qd, qdd

    def sample(self, t: float) -> Setpoint:
        t = check_number(t, "t", error=InvalidInputError)
        q, qd, _ = self.joints(t)
        T, J = self.robot.fk_and_jacobian(q)
        tc = min(max(t, 0.0), self._duration)
        found = int(np.searchsorted(self._t, tc, side="right")) - 1
        i = min(max(found, 0), self._t.size - 2)
        h = self._t[i + 1] - self._t[i]
        slope = (self._p[i + 1] - self._p[i]) / h
        p = self._p[i] + slope * (tc - self._t[i])
        rate = slope if 0.0 <= t <= self._duration else np.zeros_like(slope)
        return Setpoint(t, T, J @ qd, p, rate, tc / self._duration)


__all__ = ["LIMIT_MARGIN", "TimedPlan"]
