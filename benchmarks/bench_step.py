"""Benchmark: one full controller step of the Panda — ours compiled (workspace and object APIs),
the numpy reference, a Pinocchio-based step and a mink-based step — with the ratios.

Run ``python benchmarks/bench_step.py [--steps 3000] [--blocks 15] [--no-warm-up]``.

Every controller replays the same recorded closed-loop run (the Panda at 1 kHz moving toward a
goal 0.5 rad away in every joint and 0.3 rad in p, then holding it), so each step does what a
real loop step does.  Printed: median µs per step over ``blocks`` replays, the ratios, where
the fast step's time goes (numba's call overhead, the kernel's parts, Python), and the warm-up
(compile on a fresh cache, then load from it) in child processes.

The Pinocchio-based step is the same controller law built from Pinocchio (fk + WORLD frame
Jacobian of panda_link8), numpy's SVD and ``pin.log6``: θ̇ = J⁺Q + V(p^G − p), scaled to the
speed limits — without the reference's joint-limit check and descent line search, which ours
does (so it is a lower bound on a Pinocchio implementation of the same step).  The mink step is
``configuration.update`` + ``solve_ik`` (one FrameTask, daqp) on the same URDF in MuJoCo:
another algorithm (a QP), timed for scale.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import selfmotion as sm
from _peers import TIP, mink_panda, pinocchio_panda  # benchmarks/_peers.py
from selfmotion import fast
from selfmotion.control.codes import ModeCode

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from _random_steps_reasons import REASONS, handover_reason

THETA0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
DT = 1e-3


def median_us(block: Callable[[], float], blocks: int) -> float:
    """Median over ``blocks`` runs of ``block`` (which returns seconds per step), in µs."""
    block()  # warm-up
    return statistics.median(block() for _ in range(blocks)) * 1e6


def record_run(
    ctrl: fast.FastController, goal: sm.ArmGoal, steps: int
) -> tuple[list[Any], Counter[str]]:
    """The measured joints of a closed loop (the arm follows each command exactly)."""
    ws = ctrl.start_arrays(THETA0)
    ws.set_goal(goal)
    theta = THETA0.copy()
    thetas = []
    seen: Counter[str] = Counter()
    valid = ctrl.compiled.at[ctrl.compiled.kernels.O_SV_VALID].start
    for _ in range(steps):
        thetas.append(theta.copy())
        ctrl.step_arrays(ws, theta, DT)
        seen[f"{ws.status}/{ws.mode}"] += 1
        seen["singular values computed"] += int(ws.buffer[valid] != 0.0)
        if ws.mode == "velocity":
            theta = theta + ws.command * DT
        elif ws.mode == "position":
            theta = ws.command.copy()
    return thetas, seen


def bench_ours(
    ctrl: fast.FastController, goal: sm.ArmGoal, thetas: list[Any], blocks: int
) -> dict[str, float]:
    def lean() -> float:
        ws = ctrl.start_arrays(THETA0)
        ws.set_goal(goal)
        step = ctrl.step_arrays
        start = time.perf_counter()
        for th in thetas:
            step(ws, th, DT)
        return (time.perf_counter() - start) / len(thetas)

    def kernel_only() -> float:
        ws = ctrl.start_arrays(THETA0)
        ws.set_goal(goal)
        kernel, model, buf = ctrl.compiled.kernels.step_kernel, ctrl.compiled.model, ws.buffer
        start = time.perf_counter()
        for th in thetas:
            kernel(model, buf, th, DT)
        return (time.perf_counter() - start) / len(thetas)

    def objects(count: int = 600) -> float:
        state = ctrl.start(THETA0)
        start = time.perf_counter()
        for th in thetas[:count]:
            _, state, _ = ctrl.step(state, goal, th, DT)
        return (time.perf_counter() - start) / count

    return {
        "lean": median_us(lean, blocks),
        "kernel": median_us(kernel_only, blocks),
        "object": median_us(objects, max(3, blocks // 3)),
    }


def wrapper_part_time(
    ctrl: fast.FastController,
    goal: sm.ArmGoal,
    thetas: list[Any],
    blocks: int,
    name: str,
    counts: Callable[[Any], bool] = lambda *args: True,
) -> tuple[float, float, float]:
    """What the wrapper's method ``name`` costs in the replay: (µs per counted call, µs per
    step on average, counted calls per step), the median replay of ``blocks``, each call timed
    alone; ``counts`` (given the call's arguments) picks the calls that count."""
    method = getattr(ctrl, name)
    spent: list[float] = []
    calls = [0]

    def timed(*args: Any) -> Any:
        calls[0] += counts(*args)
        start = time.perf_counter()
        result = method(*args)
        spent[-1] += time.perf_counter() - start
        return result

    totals = []
    setattr(ctrl, name, timed)
    try:
        for _ in range(blocks):
            spent.append(0.0)
            calls[0] = 0
            ws = ctrl.start_arrays(THETA0)
            ws.set_goal(goal)
            for th in thetas:
                ctrl.step_arrays(ws, th, DT)
            totals.append((spent[-1], calls[0]))
    finally:
        delattr(ctrl, name)
    seconds, counted = sorted(totals)[len(totals) // 2]
    return seconds / max(1, counted) * 1e6, seconds / len(thetas) * 1e6, counted / len(thetas)


def chord_time(
    ctrl: fast.FastController, goal: sm.ArmGoal, thetas: list[Any], blocks: int
) -> tuple[float, float, float]:
    """What ``FastController._chord`` (the Python side of the command stage's chord rule: it
    reads the chord fraction the kernel's ``_position_target`` wrote; before the rule was
    ported it ran ``finish.position_target`` in NumPy) costs in the replay: (µs per
    position-mode step, µs per step on average, share of position-mode steps)."""
    cs = ctrl.compiled
    mode = cs.index(cs.kernels.O_MODE)

    def position(buffer: Any, *args: Any) -> bool:
        return bool(cs.parts(buffer)[2][mode] == ModeCode.POSITION)

    return wrapper_part_time(ctrl, goal, thetas, blocks, "_chord", position)


def random_states(ctrl: fast.FastController, count: int = 2000) -> dict[str, tuple[float, float]]:
    """One step from each of ``count`` random states (anchored at θ, goal 0.1 rad away), timed
    one by one: {path: (share of the steps, median µs)} over every conditioning."""
    robot = ctrl.robot
    rng = np.random.default_rng(1)
    thetas = robot.random_configurations(count, rng, margin=0.05)
    timings: dict[str, list[float]] = {}
    names = {fast.PATH_QR: "QR", fast.PATH_SVD: "QR + SVD (damped band)"}
    for th in thetas:
        ws = ctrl.start_arrays(th)
        ws.set_goal(sm.ArmGoal(pose=robot.fk(th + 0.1), p=[0.05]))
        moved = th + 1e-3
        for _ in range(3):  # warm caches: the loop's steady state
            saved = ws.buffer.copy()
            start = time.perf_counter()
            ctrl.step_arrays(ws, moved, DT)
            elapsed = time.perf_counter() - start
            path = ws.path
            ws.buffer[:] = saved
        if path == fast.PATH_REFERENCE:
            name = "reference fallback"
        elif path & fast.PATH_LIMITS:
            name = "+ Python limit re-solve"
        else:
            name = names[path]
        timings.setdefault(name, []).append(elapsed)
    return {name: (len(ts) / count, statistics.median(ts) * 1e6) for name, ts in timings.items()}


def pose_first_share(
    ctrl: fast.FastController, goals: int = 5, steps: int = 600, reasons: Counter[str] | None = None
) -> dict[str, float]:
    """Random reachable goals (FK of a configuration in the limits, p^G in [−1, 1]) from
    mid-range on an ideal arm (θ += θ̇ dt): the share of the steps the reference ran, the
    share in the pose-first mode, the shares of those the reference ran (any reason: outside
    the kernel's domain, an anchor below that may unwind) and the kernel handed over for a
    pose-first rule it does not port (the manipulability objective), and median µs of a
    kernel step, a kernel pose-first step and a reference step.  ``reasons``, where given,
    counts each step the reference ran by why (tests/_random_steps_reasons.py; "unexplained"
    where the workspace counted a reference step the classifier did not, or the other way
    round)."""
    robot = ctrl.robot
    rng = np.random.default_rng(3)
    lim = robot.position_limits
    with np.errstate(invalid="ignore"):  # inf − inf of an unlimited joint, not used
        mid = np.where(np.isfinite(lim).all(axis=1), lim.mean(axis=1), 0.0)
    rows = []  # (on the reference, pose-first, seconds)
    handed = 0
    for _ in range(goals):
        goal_theta = robot.random_configurations(1, rng)[0]
        goal = sm.ArmGoal(pose=robot.fk(goal_theta), p=rng.uniform(-1, 1, size=1))
        ws = ctrl.start_arrays(mid)
        ws.set_goal(goal)
        theta = mid.copy()
        for _ in range(steps):
            why = handover_reason(ctrl, ws, theta, 1 / 60) if reasons is not None else None
            before = ws.reference_steps
            start = time.perf_counter()
            ctrl.step_arrays(ws, theta, 1 / 60)
            elapsed = time.perf_counter() - start
            if reasons is not None and (why is not None or ws.reference_steps > before):
                ran = ws.reference_steps > before
                reasons[why if (why is not None) == ran else "unexplained"] += 1
            rows.append((ws.path == fast.PATH_REFERENCE, ws.pose_first, elapsed))
            theta = ws.command.copy() if ws.mode == "position" else theta + ws.command / 60
        handed += ws.priority_fallbacks
    prio = [r for r in rows if r[1]]

    def median(ts: list[float]) -> float:
        return statistics.median(ts) * 1e6 if ts else math.nan

    return {
        "reference": sum(r[0] for r in rows) / len(rows),
        "pose_first": len(prio) / len(rows),
        "pose_first_on_reference": sum(r[0] for r in prio) / max(1, len(prio)),
        "priority_fallback": handed / max(1, len(prio)),
        "us_kernel": median([t for ref, _, t in rows if not ref]),
        "us_kernel_pose_first": median([t for ref, pf, t in rows if pf and not ref]),
        "us_reference": median([t for ref, _, t in rows if ref]),
    }


def bench_reference(
    robot: sm.Chain, goal: sm.ArmGoal, thetas: list[Any], count: int = 150
) -> float:
    ref = sm.Controller(robot)

    def block() -> float:
        state = ref.start(THETA0)
        start = time.perf_counter()
        for th in thetas[:count]:
            _, state, _ = ref.step(state, goal, th, DT)
        return (time.perf_counter() - start) / count

    return median_us(block, 5)


def pinocchio_step_factory(robot: sm.Chain, goal: sm.ArmGoal) -> Callable[[Any], Any] | None:
    """One step of the same law from Pinocchio + numpy SVD + log6 (module docstring)."""
    peer = pinocchio_panda()
    if peer is None:
        return None
    pin, model, data, frame = peer
    assert goal.pose is not None
    target = pin.SE3(goal.pose[:3, :3].copy(), goal.pose[:3, 3].copy())
    speed = robot.speed_limits
    p_goal = float(goal.p[0])
    C = sm.SelfMotionTracker.start(robot, THETA0).C[0]
    anchor = THETA0.copy()

    def step(q: Any) -> Any:
        pin.computeJointJacobians(model, data, q)  # also the forward kinematics
        pin.updateFramePlacement(model, data, frame)
        Jvw = pin.getFrameJacobian(model, data, frame, pin.ReferenceFrame.WORLD)
        J = np.concatenate([Jvw[3:], Jvw[:3]])  # [w; v]
        U, s, Vt = np.linalg.svd(J)
        V = Vt[6]
        B = V if V @ C >= 0.0 else -V
        twist = pin.log6(target * data.oMf[frame].inverse())
        Q = np.concatenate([twist.angular, twist.linear])
        p = C @ (q - anchor)  # Eq. (28)
        correction = Vt[:6].T @ ((U.T @ Q) / s) + B * (p_goal - p)
        scale = max(1.0, float(np.max(np.abs(correction) / speed)))
        return correction / scale

    return step


def mink_step_factory(goal: sm.ArmGoal) -> Callable[[Any], Any] | None:
    """mink's solve_ik toward the same pose (one FrameTask on panda_link8, daqp)."""
    peer = mink_panda()
    if peer is None:
        return None
    mink, _, mj_model = peer
    configuration = mink.Configuration(mj_model)
    task = mink.FrameTask(TIP, "body", position_cost=1.0, orientation_cost=1.0)
    assert goal.pose is not None
    task.set_target(mink.SE3.from_matrix(goal.pose))

    def step(q: Any) -> Any:
        configuration.update(q)
        return mink.solve_ik(configuration, [task], DT, solver="daqp")

    return step


def bench_external(step: Callable[[Any], Any], thetas: list[Any], blocks: int, count: int) -> float:
    def block() -> float:
        start = time.perf_counter()
        for th in thetas[:count]:
            step(th)
        return (time.perf_counter() - start) / count

    return median_us(block, blocks)


def kernel_parts(ctrl: fast.FastController, goal: sm.ArmGoal) -> dict[str, float]:
    """ns per call of the kernel's pieces, each in a compiled loop with a varying input."""
    from numba import njit

    k = ctrl.compiled.kernels
    model = ctrl.compiled.model
    n, m = ctrl.robot.n, ctrl.robot.m
    ws = ctrl.start_arrays(THETA0)
    ws.set_goal(goal)
    ctrl.step_arrays(ws, THETA0, DT)
    T, J6, A, tau = np.zeros(16), np.zeros(6 * n), np.zeros(n * m), np.zeros(m)
    G, sv, e, xv, V = np.zeros(m * m), np.zeros(m), np.zeros(m), np.zeros(n), np.zeros(n)
    R9, Q, y = np.zeros(16), np.zeros(m), np.zeros(m)
    Jt = ctrl.robot.jacobian(THETA0).ravel().copy()
    At = Jt.reshape(m, n).T.copy().ravel()
    Tg = goal.target_pose(ctrl.robot).ravel().copy()

    @njit
    def fk_jacobian(model: Any, th: Any, T: Any, J6: Any, reps: int) -> None:
        for r in range(reps):
            th[0] = 1e-9 * r
            k._fk_jacobian(model, th, T, J6, True)

    @njit
    def qr_null(A0: Any, A: Any, tau: Any, V: Any, xv: Any, reps: int) -> None:
        for r in range(reps):
            A[:] = A0
            A[0] += 1e-12 * r
            refl = k._householder_qr(A, n, m, tau)
            k._null_basis(A, n, m, tau, refl, V, xv)

    @njit
    def singular_values(A0: Any, A: Any, tau: Any, G: Any, sv: Any, e: Any, reps: int) -> None:
        A[:] = A0
        k._householder_qr(A, n, m, tau)
        for _ in range(reps):
            A[0] += 1e-15
            k._singular_values(A, m, G, sv, e)

    @njit
    def task_error(model: Any, Tg: Any, T: Any, R9: Any, Q: Any, reps: int) -> None:
        for r in range(reps):
            T[3] = 1e-9 * r
            k._task_error(model, Tg, T, R9, Q)

    @njit
    def min_norm(A: Any, tau: Any, Q: Any, y: Any, xv: Any, reps: int) -> None:
        for r in range(reps):
            Q[0] = 1e-9 * r
            k._min_norm_solve(A, n, m, tau, Q, y, xv)

    th = THETA0.copy()
    reps = 200_000
    runs: dict[str, Callable[[int], None]] = {
        "fk + J (Eqs. 51-58)": lambda r: fk_jacobian(model, th, T, J6, r),
        "QR of J^T + null vector": lambda r: qr_null(At, A, tau, V, xv, r),
        "singular values (eig of R^T R)": lambda r: singular_values(At, A, tau, G, sv, e, r),
        "Q = log(T^G T^-1) (Eqs. 60-64)": lambda r: task_error(model, Tg, T, R9, Q, r),
        "J+ Q (two triangular sweeps)": lambda r: min_norm(A, tau, Q, y, xv, r),
    }
    out = {}
    for name, run in runs.items():
        run(10)
        start = time.perf_counter()
        run(reps)
        out[name] = (time.perf_counter() - start) / reps * 1e9
    return out


def dispatch_ns(ctrl: fast.FastController) -> float:
    """numba's call overhead for the step kernel's signature (a kernel that returns at once)."""
    from numba import njit

    @njit("int64(float64[::1], float64[::1], float64[::1], float64)")
    def empty(model: Any, buffer: Any, theta: Any, dt: float) -> int:
        return 0

    ws = ctrl.start_arrays(THETA0)
    model, buf = ctrl.compiled.model, ws.buffer
    count = 200_000
    start = time.perf_counter()
    for _ in range(count):
        empty(model, buf, THETA0, DT)
    return (time.perf_counter() - start) / count * 1e9


def warm_up_times() -> tuple[float, float] | None:
    """(fresh compile, cache load) [s] of warm_up() in child processes on an empty cache dir."""
    code = "import selfmotion.fast as f; w = f.warm_up(); print(w.seconds, w.from_cache)"
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        results = []
        for _ in range(2):
            done = subprocess.run(
                [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
            )
            seconds, from_cache = done.stdout.split()
            results.append((float(seconds), from_cache == "True"))
    (fresh, fresh_cached), (cached, cached_hit) = results
    assert not fresh_cached and cached_hit
    return fresh, cached


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="steps of the recorded run")
    parser.add_argument("--blocks", type=int, default=15, help="replays per median")
    parser.add_argument("--no-warm-up", action="store_true", help="skip the compile timing")
    parser.add_argument("--reason-goals", type=int, default=10, help="goals per arm (reasons)")
    parser.add_argument("--reason-steps", type=int, default=600, help="steps per goal (reasons)")
    args = parser.parse_args()

    robot = sm.models.panda()
    goal = sm.ArmGoal(pose=robot.fk(THETA0 + 0.5), p=[0.3])
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, load {os.getloadavg()[0]:.2f}")  # fmt: skip
    ctrl = fast.FastController(robot)
    thetas, seen = record_run(ctrl, goal, args.steps)
    print(
        f"run: {args.steps} steps at {1 / DT:.0f} Hz, "
        + ", ".join(f"{k} {v}" for k, v in seen.items())
    )

    ours = bench_ours(ctrl, goal, thetas, args.blocks)
    rows = [
        ("ours: FastController.step_arrays", ours["lean"]),
        ("ours: FastController.step (objects)", ours["object"]),
        ("reference: Controller.step (numpy)", bench_reference(robot, goal, thetas)),
    ]
    pin_step = pinocchio_step_factory(robot, goal)
    if pin_step is not None:
        rows.append(
            ("Pinocchio + numpy SVD + log6", bench_external(pin_step, thetas, args.blocks, 1500))
        )
        ws = ctrl.start_arrays(THETA0)
        ws.set_goal(goal)
        ctrl.step_arrays(ws, THETA0, DT)
        agree = float(np.max(np.abs(pin_step(THETA0) - ws.theta_dot)))
        print(f"Pinocchio step vs ours at θ0: max |Δθ̇| = {agree:.1e} rad/s")
    else:
        print("Pinocchio not installed: skipped")
    mink_step = mink_step_factory(goal)
    if mink_step is not None:
        rows.append(
            (
                "mink solve_ik (daqp)",
                bench_external(mink_step, thetas, max(3, args.blocks // 3), 600),
            )
        )
    else:
        print("mink not installed: skipped (pip install mink)")

    lean = ours["lean"]
    print(f"\n{'median per full step':40s} {'µs':>8s} {'× ours':>8s}")
    for name, us in rows:
        print(f"{name:40s} {us:8.2f} {us / lean:8.1f}")

    print("\nours at 2000 random states, by path (share of steps, median µs):")
    for name, (share, us) in sorted(random_states(ctrl).items(), key=lambda kv: -kv[1][0]):
        print(f"  {name:32s} {100 * share:5.1f} %  {us:8.2f}")

    print("\ntracking mode (goals with feed-forward, selfmotion.tracking):")
    moving = sm.ArmGoal(pose=goal.pose, p=goal.p, twist=np.full(6, 0.01), p_rate=[0.05])
    ws = ctrl.start_arrays(THETA0)
    ws.set_goal(moving)
    paths = []
    t0 = time.perf_counter()
    for k in range(200):
        ctrl.step_arrays(ws, THETA0 + 1e-4 * k, DT)
        paths.append(ws.path)
    us = (time.perf_counter() - t0) / 200 * 1e6
    share = sum(p == fast.PATH_REFERENCE for p in paths) / len(paths)
    print(f"  steps on the reference (its tracking law): {100 * share:5.1f} %, {us:8.2f} µs each")

    print("\npose first (issue 11): random reachable goals from mid-range, 60 Hz ideal arm:")
    pf = pose_first_share(ctrl)
    print(
        f"  steps on the reference: {100 * pf['reference']:5.1f} %; pose-first steps "
        f"{100 * pf['pose_first']:5.1f} % of all, of which "
        f"{100 * pf['pose_first_on_reference']:5.1f} % ran on the reference, "
        f"{100 * pf['priority_fallback']:5.1f} % because the kernel "
        "does not port a pose-first rule (PRIORITY: the manipulability escape)\n"
        f"  median µs: kernel step {pf['us_kernel']:8.2f}, kernel pose-first step "
        f"{pf['us_kernel_pose_first']:8.2f}, reference step {pf['us_reference']:8.2f}"
    )
    print(
        f"\nwhy the reference ran, per arm ({args.reason_goals} random reachable goals from "
        f"mid-range x {args.reason_steps} steps at 60 Hz; share of all steps, %):"
    )
    handover_shares(args.reason_goals, args.reason_steps)
    print("\ngoal mode as the experiments ship it (issue 10 §1), experiment 3 on the K-1207:")
    goal_mode_shares()

    print("\nwhere the fast step's time goes (µs per step):")
    call = dispatch_ns(ctrl) / 1000
    print(f"  Python wrapper (step_arrays)          {lean - ours['kernel']:6.2f}")
    per_position, per_step, share = chord_time(ctrl, goal, thetas, max(3, args.blocks // 3))
    print(
        f"    of which _chord (the chord rule)    {per_step:6.2f}  "
        f"({per_position:.2f} per position-mode step, {100 * share:.0f} % of the steps)"
    )
    _, per_step, _ = wrapper_part_time(ctrl, goal, thetas, max(3, args.blocks // 3), "_jumped")
    print(f"    of which _jumped (joint-jump check) {per_step:6.2f}  (progress.joint_jump)")
    print(f"  numba call overhead (4 arguments)     {call:6.2f}")
    body = ours["kernel"] - call
    parts = kernel_parts(ctrl, goal)
    # The step computes the singular values only where the bound on σ_min / σ_max does not
    # settle the switch rule (the workspace computes them when ε is read).
    sv_share = seen["singular values computed"] / args.steps
    parts["singular values (eig of R^T R)"] *= sv_share
    print(f"  kernel body                           {body:6.2f}, of which (each part alone):")
    for name, ns in parts.items():
        note = f"  (in {100 * sv_share:.0f} % of the steps)" if "singular" in name else ""
        print(f"    {name:34s}  {ns / 1000:6.2f}{note}")
    again = (parts["fk + J (Eqs. 51-58)"] + parts["Q = log(T^G T^-1) (Eqs. 60-64)"]) / 1000
    print(f"    {'line search: fk and Q once more':34s}  {again:6.2f}")
    rest = body - sum(parts.values()) / 1000 - again
    print(f"    {'rest: B, p, q, x, errors, buffers':34s}  {rest:6.2f}")

    if not args.no_warm_up:
        times = warm_up_times()
        if times:
            print(f"\nwarm_up(): {times[0]:.1f} s compiling on an empty cache, "
                  f"{times[1]:.2f} s loading from it")  # fmt: skip


def handover_shares(goals: int, steps: int) -> None:
    """Per arm: the share of the steps the reference ran (pose_first_share's runs), by why
    (tests/_random_steps_reasons.py), the PRIORITY reasons first summed."""
    arms = ("rrc_k1207", "panda", "iiwa14", "gen3")
    rows = {}
    for arm in arms:
        ctrl = fast.FastController(getattr(sm.models, arm)())
        reasons: Counter[str] = Counter()
        pf = pose_first_share(ctrl, goals, steps, reasons)
        rows[arm] = (reasons, goals * steps, pf["reference"])
    print(f"  {'reason':46s}" + "".join(f"{arm:>11s}" for arm in arms))
    names = [r for r in REASONS if any(rows[a][0][r] for a in arms)]
    priority = [r for r in names if r.startswith("PRIORITY")]
    lines = [("all steps on the reference", None), ("PRIORITY, all reasons", priority)]
    lines += [(r, [r]) for r in names]
    for label, keys in lines:
        cells = []
        for arm in arms:
            reasons, total, share = rows[arm]
            value = share if keys is None else sum(reasons[r] for r in keys) / total
            cells.append(f"{100 * value:10.2f}%")
        print(f"  {label:46s}" + " ".join(cells))


def goal_mode_shares() -> None:
    """Experiment 3 through FastController.step_arrays lock-step: the share of its steps the
    kernel hands to the reference (velocity laws at the predicted θ̂, prediction_s > 0), the
    share whose position command the chord rule cuts (the kernel's _position_target), and
    the share the acceleration stage scales — and the same with prediction_s = 0."""
    import dataclasses

    from selfmotion import experiments
    from selfmotion.arm import SimulatedArm
    from selfmotion.lockstep import goal_at

    spec = experiments.load_experiment(3)
    for label, options in (
        ("as shipped", spec.controller_options),
        ("prediction_s = 0", dataclasses.replace(spec.controller_options, prediction_s=0.0)),
    ):
        ctrl = fast.FastController(spec.robot, options)
        arm = SimulatedArm(spec.robot, spec.theta0, spec.arm_options)
        ws = ctrl.start_arrays(spec.theta0)
        dt = 1.0 / spec.controller_rate_hz
        steps = round(spec.duration_s / dt)
        reference = cut = scaled = 0
        current = None
        for j in range(steps):
            goal = goal_at(spec.schedule, j * dt)
            if goal is not current:
                ws.set_goal(goal)
                current = goal
            theta = np.ascontiguousarray(arm.read().theta)
            ctrl.step_arrays(ws, theta, dt)
            reference += ws.path == fast.PATH_REFERENCE
            cut += ws.chord_fraction < 1.0
            scaled += ws.acceleration_scale != 1.0
            arm.send(sm.JointCommand(ws.mode, ws.command.copy()))
            arm.advance((j + 1) * dt)
        print(
            f"  {label:18s} {steps} steps: {100 * reference / steps:5.1f} % on the reference "
            f"(fallback), {100 * cut / steps:5.1f} % chord-cut position steps, "
            f"{100 * scaled / steps:5.1f} % acceleration-scaled"
        )


if __name__ == "__main__":
    main()
