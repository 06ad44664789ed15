"""The fast path through re-anchorings and unwinds of the anchor chain (issue 16).

The kernel of :mod:`selfmotion.fast` keeps one anchor in its flat state buffer (and, for k₀ = 1,
the anchor below it in the out part, for its unwind test); a re-anchoring and an unwind run the
reference step (``PATH_REFERENCE``), the steps between them the kernel, and the chain travels
with the workspace between the buffer and the ``ControllerState``.  Oracle:
``selfmotion.Controller.step`` at every step of issue 16's K-1207 loop (p 0 → 2 → 0 at a fixed
pose, one re-anchoring, one unwind), to 1e-10 relative to max(1, |reference|).  Run time: about
35 s on the shared 2-core machine (kernels cached).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

pytest.importorskip("numba", reason="the fast path needs numba (the 'fast' extra)")

import selfmotion as sm
from selfmotion import fast
from selfmotion.coordinates import AnchorChain

TOL = 1e-10
ISSUE16_THETA0 = np.array([0.2101, -0.2644, 2.5989, 2.4524, 1.6853, 0.9266, 1.9608])
DT = 1 / 60


def assert_close(got: Any, want: Any, what: str) -> None:
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    assert got.shape == want.shape, what
    scale = np.maximum(1.0, np.abs(want))
    assert np.all(np.abs(got - want) <= TOL * scale), f"{what}: {got} != {want}"


def assert_chain_equal(chain: AnchorChain, ref: AnchorChain) -> None:
    assert chain.depth == ref.depth
    assert chain.branch_kept == ref.branch_kept and chain.detail == ref.detail
    assert_close(chain.toward, ref.toward, "toward")
    for anchor, anchor_ref in zip(chain.passed, ref.passed, strict=True):
        for name in ("C", "theta", "p", "toward"):
            assert_close(getattr(anchor, name), getattr(anchor_ref, name), f"anchor.{name}")


def test_issue16_loop_on_both_fast_apis_equals_the_reference_at_every_step() -> None:
    """The object API and the workspace follow the reference step for step through the
    re-anchoring and the unwind: commands, p, q, anchors, the anchor chain and the branch flag
    equal to 1e-10; the re-anchoring step and the unwind ran the reference (PATH_REFERENCE),
    the steps before the re-anchoring, between it and the unwind and after the unwind the
    kernel; a workspace rebuilt from a state in the middle of the chain continues the same."""
    robot = sm.models.rrc_k1207()
    ref = sm.Controller(robot)
    fst = fast.FastController(robot)
    pose = robot.fk(ISSUE16_THETA0)
    goals = (sm.ArmGoal(pose=pose, p=[2.0]), sm.ArmGoal(pose=pose, p=[0.0]))
    theta = ISSUE16_THETA0.copy()
    state_ref = state_fast = ref.start(theta)
    ws = fst.start_arrays(theta)
    paths: dict[str, set[int]] = {
        "trivial": set(),
        "chain": set(),
        "reanchor": set(),
        "unwind": set(),
    }
    rebuilt = False
    for step in range(960):
        goal = goals[step // 480]
        if step % 480 == 0:
            ws.set_goal(goal)
        before = state_ref.tracker.anchors
        depth_before = state_ref.tracker.chain.depth
        expected = ref.step(state_ref, goal, theta, DT)
        command, state_fast, info = fst.step(state_fast, goal, theta, DT)
        fst.step_arrays(ws, theta, DT)
        ref_command, state_ref, ref_info = expected
        assert command.mode == ref_command.mode == ws.mode
        assert_close(command.values, ref_command.values, "command")
        assert_close(ws.command, ref_command.values, "workspace command")
        for name in ("p", "q", "cos_mu", "epsilon", "goal_time"):
            assert_close(getattr(info, name), getattr(ref_info, name), name)
        assert_close(ws.p, ref_info.p, "workspace p")
        for name in ("anchors", "anchor_depth", "branch_kept", "branch_detail", "status"):
            assert getattr(info, name) == getattr(ref_info, name), name
        ws_info = ws.step_info()
        assert (ws_info.anchors, ws_info.anchor_depth, ws_info.branch_kept) == (
            ref_info.anchors,
            ref_info.anchor_depth,
            ref_info.branch_kept,
        )
        assert_chain_equal(state_fast.tracker.chain, state_ref.tracker.chain)
        assert_chain_equal(ws.to_state().tracker.chain, state_ref.tracker.chain)
        kind = (
            "reanchor"
            if ref_info.anchors > before
            else "unwind"
            if ref_info.anchor_depth < depth_before
            else ("chain" if ref_info.anchor_depth else "trivial")
        )
        paths[kind].add(ws.path)
        if ref_info.anchor_depth and not rebuilt:
            # A workspace built from the reference state carries the chain on.
            ws = fst.arrays_from_state(state_ref)
            ws.set_goal(goal)
            rebuilt = True
        if ref_command.mode == "velocity":
            theta = theta + ref_command.values * DT
        elif ref_command.mode == "position":
            theta = ref_command.values.copy()
    assert state_ref.tracker.anchors == 1 and state_ref.tracker.chain.depth == 0 and rebuilt
    assert float(np.max(np.abs(theta - ISSUE16_THETA0))) < 1e-6
    print(f"workspace paths by kind of step: { {k: sorted(v) for k, v in paths.items()} }")
    assert paths["reanchor"] == {fast.PATH_REFERENCE}
    assert paths["unwind"] == {fast.PATH_REFERENCE}
    # Between them nothing happens to the chain: the kernel steps (its unwind test fails).
    assert paths["chain"] & {fast.PATH_QR, fast.PATH_SVD}
    assert paths["trivial"] & {fast.PATH_QR, fast.PATH_SVD}


def test_kernel_hands_a_due_reanchoring_to_the_reference() -> None:
    """A state whose C is 0.19 from the null space (below the 0.2 threshold): the fast step
    re-anchors exactly as the reference does (C = B, one anchor pushed) and reports
    PATH_REFERENCE; the kernel never moves C itself."""
    robot = sm.models.rrc_k1207()
    theta = np.array([0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3])
    V = sm.null_space(robot.task_jacobian(theta)).V[:, 0]
    row = robot.task_jacobian(theta)[0]
    u = row - (row @ V) * V
    C = 0.19 * V + np.sqrt(1 - 0.19**2) * u / np.linalg.norm(u)
    ref = sm.Controller(robot)
    fst = fast.FastController(robot)
    goal = sm.ArmGoal(pose=robot.fk(theta), p=[0.0])
    state = ref.start(theta, C=C[None])
    ws = fst.arrays_from_state(state)
    ws.set_goal(goal)
    fst.step_arrays(ws, theta, DT)
    _, state_ref, info_ref = ref.step(state, goal, theta, DT)
    _, state_fast, info_fast = fst.step(state, goal, theta, DT)
    assert info_ref.anchors == info_fast.anchors == ws.anchors == 1
    assert ws.path == fast.PATH_REFERENCE
    for tracker in (state_fast.tracker, ws.to_state().tracker):
        assert_close(tracker.C, state_ref.tracker.C, "C")
        assert_chain_equal(tracker.chain, state_ref.tracker.chain)
    np.testing.assert_array_equal(state_ref.tracker.C, state_ref.tracker.B)
