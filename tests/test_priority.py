"""The pose-first step (``selfmotion.control.priority``): the pose first, p yields, every rate
within its box; and the reachable goals, circles and lines it must not stall on (issue 11)."""

from __future__ import annotations

import functools
from collections.abc import Iterator
from concurrent.futures import Executor

import numpy as np
import pytest

import selfmotion as sm
from _random_steps_harness import step_pool
from _yield_oracle import check_yield
from selfmotion.control.objectives import JointRangeObjective, manipulability_gradient
from selfmotion.control.priority import pose_first_rates, pose_weight, rate_box

pytest.importorskip("daqp", reason="the pose-first step needs DAQP (the 'qp' extra)")

ARMS = ("rrc_k1207", "panda", "iiwa14", "gen3")


def _robot(name: str) -> sm.Chain:
    robot: sm.Chain = getattr(sm.models, name)()
    return robot


def _well_conditioned(robot: sm.Chain, rng: np.random.Generator) -> np.ndarray:
    """A start in half the joint range around zero with ε ≥ 0.15 (the issue's starts)."""
    lim = robot.position_limits
    lo = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -np.pi)
    hi = np.where(np.isfinite(lim[:, 1]), lim[:, 1], np.pi)
    while True:
        theta = rng.uniform(lo / 2, hi / 2)
        if np.linalg.svd(robot.task_jacobian(theta), compute_uv=False)[-1] >= 0.15:
            return theta


def _fast(robot: sm.Chain):
    """FastController (the reference's results to 1e-10, the kernel's speed outside the
    pose-first mode), or the reference where numba is missing."""
    try:
        from selfmotion.fast import FastController

        return FastController(robot)
    except ImportError:  # pragma: no cover - numba is in CI
        return sm.Controller(robot)


def _mid_range(robot: sm.Chain) -> np.ndarray:
    lim = robot.position_limits
    finite = np.isfinite(lim).all(axis=1)
    return np.where(finite, np.where(finite[:, None], lim, 0.0).mean(axis=1), 0.0)


def _run(ctrl, state, goal, theta, steps: int, stop_when_reached: bool = True):
    """An ideal kinematic arm at 60 Hz (θ += θ̇ dt; a position command is reached).  With
    ``stop_when_reached`` the run ends at "reached", "unreachable", or "p_yielded" once p has
    made no progress for ``stall_steps`` (p as close as the limits allow, for good).  Returns
    (state, θ, last info, whether a recovery ran, :mod:`selfmotion.control.recovery`)."""
    info = None
    stall = ctrl.options.stall_steps
    recovered = False
    for _ in range(steps):
        command, state, info = ctrl.step(state, goal, theta, 1 / 60)
        if command.mode == "velocity":
            theta = theta + command.values / 60
        elif command.mode == "position":
            theta = command.values.copy()
        recovered |= bool(info.recovery)
        if stop_when_reached and (
            info.status in ("reached", "unreachable")
            or (info.status == "p_yielded" and state.steps_without_progress >= stall)
        ):
            break
    return state, theta, info, recovered


# ------------------------------------------------------------------------------ the box
def test_rate_box_keeps_speed_and_position_over_the_horizon() -> None:
    """lo ≤ 0 ≤ hi inside the limits; θ + θ̇ h stays within [lower, upper] for any θ̇ in the
    box; a joint beyond its limit must move back (both bounds inward)."""
    lower, upper, speed = np.array([-1.0, -1.0]), np.array([1.0, 1.0]), np.array([2.0, 2.0])
    theta = np.array([0.95, 1.2])
    lo, hi = rate_box(theta, lower, upper, speed, 0.1)
    print("box", lo, hi)
    assert lo[0] == -2.0 and hi[0] == pytest.approx(0.5)
    assert hi[1] < 0.0 and lo[1] <= hi[1]
    assert np.all(theta[:1] + hi[:1] * 0.1 <= upper[:1] + 1e-15)


def test_pose_level_equals_the_pseudo_inverse_where_nothing_binds() -> None:
    """Well inside the limits and far from singularities, level 1 + level 2 (p task) give
    θ̇ = J⁺ v + F ṗ: the paper's rate (Eq. 25), to 1e-8."""
    robot = _robot("panda")
    theta = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    tracker = sm.Controller(robot).start(theta).tracker
    rng = np.random.default_rng(1)
    v = 0.05 * rng.normal(size=6)
    pdot = np.array([0.1])
    B = tracker.F[:, :1].T
    lo, hi = -robot.speed_limits, robot.speed_limits
    got = pose_first_rates(
        robot, theta, tracker.J, tracker.null, B, v, pdot, lo, hi, 0.01, True, 1e3
    )
    want = tracker.null.pinv @ v + tracker.F[:, :1] @ pdot
    print("pose-first vs J⁺ v + F ṗ:", float(np.max(np.abs(got.theta_dot - want))))
    assert np.allclose(got.theta_dot, want, atol=1e-8)
    assert got.null_task == "p" and got.p_yield == ""


def test_p_yields_to_a_bound_and_the_pose_rate_is_kept() -> None:
    """A box that forbids p's null motion: the task rate J θ̇ is still v (the pose first),
    p's rate falls short and p_yield names the bound joints."""
    robot = _robot("panda")
    theta = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    tracker = sm.Controller(robot).start(theta).tracker
    B = tracker.F[:, :1].T
    v = np.zeros(6)
    pdot = np.array([0.5])
    motion = tracker.F[:, 0] * 0.5
    j = int(np.argmax(np.abs(motion)))
    lo, hi = -robot.speed_limits.copy(), robot.speed_limits.copy()
    if motion[j] > 0:
        hi[j] = 0.0
    else:
        lo[j] = 0.0
    got = pose_first_rates(
        robot, theta, tracker.J, tracker.null, B, v, pdot, lo, hi, 0.01, True, 1e3
    )
    print("task rate", float(np.max(np.abs(tracker.J @ got.theta_dot))), got.p_yield)
    assert np.max(np.abs(tracker.J @ got.theta_dot)) < 1e-8
    assert f"[{j + 1}]" in got.p_yield
    assert np.all(got.theta_dot <= hi + 1e-12) and np.all(got.theta_dot >= lo - 1e-12)


def test_manipulability_gradient_matches_finite_differences_of_log_det() -> None:
    """∂h/∂θ of h = ½ log det(J Jᵀ) against a coarser central difference (h = 1e-4)."""
    robot = _robot("iiwa14")
    theta = np.array([0.1, 0.5, -0.2, -1.2, 0.3, 0.7, 0.0])
    grad = manipulability_gradient(robot, theta)

    def h(th: np.ndarray) -> float:
        J = robot.task_jacobian(th)
        return 0.5 * float(np.linalg.slogdet(J @ J.T)[1])

    fd = np.array([(h(theta + 1e-4 * e) - h(theta - 1e-4 * e)) / 2e-4 for e in np.eye(robot.n)])
    print("max |∇h − fd|", float(np.max(np.abs(grad - fd))))
    assert np.allclose(grad, fd, atol=1e-5)


def test_joint_range_objective_is_the_baselines_one() -> None:
    """One objective class (Baillieul's joint range) for the baselines and the controller."""
    from selfmotion.baselines.baillieul import JointRangeObjective as Baselines

    assert Baselines is JointRangeObjective


def test_pose_weight_measures_the_hand_point_velocity() -> None:
    """W [w; v] = [(tol_d/tol_φ) w; v + w × d]: the hand point's velocity (Eq. 44's v is the
    base origin's)."""
    T = np.eye(4)
    T[:3, 3] = [0.3, -0.2, 0.5]
    W = pose_weight("spatial", T, 1e-4, 1e-3)
    assert W is not None
    w, v = np.array([0.1, 0.2, -0.3]), np.array([1.0, 0.0, 0.5])
    got = W @ np.concatenate([w, v])
    assert np.allclose(got[:3], 0.1 * w) and np.allclose(got[3:], v + np.cross(w, T[:3, 3]))
    assert pose_weight("point", T, 1e-4, 1e-4) is None


# ------------------------------------------------------------------------------ goals
#: The issue's random reachable goals per arm; the suite runs them all (on two worker
#: processes, :func:`goal_outcomes`), as benchmarks/bench_priority.py does in one process.
GOALS = 100
#: Goals per unit of a worker's work: small enough that both workers stay busy to the end.
GOALS_PER_CHUNK = 5

#: [steps] each goal's budget at 60 Hz (60 s).  The slowest of the issue's 100 per arm is
#: K-1207 goal 24: its pose is reached at step ~1950 after a recovery, and p then still has
#: 1.7 rad to go, at 0.05–0.2 rad/s (the pose-first line search halves the null share on
#: most steps, and the velocity box lets a rate grow by only a·dt = 0.03 rad/s a step); it
#: reaches p at step 3013 — "moving" at the old budget of 3000 (50 s).  K-1207 goal 85 takes
#: 2680.  The budget ends only runs still moving: every other goal stops earlier.
GOAL_STEPS = 3600


def _goals(robot: sm.Chain, count: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The issue's random reachable goals: (T^G = FK of a configuration inside the limits, p^G
    uniform in [−1, 1]) for goals 0 … count − 1 of a sequence seeded with 0."""
    rng = np.random.default_rng(0)
    out = []
    for _ in range(count):
        T = robot.fk(robot.random_configurations(1, rng)[0])
        out.append((T, rng.uniform(-1, 1, size=1)))
    return out


def _goal_outcome(
    ctrl, robot: sm.Chain, T: np.ndarray, p: np.ndarray, steps: int = GOAL_STEPS
) -> dict[str, object]:
    """One goal from mid-range for up to ``steps`` steps (:func:`_run`): what the
    issue's table counts, and for a p_yielded end the oracle's verdict (tests/_yield_oracle.py:
    is the yield forced by the limits, with the deviation reported?)."""
    theta0 = _mid_range(robot)
    state, theta, info, recovered = _run(
        ctrl, ctrl.start(theta0), sm.ArmGoal(pose=T, p=p), theta0, steps
    )
    check = None
    if info.status == "p_yielded":
        margin = ctrl.options.limit_margin
        check = check_yield(robot, state.tracker, T, float(p[0]), info.p_deviation, margin)
    return {
        "pose": info.translation_error < 1e-4 and info.orientation_error < 1e-4,
        "status": info.status,
        "detail": info.detail,
        "p_deviation": info.p_deviation,
        "recovered": recovered,
        "within_limits": robot.within_position_limits(theta),
        "steps": state.steps,
        "yield_check": check,
    }


@functools.cache
def _arm_controller(arm: str) -> tuple[sm.Chain, object]:
    """The arm and its controller (:func:`_fast`), once per process."""
    robot = _robot(arm)
    return robot, _fast(robot)


def goal_outcomes(arm: str, indices: tuple[int, ...]) -> list[dict[str, object]]:
    """:func:`_goal_outcome` of goals ``indices`` of the arm's seeded sequence, with the yield
    oracle's verdict as ``confirmed`` and ``oracle`` (plain values: a pool worker's result)."""
    robot, ctrl = _arm_controller(arm)
    goals = _goals(robot, max(indices) + 1)
    outcomes = []
    for index in indices:
        out = _goal_outcome(ctrl, robot, *goals[index])
        check = out.pop("yield_check")
        out["index"] = index
        out["confirmed"] = check is not None and check.confirmed
        out["oracle"] = check.reason if check is not None else ""
        outcomes.append(out)
    return outcomes


@pytest.fixture(scope="module")
def pool() -> Iterator[Executor | None]:
    """Two worker processes for the goals (None on a one-core machine; :func:`step_pool`)."""
    with step_pool() as executor:
        yield executor


@pytest.mark.slow
@pytest.mark.parametrize("arm", ARMS)
def test_random_reachable_pose_goals_reach_the_pose(arm: str, pool: Executor | None) -> None:
    """The issue's 100 goals per arm (:data:`GOALS`): T^G = FK of a configuration inside the
    limits, p^G random in [−1, 1], from mid-range, on an ideal arm at 60 Hz with the model's
    speed and acceleration limits (the K-1207's estimated 1.8 rad/s²), for up to 60 s.  The
    pose is reached (1e-4 m, 1e-4 rad) on every goal — among them those main once stalled
    on, held by joint limits with the goal on another IK branch, which the recovery stage
    (control/recovery.py) reaches; p is reached too, or the status is p_yielded with the
    deviation and the reason, and the yield oracle (tests/_yield_oracle.py) confirms it: the
    self-motion arc toward p^G meets a joint limit first, where the arm rests, with that
    deviation.  (K-1207 goal 97 ended p_yielded unconfirmed before the anchor chain restarted
    on a recovery's move: test_recovery.py.)"""
    chunks = [
        tuple(range(start, min(start + GOALS_PER_CHUNK, GOALS)))
        for start in range(0, GOALS, GOALS_PER_CHUNK)
    ]
    if pool is None:
        results = [goal_outcomes(arm, chunk) for chunk in chunks]
    else:
        results = list(pool.map(goal_outcomes, [arm] * len(chunks), chunks))
    outcomes = [out for chunk in results for out in chunk]
    assert [out["index"] for out in outcomes] == list(range(GOALS))
    counts = {"pose": 0, "reached": 0, "p_yielded": 0, "recovered": 0, "confirmed": 0}
    for out in outcomes:
        if out["status"] != "reached":
            print(arm, out)
        assert out["within_limits"]
        assert out["pose"], f"goal {out['index']}: {out}"
        assert out["status"] in ("reached", "p_yielded"), f"goal {out['index']}: {out}"
        if out["status"] == "p_yielded":
            assert out["p_deviation"] > 1e-4 and "p deviates" in str(out["detail"])
            assert out["confirmed"], f"goal {out['index']}: {out['oracle']}"
            counts["confirmed"] += 1
        for key in ("pose", "recovered"):
            counts[key] += bool(out[key])
        counts[str(out["status"])] += 1
    print(
        f"{arm}: pose reached {counts['pose']}/{GOALS}, p too {counts['reached']}, p yielded "
        f"{counts['p_yielded']} (forced by the limits by the oracle: {counts['confirmed']}), "
        f"recovered {counts['recovered']}, slowest {max(int(o['steps']) for o in outcomes)} "
        f"of {GOAL_STEPS} steps"
    )
    assert counts["pose"] == GOALS and counts["confirmed"] == counts["p_yielded"] > 0


def _path(robot: sm.Chain, rng: np.random.Generator, kind: str) -> tuple[np.ndarray, list]:
    """A random well-conditioned start and the goal poses of an 8 cm circle (24 goals) or a
    20 cm line toward the shoulder (10 goals) from its hand pose."""
    theta = _well_conditioned(robot, rng)
    T0 = robot.fk(theta)
    u = rng.normal(size=3)
    if kind == "line":
        # Toward the shoulder (0.3 m above the base), 20 cm stay inside the workspace.
        u = 0.5 * u / np.linalg.norm(u) - (T0[:3, 3] - [0.0, 0.0, 0.3])
    u /= np.linalg.norm(u)
    if kind == "circle":
        w = np.cross(u, rng.normal(size=3))
        w /= np.linalg.norm(w)
        angles = 2 * np.pi * np.arange(1, 25) / 24
        centre = T0[:3, 3] - 0.04 * u
        points = [centre + 0.04 * (np.cos(a) * u + np.sin(a) * w) for a in angles]
    else:
        points = [T0[:3, 3] + 0.2 * u * k / 10 for k in range(1, 11)]
    poses = []
    for point in points:
        T = T0.copy()
        T[:3, 3] = point
        poses.append(T)
    return theta, poses


def _path_outcome(ctrl, theta: np.ndarray, poses: list) -> tuple[bool, float, float]:
    """(stalled, worst intermediate error [m], final error max(m, rad)) of a path at p^G = 0
    with a new goal every 0.5 s (30 steps at 60 Hz), the last held for up to 10 s."""
    state = ctrl.start(theta)
    stalled, worst, final = False, 0.0, 0.0
    for i, T in enumerate(poses):
        last = i == len(poses) - 1
        goal = sm.ArmGoal(pose=T, p=[0.0])
        state, theta, info, _ = _run(ctrl, state, goal, theta, 600 if last else 30, last)
        stalled |= info.status == "unreachable"
        if last:
            final = max(info.translation_error, info.orientation_error)
        else:
            worst = max(worst, info.translation_error)
    return stalled, worst, final


#: Paths of each kind per arm: the issue's 20 (the first of the seeded sequence
#: benchmarks/bench_priority.py runs; about 0.4 s of CPU a path on FastController).
PATHS_IN_SUITE = 20


def path_counts(ctrl: object, robot: sm.Chain, kind: str, count: int) -> tuple[int, float, float]:
    """(stalls, worst intermediate error [m], worst final error) over ``count`` random paths of
    ``kind`` ("circle" or "line", seed 5), as the test below and bench_priority.py count them."""
    rng = np.random.default_rng(5)
    stalls, worst, final = 0, 0.0, 0.0
    for _ in range(count):
        stalled, w, f = _path_outcome(ctrl, *_path(robot, rng, kind))
        stalls += stalled
        worst, final = max(worst, w), max(final, f)
    return stalls, worst, final


@pytest.mark.slow
@pytest.mark.parametrize("arm", ARMS)
def test_circles_and_lines_at_constant_p_do_not_stall(arm: str) -> None:
    """20 random 8 cm circles and 20 random 20 cm lines per arm (:data:`PATHS_IN_SUITE`) from
    random well-conditioned starts (ε ≥ 0.15), goals every 0.5 s, p^G = 0 held, the model's
    speed and acceleration limits: none stalls ("unreachable"), every goal pose is reached to
    1 mm before the next, the last to 1e-4 m / 1e-4 rad."""
    robot = _robot(arm)
    ctrl = _fast(robot)
    for kind in ("circle", "line"):
        stalls, worst, final = path_counts(ctrl, robot, kind, PATHS_IN_SUITE)
        print(
            f"{arm} {kind}s {PATHS_IN_SUITE}: stalled {stalls}, worst intermediate {worst:.2e} m, "
            f"worst final {final:.2e}"
        )
        assert stalls == 0 and worst < 1e-3 and final < 1e-4


# ------------------------------------------------------------------------------ branch jumps
def test_a_joint_jump_no_command_explains_is_reported_on_both_paths() -> None:
    """θ moving by more than speed limit × the longest look-ahead between two steps (a
    collision, a servo fault) is reported: branch_kept false with the joints named in
    branch_detail, on the reference and on FastController alike; ordinary steps are not."""
    robot = _robot("panda")
    theta = np.array([-1.2, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    goal = sm.ArmGoal(pose=robot.fk(theta), p=[0.0])
    controllers = [sm.Controller(robot)]
    try:
        from selfmotion.fast import FastController

        controllers.append(FastController(robot))
    except ImportError:  # pragma: no cover - numba is in CI
        pass
    for ctrl in controllers:
        state = ctrl.start(theta)
        _, state, info = ctrl.step(state, goal, theta + 1e-3, 1 / 60)
        assert info.branch_kept
        jumped = theta.copy()
        jumped[0] += 2.5  # > 2.175 rad/s × 1 s
        _, state, info = ctrl.step(state, goal, jumped, 1 / 60)
        print(type(ctrl).__name__, info.branch_kept, info.branch_detail)
        assert not info.branch_kept and "joints [1]" in info.branch_detail
