"""The chord rule of a position step in the kernel (``_kernels._position_target``) against the
reference's ``control.finish.position_target`` (through ``joint_command``), and end to end:
position steps whose chord the rule cuts run in the kernel and equal ``Controller.step``.

The stage pair feeds both the same θ, goal, J, Q and θ̇ (random, with large self-motion steps
near the goal so the rule cuts, and θ̇ at the speed limits so the rescale of the Newton step
binds) on the four 7-joint arms and every task kind the kernel takes (spatial, planar,
point), undamped (E = J⁺ by QR) and damped (E from LAPACK's SVD) — and checks the chord
fraction s, the target and the reported θ̇ to 1e-10 relative to max(1, |reference|).
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

pytest.importorskip("numba", reason="the fast path needs numba (the 'fast' extra)")

import selfmotion as sm
from selfmotion.control import finish
from selfmotion.control.codes import ModeCode
from selfmotion.control.finish import PositionChord, joint_command
from selfmotion.control.limits import JointBounds
from selfmotion.fast import FastController
from selfmotion.fast._numba import load_kernels
from selfmotion.fast.convert import STATUS_NAMES, CompiledStep
from selfmotion.fast.model import FAST_PATH_MIN_RATIO
from selfmotion.nullspace import null_space_unchecked

TOL = 1e-10
K = load_kernels()
ARMS = ("rrc_k1207", "panda", "iiwa14", "gen3")
TASKS = {
    "spatial": None,
    "planar": sm.TaskSpace("planar"),
    "point": sm.TaskSpace("point", (0, 1, 2)),
}
OPTIONS = {
    "undamped": sm.ControllerOptions(),
    "damped": sm.ControllerOptions(singular_threshold=0.3),
}


def arm(name: str, task: str) -> sm.Chain:
    robot: sm.Chain = getattr(sm.models, name)()
    space = TASKS[task]
    if space is None:
        return robot
    return sm.Chain(robot.joints, robot.tool, space, f"{name}_{task}")


def assert_close(actual: object, expected: object, what: str) -> None:
    a = np.asarray(actual, dtype=float)
    b = np.asarray(expected, dtype=float)
    scale = max(1.0, float(np.max(np.abs(b))))
    err = float(np.max(np.abs(a - b)))
    assert err <= TOL * scale, f"{what}: differs by {err:.3g} (scale {scale:.3g})"


def test_chord_share_is_the_kernels_literal() -> None:
    """The kernel copies control.finish.CHORD_SHARE as a literal (numba caches by value)."""
    print(f"CHORD_SHARE {finish.CHORD_SHARE}, kernel {K._CHORD_SHARE}")
    assert K._CHORD_SHARE == finish.CHORD_SHARE


def chord_pair(
    robot: sm.Chain, options: sm.ControllerOptions, count: int, seed: int
) -> Counter[str]:
    """``count`` random position steps through the kernel's command and chord rule and through
    ``joint_command`` with the reference's chord; returns how many were cut and rescaled."""
    cs = CompiledStep.build(robot, options, K)
    k = K
    bounds = JointBounds.of(robot, options.limit_margin)
    rng = np.random.default_rng(seed)
    seen: Counter[str] = Counter()
    moving = STATUS_NAMES.index("moving")
    while seen["steps"] < count:
        theta = robot.random_configurations(1, rng, margin=0.05)[0]
        J = robot.task_jacobian(theta)
        ns = null_space_unchecked(J, options.tracker.rank_rtol)
        sv = ns.singular_values
        if not sv[-1] > FAST_PATH_MIN_RATIO * (1.0 + 1e-6) * sv[0]:
            continue  # outside the fast path's domain (the reference steps there)
        damped = sv[-1] < options.singular_threshold * (1.0 + 1e-6) * sv[0]
        pose_scale = float(rng.choice([1e-3, 1e-2, 3e-2, 0.1]))
        T_goal = robot.fk(theta + rng.normal(scale=pose_scale, size=robot.n))
        Q = robot.task.error(T_goal, robot.fk(theta))
        # A task step toward the goal and a self-motion step of up to about 1 rad.
        null = ns.V @ rng.normal(scale=rng.choice([0.01, 0.05, 0.2, 0.6]), size=ns.V.shape[1])
        step = ns.pinv @ Q + null
        horizon = float(rng.choice([1.0 / options.gain, 0.072]))
        # Half the steps near the speed limits (there the Newton step's rescale binds).
        reach = float(np.max(np.abs(step) / (bounds.speed * horizon)))
        share = rng.uniform(0.9, 1.0) if rng.random() < 0.5 else rng.uniform(0.2, 1.0)
        step = step * (share / reach)
        rate = step / horizon
        buffer = np.zeros(cs.layout.buffer_size)
        _, goal, out = cs.parts(buffer)
        goal[cs.slot(k.G_T)] = T_goal.ravel()
        goal[cs.index(k.G_ACTIVE)] = 1.0
        out[cs.slot(k.O_J)] = J.ravel()
        out[cs.slot(k.O_Q)] = Q
        out[cs.slot(k.O_THETA_DOT)] = rate
        out[cs.index(k.O_HORIZON)] = horizon
        out[cs.index(k.O_NEAR)] = 1.0
        out[cs.index(k.O_MODE)] = ModeCode.POSITION
        out[cs.index(k.O_PATH)] = k.PATH_SVD if damped else k.PATH_QR
        K._command(cs.model, theta, out, moving, 1.0)
        K._position_target(cs.model, goal, theta, out)
        chord = PositionChord(
            robot, J, ns, options.singular_threshold, T_goal, Q,
            options.position_tolerance, options.orientation_tolerance,
        )  # fmt: skip
        command, mode, theta_dot, _, s = joint_command(
            "moving", "position", theta, rate, 1.0, horizon, bounds, chord
        )
        assert mode == "position"
        assert_close(out[cs.index(k.O_CHORD)], s, "chord fraction s")
        assert_close(out[cs.slot(k.O_VALUES)], command.values, "target")
        assert_close(out[cs.slot(k.O_THETA_DOT)], theta_dot, "θ̇")
        seen["steps"] += 1
        seen["damped"] += int(damped)
        if s < 1.0:
            seen["s < 1"] += 1
            seen["s < 1, damped"] += int(damped)
            kept, _ = finish.position_target(theta, step, chord, bounds.speed * horizon)
            if abs(float(np.max(np.abs(kept) / (bounds.speed * horizon))) - 1.0) < 1e-12:
                seen["rescaled"] += 1
    return seen


@pytest.mark.parametrize("task", list(TASKS))
def test_position_target_kernel_equals_the_reference(task: str) -> None:
    """_command + _position_target give joint_command's target, θ̇ and chord fraction s (with
    the reference's PositionChord) on random position steps of the four arms, undamped and
    damped — among them steps the rule cuts (s < 1) and steps whose Newton step it rescales
    to the speed limits."""
    totals: Counter[str] = Counter()
    for i, name in enumerate(ARMS):
        robot = arm(name, task)
        for j, (label, options) in enumerate(OPTIONS.items()):
            seen = chord_pair(robot, options, 120, 100 * i + j)
            print(f"{task:8s} {name:10s} {label:9s} {dict(seen)}")
            assert seen["s < 1"] > 0, f"{name} {label}: no step cut"
            totals += seen
    print(f"{task}: {dict(totals)}")
    assert totals["rescaled"] > 0
    assert totals["s < 1, damped"] > 0
    assert totals["rescaled"] < totals["s < 1"]


def test_cut_position_steps_run_in_the_kernel_and_equal_the_reference() -> None:
    """Closed loops toward goals at the start pose with p^G 0.3–0.6 rad away (a large
    self-motion step near the goal: position mode, the chord cut): FastController.step_arrays
    runs those steps in the kernel (no reference step) and its command, θ̇ and chord fraction
    equal Controller.step's to 1e-10."""
    counts: Counter[str] = Counter()
    for i, name in enumerate(ARMS):
        robot: sm.Chain = getattr(sm.models, name)()
        fast = FastController(robot)
        ref = sm.Controller(robot)
        rng = np.random.default_rng(40 + i)
        for _ in range(6):
            theta = robot.random_configurations(1, rng, margin=0.3)[0]
            goal = sm.ArmGoal(
                pose=robot.fk(theta), p=[float(rng.choice([-1, 1]) * rng.uniform(0.3, 0.6))]
            )
            ws = fast.start_arrays(theta)
            ws.set_goal(goal)
            state = ref.start(theta)
            for _ in range(12):
                before = ws.reference_steps
                fast.step_arrays(ws, theta, 1 / 60)
                command, state, info = ref.step(state, goal, theta, 1 / 60)
                assert ws.mode == command.mode
                assert_close(ws.command, command.values, f"{name} command")
                assert_close(ws.theta_dot, info.theta_dot, f"{name} θ̇")
                assert_close(ws.chord_fraction, info.chord_fraction, f"{name} chord fraction")
                counts["steps"] += 1
                if info.chord_fraction < 1.0:
                    counts["cut"] += 1
                    counts["cut, in the kernel"] += int(ws.reference_steps == before)
                if command.mode == "position":
                    theta = command.values.copy()
                elif command.mode == "velocity":
                    theta = theta + command.values / 60
    print(dict(counts))
    assert counts["cut, in the kernel"] > 0


def test_reference_steps_leave_their_chord_fraction_in_the_slot() -> None:
    """Where the reference runs the step (here every goal step: the law at the predicted θ̂,
    prediction_s > 0), the workspace's chord fraction and the O_CHORD slot are its
    chord_fraction — among them steps it cut (s < 1)."""
    robot = sm.models.panda()
    fast = FastController(robot, sm.ControllerOptions(prediction_s=0.02))
    cs = fast.compiled
    rng = np.random.default_rng(7)
    counts: Counter[str] = Counter()
    for _ in range(8):
        theta = robot.random_configurations(1, rng, margin=0.3)[0]
        ws = fast.start_arrays(theta)
        ws.set_goal(
            sm.ArmGoal(pose=robot.fk(theta), p=[float(rng.choice([-1, 1]) * rng.uniform(0.3, 0.6))])
        )
        for _ in range(12):
            before = ws.reference_steps
            fast.step_arrays(ws, theta, 1 / 60)
            assert ws.reference_steps == before + 1
            info = ws.step_info()
            assert ws.out[cs.index(K.O_CHORD)] == ws.chord_fraction == info.chord_fraction
            counts["steps"] += 1
            counts["cut"] += int(info.chord_fraction < 1.0)
            theta = ws.command.copy() if ws.mode == "position" else theta + ws.command / 60
    print(dict(counts))
    assert counts["cut"] > 0
