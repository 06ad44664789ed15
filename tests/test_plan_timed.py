"""PathPlan.timed (TOPP-RA through toppra) and execution in the tracking mode: the 8 cm circle
in the y–z plane (issue 9's: centre 4 cm along y from the start hand) on the Panda and the Gen3
at a planned p(t), timed within joint speed and acceleration limits and executed on
SimulatedArm by selfmotion.tracking.track within 1 mm of its setpoints; the smallest ε
(σ_min(J), Eq. 30) of the planned path against the controller at a constant p, both printed."""

from __future__ import annotations

import math

import numpy as np
import pytest

import selfmotion as sm
from selfmotion import paths
from selfmotion.plan import PlanOptions, plan_path
from selfmotion.tracking import track, tracking_options

pytest.importorskip("toppra", reason="toppra (extra 'toppra') is not installed")

#: Starts: on the Panda the constant-p circle comes near a singularity (ε 0.11 → 0.018); the
#: Gen3's first is well conditioned all round, from its second (ε 0.11, found by a search over
#: random starts) the constant-p controller's circle falls to ε 0.011 (the exact constant-p
#: path to 0.006) while IK solutions with ε > 0.2 exist at every waypoint.
STARTS = {
    "panda": np.array([0.55, 1.06, 1.21, -1.33, -1.1, 2.76, -1.29]),
    "gen3": np.array([0.1, 0.4, 0.1, 1.9, 0.1, 0.8, 0.2]),
    "gen3_near_singular": np.array([-0.696, -1.882, 1.89, 1.839, -1.936, -0.384, -1.9]),
}


def _circle(robot: sm.Chain, theta0: np.ndarray, waypoints: int) -> np.ndarray:
    T0 = robot.fk(theta0)
    c = T0[:3, 3] + np.array([0.0, 0.04, 0.0])
    out = []
    for a in np.linspace(0.0, 2 * np.pi, waypoints + 1):
        T = T0.copy()
        T[:3, 3] = c + 0.04 * np.array([0.0, -math.cos(a), -math.sin(a)])
        out.append(T)
    out[-1] = out[0].copy()
    return np.array(out)


def _min_epsilon(robot: sm.Chain, theta: np.ndarray) -> float:
    T, J = robot.fk_and_jacobian(theta)
    return float(np.min(np.linalg.svd(robot.task.jacobian(J, T), compute_uv=False)[:, -1]))


@pytest.mark.parametrize(
    "name",
    [
        "panda",
        pytest.param("gen3", marks=pytest.mark.slow),
        pytest.param("gen3_near_singular", marks=pytest.mark.slow),
    ],
)
def test_the_circle_at_a_planned_p_is_timed_and_tracked_within_a_millimetre(name: str) -> None:
    """The plan (from the start, weights on ε and the limits) is valid; timed at half the
    speed limits and 2 rad/s² it respects both limits; tracked on SimulatedArm the hand stays
    within 1 mm of the setpoints and ends at the start pose; the plan's smallest ε is at least
    the constant-p controller's on the same circle, and from the Gen3's near-singular start
    at least 5 times it."""
    robot = getattr(sm.models, name.split("_")[0])()
    theta0 = STARTS[name]
    poses = _circle(robot, theta0, 72)
    plan = plan_path(
        robot,
        poses,
        theta_start=theta0,
        options=PlanOptions(p_step=0.05, seeds=12, singular_weight=0.01, limit_weight=0.01),
    )
    assert plan.valid
    speed = 0.5 * robot.speed_limits
    trajectory = plan.timed(speed, 2.0)
    t = np.linspace(0.0, trajectory.duration, 400)
    qd = np.array([trajectory.joints(x)[1] for x in t])
    qdd = np.array([trajectory.joints(x)[2] for x in t])
    print(
        f"  max |qd| / limit {np.max(np.abs(qd) / speed):.4f}, max |qdd| {np.max(np.abs(qdd)):.3f}"
    )
    assert np.all(np.abs(qd) <= speed)
    assert np.all(np.abs(qdd) <= 2.0)
    result = track(robot, theta0, trajectory, controller_options=tracking_options())
    error = float(np.max(np.linalg.norm(result.hand[:, :3, 3] - result.setpoint[:, :3, 3], axis=1)))
    end = float(np.linalg.norm(result.hand[-1, :3, 3] - poses[0, :3, 3]))
    constant = track(
        robot,
        theta0,
        paths.arc(
            robot.fk(theta0),
            poses[0, :3, 3] + [0.0, 0.04, 0.0],
            [1.0, 0.0, 0.0],
            2 * np.pi,
            [0.0],
            duration_s=6.0,
        ),
        controller_options=tracking_options(),
    )
    eps_plan = plan.metrics["min_epsilon"]
    eps_run = _min_epsilon(robot, result.theta)
    eps_constant = _min_epsilon(robot, constant.theta)
    print(
        f"{name}: duration {trajectory.duration:.2f} s, max |hand - setpoint| "
        f"{error * 1e3:.3f} mm, "
        f"end {end:.1e} m; min eps planned {eps_plan:.4f}, executed {eps_run:.4f}, constant p "
        f"{eps_constant:.4f}; stages {plan.timings_s}"
    )
    assert error <= 1e-3
    assert end <= 1e-4
    assert eps_plan >= eps_constant
    if name == "gen3_near_singular":
        assert eps_plan >= 5.0 * eps_constant
