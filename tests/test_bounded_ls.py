"""The pose-first step's bounded least-squares solver (control/bounded_ls.py) against
independent oracles: scipy's ``lsq_linear`` (BVLS) on boxes, DAQP (a dual active-set QP
solver) on general two-sided bounds, and the KKT conditions themselves — on random and
degenerate problems (pinned variables, bounds exactly at the start, weakly active bounds,
parallel rows)."""

from __future__ import annotations

import importlib.util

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


def brute_force_minimum(M, d, G, lo, hi, slack=1e-11):
    """The least ½‖M z − d‖² over every point where a set of at most k rows of G sits on one
    of its bounds (the equality-constrained least squares on that set) and which keeps every
    bound to ``slack``: the exact minimum of a small strictly convex problem, by enumeration
    (an oracle independent of any active-set bookkeeping)."""
    from itertools import combinations, product

    k = M.shape[1]
    best = np.inf
    for size in range(k + 1):
        for rows in combinations(range(G.shape[0]), size):
            for sides in product((0, 1), repeat=size):
                bounds = np.array([(lo, hi)[s][i] for s, i in zip(sides, rows, strict=True)])
                if not np.all(np.isfinite(bounds)):
                    continue
                A = G[list(rows)]
                # min ‖M z − d‖ s.t. A z = bounds, by the KKT system (least squares on it).
                K = np.block([[M.T @ M, A.T], [A, np.zeros((size, size))]])
                rhs = np.concatenate([M.T @ d, bounds])
                z = np.linalg.lstsq(K, rhs, rcond=None)[0][:k]
                Gz = G @ z
                if np.all(Gz >= lo - slack) and np.all(Gz <= hi + slack):
                    best = min(best, 0.5 * float(np.sum((M @ z - d) ** 2)))
    return best


def test_a_row_parallel_to_a_held_one_to_rounding_does_not_cycle() -> None:
    """A level-2 problem of the iiwa14 at a rank-5 J (k = 2) from the random-step harness on
    which the reference step raised BoundedSolveError: rows 0 and 1 of N are parallel to
    2.4e-12 rad (row 1 has norm 3e-5: its direction is rounding-limited), both have the start
    on their lower bound, and the pair entered and left the working set for ever.

    With STEP_RTOL = 1e-9 and the row that has just left not blocking the next step at that
    bound, the solver ends, on the reference and in the kernel (equal to 1e-12), at a KKT
    point to 1e-9 and, up to 1e-6 relative, no higher than the minimum over the points that
    keep every bound to 1e-11 (by enumeration of the active sets; that slack itself buys
    ~1e-11/‖G_i‖ along a tiny row).  So it does on 300 random problems built the same way: a
    tiny row parallel to a large one up to a relative perturbation of 1e-14 … 1e-10, both
    with the start on their lower bound."""
    M = np.array(
        [
            [0.24881232186127894, 0.9685517169929543],
            [1.991977188036836e-05, 0.0],
            [0.0, 1.991977188036836e-05],
        ]
    )
    d = np.array([1.9975455920993652, 0.0, 0.0])
    G = np.array([[0.7985926622700137, -0.1715807903138616],
                  [-3.1433282235100764e-05, 6.753564943439696e-06],
                  [-0.25025727894778804, 0.7770122312616441],
                  [0.006471903022764117, -0.0013905139477790448],
                  [-0.547327301975681, -0.6056480312100186],
                  [0.0008544952891878893, -0.00018359169068935747],
                  [0.003355880685627085, -0.0007210242310544025]])  # fmt: skip
    third = 1.0 / 3.0
    lo = np.array([0.0, 0.0, 0.0, -0.29909003593503836, 0.0, -third, 0.0])
    hi = np.array([third, third, third, 0.03424329739829496, third, 0.0, third])
    cases = [(M, d, G, lo, hi)]
    rng = np.random.default_rng(21)
    for _ in range(300):
        k = int(rng.integers(2, 4))
        big = rng.normal(size=k)
        wobble = 1 + rng.normal(size=k) * 10.0 ** rng.uniform(-14, -10)
        tiny = -big * 10.0 ** rng.uniform(-6, -3) * wobble
        G = np.vstack([big, tiny, rng.normal(size=(int(rng.integers(1, 4)), k))])
        c = G.shape[0]
        lo = np.where(rng.random(c) < 0.5, 0.0, -rng.random(c))
        hi = rng.random(c)
        lo[:2] = 0.0
        M = np.vstack([rng.normal(size=(1, k)), 2e-5 * np.eye(k)])
        cases.append((M, 3 * rng.normal(size=k + 1), G, lo, hi))
    kernel = None
    if importlib.util.find_spec("numba") is not None:
        from selfmotion.fast._numba import load_kernels

        kernel = load_kernels()._bounded_lsq
    worst_gap = worst_kkt = worst_kernel = 0.0
    for M, d, G, lo, hi in cases:
        k = M.shape[1]
        sol = bounded_lsq(M, d, G, lo, hi, np.zeros(k))
        value = 0.5 * float(np.sum((M @ sol.z - d) ** 2))
        best = brute_force_minimum(M, d, G, lo, hi)
        worst_gap = max(worst_gap, (value - best) / max(1.0, best))  # ≤ 0: ours is lower
        worst_kkt = max(worst_kkt, kkt_residual(M, d, G, lo, hi, sol))
        if kernel is not None:
            z, ok = kernel(M, d, G, lo, hi, np.zeros(k))
            assert ok
            worst_kernel = max(worst_kernel, float(np.max(np.abs(z - sol.z))))
    print(
        f"rounding-parallel rows: objective − exact minimum {worst_gap:.2e} (relative), "
        f"KKT {worst_kkt:.2e}, |kernel − reference| {worst_kernel:.2e}"
    )
    assert worst_gap < 1e-6 and worst_kkt < 1e-9 and worst_kernel < 1e-12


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
