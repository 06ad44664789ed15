"""The null space of the Jacobian by SVD (Sec. 2.1, Eqs. 29–30, 34, 38).

The paper applies the SVD to K₀ = [J; 0] (n × n, the extended Jacobian with a zero B).  Its
right singular vectors are those of J; its singular values are J's min(m, n) values padded
with zeros.  We take the SVD of J directly (same V, fewer flops):

    J = U Σ Vᵀ,   rank r = #{σ_i > tol},   tol = max(atol, rtol · σ_max, σ_tiny)
    V_null = the last k = n − r columns of V:    J V_null = 0,  V_nullᵀ V_null = I    (29–30)
    E = J⁺ = V_r Σ_r⁻¹ U_rᵀ  (the Moore–Penrose inverse, Eqs. 4, 38, truncated at rank r)

``singular_values`` holds J's min(m, n) values, descending; K₀'s are these padded with
n − min(m, n) zeros (the rows of zeros), which belong to the null space.  ε is the smallest
singular value that belongs to the range of J, σ_min(m,n): for n = m + 1 this is the paper's
"second smallest singular value" of K₀ (Fig. 14), which falls to 0 as J loses rank (it is not
the smallest value counted in the rank, which would stay away from 0).

Rank tolerance: σ_i counts toward r when σ_i > tol = max(atol, rtol · σ_max, σ_tiny), by
default rtol = ``RANK_RTOL`` = 1e-9 and atol = 0 (rtol in [0, 1), atol ≥ 0, both finite).
σ_tiny = 1 / (the largest float) ≈ 5.6e-309 is the smallest σ whose reciprocal is finite: a J
whose singular values are all below it (subnormal entries) has rank 0 and J⁺ = 0 rather than
an overflowing J⁺ (inf · 0 = NaN); the floor drops only values whose reciprocal would
overflow.  An exactly singular configuration (coaxial joints, a
stretched elbow) gives σ_min of order 1e-16 · σ_max, far below; a configuration merely near a
singularity keeps full rank, and J⁺ grows like 1/σ_min there.

When J loses rank, r drops and k = n − r grows; nothing raises.  The truncated J⁺ then drops
the task directions J can no longer produce — the paper's "remove redundant rows" (after Eq. 16).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._validate import FloatArray, as_finite_array, check_number
from .errors import InvalidInputError

#: Default relative rank tolerance: σ_i counts toward the rank when σ_i > RANK_RTOL · σ_max.
RANK_RTOL = 1e-9
#: The smallest singular value counted in a rank: 1/σ is finite above it (module docstring).
SIGMA_TINY = 1.0 / float(np.finfo(np.float64).max)

IntArray = NDArray[np.intp]


@dataclass(frozen=True, eq=False)
class NullSpace:
    """SVD facts of one m×n Jacobian: null basis ``V`` (n, k), ``rank``, ``singular_values``,
    ``epsilon`` (σ_min), the pseudo-inverse ``pinv`` (n, m), the range basis ``row_basis``
    (n, r) of Jᵀ and the left singular vectors ``left`` (m, m) (J = left · diag(σ) · Vᵀ)."""

    V: FloatArray
    rank: int
    singular_values: FloatArray
    epsilon: float
    pinv: FloatArray
    row_basis: FloatArray
    left: FloatArray

    @property
    def k(self) -> int:
        """Dimension of the null space, k = n − r."""
        return int(self.V.shape[1])


@dataclass(frozen=True, eq=False)
class BatchedNullSpace:
    """SVD facts of N Jacobians (N, m, n).

    ``basis`` (N, n, n) is an orthonormal basis as columns: the r row-space columns first (J's
    right singular vectors here; a QR basis in :func:`selfmotion.fast.null_spaces`), the k
    null-space columns last;
    ``rank`` (N,), ``singular_values`` (N, min(m, n)), ``epsilon`` (N,).
    """

    basis: FloatArray
    rank: IntArray
    singular_values: FloatArray
    epsilon: FloatArray

    def V(self, i: int) -> FloatArray:
        """The null basis (n, k_i) of Jacobian i."""
        return self.basis[i, :, int(self.rank[i]) :]

    @property
    def null_vectors(self) -> FloatArray:
        """(N, n, k) null bases; only when every Jacobian has the same rank."""
        ranks = np.unique(self.rank)
        if ranks.size != 1:
            raise InvalidInputError(
                f"null_vectors: ranks differ across the batch ({ranks.tolist()})"
            )
        return self.basis[:, :, int(ranks[0]) :]


def _tolerance(sigma_max: Any, rtol: float, atol: float) -> Any:
    return np.maximum(np.maximum(atol, rtol * sigma_max), SIGMA_TINY)


def _check_tolerances(rtol: Any, atol: Any) -> tuple[float, float]:
    """rtol in [0, 1) and atol ≥ 0, finite numbers; else :class:`InvalidInputError`."""
    rtol = check_number(rtol, "rtol", low=0.0, high=1.0, high_open=True, error=InvalidInputError)
    atol = check_number(atol, "atol", low=0.0, error=InvalidInputError)
    return rtol, atol


def null_space(J: Any, rtol: float = RANK_RTOL, atol: float = 0.0) -> NullSpace:
    """The SVD null space of one Jacobian J (m, n) (Eqs. 29–30); see the module docstring."""
    rtol, atol = _check_tolerances(rtol, atol)
    J = as_finite_array(J, "J")
    if J.ndim != 2:
        raise InvalidInputError(
            f"J: expected a 2-D (m, n) matrix, got shape {J.shape}; use null_spaces for batches"
        )
    return null_space_unchecked(J, rtol, atol)


def null_space_unchecked(J: FloatArray, rtol: float = RANK_RTOL, atol: float = 0.0) -> NullSpace:
    """:func:`null_space` without the input checks (Eqs. 29–30), for the controller and the
    fast path, which hold a finite (m, n) float64 J and validated tolerances already."""
    m, n = J.shape
    U, s, Vt = np.linalg.svd(J, full_matrices=True)
    tol = _tolerance(s[0] if s.size else 0.0, rtol, atol)
    r = int(np.count_nonzero(s > tol))
    V = Vt[r:].T
    Vr = Vt[:r].T
    pinv = (Vr / s[:r]) @ U[:, :r].T
    eps = float(s[-1]) if min(m, n) > 0 else 0.0
    return NullSpace(V=V, rank=r, singular_values=s, epsilon=eps, pinv=pinv, row_basis=Vr, left=U)


#: The former private name (still used by modules outside the controller).
_null_space = null_space_unchecked


def null_spaces(J: Any, rtol: float = RANK_RTOL, atol: float = 0.0) -> BatchedNullSpace:
    """The SVD null spaces of a batch of Jacobians J (N, m, n) in one batched SVD."""
    rtol, atol = _check_tolerances(rtol, atol)
    J = as_finite_array(J, "J")
    if J.ndim != 3:
        raise InvalidInputError(f"J: expected shape (N, m, n), got {J.shape}")
    _, s, Vt = np.linalg.svd(J, full_matrices=True)
    tol = _tolerance(s[:, 0], rtol, atol)
    rank = np.count_nonzero(s > tol[:, None], axis=1)
    return BatchedNullSpace(
        basis=np.swapaxes(Vt, 1, 2), rank=rank, singular_values=s, epsilon=s[:, -1].copy()
    )
