"""Closed cycles in x and p return the joints; plain J⁺ does not (paper Sec. 3; Klein & Huang).

The shapes of the paper's experiments 1–4 on the K-1207 from θ₀ = [0, 0.5, 0, 1.2, 0, −0.7854,
0.3] rad, each goal held 4 s (long enough for every goal to be reached), run through the
lock-step runner (controller 60 Hz, simulated arm 28 Hz host / 512 Hz servo):

1. a square in position: x₅ + 0.1 m, then x₆ + 0.1 m, x₅ back, x₆ back;
2. a loop in orientation: x₁ + 0.5 rad, then x₂ + 0.5 rad, x₁ back, x₂ back;
3. a cycle in p: 0 → 1 → −1 → 0 rad at a fixed pose;
4. a loop in x₆ and p: p → 1, x₆ + 0.1 m, p → 0, x₆ back.

With the self-motion term (Eq. 25, θ̇ = J⁺Q + V(p^G − p)) the joints come back to θ₀: p is an
exact function of θ between anchors (Eq. 28), so a closed path in (x, p) is closed in θ.  With
``self_motion_gain = 0`` the controller is Whitney's θ̇ = J⁺Q (1969) and, as Klein and Huang
found, a closed path in x need not be closed in θ.

Run time: about 5 s on the 2-core machine.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

import selfmotion as sm
from selfmotion.control.codes import StatusCode
from selfmotion.lockstep import GoalEvent, LockstepResult, run_lockstep

THETA0 = np.array([0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3])
HOLD_S = 4.0
#: How far the joints may end from θ₀ after a closed cycle [rad].
RETURN_TOL = 1e-3
#: The least drift [rad] that counts as "measurable" for plain J⁺.
DRIFT_MIN = 1e-2


def _dx(index: int, value: float) -> np.ndarray:
    """A change of the task vector x = [h; d] in component x_index (1-based, the paper's)."""
    d = np.zeros(6)
    d[index - 1] = value
    return d


ZERO = np.zeros(6)
CYCLES: dict[str, list[tuple[np.ndarray, float]]] = {
    "position_square": [
        (_dx(5, 0.1), 0.0),
        (_dx(5, 0.1) + _dx(6, 0.1), 0.0),
        (_dx(6, 0.1), 0.0),
        (ZERO, 0.0),
    ],
    "orientation_loop": [
        (_dx(1, 0.5), 0.0),
        (_dx(1, 0.5) + _dx(2, 0.5), 0.0),
        (_dx(2, 0.5), 0.0),
        (ZERO, 0.0),
    ],
    "p_cycle": [(ZERO, 1.0), (ZERO, -1.0), (ZERO, 0.0)],
    "x6_and_p_loop": [
        (ZERO, 1.0),
        (_dx(6, 0.1), 1.0),
        (_dx(6, 0.1), 0.0),
        (ZERO, 0.0),
    ],
}


@functools.cache
def cycle_run(name: str, self_motion_gain: float) -> LockstepResult:
    robot = sm.models.rrc_k1207()
    x0 = robot.task_coordinates(THETA0)
    schedule = [
        GoalEvent(j * HOLD_S, sm.ArmGoal(x=x0 + dx, p=[p]))
        for j, (dx, p) in enumerate(CYCLES[name])
    ]
    options = sm.ControllerOptions(self_motion_gain=self_motion_gain)
    duration = HOLD_S * len(schedule)
    return run_lockstep(robot, THETA0, schedule, duration, controller_options=options)


def goals_reached_before_each_change(result: LockstepResult, segments: int) -> bool:
    """True when the status is "reached" at the last sample before every goal change and at
    the end."""
    t, status = result.samples["time"], result.samples["status"]
    for j in range(1, segments + 1):
        last = int(np.flatnonzero(t < j * HOLD_S - 1e-9)[-1]) if j < segments else len(t) - 1
        if status[last] != StatusCode.REACHED:
            return False
    return True


@pytest.mark.parametrize("name", list(CYCLES))
def test_closed_cycle_in_x_and_p_returns_the_joints(name: str) -> None:
    """With the self-motion term, every goal of the cycle is reached and at the end the joints
    are back at θ₀ within 1e-3 rad, with p back at 0."""
    result = cycle_run(name, 1.0)
    assert goals_reached_before_each_change(result, len(CYCLES[name]))
    error = float(np.max(np.abs(result.theta - THETA0)))
    print(f"{name}: |θ_end − θ₀|_max = {error:.2e} rad, p_end = {result.info.p[0]:+.2e}")
    assert error < RETURN_TOL
    assert abs(result.info.p[0]) < 1e-4


def test_closed_cycles_drift_with_plain_pseudo_inverse() -> None:
    """With self_motion_gain = 0 (Whitney's J⁺) the same x cycles are completed (every pose
    reached) but the joints do not all come back: the largest drift over the cycles is at
    least 1e-2 rad (Klein & Huang 1983), and both loops that enclose an area in x drift by more
    than 5× the return tolerance.  The cycle in p alone does not move the arm at all."""
    drifts = {}
    for name in CYCLES:
        result = cycle_run(name, 0.0)
        assert goals_reached_before_each_change(result, len(CYCLES[name]))
        drifts[name] = float(np.max(np.abs(result.theta - THETA0)))
    print(
        "plain J⁺ joint drift after each cycle [rad]: "
        + ", ".join(f"{k} {v:.3g}" for k, v in drifts.items())
    )
    assert max(drifts.values()) >= DRIFT_MIN
    assert drifts["p_cycle"] < 1e-9
    for name in ("position_square", "orientation_loop"):
        assert drifts[name] > 5 * RETURN_TOL


def test_self_motion_parameter_q_need_not_return_while_p_does() -> None:
    """q integrates B θ̇ with a varying B (Eq. 26), so it is path dependent: after the x₆–p loop
    q ends away from 0 (paper Table 5: −0.0887 rad) while p and the joints return; after the p
    cycle at a fixed pose q comes back much closer (Table 3: −0.0006 rad)."""
    loop = cycle_run("x6_and_p_loop", 1.0)
    cycle = cycle_run("p_cycle", 1.0)
    q_loop, q_cycle = float(loop.info.q[0]), float(cycle.info.q[0])
    print(f"q after the x6–p loop {q_loop:+.4f} rad, after the p cycle {q_cycle:+.4f} rad")
    assert abs(q_loop) > 1e-2
    assert abs(q_cycle) < abs(q_loop) / 5
    assert abs(loop.info.p[0]) < 1e-4
