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

Past a re-anchoring p is still one function of θ — the anchor chain, unwound on the way back
(selfmotion.coordinates) — so cycles in p that re-anchor close too (issue 16): the issue's
K-1207 loop, and random p 0 → 2 → 0 cycles at a fixed pose on four arms, on an ideal kinematic
arm (θ += θ̇ dt, or θ = the position command) at 60 Hz, under the paper's law and with the
arms' acceleration limits.  Issue 11 §2: an acceleration-limited near-singular cycle and a
loop in (x, p) from the same start that ended on another branch before the fix return.

Run time: about 100 s of CPU on the 2-core machine (the random cycles 75 s of it, both kinds of
limits); ``--run-slow`` adds the 160-cycle variants (the arms' real limits), about 6 min.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest

import selfmotion as sm
from selfmotion.control.codes import StatusCode
from selfmotion.fast import FastController
from selfmotion.lockstep import GoalEvent, LockstepResult, run_lockstep

THETA0 = np.array([0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3])
HOLD_S = 4.0
#: How far the joints may end from θ₀ after a closed cycle [rad]: position commands near the
#: goal converge far below the 1e-4 goal tolerances, so the cycles close to rounding.
RETURN_TOL = 1e-9
#: A drift that plainly does not close a cycle [rad] (plain J⁺).
OPEN_DRIFT = 5e-3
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
    are back at θ₀ within 1e-9 rad, with p back at 0."""
    result = cycle_run(name, 1.0)
    assert goals_reached_before_each_change(result, len(CYCLES[name]))
    error = float(np.max(np.abs(result.theta - THETA0)))
    print(f"{name}: |θ_end − θ₀|_max = {error:.2e} rad, p_end = {result.info.p[0]:+.2e}")
    assert error < RETURN_TOL
    assert abs(result.info.p[0]) < 1e-4


@pytest.mark.slow
def test_closed_cycles_drift_with_plain_pseudo_inverse() -> None:
    """With self_motion_gain = 0 (Whitney's J⁺) the same x cycles are completed (every pose
    reached) but the joints do not all come back: the largest drift over the cycles is at
    least 1e-2 rad (Klein & Huang 1983), and both loops that enclose an area in x drift by more
    than 5e-3 rad.  The cycle in p alone does not move the arm at all."""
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
        assert drifts[name] > OPEN_DRIFT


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


# ---------------------------------------------------------------- re-anchoring (issue 16)
#: The K-1207 start of issue 16: its p 0 → 2 → 0 cycle at a fixed pose re-anchors once
#: (cos μ < 0.2) and, before the anchor chain, ended 0.607 rad from θ₀.
ISSUE16_THETA0 = np.array([0.2101, -0.2644, 2.5989, 2.4524, 1.6853, 0.9266, 1.9608])
#: How close a closed cycle must bring the joints back [rad].
CHAIN_RETURN_TOL = 1e-6
#: An ideal kinematic arm at the paper's 60 Hz: θ += θ̇ dt, or θ = the position command.
DT = 1 / 60
#: σ_min / σ_max of J below which the controller damps E (ControllerOptions default).
DAMPING_RATIO = sm.ControllerOptions().singular_threshold
CYCLE_ARMS = ("rrc_k1207", "panda", "iiwa14", "gen3")


@dataclasses.dataclass
class PCycle:
    """One p 0 → p_top → 0 cycle at a fixed pose on an ideal kinematic arm."""

    theta0: np.ndarray
    theta_end: np.ndarray
    anchors: int
    unwinds: int
    depth_end: int
    branch_kept: bool
    statuses: tuple[str, str]
    min_ratio: float  # the least σ_min / σ_max of J over the cycle
    unwind_ratio: float  # the largest |Δp| / |Δθ| on a step that unwound (and did not push)
    recovered: bool = False  # the recovery stage (control/recovery.py) moved the arm

    @property
    def error(self) -> float:
        return float(np.max(np.abs(self.theta_end - self.theta0)))

    @property
    def well_conditioned(self) -> bool:
        """J undamped at every step: σ_min ≥ singular_threshold · σ_max, so E = J⁺ holds the
        pose exactly (Eq. 38) and K_C = [J; C] is invertible with margin along the cycle."""
        return self.min_ratio >= DAMPING_RATIO


def p_cycle(
    controller: sm.Controller | FastController,
    theta0: np.ndarray,
    p_top: float = 2.0,
    leg_s: float = 8.0,
    settle_steps: int | None = 30,
) -> PCycle:
    """Drive p to p_top and back to 0 at the pose of θ₀; a leg ends after ``leg_s`` or, with
    ``settle_steps``, once the goal has been "reached" that many steps in a row (or is
    "unreachable")."""
    robot = controller.robot
    pose = robot.fk(theta0)
    state = controller.start(theta0)
    theta = theta0.copy()
    unwinds, unwind_ratio, min_ratio = 0, 0.0, math.inf
    recovered = False
    statuses = []
    for p_goal in (p_top, 0.0):
        goal = sm.ArmGoal(pose=pose, p=[p_goal])
        reached = 0
        for _ in range(round(leg_s / DT)):
            depth, anchors = state.tracker.chain.depth, state.tracker.anchors
            p_before, theta_before = state.p.copy(), state.theta.copy()
            command, state, info = controller.step(state, goal, theta, DT)
            recovered |= bool(info.recovery)
            sv = state.tracker.null.singular_values
            min_ratio = min(min_ratio, float(sv[-1] / sv[0]))
            if info.anchor_depth < depth and info.anchors == anchors:  # unwound, no new anchor
                unwinds += 1
                step = float(np.linalg.norm(state.theta - theta_before))
                unwind_ratio = max(unwind_ratio, float(np.linalg.norm(info.p - p_before)) / step)
            if command.mode == "velocity":
                theta = theta + command.values * DT
            elif command.mode == "position":
                theta = command.values.copy()
            reached = reached + 1 if info.status == "reached" else 0
            if settle_steps is not None and (
                reached > settle_steps or info.status == "unreachable"
            ):
                break
        statuses.append(info.status)
    return PCycle(
        theta0=theta0,
        theta_end=theta,
        anchors=info.anchors,
        unwinds=unwinds,
        depth_end=info.anchor_depth,
        branch_kept=info.branch_kept,
        statuses=(statuses[0], statuses[1]),
        min_ratio=min_ratio,
        unwind_ratio=unwind_ratio,
        recovered=recovered,
    )


def test_issue16_cycle_in_p_returns_the_joints_after_a_reanchoring() -> None:
    """Issue 16's loop: from its θ₀ on the K-1207, p → 2 and back to 0 at the same pose, 8 s
    each, with the reference controller.  The cycle re-anchors (cos μ < 0.2) and unwinds that
    anchor on the way back; the joints end within 1e-6 rad of θ₀ (0.607 rad before the anchor
    chain) with the hand on its pose, the chain empty, and the branch reported kept; p is
    continuous at the unwind (|Δp| ≤ |Δθ| on that step)."""
    robot = sm.models.rrc_k1207()
    cycle = p_cycle(sm.Controller(robot), ISSUE16_THETA0, settle_steps=None)
    hand = float(np.linalg.norm(robot.fk(cycle.theta_end)[:3, 3] - robot.fk(ISSUE16_THETA0)[:3, 3]))
    print(
        f"issue 16 loop: {cycle.anchors} re-anchoring(s), {cycle.unwinds} unwind(s), "
        f"|θ_end − θ₀|_max = {cycle.error:.2e} rad, hand {hand:.1e} m, "
        f"|Δp|/|Δθ| at the unwind {cycle.unwind_ratio:.3f}"
    )
    assert cycle.anchors >= 1 and cycle.unwinds >= 1 and cycle.depth_end == 0
    assert cycle.statuses == ("reached", "reached") and cycle.branch_kept
    assert cycle.error < CHAIN_RETURN_TOL
    assert hand < 1e-9
    assert cycle.unwind_ratio <= 1.0 + 1e-12


def paper_law_robot(arm: str) -> sm.Chain:
    """The built-in model without joint acceleration limits: the paper's law (Sec. 2.4) has
    none."""
    robot: sm.Chain = getattr(sm.models, arm)()
    return robot.with_limits(acceleration_limits=np.full(robot.n, np.inf))


#: The models the random cycles run on: the paper's law (no acceleration limits) and the
#: arms as built in, with their acceleration limits (the acceleration stage and the null bound
#: at work; see :func:`test_an_acceleration_limited_near_singular_cycle_returns`).
LIMITS = ("paper_law", "real")


def cycle_robot(arm: str, limits: str) -> sm.Chain:
    robot: sm.Chain = paper_law_robot(arm) if limits == "paper_law" else getattr(sm.models, arm)()
    return robot


def random_p_cycles(arm: str, count: int, limits: str) -> list[PCycle]:
    robot = cycle_robot(arm, limits)
    controller = fast_controller(arm, limits)
    starts = robot.random_configurations(count, np.random.default_rng(16), margin=0.1)
    return [p_cycle(controller, theta0) for theta0 in starts]


@functools.cache
def fast_controller(arm: str, limits: str) -> FastController:
    return FastController(cycle_robot(arm, limits))


def check_random_p_cycles(arm: str, cycles: list[PCycle]) -> None:
    """Every well-conditioned cycle (J undamped at every step) returns to θ₀ within 1e-6 rad
    with its chain unwound, p continuous at every unwind (|Δp| ≤ |Δθ|) and the branch reported
    kept; a cycle that ends elsewhere passed the damped band of J, or its pose-first step got
    stuck and the recovery stage moved the arm to another IK solution on purpose
    (control/recovery.py), and reports branch_kept = False — none ends elsewhere silently.
    The numbers of each kind are printed."""
    moved = [c for c in cycles if c.recovered]
    good = [c for c in cycles if c.well_conditioned and not c.recovered]
    off = [c for c in cycles if c.error >= CHAIN_RETURN_TOL]
    print(
        f"{arm}: {len(cycles)} cycles p 0 → 2 → 0, {sum(c.anchors > 0 for c in cycles)} "
        f"re-anchored ({sum(c.anchors > 0 for c in good)} of them well conditioned), "
        f"{sum(c.unwinds for c in cycles)} unwinds; well conditioned {len(good)}, "
        f"of which off θ₀: {sum(c.error >= CHAIN_RETURN_TOL for c in good)} "
        f"(max error {max((c.error for c in good), default=0.0):.1e} rad); "
        f"off θ₀ overall {len(off)}, flagged branch_kept = False "
        f"{sum(not c.branch_kept for c in off)}, "
        f"ending unreachable {sum('unreachable' in c.statuses for c in off)}; "
        f"max |Δp|/|Δθ| at an unwind {max((c.unwind_ratio for c in good), default=0.0):.3f}; "
        f"moved by the recovery stage {len(moved)}"
    )
    for c in good:
        assert c.error < CHAIN_RETURN_TOL, (arm, c)
        assert c.depth_end == 0 and c.branch_kept
        assert c.unwind_ratio <= 1.0 + 1e-12
    for c in off:
        assert (c.recovered or not c.well_conditioned) and not c.branch_kept, (arm, c)


@pytest.mark.parametrize("limits", LIMITS)
@pytest.mark.parametrize("arm", CYCLE_ARMS)
def test_random_p_cycles_return_the_joints(arm: str, limits: str) -> None:
    """12 random starts per arm (160 with ``--run-slow``, below; inside the limits by 0.1 rad),
    p 0 → 2 → 0 at the start pose on an ideal kinematic arm at 60 Hz with the fast controller
    (the reference wherever a re-anchoring or an anchor chain is involved), under the paper's
    law and with the arm's acceleration limits: see :func:`check_random_p_cycles`."""
    check_random_p_cycles(arm, random_p_cycles(arm, 12, limits))


@pytest.mark.slow
@pytest.mark.parametrize("arm", CYCLE_ARMS)
def test_random_p_cycles_return_the_joints_160(arm: str) -> None:
    """The same for 160 random starts per arm (issue 16's count), with the arm's acceleration
    limits (before issue 11 §2's fix, start 149 of the K-1207 ended 0.19 rad off, silently)."""
    check_random_p_cycles(arm, random_p_cycles(arm, 160, "real"))


def test_an_acceleration_limited_near_singular_cycle_returns() -> None:
    """Start 149 of the 160 random K-1207 starts, p 0 → 2 → 0 with the model's acceleration
    limits on (the reference controller; issue 11 §2).  Its start transient (σ_min/σ_max
    0.021; the acceleration stage cannot follow the self-motion curve) re-anchored with the
    hand 1 cm off its pose, so the way back missed that anchor's crease (s d fell to 0.029 and
    rose), re-anchored again and ended 0.19 rad from θ₀ with the branch reported kept.  Now,
    with the default options (the null bound keeps the hand within 1 mm, tests/test_null_bound
    .py) the way back crosses the crease (|Δp| ≤ |Δθ| at the unwind), and with the null bound
    off the anchor is unwound where the crease was nearest (coordinates, "A crease missed"; p
    jumps there once): either way the joints come back to θ₀ (1e-6 rad) with the chain empty
    and the branch kept."""
    robot = sm.models.rrc_k1207()
    theta0 = robot.random_configurations(160, np.random.default_rng(16), margin=0.1)[149]
    for share in (sm.ControllerOptions().null_acceleration_share, 0.0):
        options = sm.ControllerOptions(null_acceleration_share=share)
        cycle = p_cycle(sm.Controller(robot, options), theta0)
        print(
            f"start 149 with acceleration limits, null bound share {share}: |θ_end − θ₀|_max = "
            f"{cycle.error:.2e} rad (0.19 before the fix), {cycle.anchors} anchor(s), "
            f"{cycle.unwinds} unwind(s), depth {cycle.depth_end}, branch_kept "
            f"{cycle.branch_kept}, statuses {cycle.statuses}, |Δp|/|Δθ| at the unwind "
            f"{cycle.unwind_ratio:.2f}"
        )
        assert cycle.statuses == ("reached", "reached")
        assert cycle.anchors >= 1 and cycle.unwinds >= 1 and cycle.depth_end == 0
        assert cycle.branch_kept
        assert cycle.error < CHAIN_RETURN_TOL
        if share > 0.0:
            assert cycle.unwind_ratio <= 1.0 + 1e-12


@dataclasses.dataclass
class XPLoop:
    """One loop in (x, p) on an ideal kinematic arm: the end, the anchors, the branch flag."""

    theta_end: np.ndarray
    error: float  # max |θ_end − θ₀| [rad]
    anchors: int
    depth_end: int
    branch_kept: bool
    statuses: tuple[str, ...]
    branch_detail: str = ""


def xp_loop(
    controller: sm.Controller | FastController,
    theta0: np.ndarray,
    legs: list[tuple[np.ndarray, float]],
    leg_s: float = 8.0,
    settle_steps: int = 30,
) -> XPLoop:
    """Drive the goals (x₀ + dx, p) of ``legs`` in turn from θ₀, each until it has been
    "reached" ``settle_steps`` steps in a row (or is "unreachable", or ``leg_s`` passed)."""
    x0 = controller.robot.task_coordinates(theta0)
    state = controller.start(theta0)
    theta = theta0.copy()
    statuses = []
    for dx, p_goal in legs:
        goal = sm.ArmGoal(x=x0 + dx, p=[p_goal])
        reached = 0
        for _ in range(round(leg_s / DT)):
            command, state, info = controller.step(state, goal, theta, DT)
            if command.mode == "velocity":
                theta = theta + command.values * DT
            elif command.mode == "position":
                theta = command.values.copy()
            reached = reached + 1 if info.status == "reached" else 0
            if reached > settle_steps or info.status == "unreachable":
                break
        statuses.append(info.status)
    return XPLoop(
        theta_end=theta,
        error=float(np.max(np.abs(theta - theta0))),
        anchors=info.anchors,
        depth_end=info.anchor_depth,
        branch_kept=info.branch_kept,
        statuses=tuple(statuses),
        branch_detail=info.branch_detail,
    )


#: Experiment 4's shape from start 149: p → 2, x₆ + 5 cm, p → 0, x₆ back.
LOOP_149 = [(ZERO, 2.0), (_dx(6, 0.05), 2.0), (_dx(6, 0.05), 0.0), (ZERO, 0.0)]


def test_a_loop_in_x_and_p_that_jumped_branch_returns(monkeypatch: pytest.MonkeyPatch) -> None:
    """Start 149 (above) on the K-1207 with its acceleration limits, experiment 4's loop p → 2,
    x₆ + 0.05 m, p → 0, x₆ back (the reference controller, 60 Hz ideal arm): every goal is
    reached and the joints come back to θ₀ within 1e-9 rad with the chain unwound.  Before the
    fix — the null bound off (share 0) and the chain's crease-missed rule off, as on main —
    the same loop reached every goal too but ended 0.42 rad from θ₀ on another branch, with
    the branch reported kept."""
    robot = sm.models.rrc_k1207()
    theta0 = robot.random_configurations(160, np.random.default_rng(16), margin=0.1)[149]
    now = xp_loop(sm.Controller(robot), theta0, LOOP_149)
    monkeypatch.setattr(sm.coordinates, "_missed_crease", lambda V, C, C_below: False)
    before = xp_loop(
        sm.Controller(robot, sm.ControllerOptions(null_acceleration_share=0.0)), theta0, LOOP_149
    )
    print(
        f"start 149, loop p → 2, x6 + 5 cm, p → 0, x6 back: |θ_end − θ₀|_max = {now.error:.1e} "
        f"rad ({now.anchors} anchor(s), depth {now.depth_end}, statuses {now.statuses}); "
        f"before the fix {before.error:.3f} rad ({before.anchors} anchors, depth "
        f"{before.depth_end}, branch_kept {before.branch_kept}, statuses {before.statuses})"
    )
    assert before.statuses == ("reached",) * 4 and before.error > 0.1 and before.branch_kept
    assert now.statuses == ("reached",) * 4
    assert now.error < RETURN_TOL and now.depth_end == 0 and now.branch_kept


def test_loops_in_x_and_p_that_cannot_return_report_the_branch_lost() -> None:
    """Two loops of experiment 4's shape with the K-1207's acceleration limits that end away
    from θ₀ with every goal reached, and before issue 11 §2 said the branch was kept: from
    start 149 with x₆ − 5 cm the way back passes where the start's C₀ folds (cos μ through 0)
    and a new anchor is stacked on the one whose unwind waits; from start 1 with x₆ + 5 cm p
    yields at a joint limit and the arm re-anchors in the pose-first mode.  Both now end with
    branch_kept false and the reason in branch_detail."""
    robot = sm.models.rrc_k1207()
    starts = robot.random_configurations(160, np.random.default_rng(16), margin=0.1)
    cases = {
        "start 149, x6 − 5 cm": (starts[149], -0.05, "unwind waited"),
        "start 1, x6 + 5 cm": (starts[1], 0.05, "pose-first mode"),
    }
    controller = FastController(robot)
    for name, (theta0, dx6, reason) in cases.items():
        legs = [(ZERO, 2.0), (_dx(6, dx6), 2.0), (_dx(6, dx6), 0.0), (ZERO, 0.0)]
        loop = xp_loop(controller, theta0, legs)
        detail = loop.branch_detail
        print(
            f"{name}: |θ_end − θ₀|_max = {loop.error:.3f} rad, statuses {loop.statuses}, "
            f"branch_kept {loop.branch_kept} ({detail[:60]}…)"
        )
        assert loop.statuses[-1] == "reached" and loop.error > 0.1
        assert not loop.branch_kept and reason in detail
