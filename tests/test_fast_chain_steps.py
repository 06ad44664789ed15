"""The fast kernel steps while anchors lie below the active one (k₀ = 1, the anchor chain of
:mod:`selfmotion.coordinates`).

On a step with a non-empty chain on which nothing happens to the chain (no unwind, no push)
the reference step is the one-anchor step, p = p* + C (θ − θ*) on the active anchor.  The
kernel tells such steps apart by the first test of ``coordinates._unwound`` at θ, evaluated
with the anchor just below the active one that ``FastController`` writes into the out part
(``convert.chain_to_out``), and hands every step where it may hold to the reference (with a
margin toward the reference, ``_kernels._UNWIND_MARGIN``); pushes were hand-overs already.

Oracles: ``Controller.step`` at every step of closed loops with a non-empty chain (K-1207
p 0 → 2 → 0 cycles at a fixed pose, from issue 16's start and from random starts; random
reachable goals from mid-range on the iiwa14 and the Gen3, as ``benchmarks/bench_step.py``
runs them) on both fast APIs, to 1e-10; and ``coordinates._unwound`` itself on random
(chain, θ) cases, ties at a crease value of exactly 0 among them.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

pytest.importorskip("numba", reason="the fast path needs numba (the 'fast' extra)")

import selfmotion as sm
from selfmotion import fast
from selfmotion.coordinates import Anchor, AnchorChain, _unwound, align_null_basis
from selfmotion.fast._numba import STEP, load_kernels
from selfmotion.fast.convert import CompiledStep, chain_to_out, state_to_buffer
from selfmotion.nullspace import null_space_unchecked
from test_fast import assert_close, assert_step_equal
from test_fast_anchor_chain import ISSUE16_THETA0, assert_chain_equal

K = load_kernels(STEP)
DT = 1 / 60


class CountingController:
    """A reference controller that counts the steps it runs (the object API's hand-overs)."""

    def __init__(self, inner: sm.Controller) -> None:
        self.inner = inner
        self.steps = 0

    def step(self, *args: Any) -> Any:
        self.steps += 1
        return self.inner.step(*args)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


@dataclasses.dataclass
class Counts:
    """Steps of a run by what happened to the chain and where they ran."""

    chain_steps: int = 0  # steps that began with anchors below the active one
    kernel_workspace: int = 0  # of them, run by the kernel (step_arrays)
    kernel_objects: int = 0  # of them, run by the kernel (step)
    unwinds: int = 0  # steps on which the reference unwound an anchor
    pushes: int = 0  # steps on which the reference pushed one (a re-anchoring)

    def add(self, other: Counts) -> None:
        for field in dataclasses.fields(self):
            setattr(self, field.name, getattr(self, field.name) + getattr(other, field.name))


def run_loop(
    robot: sm.Chain,
    theta0: np.ndarray,
    goals: list[tuple[sm.ArmGoal, int]],
    rebuild: bool = True,
) -> Counts:
    """Drive an ideal arm (θ += θ̇ dt or θ = the position command) from θ₀ through ``goals``
    ((goal, steps) in turn) with the reference; at every step the object API (from the
    reference's state) and a workspace (on its own state) take the same θ and must give the
    reference's step from that state to 1e-10 — the workspace's own state, so that rounding
    differences do not add up over the run — and every unwind and push must be the
    reference's."""
    ref = sm.Controller(robot)
    fst = fast.FastController(robot)
    fst_objects = fast.FastController(robot)
    counting = CountingController(fst_objects.reference)
    fst_objects.reference = counting  # type: ignore[assignment]
    state = ref.start(theta0)
    ws = fst.start_arrays(theta0)
    theta = theta0.copy()
    counts = Counts()
    for goal, steps in goals:
        ws.set_goal(goal)
        for _ in range(steps):
            case = (ref, goal, theta, DT)
            depth, anchors = state.tracker.chain.depth, state.tracker.anchors
            before_objects = counting.steps
            expected = ref.step(state, goal, theta, DT)
            got = fst_objects.step(state, goal, theta, DT)
            assert_step_equal(got, expected, case)
            assert_chain_equal(got[1].tracker.chain, expected[1].tracker.chain)
            assert (got[2].anchor_depth, got[2].branch_kept) == (
                expected[2].anchor_depth,
                expected[2].branch_kept,
            )
            # The workspace on its own state.
            ws_state = ws.to_state()
            ws_chain, before_ws = ws.chain, ws.reference_steps
            ws_expected = ref.step(ws_state, goal, theta, DT)
            fst.step_arrays(ws, theta, DT)
            ws_command, ws_new, ws_info = ws_expected
            if ws_info.rank == robot.m:
                result = (sm.JointCommand(ws.mode, ws.command), ws.to_state(), ws.step_info())
                assert_step_equal(result, ws_expected, (ref, goal, theta, DT))
            else:
                # J lost rank: the state buffer keeps B's first k₀ rows only (the reference's
                # step ran; its command and p, q are the workspace's).
                assert ws.mode == ws_command.mode and ws.path == fast.PATH_REFERENCE
                assert_close(ws.command, ws_command.values, "command")
                assert_close(ws.p, ws_new.tracker.p, "p")
                assert_close(ws.q, ws_new.tracker.q, "q")
            assert_chain_equal(ws.chain, ws_new.tracker.chain)
            assert ws.step_info().anchor_depth == ws_info.anchor_depth
            # Where each ran.
            if depth:
                counts.chain_steps += 1
                counts.kernel_objects += counting.steps == before_objects
            on_kernel = ws.reference_steps == before_ws
            if ws_chain.depth:
                counts.kernel_workspace += on_kernel
                if on_kernel:
                    assert ws.chain is ws_chain  # nothing happened to the chain
            info = expected[2]
            unwound, pushed = info.anchor_depth < depth, info.anchors > anchors
            counts.unwinds += unwound
            counts.pushes += pushed
            if unwound or pushed:
                assert counting.steps == before_objects + 1, "an unwind or push on the kernel"
            if ws_info.anchor_depth < ws_chain.depth or ws_info.anchors > ws_state.tracker.anchors:
                assert ws.reference_steps == before_ws + 1, "an unwind or push on the kernel"
            state = expected[1]
            if rebuild and depth and info.anchor_depth:
                # A workspace rebuilt from the reference state mid-chain carries on the same.
                ws = fst.arrays_from_state(state)
                ws.set_goal(goal)
                rebuild = False
            command = expected[0]
            if command.mode == "velocity":
                theta = theta + command.values * DT
            elif command.mode == "position":
                theta = command.values.copy()
    return counts


def p_cycle_goals(robot: sm.Chain, theta0: np.ndarray, steps: int) -> list[tuple[Any, int]]:
    pose = robot.fk(theta0)
    return [(sm.ArmGoal(pose=pose, p=[2.0]), steps), (sm.ArmGoal(pose=pose, p=[0.0]), steps)]


def random_goal_loops(arm: str, goals: int, steps: int) -> Counts:
    """Random reachable goals from mid-range (benchmarks/bench_step.py's pose_first_share)."""
    robot = getattr(sm.models, arm)()
    rng = np.random.default_rng(3)
    lim = robot.position_limits
    with np.errstate(invalid="ignore"):  # inf − inf of an unlimited joint, not used
        mid = np.where(np.isfinite(lim).all(axis=1), lim.mean(axis=1), 0.0)
    counts = Counts()
    for _ in range(goals):
        goal_theta = robot.random_configurations(1, rng)[0]
        goal = sm.ArmGoal(pose=robot.fk(goal_theta), p=rng.uniform(-1, 1, size=1))
        counts.add(run_loop(robot, mid, [(goal, steps)]))
    return counts


def report(label: str, counts: Counts) -> None:
    print(
        f"{label}: {counts.chain_steps} steps with anchors below the active one, "
        f"{counts.kernel_workspace} of them on the kernel (workspace), "
        f"{counts.kernel_objects} (object API); {counts.unwinds} unwinds, {counts.pushes} "
        "pushes, all on the reference"
    )


def test_issue16_p_cycle_steps_on_the_kernel_between_the_push_and_the_unwind() -> None:
    """Issue 16's K-1207 p 0 → 2 → 0 cycle at a fixed pose (8 s a leg): every step of both
    fast APIs equals the reference's, the steps with a non-empty chain between the
    re-anchoring and the unwind run on the kernel (on main: none), and the unwind and the
    push run on the reference."""
    robot = sm.models.rrc_k1207()
    counts = run_loop(robot, ISSUE16_THETA0, p_cycle_goals(robot, ISSUE16_THETA0, 480))
    report("K-1207 issue 16 p-cycle", counts)
    assert counts.unwinds >= 1 and counts.pushes >= 1
    assert counts.kernel_workspace > 0 and counts.kernel_objects > 0
    assert counts.kernel_workspace >= counts.chain_steps // 2


@pytest.mark.slow
@pytest.mark.parametrize("limits", ["paper_law", "real"])
def test_random_k1207_p_cycle_steps_on_the_kernel_between_unwinds(limits: str) -> None:
    """The one of test_closed_cycles.py's first twelve random K-1207 p-cycles (starts from
    seed 16) that re-anchors (five or six times, four unwinds), on the paper's law and with
    the arm's acceleration limits, as above: every step equal, chain steps on the kernel,
    unwinds and pushes on the reference."""
    robot = sm.models.rrc_k1207()
    theta0 = robot.random_configurations(12, np.random.default_rng(16), margin=0.1)[11]
    if limits == "paper_law":
        robot = robot.with_limits(acceleration_limits=np.full(robot.n, np.inf))
    counts = run_loop(robot, theta0, p_cycle_goals(robot, theta0, 480))
    report(f"K-1207 random p-cycle ({limits})", counts)
    assert counts.unwinds >= 1 and counts.pushes >= 1
    assert counts.kernel_workspace > 0 and counts.kernel_objects > 0


@pytest.mark.parametrize("arm", [pytest.param("iiwa14", marks=pytest.mark.slow), "gen3"])
def test_random_goals_from_mid_range_step_on_the_kernel_with_a_chain(arm: str) -> None:
    """Random reachable goals from mid-range (as bench_step.py, where the chain was the
    reason for 93 % / 88 % of the iiwa14's / Gen3's steps on the reference): every step equal
    to the reference's, steps with a non-empty chain on the kernel (on main: none)."""
    counts = random_goal_loops(arm, 1, 400)
    report(arm, counts)
    assert counts.chain_steps > 0
    assert counts.kernel_workspace > 0 and counts.kernel_objects > 0


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["rrc_k1207", "panda", "iiwa14", "gen3"])
def test_random_goals_from_mid_range_step_on_the_kernel_with_a_chain_long(arm: str) -> None:
    """As above, four goals of 600 steps on each arm (bench_step.py's first four)."""
    counts = random_goal_loops(arm, 4, 600)
    report(f"{arm} (4 goals x 600 steps)", counts)
    assert counts.chain_steps > 0 and counts.kernel_workspace > 0


# ------------------------------------------------------------------------------ stage pair
def unwind_case(
    robot: sm.Chain, cs: CompiledStep, rng: np.random.Generator, tie: bool
) -> tuple[sm.ControllerState, AnchorChain, np.ndarray]:
    """A state whose active anchor (C_a at θ*_a, p*_a) has one anchor below (C_b, θ*_b, p*_b)
    glued at θ*_a (p*_a = p_b(θ*_a)), both C near the null space at θ*_a so either aligns
    better, a random side, and θ a small move away.  ``tie``: θ = θ*_a = θ*_b and p*_b = p*_a,
    so the crease value is exactly 0 (and toward · C_a (θ − θ*_a) exactly 0)."""
    n = robot.n
    theta_a = robot.random_configurations(1, rng, margin=0.1)[0]
    V0 = null_space_unchecked(robot.task_jacobian(theta_a), 1e-10).V[:, 0]

    def near_null(spread: float) -> np.ndarray:
        row = V0 + spread * rng.normal(size=n)
        row = row / np.linalg.norm(row)
        return row if row @ V0 > 0.25 else V0.copy()

    C_a = near_null(rng.uniform(0.0, 0.8))[None]
    C_b = near_null(rng.uniform(0.0, 0.8))[None]
    if rng.random() < 1 / 3:
        C_b = -C_b  # B aligned to it turns back from B_prev (≈ +V): an unwind there waits
    p_a = rng.uniform(-2.0, 2.0, size=1)
    if tie:
        theta_b, theta = theta_a.copy(), theta_a.copy()
        p_b = p_a.copy()
    else:
        theta_b = theta_a + rng.normal(scale=0.2, size=n)
        theta = theta_a + rng.normal(scale=10.0 ** rng.uniform(-4, -1), size=n)
        p_b = p_a - C_b @ (theta_a - theta_b)
    lim = robot.position_limits
    theta = np.clip(theta, lim[:, 0], lim[:, 1])
    toward = np.array([1.0 if rng.random() < 0.5 else -1.0])
    below = Anchor(C=C_b, theta=theta_b, p=p_b, toward=np.zeros(0))
    chain = AnchorChain(passed=(below,), toward=toward)
    start = sm.Controller(robot, cs.options).start(theta_a, C=C_a)
    tracker = dataclasses.replace(start.tracker, p_anchor=p_a, p=p_a.copy(), chain=chain)
    return dataclasses.replace(start, tracker=tracker), chain, theta


def test_kernel_unwind_test_equals_coordinates_unwound() -> None:
    """On 400 random (chain, θ) cases on the K-1207 (58 ties at crease value exactly 0; a third
    of them with an anchor below whose aligned B turns back, where the unwind waits): the
    kernel flags an unwind (O_UNWIND, OUTSIDE) wherever ``coordinates._unwound`` unwinds, and
    nowhere else outside the margin band (|crease|, the cosines' difference, |V·C_{a−1}| and
    |B_prev·B| within ``_UNWIND_MARGIN``): a waiting unwind is the kernel's step; ties are
    handed to the reference, and FastController's step there equals ``Controller.step``."""
    robot = sm.models.rrc_k1207()
    cs = CompiledStep.build(robot, sm.ControllerOptions(), K)
    ctrl = sm.Controller(robot, cs.options)
    fst = fast.FastController(robot)
    rng = np.random.default_rng(11)
    margin = K._UNWIND_MARGIN
    ratio = max(cs.model[K.H_FAST_RATIO], cs.model[K.H_RANK_RTOL])
    tally = {"unwind": 0, "wait": 0, "keep": 0, "band": 0, "tie": 0, "outside": 0}
    for i in range(400):
        tie = i % 7 == 0
        state, chain, theta = unwind_case(robot, cs, rng, tie)
        buffer = np.zeros(cs.layout.buffer_size)
        state_to_buffer(cs, state, buffer[: cs.layout.state_size])
        out = cs.parts(buffer)[2]
        assert chain_to_out(cs, chain, out)
        code = int(K.step_kernel(cs.model, buffer, theta, 0.01))
        flagged = out[cs.index(K.O_UNWIND)] != 0.0
        tr = state.tracker
        sv = out[cs.slot(K.O_SV)]
        if (
            code == K.OUTSIDE
            and not flagged
            and out[cs.index(K.O_SV_VALID)] != 0.0
            and not sv[-1] > ratio * (1.0 + 1e-6) * sv[0]
        ):
            tally["outside"] += 1  # J near rank deficient: the switch rule, before the test
            continue
        ns = null_space_unchecked(robot.task_jacobian(theta), cs.options.tracker.rank_rtol)
        B_prev = tr.B[:1]  # the previous step's B (S_B0)
        *_, unwound = _unwound(tr.C, tr.theta_anchor, tr.p_anchor, chain, theta, ns.V, B_prev)
        due = unwound.depth < chain.depth
        step = tr.C @ (theta - tr.theta_anchor)
        crease = float(chain.toward @ (tr.p_anchor + step - chain.passed[-1].p_at(theta)))
        side = float(chain.toward @ step)
        cos_a = align_null_basis(ns.V, tr.C)[1][0]
        B_b, (cos_b,) = align_null_basis(ns.V, chain.passed[-1].C)
        test = crease < 0.0 or (side < 0.0 and cos_b >= cos_a)
        wait = test and float(B_prev[0] @ B_b[0]) <= 0.0
        band = (
            abs(crease) < margin
            or (side < margin and abs(cos_b - cos_a) < margin)
            or (abs(cos_b) < 2 * margin or abs(float(B_prev[0] @ B_b[0])) < 2 * margin)
        )
        if due:
            assert flagged and code == K.OUTSIDE, f"case {i}: _unwound unwinds, kernel does not"
        elif not band:
            assert not flagged, f"case {i}: kernel flags an unwind _unwound does not make"
        if tie:
            # Handed over, unless B aligned to the anchor below clearly turns back (then the
            # unwind would wait whatever the test says).
            turned = float(B_prev[0] @ B_b[0]) < -2 * margin
            assert crease == 0.0 and band and not due, f"case {i}: tie"
            assert flagged != turned, f"case {i}: tie"
            ws = fst.arrays_from_state(state)
            fst.step_arrays(ws, theta, DT)
            expected = ctrl.step(state, None, theta, DT)
            assert (ws.path == fast.PATH_REFERENCE) == flagged
            assert_chain_equal(ws.chain, expected[1].tracker.chain)
            np.testing.assert_allclose(ws.p, expected[1].tracker.p, rtol=0, atol=1e-12)
        if wait and not band:
            assert not due and not flagged, f"case {i}: the unwind waits"
        kind = "tie" if tie else "band" if band else "unwind" if due else "wait" if wait else "keep"
        tally[kind] += 1
    print(f"unwind test vs coordinates._unwound: {tally}")
    assert tally["unwind"] >= 40 and tally["keep"] >= 40 and tally["tie"] >= 50
    assert tally["wait"] >= 20
