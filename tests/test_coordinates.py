"""Self-motion coordinates p and parameters q in selfmotion.coordinates (paper Sec. 2,
Eqs. 14–28, 37–38; Sec. 3, Tables 3–4).

Oracles: numpy.linalg.inv of K for K⁻¹ = [E F], numpy.linalg.pinv for E, the paper's closed
forms for the prismatic–revolute arm (Sec. 2.1) with the elliptic integral
∫ √(1 + 0.25 sin² θ₂) dθ₂ (scipy.special.ellipeinc) for its q, the joint-space arc length of a
path for q (k = 1: B is the unit tangent of the self-motion curve), finite-difference tangents
for cos μ, scipy.linalg.subspace_angles and orthogonal_procrustes for the k > 1 alignment.
Run time: about 8 s (pytest start-up included), on one core; the anchor-chain tests (issue 16) walk
the K-1207 self-motion manifold out past a re-anchoring and back.
"""

from __future__ import annotations

import inspect
import itertools
import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.special

import selfmotion as sm
from selfmotion.coordinates import align_null_basis

K1207_THETA0 = np.array([0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3])
# θ3 = θ5 = 0 and θ4 = θ4*: the K-1207's elbow stretched, J of rank 5 (tests/test_nullspace.py).
K1207_ELBOW_STRAIGHT = math.atan2(7.375, 21.5) - math.atan2(-0.05, 21.5)
RANDOM_CONFIGS = 500


def seven_joint_model_names() -> list[str]:
    """Every model function of sm.models callable without arguments whose chain has n = 7
    joints and a spatial task (m = 6): found at run time, so new models are picked up."""
    names = []
    required = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    for name, fn in inspect.getmembers(sm.models, inspect.isfunction):
        if name.startswith("_") or fn.__module__ != sm.models.__name__:
            continue
        params = inspect.signature(fn).parameters.values()
        if any(p.default is inspect.Parameter.empty and p.kind in required for p in params):
            continue
        chain = fn()
        if isinstance(chain, sm.Chain) and chain.n == 7 and chain.m == 6:
            names.append(name)
    return sorted(names)


SEVEN_JOINT_MODELS = seven_joint_model_names()


def model(name: str) -> sm.Chain:
    chain: sm.Chain = getattr(sm.models, name)()
    return chain


def with_task(chain: sm.Chain, task: sm.TaskSpace, name: str) -> sm.Chain:
    return sm.Chain(chain.joints, chain.tool, task, name)


def k1207_stretched() -> np.ndarray:
    th = K1207_THETA0.copy()
    th[[2, 4]] = 0.0
    th[3] = K1207_ELBOW_STRAIGHT
    return th


def walk_self_motion(
    tracker: sm.SelfMotionTracker, T_goal: np.ndarray, p_targets: np.ndarray
) -> list[sm.SelfMotionTracker]:
    """The trackers at the points of the self-motion manifold of T_goal with p = each target.

    Each step predicts along the null space, θ += Bᵀ u with C Bᵀ u = Δp (θ̇ = V u), then
    corrects by Newton onto {T(θ) = T_goal, p(θ) = p_target} with the Jacobian [J; C] of
    (Q, p) (Eqs. 17, 28; non-singular while cos μ > 0).
    """
    path = [tracker]
    robot = tracker.robot
    k0 = tracker.k0
    for p_target in p_targets:
        tr = path[-1]
        u = np.linalg.solve(tr.C @ tr.B[:k0].T, p_target - tr.p)
        theta = tr.theta + tr.B[:k0].T @ u
        for _ in range(30):
            Q = robot.task.error(T_goal, robot.fk(theta))
            dp = p_target - (tr.p_anchor + tr.C @ (theta - tr.theta_anchor))
            K_C = np.vstack([robot.task_jacobian(theta), tr.C])
            step = np.linalg.solve(K_C, np.concatenate([Q, dp]))
            theta = theta + step
            if np.linalg.norm(step) < 1e-15:
                break
        path.append(tr.update(theta))
    return path


def p_grid(start: float, stop: float, steps: int) -> np.ndarray:
    """``steps`` targets p (shape (steps, 1)) from just after ``start`` to ``stop``."""
    return np.linspace(start, stop, steps + 1)[1:, None]


def pose_error(robot: sm.Chain, T_goal: np.ndarray, T: np.ndarray) -> float:
    return float(np.linalg.norm(robot.task.error(T_goal, T)))


def signed_arc_length(path: list[sm.SelfMotionTracker]) -> float:
    """Σ ± |θ_{j+1} − θ_j| along the path, signed by the step's Δp (k₀ = 1)."""
    total = 0.0
    for a, b in itertools.pairwise(path):
        total += math.copysign(float(np.linalg.norm(b.theta - a.theta)), float(b.p[0] - a.p[0]))
    return total


def check_equations_20_to_24(tr: sm.SelfMotionTracker, atol: float) -> None:
    """JE = I, JF = 0, BE = 0, BF = I, EJ + FB = I (Eqs. 20–24) with J → J_r at rank loss."""
    E, F, B = tr.E, tr.F, tr.B
    J = tr.K[: tr.rank]  # J itself at full rank, U_rᵀ J otherwise
    if tr.rank == tr.J.shape[0]:
        np.testing.assert_array_equal(J, tr.J)
    else:
        U = np.linalg.svd(tr.J)[0][:, : tr.rank]
        np.testing.assert_allclose(J, U.T @ tr.J, atol=1e-12)
        E = E @ U  # K⁻¹ = [E U_r, F]
    r, n = J.shape
    np.testing.assert_allclose(J @ E, np.eye(r), atol=atol)
    np.testing.assert_allclose(J @ F, 0.0, atol=atol)
    np.testing.assert_allclose(B @ E, 0.0, atol=atol)
    np.testing.assert_allclose(B @ F, np.eye(n - r), atol=atol)
    np.testing.assert_allclose(E @ J + F @ B, np.eye(n), atol=atol)


# ---------------------------------------------------------------- model discovery
def test_seven_joint_models_are_discovered_at_run_time() -> None:
    """The 7-joint spatial models are found by inspecting sm.models, the K-1207 among them."""
    assert "rrc_k1207" in SEVEN_JOINT_MODELS
    assert "planar3r" not in SEVEN_JOINT_MODELS


# ---------------------------------------------------------------- Eqs. 17–24
@pytest.mark.parametrize("name", SEVEN_JOINT_MODELS)
def test_equations_20_to_24_hold_and_k_is_never_singular(name: str) -> None:
    """On 500 random configurations (one tracker updated through them, so B is aligned to a
    moving C): Eqs. 20–24 hold to 1e-10, K⁻¹ = [E F] (Eq. 19) against numpy's inverse, and the
    singular values of K = [J; B] are J's and k ones, so |det K| = Π σ_i(J) > 0: K is
    singular only where J is (never here: rank 6 on every configuration)."""
    robot = model(name)
    thetas = robot.random_configurations(RANDOM_CONFIGS, np.random.default_rng(11))
    tr = sm.SelfMotionTracker.start(robot, thetas[0])
    for theta in thetas:
        tr = tr.update(theta)
        assert (tr.rank, tr.k, tr.k0) == (6, 1, 1)
        check_equations_20_to_24(tr, atol=1e-10)
        K = tr.K
        sigma_J = np.linalg.svd(tr.J, compute_uv=False)
        np.testing.assert_allclose(
            np.sort(np.linalg.svd(K, compute_uv=False)),
            np.sort(np.concatenate([sigma_J, [1.0]])),
            rtol=1e-10,
            atol=1e-12,
        )
        assert abs(np.linalg.det(K)) == pytest.approx(np.prod(sigma_J), rel=1e-9)
        K_inv = np.linalg.inv(K)
        np.testing.assert_allclose(
            K_inv, np.hstack([tr.E, tr.F]), atol=1e-10 * max(1.0, float(np.abs(K_inv).max()))
        )
        assert tr.cos_mu > tr.options.reanchor_threshold


@pytest.mark.parametrize("name", SEVEN_JOINT_MODELS)
def test_e_is_the_pseudo_inverse_and_f_the_null_basis(name: str) -> None:
    """E = J⁺ = Jᵀ(JJᵀ)⁻¹ (Eq. 38) against numpy.linalg.pinv; F = Bᵀ = ±V (Eq. 37), unit and
    in the null space; B = V up to the sign chosen by C·B > 0."""
    robot = model(name)
    thetas = robot.random_configurations(50, np.random.default_rng(12))
    tr = sm.SelfMotionTracker.start(robot, thetas[0])
    for theta in thetas:
        tr = tr.update(theta)
        np.testing.assert_allclose(tr.E, np.linalg.pinv(tr.J), atol=1e-9)
        V = sm.null_space(tr.J).V
        assert abs(float(tr.B[0] @ V[:, 0])) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_array_equal(tr.F, tr.B.T)
        assert float(tr.C[0] @ tr.B[0]) == pytest.approx(tr.cos_mu, abs=1e-15)
        assert tr.cos_mu > 0.0


# ---------------------------------------------------------------- the 2-joint example
TWO_JOINT_THETA2 = np.linspace(-math.pi, math.pi, 721)


def test_two_joint_task_jacobian_is_the_papers() -> None:
    """prismatic_revolute: x = θ₁ + 0.5 cos θ₂ and J = [1, −0.5 sin θ₂] (Sec. 2.1)."""
    robot = sm.models.prismatic_revolute()
    for theta2 in TWO_JOINT_THETA2[::30]:
        theta = np.array([0.3, theta2])
        np.testing.assert_allclose(
            robot.task_jacobian(theta), [[1.0, -0.5 * math.sin(theta2)]], atol=1e-15
        )
        assert robot.task_coordinates(theta)[0] == pytest.approx(0.3 + 0.5 * math.cos(theta2))


def test_two_joint_k_with_the_papers_null_space_b() -> None:
    """With the paper's unnormalised B = [0.5 sin θ₂, 1] (Bᵀ in the null space of J),
    |K| = 1 + 0.25 sin² θ₂ to 1e-12 for θ₂ over [−π, π]: never singular (Sec. 2.1)."""
    robot = sm.models.prismatic_revolute()
    for theta2 in TWO_JOINT_THETA2:
        J = robot.task_jacobian(np.array([0.3, theta2]))
        B = np.array([[0.5 * math.sin(theta2), 1.0]])
        np.testing.assert_allclose(J @ B.T, 0.0, atol=1e-15)
        det = np.linalg.det(np.vstack([J, B]))
        assert det == pytest.approx(1.0 + 0.25 * math.sin(theta2) ** 2, abs=1e-12)


def test_two_joint_k_with_g_theta1_is_singular_at_theta2_zero_and_with_g_theta2_never() -> None:
    """g = θ₁: B = [1, 0], |K| = 0.5 sin θ₂, singular (rank 1) at θ₂ = 0;
    g = θ₂: B = [0, 1], |K| = 1 everywhere (Sec. 2.1), to 1e-12."""
    robot = sm.models.prismatic_revolute()
    for theta2 in TWO_JOINT_THETA2:
        J = robot.task_jacobian(np.array([0.3, theta2]))
        det1 = np.linalg.det(np.vstack([J, [[1.0, 0.0]]]))
        det2 = np.linalg.det(np.vstack([J, [[0.0, 1.0]]]))
        assert det1 == pytest.approx(0.5 * math.sin(theta2), abs=1e-12)
        assert det2 == pytest.approx(1.0, abs=1e-12)
    J0 = robot.task_jacobian(np.array([0.3, 0.0]))
    assert np.linalg.matrix_rank(np.vstack([J0, [[1.0, 0.0]]])) == 1


def test_two_joint_tracker_b_is_the_papers_b_normalised() -> None:
    """The tracker's B (θ₂ swept over [−π, π]) is the paper's [0.5 sin θ₂, 1] divided by its
    length: unit, parallel to it, never flipping; so |K| = √(1 + 0.25 sin² θ₂) to 1e-12, with
    one sign along the sweep (the same null direction, Eq. 37)."""
    robot = sm.models.prismatic_revolute()
    tr = sm.SelfMotionTracker.start(robot, np.array([0.3, TWO_JOINT_THETA2[0]]))
    signs = set()
    for theta2 in TWO_JOINT_THETA2:
        previous = tr.B[0]
        tr = tr.update(np.array([0.3, theta2]))
        paper = np.array([0.5 * math.sin(theta2), 1.0])
        assert float(np.linalg.norm(tr.B[0])) == pytest.approx(1.0, abs=1e-15)
        assert float(tr.B[0] @ paper) / float(np.linalg.norm(paper)) == pytest.approx(
            float(np.sign(tr.B[0, 1])), abs=1e-12
        )
        assert float(previous @ tr.B[0]) > 0.0
        det = float(np.linalg.det(tr.K))
        assert abs(det) == pytest.approx(math.sqrt(1.0 + 0.25 * math.sin(theta2) ** 2), abs=1e-12)
        signs.add(math.copysign(1.0, det))
    assert len(signs) == 1


def two_joint_manifold(x0: float, theta2: np.ndarray) -> np.ndarray:
    """Points of the self-motion manifold x = x0: θ₁ = x0 − 0.5 cos θ₂ (exactly)."""
    return np.stack([x0 - 0.5 * np.cos(theta2), theta2], axis=1)


def two_joint_q_error(steps: int) -> tuple[float, sm.SelfMotionTracker]:
    """|q − q_exact| after moving θ₂ from 0.2 to 1.8 rad in ``steps`` steps on x = 0.8."""
    robot = sm.models.prismatic_revolute()
    thetas = two_joint_manifold(0.8, np.linspace(0.2, 1.8, steps + 1))
    tr = sm.SelfMotionTracker.start(robot, thetas[0], sm.TrackerOptions(reanchor_threshold=0.01))
    for theta in thetas[1:]:
        tr = tr.update(theta)
    sign = float(np.sign(tr.C[0, 1]))
    exact = sign * (scipy.special.ellipeinc(1.8, -0.25) - scipy.special.ellipeinc(0.2, -0.25))
    return abs(float(tr.q[0]) - exact), tr


def test_two_joint_q_is_the_arc_length_and_p_its_projection_on_c() -> None:
    """On x = 0.8 from θ₂ = 0.2 to 1.8 rad (400 steps): q = ±∫√(1 + 0.25 sin² θ₂) dθ₂
    (elliptic integral, the arc length: B is the unit tangent) to 1e-6; p = C(θ − θ₀) exactly;
    cos μ = C·B(θ) in closed form; and q − p, by how much q is not a coordinate, is
    1.72027 − 1.65183 = 0.06844 (closed form: the arc length less its projection on C)."""
    err, tr = two_joint_q_error(400)
    assert err < 1e-6
    theta0 = two_joint_manifold(0.8, np.array([0.2]))[0]
    np.testing.assert_allclose(tr.p, tr.C @ (tr.theta - theta0), atol=1e-15)
    assert tr.anchors == 0
    paper_B = np.array([0.5 * math.sin(1.8), 1.0])
    assert tr.cos_mu == pytest.approx(abs(float(tr.C[0] @ paper_B)) / np.linalg.norm(paper_B))
    sign = float(np.sign(tr.C[0, 1]))
    exact_q = sign * (scipy.special.ellipeinc(1.8, -0.25) - scipy.special.ellipeinc(0.2, -0.25))
    assert sign * float(tr.q[0] - tr.p[0]) == pytest.approx(
        sign * (exact_q - float(tr.p[0])), abs=1e-6
    )
    assert sign * float(tr.q[0] - tr.p[0]) == pytest.approx(0.06844, abs=1e-5)


def two_joint_line_q_error(steps: int) -> float:
    """|q − q_exact| along the joint-space line θ(s) = (0.3 + 0.5 s, 0.2 + 1.6 s), s ∈ [0, 1]
    (off the self-motion manifold, so B·θ' varies), q_exact = ∫ B(θ(s))·θ'(s) ds by quad with
    the closed-form B = ±[0.5 sin θ₂, 1]/√(1 + 0.25 sin² θ₂)."""
    robot = sm.models.prismatic_revolute()
    direction = np.array([0.5, 1.6])
    thetas = np.array([0.3, 0.2]) + np.linspace(0.0, 1.0, steps + 1)[:, None] * direction
    tr = sm.SelfMotionTracker.start(robot, thetas[0], sm.TrackerOptions(reanchor_threshold=0.01))
    for theta in thetas[1:]:
        tr = tr.update(theta)

    def b_dot_direction(s: float) -> float:
        theta2 = 0.2 + 1.6 * s
        B = np.array([0.5 * math.sin(theta2), 1.0])
        return float(B @ direction) / float(np.linalg.norm(B))

    exact = float(np.sign(tr.C[0, 1])) * scipy.integrate.quad(b_dot_direction, 0.0, 1.0)[0]
    return abs(float(tr.q[0]) - exact)


def test_q_integration_is_second_order() -> None:
    """Halving the step divides the q error by 4 on a general joint path (the trapezoidal
    rule of Eq. 26: ratio between 3.5 and 4.5; a one-sided rule would give 2)."""
    coarse = two_joint_line_q_error(50)
    fine = two_joint_line_q_error(100)
    assert fine < 1e-4
    assert 3.5 < coarse / fine < 4.5


# ---------------------------------------------------------------- moving on the manifold
Path = list[sm.SelfMotionTracker]
Cycle = tuple[sm.SelfMotionTracker, Path, Path, Path]


def k1207_walks() -> Cycle:
    robot = sm.models.rrc_k1207()
    start = sm.SelfMotionTracker.start(robot, K1207_THETA0)
    T0 = robot.fk(K1207_THETA0)
    out = walk_self_motion(start, T0, p_grid(0.0, 1.0, 100))
    over = walk_self_motion(out[-1], T0, p_grid(1.0, -1.0, 200))
    back = walk_self_motion(over[-1], T0, p_grid(-1.0, 0.0, 100))
    return start, out, over, back


@pytest.fixture(scope="module")
def k1207_cycle() -> Cycle:
    """The K-1207 at θ₀ moved at fixed pose to p = 1, then to p = −1, then back to p = 0
    (the paper's third experiment, Table 3, in 0.01 rad steps of p)."""
    return k1207_walks()


def test_moving_on_the_manifold_changes_p_by_exactly_c_times_the_joint_change(
    k1207_cycle: Cycle,
) -> None:
    """Along the whole cycle the pose stays within 1e-9 of T(θ₀), no re-anchoring happens,
    C stays C(0), and p = C(θ − θ₀) to 1e-12 (Eq. 28 integrated exactly)."""
    start, out, over, back = k1207_cycle
    robot = start.robot
    T0 = robot.fk(K1207_THETA0)
    for tr in out + over + back:
        assert pose_error(robot, T0, tr.T) < 1e-9
        assert tr.anchors == 0
        np.testing.assert_array_equal(tr.C, start.C)
        np.testing.assert_allclose(tr.p, start.C @ (tr.theta - K1207_THETA0), atol=1e-12)
    assert out[-1].p[0] == pytest.approx(1.0, abs=1e-12)
    assert over[-1].p[0] == pytest.approx(-1.0, abs=1e-12)


def test_out_and_back_returns_theta_p_and_q_to_the_start(
    k1207_cycle: Cycle,
) -> None:
    """0 → 1 → −1 → 0 in p at fixed pose returns θ to θ₀ within 1e-9 and p to 0 within 1e-12
    (closed cycles in (x, p) are closed in θ, Table 4); at fixed pose q also returns, to 1e-9
    (the paper's −0.0006 comes from the pose errors of the real moves)."""
    _, _, _, back = k1207_cycle
    np.testing.assert_allclose(back[-1].theta, K1207_THETA0, atol=1e-9)
    assert abs(float(back[-1].p[0])) < 1e-12
    assert abs(float(back[-1].q[0])) < 1e-9


def test_q_differs_from_p_by_the_arc_length_minus_the_projection(
    k1207_cycle: Cycle,
) -> None:
    """At p = ±1, q equals the signed joint-space arc length of the path (B is the unit
    tangent) to 1e-5, so q − p is the arc length beyond its projection on C: positive at
    p = 1, negative at p = −1 (Sec. 3, Table 3, Fig. 11).  For this θ₀, q = ±1.0111, so
    q − p = ±0.0111 (the paper's θ₀ gives +0.0778 and −0.0228)."""
    start, out, over, _ = k1207_cycle
    at_plus, at_minus = out[-1], over[-1]
    arc_plus = signed_arc_length(out)
    arc_minus = signed_arc_length(
        walk_self_motion(start, start.robot.fk(K1207_THETA0), p_grid(0.0, -1.0, 100))
    )
    assert float(at_plus.q[0]) == pytest.approx(arc_plus, abs=1e-5)
    assert float(at_minus.q[0]) == pytest.approx(arc_minus, abs=1e-5)
    assert float(at_plus.q[0] - at_plus.p[0]) == pytest.approx(0.0111, abs=1e-4)
    assert float(at_minus.q[0] - at_minus.p[0]) == pytest.approx(-0.0111, abs=1e-4)


def test_cos_mu_is_the_cosine_between_c_and_the_manifold_tangent(
    k1207_cycle: Cycle,
) -> None:
    """cos μ = C·t with t the unit tangent of the walked path by central differences
    (to 1e-4 with 0.01 rad steps), and μ is signed like p (Table 7)."""
    start, out, over, _ = k1207_cycle
    for path in (out, over):
        for a, tr, b in zip(path[:-2], path[1:-1], path[2:], strict=True):
            t = b.theta - a.theta
            t /= np.linalg.norm(t)
            assert tr.cos_mu == pytest.approx(abs(float(start.C[0] @ t)), abs=1e-4)
    assert out[-1].mu == pytest.approx(math.acos(out[-1].cos_mu))
    assert over[-1].mu == pytest.approx(-math.acos(over[-1].cos_mu))


@pytest.mark.parametrize("name", SEVEN_JOINT_MODELS)
def test_every_seven_joint_arm_moves_on_its_manifold_with_exact_p(name: str) -> None:
    """For each 7-joint model, from a random configuration, p from 0 to ±0.3 and back at
    fixed pose: pose within 1e-9, p = C(θ − θ₀) to 1e-12, θ back within 1e-9."""
    robot = model(name)
    theta0 = robot.random_configurations(1, np.random.default_rng(5), margin=0.3)[0]
    start = sm.SelfMotionTracker.start(robot, theta0)
    T0 = robot.fk(theta0)
    path = walk_self_motion(start, T0, p_grid(0.0, 0.3, 30))
    path += walk_self_motion(path[-1], T0, p_grid(0.3, -0.3, 60))[1:]
    path += walk_self_motion(path[-1], T0, p_grid(-0.3, 0.0, 30))[1:]
    for tr in path:
        assert pose_error(robot, T0, tr.T) < 1e-9
        assert tr.anchors == 0
        np.testing.assert_allclose(tr.p, start.C @ (tr.theta - theta0), atol=1e-12)
    np.testing.assert_allclose(path[-1].theta, theta0, atol=1e-9)


# ---------------------------------------------------------------- re-anchoring
def test_reanchoring_keeps_p_continuous_and_sets_c_to_the_current_b() -> None:
    """With threshold 0.995 the walk to p = 1 re-anchors (twice here); at each anchor
    C = B(t*), θ* = θ, p* = p, cos μ = 1; p stays = p* + C(θ − θ*), every step moves p by
    its 0.01 target; cos μ never reads below the threshold; q is the same as without
    re-anchoring (q does not depend on C for k = 1)."""
    robot = sm.models.rrc_k1207()
    T0 = robot.fk(K1207_THETA0)
    options = sm.TrackerOptions(reanchor_threshold=0.995)
    path = walk_self_motion(
        sm.SelfMotionTracker.start(robot, K1207_THETA0, options), T0, p_grid(0.0, 1.0, 100)
    )
    assert path[-1].anchors >= 2
    for before, tr in itertools.pairwise(path):
        assert float(tr.p[0] - before.p[0]) == pytest.approx(0.01, abs=1e-12)
        assert tr.cos_mu >= 0.995
        np.testing.assert_allclose(tr.p, tr.p_anchor + tr.C @ (tr.theta - tr.theta_anchor))
        if tr.anchors > before.anchors:
            np.testing.assert_array_equal(tr.C, tr.B[:1])
            np.testing.assert_array_equal(tr.theta_anchor, tr.theta)
            np.testing.assert_array_equal(tr.p_anchor, tr.p)
            assert tr.cos_mu == pytest.approx(1.0, abs=1e-12)
    assert path[-1].p[0] == pytest.approx(1.0, abs=1e-12)
    # Different anchors reach p = 1 at a different place on the manifold, so compare q along
    # the re-anchored path with q recomputed by the un-anchored tracker on the same θ's.
    tr = sm.SelfMotionTracker.start(robot, K1207_THETA0)
    for point in path[1:]:
        tr = tr.update(point.theta)
    assert float(tr.q[0]) == pytest.approx(float(path[-1].q[0]), abs=1e-12)


# ---------------------------------------------------------------- sign of V
@pytest.mark.parametrize("name", SEVEN_JOINT_MODELS)
def test_raw_svd_flips_the_sign_of_v_but_b_never_flips(name: str) -> None:
    """On a straight joint-space line of 201 points along which the null direction turns
    smoothly (|V·V_prev| > 0.95) but the raw SVD null vector flips sign between neighbours
    (such a line is found, not assumed), B·B_prev = |V·V_prev| > 0 at every step (B turns
    no more than the null space does) and B = ±V."""
    robot = model(name)
    for seed in range(50):
        a, b = robot.random_configurations(2, np.random.default_rng(seed), margin=0.1)
        thetas = a + np.linspace(0.0, 1.0, 201)[:, None] * (b - a)
        V = sm.null_spaces(robot.task_jacobian(thetas)).null_vectors[:, :, 0]
        dots = np.einsum("ij,ij->i", V[1:], V[:-1])
        if np.abs(dots).min() > 0.95 and np.any(dots < 0):
            break
    else:
        pytest.fail(f"{name}: no smooth line with a raw sign flip among 50 seeds")
    tr = sm.SelfMotionTracker.start(robot, thetas[0])
    for theta, v, dot in zip(thetas[1:], V[1:], dots, strict=True):
        previous = tr.B[0]
        tr = tr.update(theta)
        assert float(previous @ tr.B[0]) == pytest.approx(abs(float(dot)), abs=1e-12)
        assert abs(float(tr.B[0] @ v)) == pytest.approx(1.0, abs=1e-12)


def test_b_does_not_flip_when_cos_mu_crosses_zero_within_one_step() -> None:
    """A C with cos μ = 0.25 at θa (above the 0.2 threshold) and C·V(θb) < 0 at the next θb:
    aligning to C alone would flip B; instead B(θb)·B(θa) = |V(θa)·V(θb)| > 0, C is
    re-anchored to B(θb), and q grows by ½(B(θa) + B(θb))·(θb − θa) of the continuous B."""
    robot = sm.models.rrc_k1207()
    theta_a = K1207_THETA0
    theta_b = K1207_THETA0 + np.array([0.2, 0.3, -0.2, -0.6, 0.3, 0.3, 0.0])  # V turns 16.9°
    Va = sm.null_space(robot.task_jacobian(theta_a)).V[:, 0]
    Vb = sm.null_space(robot.task_jacobian(theta_b)).V[:, 0]
    Vb = Vb * np.sign(Va @ Vb)
    u = Vb - (Va @ Vb) * Va
    u /= np.linalg.norm(u)
    C = 0.25 * Va - math.sqrt(1 - 0.25**2) * u
    assert float(C @ Vb) < 0.0 < float(C @ Va)
    start = sm.SelfMotionTracker.start(robot, theta_a, C=C[None])
    assert start.cos_mu == pytest.approx(0.25)
    tr = start.update(theta_b)
    np.testing.assert_allclose(tr.B[0], Vb, atol=1e-12)
    assert tr.anchors == 1
    np.testing.assert_array_equal(tr.C, tr.B)
    assert float(tr.q[0]) == pytest.approx(0.5 * float((Va + Vb) @ (theta_b - theta_a)))
    assert float(tr.p[0]) == pytest.approx(float(C @ (theta_b - theta_a)))


def test_align_null_basis_picks_the_sign_with_positive_c_dot_b() -> None:
    """k = 1: V and −V give the same B, with C·B = |C·V| = cos μ > 0."""
    robot = sm.models.rrc_k1207()
    V = sm.null_space(robot.task_jacobian(K1207_THETA0)).V
    C = np.array([[0.3, -0.2, 0.5, 0.1, -0.6, 0.2, 0.4]])
    B_plus, cos_plus = align_null_basis(V, C)
    B_minus, _ = align_null_basis(-V, C)
    np.testing.assert_array_equal(B_plus, B_minus)
    assert float(C[0] @ B_plus[0]) == pytest.approx(float(cos_plus[0]))
    assert float(cos_plus[0]) == pytest.approx(abs(float(C[0] @ V[:, 0])))
    assert float(cos_plus[0]) > 0.0


# ---------------------------------------------------------------- k > 1 (Procrustes)
def k1207_position_task() -> sm.Chain:
    """The K-1207 with the hand position only as the task: m = 3, k₀ = 4."""
    return with_task(sm.models.rrc_k1207(), sm.TaskSpace("point", (0, 1, 2)), "k1207-position")


def test_procrustes_alignment_is_symmetric_positive_definite_with_principal_cosines() -> None:
    """k = k₀ = 4: for random C, C Bᵀ = ½(C Bᵀ + B Cᵀ) is symmetric positive definite, its
    eigenvalues are the cosines of the principal angles between C and the null space
    (scipy.linalg.subspace_angles), and B = (V R)ᵀ with R from
    scipy.linalg.orthogonal_procrustes(V, Cᵀ)."""
    robot = k1207_position_task()
    rng = np.random.default_rng(6)
    for theta in robot.random_configurations(50, rng):
        V = sm.null_space(robot.task_jacobian(theta)).V
        C = np.linalg.qr(rng.normal(size=(7, 4)))[0].T
        B, eig = align_null_basis(V, C)
        M = C @ B.T
        np.testing.assert_allclose(M, M.T, atol=1e-12)
        np.testing.assert_allclose(np.linalg.eigvalsh(0.5 * (M + M.T)), eig, atol=1e-12)
        assert eig[0] > 0.0
        cosines = np.sort(np.cos(scipy.linalg.subspace_angles(C.T, V)))
        np.testing.assert_allclose(eig, cosines, atol=1e-10)
        R, _ = scipy.linalg.orthogonal_procrustes(V, C.T)
        np.testing.assert_allclose(B, (V @ R).T, atol=1e-10)
        np.testing.assert_allclose(B @ B.T, np.eye(4), atol=1e-12)


def test_procrustes_in_a_larger_null_space_keeps_the_part_closest_to_c() -> None:
    """k = 5 > k₀ = 4 (a 5-dimensional subspace): rows 0..3 of B are the 4-dimensional part
    closest to C (no random rotation of the subspace comes closer in Frobenius norm),
    row 4 is orthogonal to C, and all 5 rows are an orthonormal basis of span V."""
    rng = np.random.default_rng(7)
    V = np.linalg.qr(rng.normal(size=(7, 5)))[0]
    C = np.linalg.qr(rng.normal(size=(7, 4)))[0].T
    B, eig = align_null_basis(V, C)
    np.testing.assert_allclose(B @ B.T, np.eye(5), atol=1e-12)
    np.testing.assert_allclose(B.T @ B, V @ V.T, atol=1e-12)
    np.testing.assert_allclose(C @ B[4], 0.0, atol=1e-12)
    best = float(np.linalg.norm(B[:4] - C))
    for _ in range(200):
        Q = np.linalg.qr(rng.normal(size=(5, 5)))[0]
        assert float(np.linalg.norm((V @ Q)[:, :4].T - C)) >= best - 1e-12
    np.testing.assert_allclose(eig, np.sort(np.cos(scipy.linalg.subspace_angles(C.T, V))))


def test_k0_4_tracker_stays_aligned_along_a_smooth_path() -> None:
    """Position-only K-1207 (k₀ = 4) along a smooth joint path of 200 steps: the alignment
    stays positive definite, B moves continuously (|ΔB|_F < 0.1 per step), Eqs. 20–24 hold to
    1e-10, and p = p* + C(θ − θ*)."""
    robot = k1207_position_task()
    s = np.linspace(0.0, 1.0, 201)[:, None]
    thetas = K1207_THETA0 + 0.8 * np.sin(np.pi * s * np.array([1, 2, 1, 0.5, 3, 1, 2]))
    tr = sm.SelfMotionTracker.start(robot, thetas[0])
    assert (tr.k0, tr.k) == (4, 4)
    for theta in thetas[1:]:
        previous = tr.B
        tr = tr.update(theta)
        assert tr.alignment[0] > 0.0
        assert float(np.linalg.norm(tr.B - previous)) < 0.1
        check_equations_20_to_24(tr, atol=1e-10)
        np.testing.assert_allclose(tr.p, tr.p_anchor + tr.C @ (tr.theta - tr.theta_anchor))


# ---------------------------------------------------------------- rank loss
RANK_LOSS_CASES = {
    # (robot, singular θ, direction of the line through it); the singular point is s = 0.
    "rrc_k1207-elbow": (
        sm.models.rrc_k1207,
        k1207_stretched,
        np.array([0.5, 0.2, 0.3, -1.0, 0.4, 0.2, 0.6]),
    ),
    "planar3r-point-straight": (
        lambda: with_task(sm.models.planar3r(), sm.TaskSpace("point", (0, 1)), "planar3r-point"),
        lambda: np.array([0.3, 0.0, 0.0]),
        np.array([0.2, 1.0, -0.5]),
    ),
}


def rank_loss_passage(case: str) -> list[sm.SelfMotionTracker]:
    """The trackers along θ(s) = θ_sing + s d, s = −0.2 … 0.2 in 0.01 steps (s = 0 exact)."""
    make_robot, singular, direction = RANK_LOSS_CASES[case]
    robot = make_robot()
    thetas = singular() + (np.arange(-20, 21) * 0.01)[:, None] * direction
    path = [sm.SelfMotionTracker.start(robot, thetas[0])]
    for theta in thetas[1:]:
        path.append(path[-1].update(theta))
    return path


@pytest.mark.parametrize("case", sorted(RANK_LOSS_CASES))
def test_tracker_passes_through_a_rank_loss_and_out_again(case: str) -> None:
    """Through the singular configuration (s = 0): k = 1 → 2 → 1 with ε < 1e-14 there, every
    field finite, no exception; C is kept (no re-anchoring), p = C(θ − θ₀) exactly, q and the
    aligned row B[0] change continuously (|Δq| ≤ |Δθ|, B·B_prev > 0.99), K stays non-singular
    (singular values σ_1..σ_r of J and ones) and Eqs. 20–24 hold with J_r, to 1e-10."""
    path = rank_loss_passage(case)
    ks = [tr.k for tr in path]
    assert ks == [1] * 20 + [2] + [1] * 20
    assert path[20].epsilon < 1e-14
    assert min(tr.epsilon for tr in path if tr.k == 1) > 1e-4
    for before, tr in itertools.pairwise(path):
        assert tr.k0 == 1 and tr.anchors == 0
        for value in (tr.B, tr.C, tr.p, tr.q, tr.E, tr.F, tr.K, tr.alignment):
            assert np.all(np.isfinite(value))
        np.testing.assert_array_equal(tr.C, path[0].C)
        np.testing.assert_allclose(tr.p, tr.C @ (tr.theta - path[0].theta), atol=1e-14)
        assert abs(float(tr.q[0] - before.q[0])) <= float(np.linalg.norm(tr.theta - before.theta))
        assert float(tr.B[0] @ before.B[0]) > 0.99
        check_equations_20_to_24(tr, atol=1e-10)
        sigma = np.linalg.svd(tr.J, compute_uv=False)[: tr.rank]
        np.testing.assert_allclose(
            np.sort(np.linalg.svd(tr.K, compute_uv=False)),
            np.sort(np.concatenate([sigma, np.ones(tr.k)])),
            atol=1e-12,
        )
    singular = path[20]
    assert singular.B.shape == (2, singular.robot.n)
    np.testing.assert_allclose(singular.B @ singular.B.T, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(singular.C @ singular.B[1], 0.0, atol=1e-12)


# ---------------------------------------------------------------- options and inputs
@pytest.mark.parametrize(
    "fields",
    [
        {"reanchor_threshold": 0.0},
        {"reanchor_threshold": 1.0},
        {"rank_rtol": 0.0},
        {"rank_rtol": 1.5},
    ],
)
def test_tracker_options_reject_values_outside_their_range(fields: dict[str, float]) -> None:
    """reanchor_threshold and rank_rtol must lie in (0, 1): OptionsError otherwise."""
    with pytest.raises(sm.OptionsError):
        sm.TrackerOptions(**fields)


def test_start_rejects_a_batch_and_a_c_of_the_wrong_shape() -> None:
    """start wants one θ₀ (n,) and C (k₀, n); update wants θ (n,): errors name the shape."""
    robot = sm.models.rrc_k1207()
    with pytest.raises(sm.OptionsError, match="theta0"):
        sm.SelfMotionTracker.start(robot, np.zeros((2, 7)))
    with pytest.raises(sm.OptionsError, match="C: expected"):
        sm.SelfMotionTracker.start(robot, K1207_THETA0, C=np.ones((2, 7)))
    tr = sm.SelfMotionTracker.start(robot, K1207_THETA0)
    with pytest.raises(sm.InvalidInputError):
        tr.update(np.zeros(6))
    with pytest.raises(sm.OptionsError):
        tr.update(np.zeros((2, 7)))


def test_a_given_c_fixes_the_direction_of_p() -> None:
    """Starting with C = −C(0) gives B = −B(0) and p of the opposite sign on the same move."""
    robot = sm.models.rrc_k1207()
    default = sm.SelfMotionTracker.start(robot, K1207_THETA0)
    flipped = sm.SelfMotionTracker.start(robot, K1207_THETA0, C=-default.C)
    np.testing.assert_array_equal(flipped.B, -default.B)
    theta = K1207_THETA0 + 0.05 * default.B[0]
    assert float(default.update(theta).p[0]) == pytest.approx(0.05)
    assert float(flipped.update(theta).p[0]) == pytest.approx(-0.05)


def test_a_non_redundant_arm_has_empty_p_and_q() -> None:
    """ur5 (n = m = 6): k₀ = 0, p and q empty, cos μ = 1; at full rank B has no rows and
    K = J; at the wrist singularity (θ5 = 0) k = 1 and K is still non-singular."""
    robot = sm.models.ur5()
    tr = sm.SelfMotionTracker.start(robot, np.array([0.1, -1.0, 1.2, 0.3, 0.8, 0.2]))
    assert (tr.k0, tr.k, tr.p.shape, tr.q.shape, tr.cos_mu) == (0, 0, (0,), (0,), 1.0)
    np.testing.assert_array_equal(tr.K, tr.J)
    singular = tr.update(np.array([0.1, -1.0, 1.2, 0.3, 0.0, 0.2]))
    assert (singular.k0, singular.k) == (0, 1)
    assert abs(np.linalg.det(singular.K)) > 1e-3


def test_a_given_anchor_must_have_orthonormal_rows() -> None:
    """A user's C must have orthonormal rows like B = Vᵀ (else p is not in radians and cos μ
    can exceed 1): 2·B(0) raises OptionsError naming the problem; −B(0) is accepted, is
    aligned by B's sign choice and gives cos μ = 1.  (A unit C far from the null space is
    accepted and re-anchored at the first update, like any degraded anchor.)"""
    robot = sm.models.rrc_k1207()
    theta0 = np.array([0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3])
    B0 = sm.SelfMotionTracker.start(robot, theta0).B
    with pytest.raises(sm.OptionsError, match="orthonormal"):
        sm.SelfMotionTracker.start(robot, theta0, C=2.0 * B0)
    tracker = sm.SelfMotionTracker.start(robot, theta0, C=-B0)
    assert tracker.cos_mu == pytest.approx(1.0, abs=1e-12)
    row = robot.jacobian(theta0)[0]
    far = sm.SelfMotionTracker.start(robot, theta0, C=(row / np.linalg.norm(row))[None])
    assert far.cos_mu < far.options.reanchor_threshold
    assert far.update(theta0).anchors == 1


# ---------------------------------------------------------------- the anchor chain (issue 16)
#: The K-1207 start of issue 16 whose p 0 → 2 → 0 cycle re-anchors once.
ISSUE16_THETA0 = np.array([0.2101, -0.2644, 2.5989, 2.4524, 1.6853, 0.9266, 1.9608])


def out_and_back(
    tracker: sm.SelfMotionTracker, thetas: list[np.ndarray]
) -> tuple[list[sm.SelfMotionTracker], list[sm.SelfMotionTracker]]:
    """The trackers along ``thetas`` and then along the same joints in reverse order."""
    out = [tracker]
    for theta in thetas[1:]:
        out.append(out[-1].update(theta))
    back = [out[-1]]
    for theta in reversed(thetas[:-1]):
        back.append(back[-1].update(theta))
    return out, back


def crease_value(tr: sm.SelfMotionTracker, theta: np.ndarray) -> float:
    """s_a d_a(θ) = toward · (p_a(θ) − p_{a−1}(θ)) for the active anchor a of ``tr``."""
    active = tr.p_anchor + tr.C @ (theta - tr.theta_anchor)
    return float(tr.chain.toward @ (active - tr.chain.passed[-1].p_at(theta)))


def assert_unwinds_keep_p_continuous(path: list[sm.SelfMotionTracker]) -> tuple[float, float]:
    """At every step ‖Δp‖ ≤ ‖Δθ‖ (C has orthonormal rows on either side of a crease); at every
    unwind the crease lies on the step: with d = p_a − p_{a−1} affine along the segment, at
    its zero θ_c the two maps agree to 1e-12.  Returns the largest ‖Δp‖ / ‖Δθ‖ at an unwind
    and the largest overshoot |wᵀ d_a(θ_{j+1})| / ‖(C_a − C_{a−1}) Δθ‖ (≤ 1)."""
    ratio = overshoot = 0.0
    for before, tr in itertools.pairwise(path):
        step = float(np.linalg.norm(tr.theta - before.theta))
        jump = float(np.linalg.norm(tr.p - before.p))
        assert jump <= step * (1.0 + 1e-12) + 1e-15
        if tr.chain.depth < before.chain.depth:
            assert tr.chain.depth == before.chain.depth - 1
            below = before.chain.passed[-1]
            d0, d1 = crease_value(before, before.theta), crease_value(before, tr.theta)
            assert d0 >= 0.0 > d1
            crossing = before.theta + d0 / (d0 - d1) * (tr.theta - before.theta)
            active = before.p_anchor + before.C @ (crossing - before.theta_anchor)
            np.testing.assert_allclose(active, below.p_at(crossing), atol=1e-12)
            np.testing.assert_array_equal(tr.C, below.C)
            np.testing.assert_array_equal(tr.theta_anchor, below.theta)
            np.testing.assert_array_equal(tr.p_anchor, below.p)
            ratio = max(ratio, jump / step)
            bound = float(np.linalg.norm((before.C - below.C) @ (tr.theta - before.theta)))
            overshoot = max(overshoot, abs(d1) / bound)
    return ratio, overshoot


def test_p_is_single_valued_out_past_a_reanchoring_and_back() -> None:
    """Issue 16's K-1207 start: walking its self-motion manifold p = 0 → 2 re-anchors; the
    same joints taken in reverse read the same p at every point (1e-12), unwind every anchor
    on the way (the chain is empty again at θ₀, C = C₀, θ* = θ₀ bit for bit) and end at
    p = 0 exactly.  At each unwind p is continuous: ‖Δp‖ ≤ ‖Δθ‖ and the two maps agree where
    the step crosses the crease."""
    robot = sm.models.rrc_k1207()
    T0 = robot.fk(ISSUE16_THETA0)
    start = sm.SelfMotionTracker.start(robot, ISSUE16_THETA0)
    walk = walk_self_motion(start, T0, p_grid(0.0, 2.0, 100))
    out, back = out_and_back(start, [tr.theta for tr in walk])
    assert out[-1].anchors >= 1 and out[-1].chain.depth == out[-1].anchors
    for there, here in zip(out, reversed(back), strict=True):
        np.testing.assert_allclose(here.p, there.p, atol=1e-12)
    end = back[-1]
    assert end.chain.depth == 0 and end.branch_kept
    np.testing.assert_array_equal(end.C, start.C)
    np.testing.assert_array_equal(end.theta_anchor, ISSUE16_THETA0)
    assert float(end.p[0]) == 0.0
    ratio, overshoot = assert_unwinds_keep_p_continuous(back)
    print(
        f"anchors out {out[-1].anchors}, unwound {out[-1].chain.depth}; at the unwinds "
        f"max |Δp|/|Δθ| = {ratio:.3f} (≤ 1), overshoot past the crease ≤ {overshoot:.3f} of "
        "‖(C_a − C_a−1)Δθ‖"
    )
    assert 0.0 < ratio <= 1.0


def test_a_restarted_chain_keeps_p_and_the_active_anchor_and_drops_the_anchors_passed() -> None:
    """with_chain_restarted (a move that follows no self-motion, the controller's recovery):
    at the end of issue 16's walk out (one anchor passed) C, θ*, p* and p stay bit for bit,
    the chain is empty and the branch reported lost with the reason given (a second call
    keeps the first reason and returns the tracker itself); walking back, no anchor unwinds:
    p is the active anchor's map p* + C (θ − θ*) (Eq. 28) until the paper's rule re-anchors,
    so back at θ₀ p ≠ 0 — what the chain would have undone, had it been kept."""
    robot = sm.models.rrc_k1207()
    T0 = robot.fk(ISSUE16_THETA0)
    start = sm.SelfMotionTracker.start(robot, ISSUE16_THETA0)
    walk = walk_self_motion(start, T0, p_grid(0.0, 2.0, 100))
    end = walk[-1]
    assert end.chain.depth >= 1 and end.branch_kept
    restarted = end.with_chain_restarted("a joint-space move")
    assert restarted.chain.depth == 0 and not restarted.branch_kept
    assert restarted.chain.reason == "a joint-space move"
    for name in ("C", "theta_anchor", "p_anchor", "p", "q", "B", "theta"):
        np.testing.assert_array_equal(getattr(restarted, name), getattr(end, name))
    assert restarted.anchors == end.anchors
    again = restarted.with_chain_restarted("another reason")
    assert again is restarted and again.chain.reason == "a joint-space move"
    tr = restarted
    for point in reversed(walk[:-1]):
        before = tr
        tr = tr.update(point.theta)
        assert tr.chain.depth <= 1
        if tr.anchors == before.anchors:
            expected = before.p_anchor + before.C @ (point.theta - before.theta_anchor)
            np.testing.assert_array_equal(tr.p, expected)
    kept = walk[-1]
    for point in reversed(walk[:-1]):
        kept = kept.update(point.theta)
    print(
        f"back at θ₀: p = {tr.p[0]:.4f} after the restart ({tr.anchors - end.anchors} new "
        f"anchors), {kept.p[0]:.1e} with the chain kept"
    )
    assert abs(float(kept.p[0])) < 1e-15 < abs(float(tr.p[0]))


def test_an_anchor_pushed_right_after_an_unwind_takes_the_unwound_side() -> None:
    """Step back across the crease by a hair (where cos μ against C₀ is still below the
    threshold): the tracker unwinds and at once re-anchors — on the side of the anchor it
    unwound, where the previous configuration was — so the next step back unwinds again, and
    back at θ₀ p = 0 with the first anchor active.  (A new anchor on the far side would hold
    all the way back, giving p(θ₀) ≠ 0, the fault of issue 16.)"""
    robot = sm.models.rrc_k1207()
    T0 = robot.fk(ISSUE16_THETA0)
    start = sm.SelfMotionTracker.start(robot, ISSUE16_THETA0)
    walk = walk_self_motion(start, T0, p_grid(0.0, 2.0, 100))
    a = next(j for j, tr in enumerate(walk) if tr.anchors == 1)
    pushed = walk[a]
    assert pushed.chain.depth == 1
    hair = walk[a].theta - 1e-3 * (walk[a].theta - walk[a - 1].theta)
    again = pushed.update(hair)
    assert again.anchors == 2 and again.chain.depth == 1
    cos_c0 = abs(float(start.C[0] @ sm.null_space(robot.task_jacobian(hair)).V[:, 0]))
    assert cos_c0 < start.options.reanchor_threshold
    tr = again
    for point in reversed(walk[:a]):
        tr = tr.update(point.theta)
        if point is walk[a - 1]:
            assert tr.chain.depth == 0
    assert tr.chain.depth == 0
    np.testing.assert_array_equal(tr.C, start.C)
    assert abs(float(tr.p[0])) < 1e-15
    print(f"cos μ against C₀ just behind the crease {cos_c0:.4f}; back at θ₀ p = {tr.p[0]:.1e}")


def test_k0_4_reanchoring_turns_one_principal_direction_and_unwinds() -> None:
    """Position-only K-1207 (k₀ = 4), the smooth path of the k₀ = 4 test with threshold 0.9:
    each new anchor differs from the one below by a rank-one change (its second singular value
    < 1e-12) with orthonormal rows, every principal cosine against the new C is above the
    threshold after every re-anchoring step; back along the same joints p reads the same
    (1e-12) and every anchor is unwound, p continuous at each unwind."""
    robot = k1207_position_task()
    s = np.linspace(0.0, 1.0, 201)[:, None]
    thetas = K1207_THETA0 + 0.8 * np.sin(np.pi * s * np.array([1, 2, 1, 0.5, 3, 1, 2]))
    options = sm.TrackerOptions(reanchor_threshold=0.9)
    start = sm.SelfMotionTracker.start(robot, thetas[0], options)
    out, back = out_and_back(start, list(thetas))
    assert out[-1].anchors >= 2
    for before, tr in itertools.pairwise(out):
        if tr.anchors == before.anchors:
            continue
        chain = [*tr.chain.passed[before.chain.depth :]]
        Cs = [a.C for a in chain] + [tr.C]
        for lower, upper in itertools.pairwise(Cs):
            sv = np.linalg.svd(upper - lower, compute_uv=False)
            assert sv[0] > 1e-3 and sv[1] < 1e-12
            np.testing.assert_allclose(upper @ upper.T, np.eye(4), atol=1e-12)
        assert tr.alignment[0] >= 0.9
    for there, here in zip(out, reversed(back), strict=True):
        np.testing.assert_allclose(here.p, there.p, atol=1e-12)
    assert back[-1].chain.depth == 0
    np.testing.assert_array_equal(back[-1].C, start.C)
    ratio, _ = assert_unwinds_keep_p_continuous(back)
    print(f"k₀ = 4: {out[-1].anchors} anchors out, all unwound; max |Δp|/|Δθ| {ratio:.3f}")


def test_a_turn_through_zero_in_one_step_and_a_rank_loss_are_reported() -> None:
    """Where p cannot be kept single-valued the tracker says so: B turning ≥ 90° within one
    step (the case of the test above) restarts the chain with branch_kept false; passing a
    rank loss of J sets it false from the singular configuration on, naming the rank."""
    robot = sm.models.rrc_k1207()
    theta_a = K1207_THETA0
    theta_b = K1207_THETA0 + np.array([0.2, 0.3, -0.2, -0.6, 0.3, 0.3, 0.0])
    Va = sm.null_space(robot.task_jacobian(theta_a)).V[:, 0]
    Vb = sm.null_space(robot.task_jacobian(theta_b)).V[:, 0]
    Vb = Vb * np.sign(Va @ Vb)
    u = Vb - (Va @ Vb) * Va
    C = 0.25 * Va - math.sqrt(1 - 0.25**2) * u / np.linalg.norm(u)
    start = sm.SelfMotionTracker.start(robot, theta_a, C=C[None])
    assert start.branch_kept
    turned = start.update(theta_b)
    assert not turned.branch_kept and turned.chain.depth == 0
    assert "90°" in turned.chain.detail
    path = rank_loss_passage("rrc_k1207-elbow")
    kept = [tr.branch_kept for tr in path]
    assert kept == [True] * 20 + [False] * 21
    assert "lost rank (r = 5" in path[-1].chain.detail
