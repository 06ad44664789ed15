"""Serial chains: FK, partial products and the spatial Jacobian (Sec. 2.3, Eqs. 46–58)."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from functools import reduce
from pathlib import Path

import numpy as np
import pytest

import selfmotion as sm
from selfmotion import lie
from selfmotion.kinematics import rot_x, rot_z, translation

MODEL_NAMES = sorted(sm.models.__all__)
CONFIGS = 200
# Central-difference step: truncation O(δ²) ~ 1e-10, round-off ~ eps/δ ~ 1e-11.
DELTA = 1e-5
_INCH = 0.0254


def model(name: str) -> sm.Chain:
    chain: sm.Chain = getattr(sm.models, name)()
    return chain


def configurations(chain: sm.Chain, count: int = CONFIGS, seed: int = 0) -> np.ndarray:
    return chain.random_configurations(count, np.random.default_rng(seed))


def finite_difference_twists(chain: sm.Chain, thetas: np.ndarray) -> np.ndarray:
    """(N, 6, n): column i = vee(log(T(θ + δe_i) T(θ − δe_i)⁻¹)) / 2δ, Eq. 48 centrally."""
    E = DELTA * np.eye(chain.n)
    plus, minus = thetas[:, None, :] + E, thetas[:, None, :] - E
    N, n = thetas.shape
    Tp = chain.fk(plus.reshape(-1, n)).reshape(N, n, 4, 4)
    Tm_inv = lie.inverse_pose(chain.fk(minus.reshape(-1, n))).reshape(N, n, 4, 4)
    J = np.empty((N, 6, n))
    for k in range(N):
        for i in range(n):
            J[k, :, i] = lie.log_se3(Tp[k, i] @ Tm_inv[k, i]) / (2 * DELTA)
    return J


def test_the_models_module_lists_every_built_in_robot() -> None:
    """sm.models.__all__ names the eight built-in models, and each builds a Chain."""
    assert set(MODEL_NAMES) == {
        "rrc_k1207",
        "rrc_k1607",
        "panda",
        "iiwa14",
        "gen3",
        "ur5",
        "planar3r",
        "prismatic_revolute",
    }
    for name in MODEL_NAMES:
        assert isinstance(model(name), sm.Chain)


# ---------------------------------------------------------------- J against finite differences
@pytest.mark.parametrize("name", MODEL_NAMES)
def test_spatial_jacobian_equals_finite_difference_twists(name: str) -> None:
    """J(θ) = vee(log(T(θ+δe_i) T(θ−δe_i)⁻¹))/2δ to 1e-6 on 200 configurations inside the limits."""
    chain = model(name)
    thetas = configurations(chain)
    np.testing.assert_allclose(
        chain.jacobian(thetas), finite_difference_twists(chain, thetas), atol=1e-6, rtol=0
    )


def _with_point_task(chain: sm.Chain) -> sm.Chain:
    if chain.task.kind != "spatial":
        return chain
    return dataclasses.replace(chain, task=sm.TaskSpace("point", (0, 1, 2)))


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _central_task_differences(chain: sm.Chain, theta: np.ndarray) -> np.ndarray:
    """(m, n): column i = (x(θ + δe_i) − x(θ − δe_i)) / 2δ, angles wrapped for the planar task."""
    E = DELTA * np.eye(chain.n)
    dx = np.array(
        [chain.task_coordinates(theta + e) - chain.task_coordinates(theta - e) for e in E]
    ).T
    if chain.task.kind == "planar":
        dx[0] = _wrap(dx[0])
    return dx / (2 * DELTA)


@pytest.mark.parametrize("name", [n for n in MODEL_NAMES if model(n).task.kind != "planar"])
def test_point_task_jacobian_equals_finite_differences_of_the_tip_point(name: str) -> None:
    """The point-task Jacobian ḋ = (J_v − hat(d) J_w) θ̇ equals central differences of d to 1e-6.

    Spatial models are checked with a point task on the whole tip position d, since the
    spatial x = [h; d] is not the integral of Q (Sec. 2.2, after Eq. 45).
    """
    chain = _with_point_task(model(name))
    thetas = configurations(chain, seed=1)
    Jt = chain.task_jacobian(thetas)
    assert Jt.shape == (CONFIGS, chain.m, chain.n)
    for k, theta in enumerate(thetas):
        np.testing.assert_allclose(
            Jt[k], _central_task_differences(chain, theta), atol=1e-6, rtol=0
        )


def test_planar_task_jacobian_maps_to_finite_differences_of_phi_and_the_tip() -> None:
    """planar3r: the task Jacobian holds the twist rows (w_z, v_x, v_y), v at the base origin, so

    d(φ, d_x, d_y)/dθ = [[1, 0, 0], [−d_y, 1, 0], [d_x, 0, 1]] J_task  (ḋ = v + w × d),

    checked against central differences to 1e-6 on 200 configurations; the φ row is J_task's first.
    """
    chain = sm.models.planar3r()
    thetas = configurations(chain, seed=1)
    Jt = chain.task_jacobian(thetas)
    T = chain.fk(thetas)
    for k, theta in enumerate(thetas):
        dx, dy = T[k, 0, 3], T[k, 1, 3]
        K = np.array([[1.0, 0.0, 0.0], [-dy, 1.0, 0.0], [dx, 0.0, 1.0]])
        np.testing.assert_allclose(
            K @ Jt[k], _central_task_differences(chain, theta), atol=1e-6, rtol=0
        )


@pytest.mark.parametrize("name", [n for n in MODEL_NAMES if model(n).task.kind == "spatial"])
def test_spatial_task_jacobian_is_the_spatial_jacobian(name: str) -> None:
    """For the paper's spatial task ẋ = Q (Eq. 45), so the task Jacobian is J itself (Eq. 53)."""
    chain = model(name)
    thetas = configurations(chain, count=20)
    np.testing.assert_array_equal(chain.task_jacobian(thetas), chain.jacobian(thetas))


def test_jacobian_does_not_depend_on_the_tool() -> None:
    """v_i is the velocity of the point at the base origin, so the tool does not enter J."""
    chain = sm.models.panda()
    other = dataclasses.replace(chain, tool=translation([0.3, -0.2, 0.5]) @ rot_x(0.7))
    thetas = configurations(chain, count=20)
    np.testing.assert_array_equal(chain.jacobian(thetas), other.jacobian(thetas))


# ---------------------------------------------------------------- batches, Eq. 58, Eq. 54
@pytest.mark.parametrize("name", MODEL_NAMES)
def test_batched_fk_and_jacobian_equal_single_configuration_results(name: str) -> None:
    """fk/jacobian/fk_and_jacobian on (N, n) give (N, 4, 4)/(N, 6, n), each equal to the
    single-configuration result to 1e-12."""
    chain = model(name)
    thetas = configurations(chain, count=25, seed=2)
    T, J = chain.fk_and_jacobian(thetas)
    assert T.shape == (25, 4, 4) and J.shape == (25, 6, chain.n)
    np.testing.assert_allclose(chain.fk(thetas), T, atol=1e-12, rtol=0)
    np.testing.assert_allclose(chain.jacobian(thetas), J, atol=1e-12, rtol=0)
    for k, theta in enumerate(thetas):
        Tk, Jk = chain.fk_and_jacobian(theta)
        assert Tk.shape == (4, 4) and Jk.shape == (6, chain.n)
        np.testing.assert_allclose(chain.fk(theta), T[k], atol=1e-12, rtol=0)
        np.testing.assert_allclose(chain.jacobian(theta), J[k], atol=1e-12, rtol=0)
        np.testing.assert_allclose(Tk, T[k], atol=1e-12, rtol=0)
        np.testing.assert_allclose(Jk, J[k], atol=1e-12, rtol=0)


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_partial_tangents_are_the_jacobian_columns(name: str) -> None:
    """S_i = U_{i−1} (dA_i/dθ_i) U_i⁻¹ (Eq. 58, literally) is in se(3) and vee(S_i) = Q_i."""
    chain = model(name)
    for theta in configurations(chain, seed=3):
        S = chain.partial_tangents(theta)
        assert S.shape == (chain.n, 4, 4)
        np.testing.assert_allclose(S[:, 3, :], 0.0, atol=1e-12)
        np.testing.assert_allclose(S[:, :3, :3], -np.swapaxes(S[:, :3, :3], 1, 2), atol=1e-12)
        np.testing.assert_allclose(lie.vee_se3(S).T, chain.jacobian(theta), atol=1e-12, rtol=0)


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_product_of_a_matrices_and_tool_is_the_fk(name: str) -> None:
    """T = A_1 ⋯ A_n T_tool (Eq. 54); the partial products are U_i = U_{i−1} A_i (Eqs. 56–57)."""
    chain = model(name)
    for theta in configurations(chain, count=50, seed=4):
        A = chain.a_matrices(theta)
        U = chain.partial_products(theta)
        np.testing.assert_allclose(
            reduce(np.matmul, A) @ chain.tool, chain.fk(theta), atol=1e-12, rtol=0
        )
        np.testing.assert_allclose(U[0], A[0], atol=1e-15)
        for i in range(1, chain.n):
            np.testing.assert_allclose(U[i], U[i - 1] @ A[i], atol=1e-12, rtol=0)


# ---------------------------------------------------------------- DH conventions
def _anthropomorphic(d1: float, a2: float, a3: float) -> tuple[sm.Chain, sm.Chain]:
    """An elbow (anthropomorphic) 3R arm as a standard and as a modified DH table."""
    point = sm.TaskSpace("point", (0, 1, 2))
    h = np.pi / 2
    std = sm.Chain.from_dh([(0, h, d1, 0), (a2, 0, 0, 0), (a3, 0, 0, 0)], "standard", task=point)
    mod = sm.Chain.from_dh(
        [(0, 0, d1, 0), (0, h, 0, 0), (a2, 0, 0, 0)],
        "modified",
        tool=translation([a3, 0, 0]),
        task=point,
    )
    return std, mod


def test_standard_and_modified_dh_give_the_closed_form_elbow_arm() -> None:
    """Both DH conventions of the elbow arm give the closed form

    p = [c₁ r, s₁ r, d₁ + a₂ s₂ + a₃ s₂₃], r = a₂ c₂ + a₃ c₂₃, R = Rz(θ₁) Rx(π/2) Rz(θ₂ + θ₃).
    """
    d1, a2, a3 = 0.4, 0.5, 0.35
    std, mod = _anthropomorphic(d1, a2, a3)
    for t1, t2, t3 in np.random.default_rng(5).uniform(-np.pi, np.pi, (100, 3)):
        r = a2 * np.cos(t2) + a3 * np.cos(t2 + t3)
        T = rot_z(t1) @ rot_x(np.pi / 2) @ rot_z(t2 + t3)
        T[:3, 3] = [np.cos(t1) * r, np.sin(t1) * r, d1 + a2 * np.sin(t2) + a3 * np.sin(t2 + t3)]
        np.testing.assert_allclose(std.fk([t1, t2, t3]), T, atol=1e-12, rtol=0)
        np.testing.assert_allclose(mod.fk([t1, t2, t3]), T, atol=1e-12, rtol=0)


def test_the_dh_convention_changes_the_chain() -> None:
    """The same rows read as standard and as modified DH give different poses (the flag matters)."""
    rows = [(0.1, np.pi / 2, 0.3, 0.0), (0.4, 0.0, 0.0, 0.2), (0.2, -np.pi / 2, 0.1, 0.0)]
    theta = np.array([0.3, -0.5, 0.8])
    point = sm.TaskSpace("point", (0, 1, 2))
    std = sm.Chain.from_dh(rows, "standard", task=point)
    mod = sm.Chain.from_dh(rows, "modified", task=point)
    assert np.abs(std.fk(theta) - mod.fk(theta)).max() > 0.05


@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_prismatic_dh_row_slides_along_z_and_keeps_its_constant_theta(convention: str) -> None:
    """A prismatic row (a, α, d, θ_c) is Rz(θ_c) Tz(d + q) Tx(a) Rx(α) (standard) or
    Rx(α) Tx(a) Rz(θ_c) Tz(d + q) (modified): q adds to d and θ_c is a fixed rotation."""
    a, alpha, d, theta_c = 0.1, 0.4, 0.3, np.pi / 2
    chain = sm.Chain.from_dh(
        [(0.2, 0.0, 0.0, 0.1), (a, alpha, d, theta_c)],
        convention,  # type: ignore[arg-type]
        joint_kinds=["revolute", "prismatic"],
        task=sm.TaskSpace("point", (0, 1)),
    )
    for t1, q in np.random.default_rng(6).uniform(-1, 1, (20, 2)):
        if convention == "standard":
            A1 = rot_z(t1 + 0.1) @ translation([0.2, 0, 0])
            A2 = rot_z(theta_c) @ translation([0, 0, d + q]) @ translation([a, 0, 0]) @ rot_x(alpha)
        else:
            A1 = translation([0.2, 0, 0]) @ rot_z(t1 + 0.1)
            A2 = rot_x(alpha) @ translation([a, 0, 0]) @ rot_z(theta_c) @ translation([0, 0, d + q])
        np.testing.assert_allclose(chain.fk([t1, q]), A1 @ A2, atol=1e-12, rtol=0)


# ---------------------------------------------------------------- K-1207: independent forms
def _k1207_standard_dh() -> sm.Chain:
    """A standard DH table for the K-1207, derived by hand from its POE data (rrc-k1207.md).

    z_{i−1} is joint i's axis (roll axes along the base x line, pitch axes along z, offset in y);
    x_i runs along the common normals (±y at the zero pose), so a_i are the y offsets (4, 4,
    3.375, 3.375, 3.325, 3.325 in), d_i the x distances (20, 0, 21.5, 0, 21.5, 0 in), α_i = ±π/2,
    and θ offsets of π where x_i flips between −y and +y.  Frame 0 is the base rotated to
    [x₀ y₀ z₀] = [−e_y, −e_z, e_x]; the tool undoes that rotation and adds 7 in along z₇ = e_x.
    """
    h, pi = np.pi / 2, np.pi
    rows_in = [
        (4.0, h, 20.0, 0.0),
        (4.0, h, 0.0, pi),
        (3.375, -h, 21.5, 0.0),
        (3.375, -h, 0.0, pi),
        (3.325, -h, 21.5, pi),
        (3.325, -h, 0.0, pi),
        (0.0, 0.0, 0.0, 0.0),
    ]
    R0 = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    base, tool = np.eye(4), np.eye(4)
    base[:3, :3] = R0
    tool[:3, :3] = R0.T
    tool[2, 3] = 7 * _INCH
    rows = [(a * _INCH, alpha, d * _INCH, o) for a, alpha, d, o in rows_in]
    return sm.Chain.from_dh(rows, "standard", base=base, tool=tool)


def test_k1207_poe_model_equals_a_derived_standard_dh_table() -> None:
    """The built-in K-1207 (POE) equals the hand-derived standard DH table: FK and J to 1e-12."""
    robot, dh = sm.models.rrc_k1207(), _k1207_standard_dh()
    thetas = configurations(robot, seed=7)
    np.testing.assert_allclose(dh.fk(thetas), robot.fk(thetas), atol=1e-12, rtol=0)
    np.testing.assert_allclose(dh.jacobian(thetas), robot.jacobian(thetas), atol=1e-12, rtol=0)


def _k1207_screws() -> tuple[np.ndarray, np.ndarray]:
    """Space-frame screw axes S_i = [h_i; −h_i × q_i] (q_i on axis i) and home pose M."""
    ex, ey, ez = np.eye(3)
    axes = [ex, ez, ex, ez, ex, ez, ex]
    steps_in = [
        0 * ex,
        20 * ex - 4 * ey,
        4 * ey,
        21.5 * ex + 3.375 * ey,
        -3.375 * ey,
        21.5 * ex + 3.325 * ey,
        -3.325 * ey,
    ]
    points = np.cumsum(steps_in, axis=0) * _INCH
    S = np.array([np.concatenate([h, -np.cross(h, q)]) for h, q in zip(axes, points, strict=True)])
    M = translation(points[-1] + 7 * _INCH * ex)
    return S, M


def test_k1207_equals_the_product_of_exponentials_formula() -> None:
    """T = exp(S₁θ₁) ⋯ exp(S₇θ₇) M, and J_i = Ad(exp(S₁θ₁) ⋯ exp(S_{i−1}θ_{i−1})) S_i."""
    robot = sm.models.rrc_k1207()
    S, M = _k1207_screws()
    for theta in configurations(robot, count=50, seed=8):
        E = [lie.exp_se3(s * t) for s, t in zip(S, theta, strict=True)]
        np.testing.assert_allclose(robot.fk(theta), reduce(np.matmul, E) @ M, atol=1e-12, rtol=0)
        J = robot.jacobian(theta)
        prefix = np.eye(4)
        for i in range(robot.n):
            np.testing.assert_allclose(J[:, i], lie.adjoint(prefix) @ S[i], atol=1e-12, rtol=0)
            prefix = prefix @ E[i]


# ---------------------------------------------------------------- inputs and building errors
@pytest.mark.parametrize(
    ("theta", "words"),
    [
        (np.zeros(6), "expected shape (7,) or (N, 7)"),
        (np.zeros((3, 8)), "expected shape (7,) or (N, 7)"),
        (np.zeros((2, 3, 7)), "expected shape (7,) or (N, 7)"),
        (np.array([0, 0, np.nan, 0, 0, 0, 0]), "NaN"),
        (np.full((2, 7), np.inf), "infinite"),
    ],
)
def test_bad_joint_vectors_raise_invalid_input_naming_the_problem(
    theta: np.ndarray, words: str
) -> None:
    """fk, jacobian, fk_and_jacobian reject bad shapes and non-finite joints: InvalidInputError."""
    robot = sm.models.rrc_k1207()
    for call in (robot.fk, robot.jacobian, robot.fk_and_jacobian, robot.task_jacobian):
        with pytest.raises(sm.InvalidInputError, match="theta") as info:
            call(theta)
        assert words in str(info.value)


@pytest.mark.parametrize(
    ("build", "words"),
    [
        (
            lambda: sm.Chain.from_dh([(0, 0, 0)], task=sm.TaskSpace("point", (0,))),
            "expected shape (n, 4)",
        ),
        (lambda: sm.Chain.from_dh([(0, np.nan, 0, 0)], task=sm.TaskSpace("point", (0,))), "NaN"),
        (lambda: sm.Chain.from_dh([(0, 0, 0, 0)] * 6, "craig"), "convention"),  # type: ignore[arg-type]
        (
            lambda: sm.Chain.from_dh([(0, 0, 0, 0)] * 6, position_limits=[[0, 1]] * 5),
            "position_limits",
        ),
        (
            lambda: sm.Chain.from_dh([(0, 0, 0, 0)] * 6, position_limits=[[1, 0]] * 6),
            "lower < upper",
        ),
        (lambda: sm.Chain.from_dh([(0, 0, 0, 0)] * 6, speed_limits=[0.0] * 6), "speed limit"),
        (lambda: sm.Chain.from_dh([(0, 0, 0, 0)] * 3), "exceeds the joint count"),
        (lambda: sm.Chain.from_poe([[0, 0, 0]] * 6, [[0, 0, 0]] * 6), "axis"),
        (lambda: sm.Chain.from_poe([[0, 0, 1]] * 6, [[0, 0, 0]] * 5), "offsets"),
    ],
)
def test_malformed_chain_descriptions_raise_model_error(build, words: str) -> None:  # type: ignore[no-untyped-def]
    """Bad DH/POE data (shape, NaN, convention, limits, zero axes, m > n) raise ModelError."""
    with pytest.raises(sm.ModelError) as info:
        build()
    assert words in str(info.value)


_SEVEN = [0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7]


@pytest.mark.parametrize(
    ("theta", "words"),
    [
        (np.array([str(v) for v in _SEVEN]), "expected real numbers"),
        ([str(v) for v in _SEVEN], "expected real numbers"),
        (np.ones(7, dtype=bool), "booleans"),
        ([True, False, True, False, True, False, True], "booleans"),
        ([True, *_SEVEN[1:]], "booleans"),  # NumPy would make this a float array
        ([[0.0] * 6 + [False]] * 2, "booleans"),
        (np.array(_SEVEN) + 1e-3j, "complex"),
        ([complex(v) for v in _SEVEN], "complex"),
        (np.array(["2024-01-01"] * 7, dtype="datetime64[D]"), "datetime64"),
        (np.array(_SEVEN, dtype=object), "object"),
        ([[0.0] * 7, [0.0] * 6], "expected real numbers"),  # ragged
        (None, "object"),
        (np.array([*_SEVEN[:6], 1e300]), "beyond ±1e+06"),
        (np.array([*_SEVEN[:6], -1.5e6]), "beyond ±1e+06"),
    ],
)
def test_joint_vectors_that_are_not_real_bounded_numbers_are_refused(
    theta: object, words: str
) -> None:
    """Strings, booleans (also one bool among floats), complex numbers, dates, objects and
    |θ_i| > MAX_JOINT_VALUE: every single-configuration and batched entry, and Controller.start,
    raise InvalidInputError naming the field (NumPy would have converted most of them)."""
    robot = sm.models.panda()
    calls = (robot.fk, robot.jacobian, robot.fk_and_jacobian, robot.task_jacobian)
    for call in calls:
        with pytest.raises(sm.InvalidInputError, match="theta") as info:
            call(theta)
        assert words in str(info.value)
    with pytest.raises(sm.InvalidInputError, match="theta"):
        sm.Controller(robot).start(theta)


def test_joint_values_up_to_the_bound_and_integers_are_accepted() -> None:
    """|θ_i| = MAX_JOINT_VALUE exactly, integer arrays, float32 and lists of ints give the FK of
    the same values as float64."""
    robot = sm.models.panda()
    edge = np.array([*_SEVEN[:6], sm.kinematics.MAX_JOINT_VALUE])
    np.testing.assert_array_equal(robot.fk(edge), robot.fk(edge.tolist()))
    ints = np.arange(-3, 4)
    expected = robot.fk(ints.astype(np.float64))
    for value in (ints, ints.tolist(), ints.astype(np.int32)):
        np.testing.assert_array_equal(robot.fk(value), expected)
    np.testing.assert_array_equal(
        robot.fk(np.array(_SEVEN, dtype=np.float32)),
        robot.fk(np.array(_SEVEN, dtype=np.float32).astype(np.float64)),
    )


def test_an_axis_whose_length_overflows_is_normalised_and_zero_axes_are_refused() -> None:
    """Joint axis (1e308, 1e308, 0): |a| = inf in floating point, yet the stored axis is
    (1, 1, 0)/√2; (0, 0, 0) and (1e-13, 0, 0) (shorter than MIN_AXIS_NORM) raise ModelError."""
    joint = sm.Joint("j", "revolute", np.array([1e308, 1e308, 0.0]))
    np.testing.assert_allclose(joint.axis, [2**-0.5, 2**-0.5, 0.0], rtol=1e-15)
    for axis in ([0.0, 0.0, 0.0], [1e-13, 0.0, 0.0], [np.inf, 0.0, 0.0]):
        with pytest.raises(sm.ModelError, match="axis"):
            sm.Joint("j", "revolute", np.array(axis))


def test_more_joints_than_the_limit_are_refused_before_they_are_built() -> None:
    """A DH table of MAX_JOINTS + 1 rows: ModelError stating the limit."""
    rows = [(0.1, 0.0, 0.0, 0.0)] * (sm.kinematics.MAX_JOINTS + 1)
    with pytest.raises(sm.ModelError, match="at most 1000"):
        sm.Chain.from_dh(rows)


def test_builder_options_are_keyword_only_and_misspellings_are_refused() -> None:
    """from_dh/from_poe take their options by keyword (one ChainOptions definition); an unknown
    key raises ModelError listing the valid ones."""
    import inspect

    params = inspect.signature(sm.Chain.from_dh).parameters
    assert list(params) == ["rows", "convention", "options"]
    assert params["options"].kind is inspect.Parameter.VAR_KEYWORD
    assert set(sm.kinematics.ChainOptions.__optional_keys__) == {
        "joint_kinds", "base", "tool", "position_limits", "speed_limits",
        "acceleration_limits", "task", "name",
        "joint_names",
    }  # fmt: skip
    with pytest.raises(sm.ModelError, match=r"unknown option.*'speed_limit'.*speed_limits"):
        sm.Chain.from_poe([[0, 0, 1]] * 6, [[0, 0, 0]] * 6, speed_limit=[1.0] * 6)  # type: ignore[call-arg]


# ---------------------------------------------------------------- the compiled single-config path
def _numba_or_skip() -> None:
    pytest.importorskip("numba")


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_compiled_single_configuration_fk_and_jacobian_equal_the_numpy_reference(
    name: str,
) -> None:
    """For every built-in model: fk, jacobian, fk_and_jacobian and task_jacobian of one
    configuration on the compiled kernel equal backend="numpy" to 1e-12."""
    _numba_or_skip()
    chain = model(name)
    for theta in configurations(chain, 100, seed=3):
        T, J = chain.fk_and_jacobian(theta, "compiled")
        T0, J0 = chain.fk_and_jacobian(theta, "numpy")
        np.testing.assert_allclose(T, T0, atol=1e-12, rtol=0)
        np.testing.assert_allclose(J, J0, atol=1e-12, rtol=0)
        np.testing.assert_array_equal(chain.fk(theta, "compiled"), T)
        np.testing.assert_array_equal(chain.jacobian(theta, "compiled"), J)
        np.testing.assert_allclose(
            chain.task_jacobian(theta, "compiled"),
            chain.task_jacobian(theta, "numpy"),
            atol=1e-12,
            rtol=0,
        )


def test_auto_runs_the_compiled_kernel_on_one_configuration_and_numpy_on_batches() -> None:
    """backend="auto": one configuration gives the compiled result bit for bit; a batch the
    NumPy result bit for bit (also for a strided view and a list)."""
    _numba_or_skip()
    chain = sm.models.iiwa14()
    thetas = configurations(chain, 20, seed=5)
    for theta in thetas:
        np.testing.assert_array_equal(chain.fk(theta), chain.fk(theta, "compiled"))
        np.testing.assert_array_equal(chain.fk(theta.tolist()), chain.fk(theta, "compiled"))
    wide = np.repeat(thetas[0], 2)[::2]
    np.testing.assert_array_equal(chain.jacobian(wide), chain.jacobian(thetas[0], "compiled"))
    np.testing.assert_array_equal(chain.fk(thetas), chain.fk(thetas, "numpy"))
    with pytest.raises(sm.InvalidInputError, match="one configuration"):
        chain.fk(thetas, "compiled")
    with pytest.raises(sm.InvalidInputError, match="backend"):
        chain.fk(thetas[0], "fortran")  # type: ignore[arg-type]


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_the_batched_kernel_equals_the_numpy_reference(name: str) -> None:
    """For every built-in model: the batched kernel's T, J (Chain._fk_and_jacobian, the
    planner's path) and partial products U (Chain._frames) of 300 configurations equal the
    NumPy reference to 1e-12; a batch with a NaN row, and the switch off, run NumPy."""
    _numba_or_skip()
    from selfmotion.kinematics import _compiled

    chain = model(name)
    theta = configurations(chain, 300, seed=11)
    assert _compiled.batch_kernel() is not None
    T, J = chain._fk_and_jacobian(theta)
    T0, J0 = chain._numpy_fk_and_jacobian(theta)
    U, U0 = chain._frames(theta), chain._partial_products(theta)
    err = max(float(np.max(np.abs(a - b))) for a, b in ((T, T0), (J, J0), (U, U0)))
    print(f"{name}: batched kernel vs NumPy, max |difference| {err:.1e}")
    assert err <= 1e-12
    bad = theta.copy()
    bad[5, 0] = np.nan
    Tn, _ = chain._fk_and_jacobian(bad)
    assert np.isnan(Tn[5]).any()
    assert np.array_equal(Tn[:5], chain._numpy_fk_and_jacobian(bad)[0][:5])
    _compiled.set_enabled(False)
    try:
        assert np.array_equal(chain._fk_and_jacobian(theta)[1], J0)
    finally:
        _compiled.set_enabled(True)


@pytest.mark.parametrize(
    ("bad", "words"), [(np.nan, "NaN"), (np.inf, "infinite"), (1e300, r"beyond ±1e\+06")]
)
def test_the_compiled_kernel_refuses_what_check_joints_refuses(bad: float, words: str) -> None:
    """A NaN, inf or 1e300 joint reaching the kernel raises InvalidInputError (the kernel checks
    |θ_i| ≤ MAX_JOINT_VALUE, then check_joints names the problem)."""
    _numba_or_skip()
    theta = np.array([0.1, 0.2, bad, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(sm.InvalidInputError, match=words):
        sm.models.panda().fk_and_jacobian(theta, "compiled")


def _python(code: str, **env: str) -> subprocess.CompletedProcess[str]:
    src = str(Path(sm.__file__).parents[1])
    full = dict(os.environ, PYTHONPATH=src, **env)
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=full, check=True
    )


def test_switching_the_compiled_path_off_keeps_numba_unimported() -> None:
    """SELFMOTION_COMPILED_KINEMATICS=0: fk runs on NumPy and numba is never imported; a
    process without numba computes fk on NumPy and backend="compiled" names the extra."""
    code = (
        "import sys, numpy as np, selfmotion as sm\n"
        "r = sm.models.panda(); T = r.fk(np.zeros(7))\n"
        "assert 'numba' not in sys.modules, 'numba imported'\n"
        "assert np.array_equal(T, r.fk(np.zeros(7), 'numpy'))\n"
        "print(sm.kinematics.compiled_status().state)\n"
    )
    assert _python(code, SELFMOTION_COMPILED_KINEMATICS="0").stdout.strip() == "unloaded"
    without = (
        "import sys; sys.modules['numba'] = None\n"
        "import numpy as np, selfmotion as sm\n"
        "r = sm.models.panda(); r.fk(np.zeros(7))\n"
        "try:\n"
        "    r.fk(np.zeros(7), 'compiled')\n"
        "except sm.FastPathUnavailableError as e:\n"
        "    assert 'selfmotion[fast]' in str(e)\n"
        "    print(sm.kinematics.compiled_status().state)\n"
    )
    assert _python(without).stdout.strip() == "unavailable"


@pytest.mark.slow
def test_a_cold_cache_compile_is_announced_and_a_cached_load_is_quiet(tmp_path: Path) -> None:
    """The first fk on an empty numba cache warns with a CompilingWarning before compiling; the
    next process loads the kernel from the cache without a warning."""
    _numba_or_skip()
    code = (
        "import warnings, numpy as np, selfmotion as sm\n"
        "with warnings.catch_warnings(record=True) as caught:\n"
        "    warnings.simplefilter('always')\n"
        "    sm.models.panda().fk(np.zeros(7))\n"
        "kinds = [w.category.__name__ for w in caught]\n"
        "print(kinds.count('CompilingWarning'), sm.kinematics.compiled_status().compiled)\n"
    )
    cache = str(tmp_path / "numba")
    assert _python(code, NUMBA_CACHE_DIR=cache).stdout.split() == ["1", "True"]
    assert _python(code, NUMBA_CACHE_DIR=cache).stdout.split() == ["0", "False"]


def test_compiled_fk_takes_read_only_and_strided_joint_arrays() -> None:
    """A read-only joint vector (a JointCommand's values, an ArmGoal's arrays) or a strided
    view gives the NumPy result on the compiled backend (the kernel needs writable C arrays,
    so the chain copies such input)."""
    pytest.importorskip("numba")
    robot = sm.models.panda()
    theta = np.array([0.1, -0.3, 0.2, -1.8, 0.1, 1.6, 0.3])
    frozen = theta.copy()
    frozen.flags.writeable = False
    strided = np.repeat(theta, 2)[::2]
    for th in (frozen, strided, sm.JointCommand("position", theta).values):
        T, J = robot.fk_and_jacobian(th, backend="compiled")
        T0, J0 = robot.fk_and_jacobian(theta, backend="numpy")
        assert np.max(np.abs(T - T0)) < 1e-12 and np.max(np.abs(J - J0)) < 1e-12
