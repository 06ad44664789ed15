"""Properties of the conventional baselines in selfmotion.baselines (paper Sec. 1, Eqs. 3–12;
elbow angle ψ of Sec. 3, Table 7)."""

from __future__ import annotations

import doctest
import itertools
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

import selfmotion as sm
from selfmotion import baselines as bl
from selfmotion.kinematics import TaskSpace, translation

#: The experiments' initial configuration (θ1, θ3, θ5, θ6 from the paper's Tables 4 and 6).
THETA0 = np.array([0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3])

seeds = st.integers(0, 2**32 - 1)
fast = settings(max_examples=25, deadline=None)


def planar7r(task: TaskSpace | None = None) -> sm.Chain:
    """A planar 7R arm in the base x–y plane, like ``planar3r`` with seven links (k = 4)."""
    ex, ez = np.eye(3)[0], np.eye(3)[2]
    lengths = [0.0, 0.4, 0.35, 0.3, 0.25, 0.2, 0.15]
    return sm.Chain.from_poe(
        [ez] * 7,
        [length * ex for length in lengths],
        tool=translation(0.1 * ex),
        position_limits=[[-np.pi, np.pi]] * 7,
        speed_limits=np.ones(7),
        task=task or TaskSpace("planar"),
        name="planar7r",
    )


def central_difference(
    f: Callable[[np.ndarray], np.ndarray], theta: np.ndarray, h: float = 1e-6
) -> np.ndarray:
    """∂f/∂θ by central differences; the last axis indexes the joint."""
    cols = [(f(theta + h * e) - f(theta - h * e)) / (2 * h) for e in np.eye(theta.size)]
    out: np.ndarray = np.stack(cols, axis=-1)
    return out


def configuration(robot: sm.Chain, seed: int, margin: float = 0.1) -> np.ndarray:
    """One uniform configuration inside the limits shrunk by ``margin``, reproducible by seed."""
    theta: np.ndarray = robot.random_configurations(1, np.random.default_rng(seed), margin)[0]
    return theta


def svd_null_basis(J: np.ndarray) -> np.ndarray:
    _, s, Vt = np.linalg.svd(J)
    null: np.ndarray = Vt[np.count_nonzero(s > 1e-9 * s[0]) :].T
    return null


K1207 = sm.models.rrc_k1207()
SEVEN_JOINT = [
    K1207,
    sm.models.panda(),
    sm.models.iiwa14(),
    sm.models.gen3(),
    sm.models.rrc_k1607(),
]
ALL_TASKS = [
    *SEVEN_JOINT,
    planar7r(),
    planar7r(TaskSpace("point", (0, 1))),
    sm.models.prismatic_revolute(),
]


def test_worked_examples_in_docstrings_hold() -> None:
    """The docstring examples of the baselines (Whitney's J⁺ on the paper's prismatic–revolute
    arm; ψ = 0 at the reference configuration) run and print what they claim."""
    for module in (bl.whitney, bl.elbow):
        result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
        assert result.failed == 0 and result.attempted > 0


# ---------------------------------------------------------------- Whitney (Eqs. 3–4)
@pytest.mark.parametrize(
    "robot",
    [K1207, planar7r(), planar7r(TaskSpace("point", (0, 1)))],
    ids=lambda r: f"{r.name}-{r.m}",
)
@fast
@given(seed=seeds)
def test_whitney_rates_produce_the_task_rate_with_minimum_norm(robot: sm.Chain, seed: int) -> None:
    """Whitney's θ̇ = J⁺ẋ satisfies Jθ̇ = ẋ and is orthogonal to the null space of J (hence the
    minimum-norm solution) on random configurations, for k = 1 (K-1207) and k = 4, 5 (planar)."""
    rng = np.random.default_rng(seed)
    theta = configuration(robot, seed)
    J = robot.task_jacobian(theta)
    assume(np.linalg.svd(J, compute_uv=False)[-1] > 1e-3)
    x_dot = rng.normal(size=robot.m)
    sol = bl.whitney_rates(robot, theta, x_dot)
    np.testing.assert_allclose(
        J @ sol.theta_dot, x_dot, atol=1e-9 * max(1.0, np.abs(sol.theta_dot).max())
    )
    V = svd_null_basis(J)
    assert V.shape[1] == robot.n - robot.m
    np.testing.assert_allclose(
        V.T @ sol.theta_dot, 0.0, atol=1e-9 * float(np.linalg.norm(sol.theta_dot))
    )
    other = sol.theta_dot + V @ rng.normal(size=V.shape[1])  # another solution of J θ̇ = ẋ
    assert np.linalg.norm(sol.theta_dot) < np.linalg.norm(other)


def test_whitney_drops_lost_task_directions_at_a_singularity() -> None:
    """At the stretched K-1207 (θ = 0, rank J = 4) the SVD pseudo-inverse with its rank
    tolerance stays finite and J θ̇ is the projection of ẋ onto the range of J."""
    theta = np.zeros(7)
    J = K1207.task_jacobian(theta)
    x_dot = np.array([0.1, 0.2, -0.1, 0.05, 0.3, -0.2])
    sol = bl.whitney_rates(K1207, theta, x_dot)
    assert np.all(np.isfinite(sol.theta_dot)) and np.linalg.norm(sol.theta_dot) < 10.0
    U, s, _ = np.linalg.svd(J)
    Ur = U[:, : np.count_nonzero(s > 1e-9 * s[0])]
    np.testing.assert_allclose(J @ sol.theta_dot, Ur @ Ur.T @ x_dot, atol=1e-12)
    assert sol.condition.condition_number == np.inf or sol.condition.condition_number > 1e12


# ---------------------------------------------------------------- derivatives
@pytest.mark.parametrize("robot", ALL_TASKS, ids=lambda r: f"{r.name}-{r.task.kind}")
def test_task_jacobian_derivative_matches_finite_differences(robot: sm.Chain) -> None:
    """∂J/∂θ_j from Lie brackets [Q_j, Q_i] (and the moving tip for point tasks) equals central
    differences of robot.task_jacobian to 1e-8."""
    for seed in range(3):
        theta = configuration(robot, seed)
        fd = central_difference(robot.task_jacobian, theta)  # (m, n, n_j)
        np.testing.assert_allclose(
            bl.task_jacobian_derivative(robot, theta), np.moveaxis(fd, -1, 0), atol=1e-8
        )


@pytest.mark.parametrize("joint", [1, 2, 4, 6, 7])
def test_joint_origin_jacobian_matches_finite_differences(joint: int) -> None:
    """The Jacobian of the origin of U_joint (Eq. 57) equals central differences of that origin."""
    theta = configuration(K1207, joint)
    P, JP = bl.joint_origin_jacobian(K1207, theta, joint)
    np.testing.assert_allclose(P, K1207.partial_products(theta)[joint - 1, :3, 3])
    fd = central_difference(lambda t: K1207.partial_products(t)[joint - 1, :3, 3], theta)
    np.testing.assert_allclose(JP, fd, atol=1e-8)


# ---------------------------------------------------------------- the cofactor null vector
@pytest.mark.parametrize("robot", SEVEN_JOINT, ids=lambda r: r.name)
def test_cofactor_null_vector_is_a_positively_oriented_smooth_unit_null_vector(
    robot: sm.Chain,
) -> None:
    """N spans the null space of J (J N = 0, ‖N‖ = 1), det [J; Nᵀ] > 0, and N varies smoothly
    along a joint path (consecutive N differ by O(step), never by a sign flip)."""
    rng = np.random.default_rng(7)
    theta = configuration(robot, 3)
    step = 1e-3 * rng.normal(size=robot.n)
    previous = None
    for i in range(50):
        th = theta + i * step
        J = robot.task_jacobian(th)
        N = bl.cofactor_null_vector(J)
        np.testing.assert_allclose(J @ N, 0.0, atol=1e-12)
        assert abs(np.linalg.norm(N) - 1.0) < 1e-12
        assert np.linalg.det(np.vstack([J, N])) > 0.0
        if previous is not None:
            assert np.linalg.norm(N - previous) < 0.1
        previous = N


def test_cofactor_null_vector_raises_where_j_loses_rank() -> None:
    """At the stretched K-1207 (θ = 0) J has rank 4: no null direction, a clear error."""
    with pytest.raises(bl.SingularConfigurationError, match="lost rank"):
        bl.cofactor_null_vector(K1207.task_jacobian(np.zeros(7)))


# ---------------------------------------------------------------- Baillieul (Eqs. 5–9)
@pytest.mark.parametrize("robot", SEVEN_JOINT, ids=lambda r: r.name)
def test_baillieul_constraint_jacobian_matches_finite_differences_of_g(robot: sm.Chain) -> None:
    """The analytic J_c = ∂G/∂θ (Eq. 7) equals central differences of G = ∂g/∂θ · N (Eq. 5)."""
    objective = bl.JointRangeObjective.from_limits(robot)
    for seed in range(3):
        theta = configuration(robot, seed)
        con = bl.baillieul_constraint(robot, theta, objective)
        fd = central_difference(lambda t: bl.baillieul_constraint(robot, t, objective).G, theta)
        np.testing.assert_allclose(con.J_c, fd, atol=1e-8)
        np.testing.assert_allclose(con.G, objective.gradient(theta) @ con.N)


@fast
@given(seed=seeds, gain=st.floats(0.0, 5.0))
def test_baillieul_rates_solve_the_extended_system(seed: int, gain: float) -> None:
    """Baillieul's θ̇ satisfies J θ̇ = ẋ and J_c θ̇ = −κ G (Eq. 9 with the gain κ; κ = 0 is
    Eq. 9 itself) on random K-1207 configurations, and reports det/condition of J_e."""
    theta = configuration(K1207, seed)
    sol0 = bl.baillieul_rates(K1207, theta, np.zeros(6))
    assume(sol0.condition.condition_number < 1e6)
    x_dot = np.random.default_rng(seed).normal(size=6)
    sol = bl.baillieul_rates(K1207, theta, x_dot, options=bl.BaillieulOptions(gain=gain))
    scale = max(1.0, float(np.abs(sol.theta_dot).max()))
    np.testing.assert_allclose(K1207.task_jacobian(theta) @ sol.theta_dot, x_dot, atol=1e-9 * scale)
    np.testing.assert_allclose(
        sol.constraint_jacobian @ sol.theta_dot, -gain * sol.constraint, atol=1e-9 * scale
    )
    assert sol.matrix.shape == (7, 7)
    np.testing.assert_allclose(sol.condition.determinant, np.linalg.det(sol.matrix))


def test_baillieul_gain_drives_g_to_zero_with_the_hand_held() -> None:
    """Holding the hand (ẋ = pose-error feedback) with κ = 2 1/s, G decays like e^{−κt} onto the
    optimality condition G = 0 (Eq. 6) while the pose stays put."""
    T0 = K1207.fk(THETA0)
    objective = bl.JointRangeObjective.from_limits(K1207)
    options = bl.BaillieulOptions(gain=2.0)
    theta, dt = THETA0.copy(), 0.005
    G0 = bl.baillieul_constraint(K1207, theta, objective).G[0]
    for _ in range(200):  # 1 s
        x_dot = 5.0 * K1207.task.error(T0, K1207.fk(theta))
        theta = theta + dt * bl.baillieul_rates(K1207, theta, x_dot, objective, options).theta_dot
    G1 = bl.baillieul_constraint(K1207, theta, objective).G[0]
    assert abs(G0) > 1e-3
    assert abs(G1 / G0 - np.exp(-2.0)) < 0.02
    assert np.linalg.norm(K1207.task.error(T0, K1207.fk(theta))) < 1e-5


def test_baillieul_needs_one_redundant_joint() -> None:
    """The cofactor null vector needs k = n − m = 1; the planar 7R (k = 4) gets a clear error."""
    with pytest.raises(sm.InvalidInputError, match="k = n − m = 1"):
        bl.baillieul_rates(planar7r(), np.full(7, 0.3), np.zeros(3))


def test_joint_range_objective_uses_mid_range_and_half_range() -> None:
    """c_i, r_i are the mid-range and half-range of each joint's limits; an unlimited joint
    counts as −π..π; g is 0 at the centre and −½ n at the limits."""
    gen3 = sm.models.gen3()
    obj = bl.JointRangeObjective.from_limits(gen3)
    np.testing.assert_allclose(obj.centre, 0.0)
    np.testing.assert_allclose(obj.half_range, [np.pi, 2.41, np.pi, 2.66, np.pi, 2.23, np.pi])
    panda = sm.models.panda()
    obj = bl.JointRangeObjective.from_limits(panda)
    lim = panda.position_limits
    assert obj.value(lim.mean(axis=1)) == 0.0
    assert obj.value(lim[:, 1]) == pytest.approx(-3.5)


# ---------------------------------------------------------------- closed cycles (Klein & Huang)
def square_cycle(
    law: Callable[[np.ndarray, np.ndarray], np.ndarray], theta_start: np.ndarray
) -> np.ndarray:
    """Drive the K-1207 hand around a 0.1 m square in the base y–z plane (the paper's x5–x6
    loop of experiment 1) at 0.1 m/s, orientation fixed, by Euler steps of 10 ms with
    ẋ = ẋ_ref + 5 · error; then hold the start pose for 1 s.  Returns the final joints."""
    robot, dt, gain, side, speed = K1207, 0.01, 5.0, 0.1, 0.1
    T0 = robot.fk(theta_start)
    d0, ey, ez = T0[:3, 3], np.eye(3)[1], np.eye(3)[2]
    corners = [d0, d0 + side * ey, d0 + side * (ey + ez), d0 + side * ez, d0]
    steps = round(side / speed / dt)
    theta = theta_start.copy()
    for c0, c1 in itertools.pairwise(corners):
        velocity = (c1 - c0) / (steps * dt)
        for i in range(steps):
            T_ref = T0.copy()
            T_ref[:3, 3] = c0 + velocity * (i * dt)
            x_dot = np.concatenate([np.zeros(3), velocity]) + gain * robot.task.error(
                T_ref, robot.fk(theta)
            )
            theta = theta + dt * law(theta, x_dot)
    for _ in range(100):
        theta = theta + dt * law(theta, gain * robot.task.error(T0, robot.fk(theta)))
    np.testing.assert_allclose(robot.fk(theta), T0, atol=1e-6)  # the hand is back
    return theta


def test_closed_cycle_in_x_does_not_return_whitneys_joints_but_returns_baillieuls() -> None:
    """Klein & Huang (1983): after a closed square in hand position, Whitney's J⁺ leaves the
    joints displaced (drift > 1e-3 rad), while Baillieul's extended Jacobian (Eq. 9, κ = 0, G
    conserved) brings them back (< 1e-3 rad, the remainder being Euler integration error)."""
    whitney = square_cycle(lambda th, xd: bl.whitney_rates(K1207, th, xd).theta_dot, THETA0)
    eq9 = bl.BaillieulOptions(gain=0.0)
    baillieul = square_cycle(
        lambda th, xd: bl.baillieul_rates(K1207, th, xd, options=eq9).theta_dot, THETA0
    )
    drift_w = float(np.abs(whitney - THETA0).max())
    drift_b = float(np.abs(baillieul - THETA0).max())
    print(
        f"closed square cycle: Whitney drift {drift_w:.3e} rad, "
        f"Baillieul (κ = 0) drift {drift_b:.3e} rad"
    )
    assert drift_w > 1e-3
    assert drift_b < 1e-3


def test_closed_cycle_returns_baillieuls_joints_on_the_optimal_set() -> None:
    """With κ = 1 1/s the arm first settles onto G = 0 at the start pose; a closed square from
    there returns the joints to that configuration (< 1e-3 rad)."""
    options = bl.BaillieulOptions(gain=1.0)
    T0 = K1207.fk(THETA0)
    theta = THETA0.copy()
    for _ in range(1500):  # 15 s of holding the pose: G → 0
        x_dot = 5.0 * K1207.task.error(T0, K1207.fk(theta))
        theta = theta + 0.01 * bl.baillieul_rates(K1207, theta, x_dot, options=options).theta_dot
    objective = bl.JointRangeObjective.from_limits(K1207)
    assert abs(bl.baillieul_constraint(K1207, theta, objective).G[0]) < 1e-8
    end = square_cycle(
        lambda th, xd: bl.baillieul_rates(K1207, th, xd, options=options).theta_dot, theta
    )
    drift = float(np.abs(end - theta).max())
    print(f"closed square cycle from G = 0: Baillieul (κ = 1) drift {drift:.3e} rad")
    assert drift < 1e-3


# ---------------------------------------------------------------- the elbow angle ψ
@pytest.mark.parametrize("robot", SEVEN_JOINT, ids=lambda r: r.name)
def test_default_arm_points_are_distinct_and_psi_is_zero_at_the_reference(robot: sm.Chain) -> None:
    """For every 7-joint model the origins of joints 2, 4, 6 (S, E, W) are distinct points at
    random configurations, and ψ(θ_ref) = 0 for the reference built at θ_ref."""
    for seed in range(5):
        theta = configuration(robot, seed)
        ref = bl.ElbowReference.at(robot, theta)
        S, E, W = bl.arm_points(robot, theta, ref)
        assert min(np.linalg.norm(S - E), np.linalg.norm(E - W), np.linalg.norm(S - W)) > 0.05
        assert abs(bl.elbow_angle(robot, theta, ref)) < 1e-12


def test_psi_is_zero_at_the_papers_initial_configuration() -> None:
    """Table 7 starts at ψ = 0: the K-1207 reference built at θ0 gives ψ(θ0) = 0, and the
    reference plane is then the arm plane at θ0 (v ⟂ S–W, in the plane of S, E, W)."""
    ref = bl.ElbowReference.at(K1207, THETA0)
    S, E, W = bl.arm_points(K1207, THETA0, ref)
    assert bl.elbow_angle(K1207, THETA0, ref) == pytest.approx(0.0, abs=1e-12)
    assert abs(ref.direction @ (W - S)) < 1e-12
    assert abs(np.linalg.det(np.stack([E - S, W - S, ref.direction]))) < 1e-12


@pytest.mark.parametrize("robot", SEVEN_JOINT, ids=lambda r: r.name)
@fast
@given(seed=seeds)
@example(seed=623729)
def test_psi_gradient_matches_finite_differences(robot: sm.Chain, seed: int) -> None:
    """The analytic ∇ψ (Seraji's J_c, Eq. 11) equals central differences of ψ away from where ψ
    is undefined or wraps at ±π."""
    ref = bl.ElbowReference.at(robot, configuration(robot, seed + 1))
    theta = configuration(robot, seed)
    try:
        psi = bl.elbow_angle(robot, theta, ref)
        g = bl.elbow_angle_gradient(robot, theta, ref)
    except bl.SingularConfigurationError:
        assume(False)
    assume(abs(abs(psi) - np.pi) > 1e-3 and np.linalg.norm(g) < 1e3)

    # h = 1e-5: ψ carries ~1e-12 of rounding (atan2 of cross products of S, E, W), which a
    # 1e-6 step turns into ~5e-7 of difference noise (hypothesis found seed 403 on the Panda).
    # Richardson's (4 D(h/2) − D(h)) / 3 cancels the h² term of the truncation error: where ψ
    # curves hard (|∇ψ| = 22, K-1207 seed 623729) D(1e-5) alone is off by 9.4e-6, the
    # extrapolation by 4e-10.
    def psi_of(t: np.ndarray) -> np.ndarray:
        return np.array(bl.elbow_angle(robot, t, ref))

    coarse = central_difference(psi_of, theta, h=2e-5)
    fine = central_difference(psi_of, theta, h=1e-5)
    fd = (4.0 * fine - coarse) / 3.0
    np.testing.assert_allclose(g, fd, atol=1e-7 * max(1.0, float(np.linalg.norm(g))))


@fast
@given(seed=seeds, d6=st.floats(-3.0, 3.0), d7=st.floats(-3.0, 3.0))
def test_psi_is_invariant_under_motions_that_keep_s_e_w_fixed(
    seed: int, d6: float, d7: float
) -> None:
    """Joints 6 and 7 of the K-1207 do not move S, E, W (joint 6 turns about an axis through W),
    so changing them leaves ψ unchanged, and ∂ψ/∂θ₆ = ∂ψ/∂θ₇ = 0."""
    ref = bl.ElbowReference.at(K1207, THETA0)
    theta = configuration(K1207, seed)
    moved = theta + np.array([0, 0, 0, 0, 0, d6, d7])
    np.testing.assert_allclose(
        bl.arm_points(K1207, moved, ref), bl.arm_points(K1207, theta, ref), atol=1e-12
    )
    assert bl.elbow_angle(K1207, moved, ref) == pytest.approx(
        bl.elbow_angle(K1207, theta, ref), abs=1e-12
    )
    np.testing.assert_allclose(bl.elbow_angle_gradient(K1207, theta, ref)[5:], 0.0, atol=1e-12)


@fast
@given(seed=seeds, axis=st.integers(0, 2), angle=st.floats(-3.0, 3.0))
def test_psi_is_invariant_under_a_rigid_motion_of_base_and_reference(
    seed: int, axis: int, angle: float
) -> None:
    """ψ is geometric: mounting the arm on a rotated, shifted base and rotating the reference
    direction with it leaves ψ unchanged."""
    base = sm.lie.exp_se3(np.concatenate([angle * np.eye(3)[axis], [0.3, -0.2, 0.5]]))
    moved_arm = sm.models.rrc_k1207(base=base)
    ref = bl.ElbowReference.at(K1207, THETA0)
    moved_ref = bl.ElbowReference(base[:3, :3] @ ref.direction)
    theta = configuration(K1207, seed)
    try:
        psi = bl.elbow_angle(K1207, theta, ref)
    except bl.SingularConfigurationError:
        assume(False)
    assert bl.elbow_angle(moved_arm, theta, moved_ref) == pytest.approx(psi, abs=1e-9)


def test_self_motion_changes_psi_while_the_pose_stays_fixed() -> None:
    """Moving along the null vector (θ̇ = N, plus a J⁺ correction of the O(step²) pose drift)
    keeps the K-1207 hand pose fixed while ψ turns — ψ parameterises the self-motion here, and
    its rate is ∇ψ · N."""
    ref = bl.ElbowReference.at(K1207, THETA0)
    T0 = K1207.fk(THETA0)
    theta, ds = THETA0.copy(), 0.01
    predicted = 0.0
    for _ in range(50):
        N = bl.cofactor_null_vector(K1207.task_jacobian(theta))
        predicted += ds * float(bl.elbow_angle_gradient(K1207, theta, ref) @ N)
        theta = theta + ds * N
        theta = (
            theta + bl.whitney_rates(K1207, theta, K1207.task.error(T0, K1207.fk(theta))).theta_dot
        )
    np.testing.assert_allclose(K1207.fk(theta), T0, atol=1e-7)
    psi = bl.elbow_angle(K1207, theta, ref)
    assert abs(psi) > 0.2
    assert psi == pytest.approx(predicted, abs=5e-3)


def test_psi_is_undefined_when_shoulder_elbow_and_wrist_are_collinear() -> None:
    """At the iiwa's zero pose S, E, W lie on one vertical line: no arm plane, a clear error."""
    iiwa = sm.models.iiwa14()
    ref = bl.ElbowReference(np.array([1.0, 0.0, 0.0]))
    with pytest.raises(bl.SingularConfigurationError, match="shoulder–wrist line"):
        bl.elbow_angle(iiwa, np.zeros(7), ref)
    with pytest.raises(bl.SingularConfigurationError):
        bl.ElbowReference.at(iiwa, np.zeros(7))


def test_elbow_reference_checks_its_joints() -> None:
    """Joint numbers must be distinct, ≥ 1 and within the chain; the direction non-zero."""
    with pytest.raises(sm.InvalidInputError):
        bl.ElbowReference(np.zeros(3))
    with pytest.raises(sm.InvalidInputError):
        bl.ElbowReference(np.ones(3), shoulder_joint=2, elbow_joint=2)
    with pytest.raises(sm.InvalidInputError, match="exceed"):
        bl.elbow_angle(sm.models.prismatic_revolute(), np.zeros(2), bl.ElbowReference(np.ones(3)))


# ---------------------------------------------------------------- Seraji (Eqs. 10–12)
@fast
@given(seed=seeds)
def test_seraji_rates_track_the_task_and_the_elbow_angle(seed: int) -> None:
    """Away from singularities (cond J_e < 1e6) Seraji's θ̇ solves J_e θ̇ = [ẋ; ψ̇] (Eq. 12)."""
    ref = bl.ElbowReference.at(K1207, THETA0)
    theta = configuration(K1207, seed)
    rng = np.random.default_rng(seed)
    x_dot, psi_dot = rng.normal(size=6), float(rng.normal())
    try:
        sol = bl.seraji_rates(K1207, theta, x_dot, psi_dot, ref)
    except bl.SingularConfigurationError:
        assume(False)
    assume(sol.condition.condition_number < 1e6)
    scale = max(1.0, float(np.abs(sol.theta_dot).max()))
    np.testing.assert_allclose(K1207.task_jacobian(theta) @ sol.theta_dot, x_dot, atol=1e-9 * scale)
    assert bl.elbow_angle_gradient(K1207, theta, ref) @ sol.theta_dot == pytest.approx(
        psi_dot, abs=1e-9 * scale
    )
    assert sol.constraint[0] == bl.elbow_angle(K1207, theta, ref)


def test_seraji_integration_moves_psi_with_the_hand_fixed() -> None:
    """Integrating Seraji's law with ẋ = pose feedback and ż = ψ̇_ref + 5 (ψ_ref − ψ), ψ_ref
    ramping 0 → 0.5 rad in 1 s and then held for 0.5 s, turns ψ to 0.5 rad at a fixed hand
    pose (configuration control of the elbow)."""
    ref = bl.ElbowReference.at(K1207, THETA0)
    T0 = K1207.fk(THETA0)
    theta, dt = THETA0.copy(), 0.005
    for i in range(300):
        t = i * dt
        psi_ref, psi_ref_dot = (0.5 * t, 0.5) if t < 1.0 else (0.5, 0.0)
        x_dot = 5.0 * K1207.task.error(T0, K1207.fk(theta))
        z_dot = psi_ref_dot + 5.0 * (psi_ref - bl.elbow_angle(K1207, theta, ref))
        theta = theta + dt * bl.seraji_rates(K1207, theta, x_dot, z_dot, ref).theta_dot
    assert bl.elbow_angle(K1207, theta, ref) == pytest.approx(0.5, abs=1e-3)
    np.testing.assert_allclose(K1207.fk(theta), T0, atol=1e-5)


def algorithmic_singularity() -> tuple[np.ndarray, bl.ElbowReference]:
    """A K-1207 configuration where ∇ψ ∈ rowspace(J) with J of full rank: bisect θ₂ between
    −0.1 and −0.2 rad (the other joints at θ0), reference plane the arm plane at θ0."""
    ref = bl.ElbowReference.at(K1207, THETA0)
    a, b = THETA0.copy(), THETA0.copy()
    a[1], b[1] = -0.1, -0.2
    return bl.elbow_singularity_between(K1207, a, b, ref), ref


def test_seraji_extended_jacobian_is_singular_where_the_null_space_k_is_not() -> None:
    """At the constructed algorithmic singularity J is well conditioned (σ_min > 0.1) but
    Seraji's J_e = [J; ∇ψ] has condition number > 1e8 and det ≈ 0, while K = [J; Vᵀ] has
    σ_min(K) = min(σ_min(J), 1) and a small condition number (Sec. 2.1: K cannot be singular)."""
    theta, ref = algorithmic_singularity()
    c = bl.compare_extended_jacobians(K1207, theta, ref)
    print(
        f"theta2 = {theta[1]:.6f}: sigma_min(J) = {c.jacobian.smallest_singular_value:.3f}, "
        f"cond(J_e) = {c.seraji.condition_number:.3g}, det(J_e) = {c.seraji.determinant:.3g}, "
        f"cond(K) = {c.null_space.condition_number:.3g}"
    )
    assert c.jacobian.smallest_singular_value > 0.1
    assert np.linalg.norm(bl.elbow_angle_gradient(K1207, theta, ref)) > 0.1
    assert c.seraji.condition_number > 1e8
    assert abs(c.seraji.determinant) < 1e-8
    assert c.null_space.smallest_singular_value == pytest.approx(
        min(c.jacobian.smallest_singular_value, 1.0)
    )
    assert c.null_space.condition_number < 100.0


def test_null_space_k_stays_well_conditioned_at_a_kinematic_singularity() -> None:
    """At the stretched K-1207 (rank J = 4) J_e is exactly singular, while K = [Σ_r V_rᵀ; V_nullᵀ]
    (redundant rows of J removed, Eq. 17) keeps singular values {σ_1..σ_4 of J} ∪ {1, 1, 1}."""
    ref = bl.ElbowReference.at(K1207, THETA0)
    c = bl.compare_extended_jacobians(K1207, np.zeros(7), ref)
    assert c.seraji.condition_number > 1e12
    s = c.jacobian.singular_values
    np.testing.assert_allclose(
        np.sort(c.null_space.singular_values), np.sort(np.r_[s[:4], 1.0, 1.0, 1.0]), atol=1e-12
    )


def test_damped_least_squares_stays_bounded_where_seraji_blows_up() -> None:
    """Approaching the algorithmic singularity (θ₂ offset 1e-3 → 1e-7 rad), ‖J_e⁻¹ [ẋ; ψ̇]‖ grows
    like 1/offset past 1e4 rad/s, while the DLS rates stay below ‖[ẋ; ψ̇]‖ / (2λ) and barely move."""
    theta_s, ref = algorithmic_singularity()
    x_dot, psi_dot = np.array([0.1, 0.0, 0.0, 0.0, 0.05, 0.0]), 0.1
    options = bl.DampedLeastSquaresOptions(damping=0.05)
    bound = np.linalg.norm(np.r_[x_dot, psi_dot]) / (2 * options.damping)
    plain, damped = [], []
    for offset in (1e-3, 1e-5, 1e-7):
        theta = theta_s + offset * np.eye(7)[1]
        plain.append(np.linalg.norm(bl.seraji_rates(K1207, theta, x_dot, psi_dot, ref).theta_dot))
        damped.append(
            np.linalg.norm(
                bl.seraji_dls_rates(K1207, theta, x_dot, psi_dot, ref, options).theta_dot
            )
        )
    assert plain[-1] > 1e4 and plain[-1] > 100 * plain[0]
    assert max(damped) <= bound
    assert max(damped) - min(damped) < 0.01


def test_damped_least_squares_approaches_the_exact_solution_as_damping_vanishes() -> None:
    """Away from singularities the DLS θ̇ tends to J_e⁻¹ [ẋ; ż] as λ → 0 (error O(λ²)),
    with any positive weights."""
    ref = bl.ElbowReference.at(K1207, THETA0)
    theta = THETA0 + 0.1
    x_dot, psi_dot = np.array([0.1, -0.2, 0.05, 0.1, 0.0, -0.1]), 0.3
    exact = bl.seraji_rates(K1207, theta, x_dot, psi_dot, ref).theta_dot
    options = bl.DampedLeastSquaresOptions(
        damping=1e-4, task_weights=(1, 1, 1, 2, 2, 2), constraint_weight=0.5
    )
    damped = bl.seraji_dls_rates(K1207, theta, x_dot, psi_dot, ref, options).theta_dot
    np.testing.assert_allclose(damped, exact, atol=1e-5)


def test_options_are_validated() -> None:
    """Every options field is checked: negative gains, zero damping, wrong weight counts."""
    with pytest.raises(sm.OptionsError):
        bl.BaillieulOptions(gain=-1.0)
    with pytest.raises(sm.OptionsError):
        bl.WhitneyOptions(rank_tolerance=1.5)
    with pytest.raises(sm.OptionsError):
        bl.DampedLeastSquaresOptions(damping=0.0)
    with pytest.raises(sm.OptionsError):
        bl.DampedLeastSquaresOptions(task_weights=(1.0, -1.0))
    with pytest.raises(sm.OptionsError, match="6 weights"):
        ref = bl.ElbowReference.at(K1207, THETA0)
        bl.seraji_dls_rates(
            K1207, THETA0, np.zeros(6), 0.0, ref, bl.DampedLeastSquaresOptions(task_weights=(1.0,))
        )
