"""The path search (selfmotion.plan.search): the lazily evaluated, cell-banded DP returns the
optimum of a dense DP over every pair, with fewer edges evaluated than a banded DP."""

from __future__ import annotations

import math

import numpy as np
import pytest

from selfmotion.plan.search import band_pairs, cell_pairs, cheapest_path
from test_plan import _dense_dp


def _layers(rng, W, k, n, h):  # type: ignore[no-untyped-def]
    """Layers whose nodes lie exactly on a p grid: θ = Cᵀ p + N z, C (k, n) orthonormal rows,
    N the rest of an orthonormal basis, so C Δθ = Δp and ‖Δθ‖ ≥ ‖Δp‖ (σ_max(C) = 1)."""
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    C, N = Q[:, :k].T, Q[:, k:]
    out, index = [], []
    centre = rng.normal(scale=0.2, size=n - k)
    for _ in range(W):
        j = rng.integers(0, 10, size=(14, k))
        j = j[np.unique(j, axis=0, return_index=True)[1]]
        z = centre + rng.normal(scale=0.06, size=(j.shape[0], n - k))
        z[: j.shape[0] // 3] += 1.5  # a second, distant branch
        out.append(j @ (h * C) + z @ N.T)
        index.append(j)
        centre = centre + rng.normal(scale=0.03, size=n - k)
    return out, index, C


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("k", [1, 2])
def test_lazy_cell_dp_finds_the_dense_optimum_with_fewer_evaluations(closed: bool, k: int) -> None:
    """On random layers on a p grid (with a second branch far away), the DP's cost equals a
    dense DP over every pair and its path adds up to it; it evaluates fewer edges than the
    band holds, and the same cost comes without the grid bound (grid_spacing = 0)."""
    rng = np.random.default_rng(7 + k)
    n, h = 4, 0.1
    bound = np.full(n, 0.25)
    evaluated = banded = 0
    for trial in range(12):
        layers, index, C = _layers(rng, 7, k, n, h)
        costs = [rng.uniform(0, 0.02, size=L.shape[0]) for L in layers]
        if closed:
            layers[-1], index[-1], costs[-1] = layers[0].copy(), index[0].copy(), costs[0] * 0
        band = np.ceil(np.abs(C) @ bound / h).astype(int) + 1
        want = _dense_dp(layers, costs, bound, closed)
        result = cheapest_path(layers, index, costs, bound, band, 1.0, closed, grid_spacing=h)
        plain = cheapest_path(layers, index, costs, bound, band, 1.0, closed)
        if result is None:
            assert want == math.inf and plain is None
            continue
        assert plain is not None
        assert result.cost == pytest.approx(want, rel=1e-12), trial
        assert plain.cost == pytest.approx(want, rel=1e-12), trial
        path = np.array([layers[w][result.nodes[w]] for w in range(len(layers))])
        total = sum(costs[w][result.nodes[w]] for w in range(len(layers)))
        assert total + np.sum(np.diff(path, axis=0) ** 2) == pytest.approx(result.cost, rel=1e-12)
        if closed:
            np.testing.assert_allclose(path[0], path[-1], atol=1e-6)
        evaluated += result.edge_evaluations
        banded += sum(
            band_pairs(index[w], index[w + 1], band)[0].size for w in range(len(layers) - 1)
        )
    print(f"k = {k}, closed {closed}: {evaluated} edges evaluated, the band holds {banded}")
    assert evaluated < banded


def test_cells_hold_every_pair_within_the_step_bound_and_band() -> None:
    """cell_pairs returns every (a, b) with |Δθ_i| ≤ β_i and |Δj| ≤ band (checked against all
    pairs), each once."""
    rng = np.random.default_rng(3)
    for n in (3, 7):
        Xa = rng.uniform(-1, 1, size=(300, n))
        Xb = Xa + rng.normal(scale=0.1, size=Xa.shape)
        ja = rng.integers(0, 20, size=(300, 1))
        jb = np.clip(ja + rng.integers(-3, 4, size=ja.shape), 0, 19)
        bound = np.full(n, 0.15)
        band = np.array([2])
        a, b = cell_pairs(Xa, Xb, ja, jb, band, bound)
        got = set(zip(a.tolist(), b.tolist(), strict=True))
        assert len(got) == a.size
        d = np.abs(Xb[None, :, :] - Xa[:, None, :])
        ok = np.all(d <= bound, axis=-1) & (np.abs(ja[:, None, 0] - jb[None, :, 0]) <= 2)
        want = set(zip(*np.nonzero(ok), strict=True))
        print(f"n = {n}: {len(want)} admissible pairs, {a.size} candidates of {300 * 300}")
        assert want <= got
