"""The SVD null space of J in selfmotion.nullspace (paper Sec. 2.1, Eqs. 29–30, 38; Fig. 14).

Oracles: scipy.linalg.null_space and numpy.linalg.pinv for V and J⁺, the literal SVD of
K₀ = [J; 0] for the singular values and ε, matrices built with a known rank, and the closed-form
singular configurations of the models (coaxial roll joints; the K-1207's stretched elbow).
Run time: about 4 s (pytest start-up included), on one core.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import selfmotion as sm
from selfmotion.nullspace import RANK_RTOL

MODEL_NAMES = sorted(sm.models.__all__)
CONFIGS = 100

# The RRC K-1207's in-plane link offsets [in] (models.rrc_k1207): with θ3 = θ5 = 0 the pitch
# axes 2, 4, 6 are parallel; joint 2 → joint 4 is (21.5, 4 + 3.375) and joint 4 → joint 6 is
# (21.5, 3.325 − 3.375) at θ4 = 0.  The three axes become coplanar (the elbow is stretched)
# when θ4 turns the second onto the first: θ4* = atan2(7.375, 21.5) − atan2(−0.05, 21.5).
K1207_ELBOW_STRAIGHT = math.atan2(7.375, 21.5) - math.atan2(-0.05, 21.5)
K1207_THETA0 = np.array([0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3])


def model(name: str) -> sm.Chain:
    chain: sm.Chain = getattr(sm.models, name)()
    return chain


def k1207_stretched(theta: np.ndarray = K1207_THETA0) -> np.ndarray:
    """θ with θ3 = θ5 = 0 and θ4 = θ4*: the K-1207 with its elbow stretched (rank 5)."""
    th = np.array(theta, dtype=float)
    th[[2, 4]] = 0.0
    th[3] = K1207_ELBOW_STRAIGHT
    return th


def planar3r_point() -> sm.Chain:
    """planar3r with the tip point (x, y) as the task: m = 2, n = 3, k = 1."""
    base = sm.models.planar3r()
    return sm.Chain(base.joints, base.tool, sm.TaskSpace("point", (0, 1)), "planar3r-point")


def projector(V: np.ndarray) -> np.ndarray:
    """The orthogonal projector V Vᵀ onto span(V): independent of the basis chosen."""
    return V @ V.T


@st.composite
def known_rank_matrices(draw: st.DrawFn) -> tuple[np.ndarray, int]:
    """(J, r): J = A Bᵣ with A (m×r), Bᵣ (r×n) drawn, so rank J = r (kept well conditioned)."""
    m = draw(st.integers(1, 6))
    n = draw(st.integers(m, 8))
    r = draw(st.integers(0, m))
    entries = st.floats(-2.0, 2.0, allow_nan=False)
    A = draw(arrays(np.float64, (m, r), elements=entries))
    Br = draw(arrays(np.float64, (r, n), elements=entries))
    J = A @ Br
    s = np.linalg.svd(J, compute_uv=False)
    if r > 0 and not s[r - 1] > 1e-4 * max(s[0], 1.0):
        # A rank-deficient draw of A or Bᵣ: fall back to a rank-r matrix with unit σ's.
        Q1 = np.linalg.qr(np.arange(1.0, m * m + 1).reshape(m, m) ** 0.5 + np.eye(m))[0]
        Q2 = np.linalg.qr(np.arange(1.0, n * n + 1).reshape(n, n) ** 0.5 + np.eye(n))[0]
        J = Q1[:, :r] @ Q2[:, :r].T
    return J, r


# ---------------------------------------------------------------- rank and null basis
@settings(max_examples=300, deadline=None)
@given(known_rank_matrices())
def test_rank_and_null_dimension_of_a_matrix_of_known_rank(case: tuple[np.ndarray, int]) -> None:
    """rank = r and k = n − r for J = A Bᵣ of rank r; J V = 0 and Vᵀ V = I (Eqs. 29–30)."""
    J, r = case
    n = J.shape[1]
    ns = sm.null_space(J)
    assert ns.rank == r
    assert ns.k == n - r == ns.V.shape[1]
    scale = max(1.0, float(np.abs(J).max()))
    np.testing.assert_allclose(J @ ns.V, 0.0, atol=1e-12 * scale * n)
    np.testing.assert_allclose(ns.V.T @ ns.V, np.eye(n - r), atol=1e-12)


@settings(max_examples=300, deadline=None)
@given(known_rank_matrices())
def test_null_basis_spans_the_same_space_as_scipy_null_space(case: tuple[np.ndarray, int]) -> None:
    """span V equals scipy.linalg.null_space(J): the projectors V Vᵀ agree to 1e-10."""
    J, _ = case
    ns = sm.null_space(J)
    oracle = scipy.linalg.null_space(J, rcond=RANK_RTOL)
    assert oracle.shape == ns.V.shape
    np.testing.assert_allclose(projector(ns.V), projector(oracle), atol=1e-10)


@settings(max_examples=300, deadline=None)
@given(known_rank_matrices())
def test_row_basis_and_null_basis_together_are_an_orthonormal_basis(
    case: tuple[np.ndarray, int],
) -> None:
    """[row_basis, V] is n×n orthogonal (the paper's basis [Jᵀ, V], Sec. 2.1), and row_basis
    spans the row space of J: J (I − P_row) = 0."""
    J, r = case
    n = J.shape[1]
    ns = sm.null_space(J)
    basis = np.hstack([ns.row_basis, ns.V])
    assert ns.row_basis.shape == (n, r)
    np.testing.assert_allclose(basis.T @ basis, np.eye(n), atol=1e-12)
    np.testing.assert_allclose(J @ (np.eye(n) - projector(ns.row_basis)), 0.0, atol=1e-11)


@settings(max_examples=300, deadline=None)
@given(known_rank_matrices())
def test_pinv_is_the_moore_penrose_inverse(case: tuple[np.ndarray, int]) -> None:
    """pinv equals numpy.linalg.pinv(J) (E = J⁺, Eq. 38), truncated at the same rank."""
    J, _ = case
    ns = sm.null_space(J)
    oracle = np.linalg.pinv(J, rcond=RANK_RTOL)
    scale = max(1.0, float(np.abs(oracle).max()))
    np.testing.assert_allclose(ns.pinv, oracle, atol=1e-10 * scale)


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_pinv_is_jt_inverse_of_j_jt_at_full_rank(name: str) -> None:
    """At full row rank J⁺ = Jᵀ (J Jᵀ)⁻¹ (Eqs. 4, 34, 38) and J J⁺ = I, on 100 configurations."""
    chain = model(name)
    for theta in chain.random_configurations(CONFIGS, np.random.default_rng(1)):
        J = chain.task_jacobian(theta)
        ns = sm.null_space(J)
        assert ns.rank == chain.m
        formula = J.T @ np.linalg.inv(J @ J.T)
        scale = max(1.0, float(np.abs(formula).max()))
        np.testing.assert_allclose(ns.pinv, formula, atol=1e-10 * scale)
        np.testing.assert_allclose(J @ ns.pinv, np.eye(chain.m), atol=1e-10 * scale)


# ---------------------------------------------------------------- singular values and ε
@pytest.mark.parametrize("name", MODEL_NAMES)
def test_singular_values_are_those_of_k0_less_its_zero_padding(name: str) -> None:
    """The SVD of K₀ = [J; 0] (n×n, Sec. 2.1) gives J's singular values plus n − m zeros."""
    chain = model(name)
    n, m = chain.n, chain.m
    for theta in chain.random_configurations(CONFIGS, np.random.default_rng(2)):
        J = chain.task_jacobian(theta)
        K0 = np.vstack([J, np.zeros((n - m, n))])
        oracle = np.linalg.svd(K0, compute_uv=False)
        ns = sm.null_space(J)
        assert ns.singular_values.shape == (min(m, n),)
        np.testing.assert_allclose(oracle[: min(m, n)], ns.singular_values, atol=1e-12)
        np.testing.assert_allclose(oracle[min(m, n) :], 0.0, atol=1e-12)


@pytest.mark.parametrize("name", [n for n in MODEL_NAMES if model(n).n == model(n).m + 1])
def test_epsilon_is_the_second_smallest_singular_value_of_k0(name: str) -> None:
    """For n = m + 1 (the 7-joint arms) ε is K₀'s second smallest singular value (Fig. 14)."""
    chain = model(name)
    for theta in chain.random_configurations(CONFIGS, np.random.default_rng(3)):
        J = chain.task_jacobian(theta)
        K0 = np.vstack([J, np.zeros((1, chain.n))])
        second_smallest = np.sort(np.linalg.svd(K0, compute_uv=False))[1]
        assert sm.null_space(J).epsilon == pytest.approx(second_smallest, abs=1e-12)


def test_rank_counts_singular_values_above_the_documented_tolerance() -> None:
    """σ_i counts when σ_i > max(atol, rtol·σ_max): σ = 2, 1, 2·rtol·2 keeps rank 3,
    σ = 2, 1, 0.5·rtol·2 drops to rank 2 (k from 1 to 2); atol overrides a smaller rtol·σ_max."""
    U = np.linalg.qr(np.array([[2.0, 1, 0], [1, 3, 1], [0, 1, 4]]))[0]
    W = np.linalg.qr(np.array([[1.0, 2, 0, 1], [0, 1, 3, 1], [1, 0, 1, 5], [2, 1, 1, 1]]))[0]

    def with_singular_values(s: list[float]) -> np.ndarray:
        return np.asarray(U @ np.diag(s) @ W[:, :3].T)

    above = sm.null_space(with_singular_values([2.0, 1.0, 2 * RANK_RTOL * 2.0]))
    below = sm.null_space(with_singular_values([2.0, 1.0, 0.5 * RANK_RTOL * 2.0]))
    assert (above.rank, above.k) == (3, 1)
    assert (below.rank, below.k) == (2, 2)
    assert below.epsilon == pytest.approx(0.5 * RANK_RTOL * 2.0, rel=1e-6)
    J = with_singular_values([2.0, 1.0, 1e-3])
    assert sm.null_space(J).rank == 3
    assert sm.null_space(J, atol=2e-3).rank == 2
    assert sm.null_space(J, rtol=1e-2).rank == 2


# ---------------------------------------------------------------- rank loss
def test_k1207_stretched_elbow_loses_rank_with_epsilon_near_zero() -> None:
    """The K-1207 with θ3 = θ5 = 0 and θ4 = θ4* (elbow stretched) has rank 5, k = 2,
    ε < 1e-14, finite V, J⁺ and singular values; J V = 0, Vᵀ V = I."""
    chain = sm.models.rrc_k1207()
    J = chain.task_jacobian(k1207_stretched())
    ns = sm.null_space(J)
    assert (ns.rank, ns.k) == (5, 2)
    assert ns.epsilon < 1e-14
    for value in (ns.V, ns.pinv, ns.singular_values, ns.row_basis):
        assert np.all(np.isfinite(value))
    np.testing.assert_allclose(J @ ns.V, 0.0, atol=1e-13)
    np.testing.assert_allclose(ns.V.T @ ns.V, np.eye(2), atol=1e-13)
    # The pseudo-inverse is that of the rank-5 matrix: still the Moore–Penrose inverse.
    np.testing.assert_allclose(ns.pinv, np.linalg.pinv(J, rcond=RANK_RTOL), atol=1e-10)


def test_k1207_elbow_singularity_found_numerically_is_the_closed_form_one() -> None:
    """Minimising σ_min(J) over θ4 (θ3 = θ5 = 0, the other joints of θ₀) lands on θ4* to 1e-6
    with σ_min < 1e-9; at θ4 = 0 the K-1207 is *not* singular (σ_min > 0.05): the link
    offsets move the stretched elbow away from zero."""
    chain = sm.models.rrc_k1207()
    base = k1207_stretched()

    def sigma_min(theta4: float) -> float:
        th = base.copy()
        th[3] = theta4
        return float(np.linalg.svd(chain.task_jacobian(th), compute_uv=False)[-1])

    found = scipy.optimize.minimize_scalar(
        sigma_min, bounds=(0.1, 0.6), method="bounded", options={"xatol": 1e-12}
    )
    assert found.x == pytest.approx(K1207_ELBOW_STRAIGHT, abs=1e-6)
    assert found.fun < 1e-9
    assert sigma_min(0.0) > 0.05


def test_k1207_coaxial_roll_joints_lose_rank() -> None:
    """θ4 = θ6 = 0 puts the roll axes 3, 5, 7 on one line (three equal columns of J):
    rank 5; θ = 0 puts 1, 3, 5, 7 on one line: rank 4, k = 3."""
    chain = sm.models.rrc_k1207()
    assert sm.null_space(chain.task_jacobian(np.array([0, 0.5, 0, 0, 0, 0, 0.0]))).k == 2
    assert sm.null_space(chain.task_jacobian(np.zeros(7))).k == 3


def test_planar3r_point_task_stretched_straight_has_k_2() -> None:
    """planar3r with a point task, arm straight (θ2 = θ3 = 0): J (2×3) has rank 1, k = 2,
    ε < 1e-15; bent (θ2 = 0.4) it has rank 2, k = 1."""
    chain = planar3r_point()
    straight = sm.null_space(chain.task_jacobian(np.array([0.3, 0.0, 0.0])))
    bent = sm.null_space(chain.task_jacobian(np.array([0.3, 0.4, 0.0])))
    assert (straight.rank, straight.k) == (1, 2)
    assert straight.epsilon < 1e-15
    assert (bent.rank, bent.k) == (2, 1)


def test_epsilon_falls_linearly_to_zero_and_the_rank_recovers() -> None:
    """Along θ4 → θ4* (K-1207, θ3 = θ5 = 0), ε ∝ |θ4 − θ4*| (a simple singularity): the ratio
    ε/|Δθ4| is the same to 1 % at Δθ4 = 1e-3 and 1e-5; k = 1 on both sides, 2 at θ4*."""
    chain = sm.models.rrc_k1207()
    base = k1207_stretched()
    ratios = []
    for delta in (-1e-3, -1e-5, 1e-5, 1e-3):
        th = base.copy()
        th[3] += delta
        ns = sm.null_space(chain.task_jacobian(th))
        assert ns.k == 1
        ratios.append(ns.epsilon / abs(delta))
    np.testing.assert_allclose(ratios, ratios[0], rtol=1e-2)
    assert sm.null_space(chain.task_jacobian(base)).k == 2


# ---------------------------------------------------------------- batched
@pytest.mark.parametrize("name", MODEL_NAMES)
def test_batched_null_spaces_agree_with_one_at_a_time(name: str) -> None:
    """null_spaces over (N, m, n) gives the ranks, singular values, ε and null projectors of
    null_space applied to each Jacobian."""
    chain = model(name)
    J = chain.task_jacobian(chain.random_configurations(CONFIGS, np.random.default_rng(4)))
    batch = sm.null_spaces(J)
    V_all = batch.null_vectors
    for i in range(len(J)):
        one = sm.null_space(J[i])
        assert int(batch.rank[i]) == one.rank
        assert batch.epsilon[i] == pytest.approx(one.epsilon, abs=1e-13)
        np.testing.assert_allclose(batch.singular_values[i], one.singular_values, atol=1e-13)
        np.testing.assert_allclose(projector(batch.V(i)), projector(one.V), atol=1e-12)
        np.testing.assert_allclose(V_all[i], batch.V(i), atol=0)


def test_batched_null_spaces_with_mixed_ranks() -> None:
    """A batch holding a rank-6 and a rank-5 K-1207 Jacobian: V(i) has k_i = 1 and 2 columns;
    null_vectors (one common k) raises InvalidInputError instead of guessing."""
    chain = sm.models.rrc_k1207()
    J = chain.task_jacobian(np.stack([K1207_THETA0, k1207_stretched()]))
    batch = sm.null_spaces(J)
    assert batch.rank.tolist() == [6, 5]
    assert batch.V(0).shape == (7, 1)
    assert batch.V(1).shape == (7, 2)
    assert batch.epsilon[1] < 1e-14
    with pytest.raises(sm.InvalidInputError, match="ranks differ"):
        _ = batch.null_vectors


# ---------------------------------------------------------------- inputs
@pytest.mark.parametrize(
    "J", [np.zeros(3), np.zeros((2, 3, 4)), np.array([[1.0, np.nan]]), [["a", "b"]]]
)
def test_null_space_rejects_a_malformed_jacobian(J: object) -> None:
    """null_space wants one finite (m, n) matrix: 1-D, 3-D, NaN or text raise InvalidInputError."""
    with pytest.raises(sm.InvalidInputError):
        sm.null_space(J)


def test_null_spaces_rejects_a_single_matrix() -> None:
    """null_spaces wants (N, m, n); a 2-D J raises InvalidInputError naming the shape."""
    with pytest.raises(sm.InvalidInputError, match=r"\(N, m, n\)"):
        sm.null_spaces(np.zeros((6, 7)))


BAD_TOLERANCES = [
    *(("rtol", bad) for bad in ("x", -1.0, math.nan, 2.0, 1.0, math.inf, True, None, 1j)),
    *(("atol", bad) for bad in ("x", -1.0, math.nan, math.inf, True, None, 1j)),
]


@pytest.mark.parametrize(("name", "bad"), BAD_TOLERANCES)
def test_null_space_refuses_a_bad_tolerance(name: str, bad: object) -> None:
    """rtol must be a finite number in [0, 1) and atol a finite number ≥ 0: a string, −1,
    NaN, inf, 1 or 2 (rtol), a bool, None or a complex number raise InvalidInputError naming
    the tolerance, in null_space and in null_spaces."""
    J = np.eye(3)
    with pytest.raises(sm.InvalidInputError, match=name):
        sm.null_space(J, **{name: bad})  # type: ignore[arg-type]
    with pytest.raises(sm.InvalidInputError, match=name):
        sm.null_spaces(J[None], **{name: bad})  # type: ignore[arg-type]


@pytest.mark.parametrize("scale", [1e-310, 1e-315, 5e-324])
def test_a_jacobian_of_subnormal_entries_has_rank_zero_and_a_finite_pinv(scale: float) -> None:
    """A J whose singular values are all below 1/max_float (subnormal entries) cannot be
    inverted in floats: its rank is 0, V spans everything and J⁺ = 0 — finite, never the NaN of
    an overflowing 1/σ — in null_space and null_spaces alike."""
    J = scale * np.array([[1.0, 2.0, 0.0], [0.0, 1.0, 3.0]])
    ns = sm.null_space(J)
    assert ns.rank == 0 and ns.k == 3
    np.testing.assert_array_equal(ns.pinv, np.zeros((3, 2)))
    np.testing.assert_allclose(ns.V.T @ ns.V, np.eye(3), atol=1e-12)
    batch = sm.null_spaces(J[None])
    assert int(batch.rank[0]) == 0


def test_a_tiny_but_invertible_jacobian_keeps_its_rank() -> None:
    """J = 1e-300 · A (normal floats, 1/σ finite) keeps A's rank 2 and J⁺ = 1e300 · A⁺: the
    floor on σ drops only values whose reciprocal would overflow."""
    A = np.array([[1.0, 2.0, 0.0], [0.0, 1.0, 3.0]])
    ns = sm.null_space(1e-300 * A)
    assert ns.rank == 2
    assert np.all(np.isfinite(ns.pinv))
    np.testing.assert_allclose(ns.pinv * 1e-300, np.linalg.pinv(A), rtol=1e-10)
