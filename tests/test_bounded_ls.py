"""The pose-first step's bounded least-squares solver (control/bounded_ls.py) against
independent oracles: scipy's ``lsq_linear`` (BVLS) on boxes, DAQP (a dual active-set QP
solver) on general two-sided bounds, and the KKT conditions themselves — on random and
degenerate problems (pinned variables, bounds exactly at the start, weakly active bounds,
parallel rows)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from selfmotion.control.bounded_ls import BoundedSolveError, bounded_lsq, null_level, pose_level


def kkt_residual(M, d, G, lo, hi, sol) -> float:
    """Largest violation of the KKT conditions at sol [relative to the gradient scale]:
    feasibility, the gradient in the span of the active rows, the multipliers' signs."""
    z = sol.z
    Gz = G @ z
    scale = np.linalg.norm(M) * (np.linalg.norm(M) * np.linalg.norm(z) + np.linalg.norm(d)) + 1
    feas = max(0.0, float(np.max(np.concatenate([lo - Gz, Gz - hi]))))
    grad = M.T @ (M @ z - d)
    rows = [i for i, _ in sol.active]
    if rows:
        lam = np.linalg.lstsq(G[rows].T, grad, rcond=None)[0]
        stat = np.linalg.norm(G[rows].T @ lam - grad)
        signs = [lam[j] if side < 0 else -lam[j] for j, (_, side) in enumerate(sol.active)]
        sign = max(0.0, -min(signs))
        at = max(abs(Gz[i] - (lo[i] if side < 0 else hi[i])) for i, side in sol.active)
    else:
        stat, sign, at = np.linalg.norm(grad), 0.0, 0.0
    return max(feas, at, (stat + sign) / scale)


def random_box(rng, degenerate):
    k = int(rng.integers(1, 10))
    r = k + int(rng.integers(0, 9))
    M = rng.normal(size=(r, k)) * 10.0 ** rng.uniform(-2, 2)
    d = rng.normal(size=r) * 3
    lo = -rng.random(k)
    hi = rng.random(k)
    if degenerate:
        lo[rng.random(k) < 0.3] = 0.0  # the start (0) on a bound
        pin = rng.random(k) < 0.15
        hi[pin] = lo[pin]  # pinned variables (lo = hi)
    return M, d, lo, hi


@pytest.mark.parametrize("degenerate", [False, True])
def test_box_problems_equal_lsq_linear_and_meet_kkt(degenerate: bool) -> None:
    """600 random box problems: z* equals scipy's BVLS to 1e-10 relative and meets the KKT
    conditions to 1e-12."""
    rng = np.random.default_rng(1 + degenerate)
    worst_ref = worst_kkt = 0.0
    for _ in range(600):
        M, d, lo, hi = random_box(rng, degenerate)
        k = M.shape[1]
        sol = bounded_lsq(M, d, np.eye(k), lo, hi, np.clip(np.zeros(k), lo, hi))
        free = hi > lo
        if free.any():
            # lsq_linear needs lo < hi: solve it on the free variables.
            fixed = ~free
            rhs = d - M[:, fixed] @ lo[fixed]
            ref = lsq_linear(M[:, free], rhs, (lo[free], hi[free]), method="bvls", tol=1e-15).x
            err = np.max(np.abs(sol.z[free] - ref)) / max(1.0, np.max(np.abs(ref)))
            worst_ref = max(worst_ref, float(err))
        assert np.all(sol.z[~free] == lo[~free])
        worst_kkt = max(worst_kkt, kkt_residual(M, d, np.eye(k), lo, hi, sol))
    print(f"degenerate={degenerate}: max |z − lsq_linear| {worst_ref:.2e}, KKT {worst_kkt:.2e}")
    assert worst_ref < 1e-10
    assert worst_kkt < 1e-12


def test_general_bounds_equal_daqp_and_meet_kkt() -> None:
    """1000 problems lo ≤ G z ≤ hi with G (c × k), c up to 2k rows, some parallel or repeated
    rows and one-sided bounds, from z = 0: z* equals DAQP's to 1e-8 (DAQP's own tolerance)
    and meets the KKT conditions to 1e-12."""
    daqp = pytest.importorskip("daqp")
    rng = np.random.default_rng(3)
    worst_ref = worst_kkt = 0.0
    for t in range(1000):
        k = int(rng.integers(1, 6))
        c = int(rng.integers(1, 2 * k + 3))
        M = rng.normal(size=(k + int(rng.integers(0, 4)), k))
        d = rng.normal(size=M.shape[0]) * 3
        G = rng.normal(size=(c, k))
        if t % 4 == 0 and c > 1:
            G[1] = -2.0 * G[0]  # a parallel row (opposite side)
        lo = -rng.random(c)
        hi = rng.random(c)
        if t % 5 == 0:
            lo[0] = -np.inf
        if t % 7 == 0:
            lo[-1] = 0.0  # the start on a bound
        sol = bounded_lsq(M, d, G, lo, hi, np.zeros(k))
        H = M.T @ M
        f = -M.T @ d
        blo = np.where(np.isfinite(lo), lo, -1e30)
        x, _, flag, _ = daqp.solve(H, f, G, hi, blo, np.zeros(c, dtype=np.int32), primal_tol=1e-12)
        assert flag >= 1
        worst_ref = max(worst_ref, float(np.max(np.abs(sol.z - x)) / max(1.0, np.max(np.abs(x)))))
        worst_kkt = max(worst_kkt, kkt_residual(M, d, G, lo, hi, sol))
    print(f"general bounds: max |z − DAQP| {worst_ref:.2e}, KKT {worst_kkt:.2e}")
    assert worst_ref < 1e-8
    assert worst_kkt < 1e-12


def test_a_weakly_active_bound_ends_with_the_exact_solution() -> None:
    """The unconstrained minimiser exactly on a bound (multiplier 0): the solver ends there."""
    M = np.eye(3)
    d = np.array([1.0, -0.5, 0.25])
    sol = bounded_lsq(M, d, np.eye(3), np.array([-1, -0.5, -1.0]), np.array([1.0, 1, 1]), d * 0)
    assert np.allclose(sol.z, d, atol=1e-15)


def test_an_infeasible_start_is_refused() -> None:
    with pytest.raises(BoundedSolveError, match="not feasible"):
        bounded_lsq(np.eye(2), np.ones(2), np.eye(2), np.zeros(2), np.ones(2), -np.ones(2))


def test_levels_equal_the_normal_equation_qps_solved_by_daqp() -> None:
    """pose_level and null_level solve priority.py's two QPs (the Hessian forms
    H₁ = (WJ)ᵀWJ + V_r Λ² V_rᵀ + μ I and level 2 with V_rᵀ θ̇ = V_rᵀ θ̇₁): DAQP on those
    forms agrees to 1e-7 rad/s on 300 random damped 6×7 problems (μ = 1e-6 σ_max² here: DAQP's
    normal equations carry κ(H₁) ≈ σ_max²/μ rounding in the null direction)."""
    daqp = pytest.importorskip("daqp")
    rng = np.random.default_rng(5)
    worst1 = worst2 = 0.0
    for _ in range(300):
        J = rng.normal(size=(6, 7))
        v = rng.normal(size=6)
        _, s, Vt = np.linalg.svd(J)
        Vr = Vt[:6].T
        N = Vt[6:].T
        lam2 = np.maximum(0.0, (0.3 * s[0]) ** 2 - s**2)
        mu = 1e-6 * s[0] ** 2
        lo, hi = -rng.random(7), rng.random(7)
        rate1 = pose_level(J, v, Vr, lam2, mu, lo, hi)
        H1 = J.T @ J + (Vr * lam2) @ Vr.T + mu * np.eye(7)
        x1 = daqp.solve(
            H1, -(J.T @ v), np.zeros((0, 7)), hi, lo, np.zeros(7, dtype=np.int32), primal_tol=1e-12
        )[0]
        worst1 = max(worst1, float(np.max(np.abs(rate1 - x1))))
        target = rng.normal(size=7)
        rate = null_level(N, target, N, rate1, lo, hi)
        pinned = Vr.T @ rate1
        x2 = daqp.solve(
            np.eye(7),
            -(rate1 + target),
            Vr.T,
            np.concatenate([hi, pinned]),
            np.concatenate([lo, pinned]),
            np.r_[np.zeros(7), np.full(6, 5)].astype(np.int32),
            primal_tol=1e-12,
        )[0]
        worst2 = max(worst2, float(np.max(np.abs(rate - x2))))
        assert np.all(rate >= lo - 1e-12) and np.all(rate <= hi + 1e-12)
        assert np.max(np.abs(Vr.T @ (rate - rate1))) < 1e-12
    print(f"level 1 vs DAQP {worst1:.2e} rad/s, level 2 vs DAQP {worst2:.2e} rad/s")
    assert worst1 < 1e-7 and worst2 < 1e-7


def test_a_zero_row_never_blocks() -> None:
    """A row G_i ≈ 0 (a joint the self-motion leaves fixed, as the iiwa's elbow) with the
    start on its bound: z* is that of the problem without the row, whatever the sign of its
    rounding (±2e-16), in both implementations."""
    rng = np.random.default_rng(9)
    M = rng.normal(size=(4, 2))
    d = rng.normal(size=4) * 3
    G = rng.normal(size=(3, 2))
    lo, hi = -np.ones(3), np.ones(3)
    free = bounded_lsq(M, d, G, lo, hi, np.zeros(2)).z
    for sign in (1.0, -1.0):
        Gz = np.vstack([G, sign * 2e-16 * np.ones((1, 2))])
        sol = bounded_lsq(M, d, Gz, np.r_[lo, 0.0], np.r_[hi, 1.0], np.zeros(2))
        print(f"zero row of sign {sign:+.0f}: z* {sol.z}, without it {free}")
        assert np.allclose(sol.z, free, atol=1e-14)


def test_parallel_rows_held_at_the_start_do_not_cycle() -> None:
    """A level-2 problem of the iiwa14 at a rank-5 J (k = 2) that cycled: five of the seven
    rows of N are parallel and the start is on a bound of six of them.  The solver ends, at
    DAQP's solution and KKT point; so it does on 300 random problems with parallel rows whose
    bounds pass through the start."""
    daqp = pytest.importorskip("daqp")
    M = np.array(
        [
            [-0.8232989462868343, 0.5676080029765156],
            [2.0404402405875352e-05, 0.0],
            [0.0, 2.0404402405875352e-05],
        ]
    )
    d = np.array([-1.798441257354525, 0.0, 0.0])
    G = np.array(
        [
            [0.31658726826257294, 0.6560861065712041],
            [0.036238305193746156, 0.07509919364029774],
            [-0.7767967021128938, 0.017260343485974185],
            [0.1940997820942135, 0.4022466570414723],
            [0.4968850302458719, -0.5973410270425769],
            [-0.0899808508642983, -0.1864736583802188],
            [0.04878686486681942, 0.10110445817340903],
        ]
    )
    lo = np.array(
        [
            -0.18055555555555403,
            -0.3333333333333333,
            -0.33333333333333326,
            0.0,
            -0.3333333333333333,
            -0.1799753837245656,
            0.0,
        ]
    )
    hi = np.array(
        [
            0.0,
            0.0,
            2.7755575615628914e-17,
            0.3333333333333333,
            0.0,
            0.0005801718309884386,
            0.18055555555555403,
        ]
    )
    cases = [(M, d, G, lo, hi)]
    rng = np.random.default_rng(11)
    for _ in range(300):
        k = int(rng.integers(1, 4))
        base = rng.normal(size=(int(rng.integers(1, 3)), k))
        G = np.vstack(
            [base[int(rng.integers(0, base.shape[0]))] * rng.uniform(-2, 2) for _ in range(6)]
        )
        G = np.vstack([G, rng.normal(size=(2, k))])
        lo = np.where(rng.random(8) < 0.5, 0.0, -rng.random(8))
        hi = np.where(lo < 0.0, np.where(rng.random(8) < 0.5, 0.0, rng.random(8)), rng.random(8))
        cases.append((rng.normal(size=(k + 1, k)), 3 * rng.normal(size=k + 1), G, lo, hi))
    worst = worst_kkt = 0.0
    for M, d, G, lo, hi in cases:
        k = M.shape[1]
        sol = bounded_lsq(M, d, G, lo, hi, np.zeros(k))
        x, _, flag, _ = daqp.solve(
            M.T @ M, -M.T @ d, G, hi, lo, np.zeros(G.shape[0], dtype=np.int32), primal_tol=1e-12
        )
        assert flag >= 1
        worst = max(worst, float(np.max(np.abs(sol.z - x))))
        worst_kkt = max(worst_kkt, kkt_residual(M, d, G, lo, hi, sol))
    print(f"parallel rows: max |z − DAQP| {worst:.2e}, KKT {worst_kkt:.2e}")
    assert worst < 1e-8 and worst_kkt < 1e-10


def test_the_pose_first_step_works_without_daqp(monkeypatch: pytest.MonkeyPatch) -> None:
    """With daqp not importable, a step that stalls at a position limit (joint 4 of the Panda
    driven past it) runs the pose-first step on the bounded least squares: the joint is held
    at its limit and reported, no error (before, it raised PrioritySolveError)."""
    import sys

    import selfmotion as sm

    monkeypatch.setitem(sys.modules, "daqp", None)
    robot = sm.models.panda()
    ctrl = sm.Controller(robot)
    theta = np.array([0.0, 0.2, 0.0, -0.0698 - 1e-4, 0.0, 1.5, 0.0])
    toward = theta.copy()
    toward[3] = -0.5
    pose = robot.fk(theta) @ np.linalg.inv(robot.fk(toward)) @ robot.fk(theta)
    command, state, info = ctrl.step(
        ctrl.start(theta), sm.ArmGoal(pose=pose, p=[0.0]), theta, 1 / 60
    )
    print(info.status, info.null_task, info.limited_joints, info.detail)
    assert state.pose_first and info.null_task == "p"
    assert 3 in info.limited_joints
    assert np.all(np.isfinite(command.values))
