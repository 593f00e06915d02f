"""The area Hessian's factorization ordered by size (shape.AreaNewton.factor): MMD_AT_PLUS_A on small
nets, a geometric nested dissection (core/ordering.py) from shape.DISSECTION_FROM dofs; both are
symmetric permutations without pivoting, so the Newton step and the LDL^T inertia (the Hessian index)
do not depend on the choice, and a resumed run orders its factorizations as the straight run did."""

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from tpms_grower.core.soap import shape
from tpms_grower.core.soap.ordering import nested_dissection
from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.product.simulation import Simulation

from run_helpers import assert_resumes_bit_identically


@pytest.fixture(scope="module")
def newton_at_the_end():
    sim = Simulation(load_preset("P")[1])
    sim.run()
    eng = sim.engine
    p = eng.patch
    newton = shape.AreaNewton(eng.geometry, p.triangles, p.kind, p.constraint, eng.mean_edge)
    return newton, newton.gradient(p.positions), p.positions


def factored(newton, gradient, positions, dissection_from, monkeypatch):
    monkeypatch.setattr(shape, "DISSECTION_FROM", dissection_from)
    _, g, _, terms = gradient
    values = newton.hessian(terms)
    newton.factor(values, positions)
    return newton.lu, newton.order, newton.solve(g), newton.negative_eigenvalues(values, positions)


def test_both_orderings_give_the_same_step_and_inertia(newton_at_the_end, monkeypatch):
    newton, gradient, positions = newton_at_the_end
    assert newton.m < shape.DISSECTION_FROM  # P's default net: the minimum-degree ordering
    mmd, no_order, step_mmd, index_mmd = factored(newton, gradient, positions, shape.DISSECTION_FROM, monkeypatch)
    dissected, order, step_dissected, index_dissected = factored(newton, gradient, positions, 0, monkeypatch)
    assert no_order is None and np.array_equal(np.sort(order), np.arange(newton.m))
    assert np.array_equal(dissected.perm_r, dissected.perm_c)  # symmetric, unpivoted
    assert np.abs(step_dissected - step_mmd).max() <= 1e-12 * np.abs(step_mmd).max()
    assert index_mmd == index_dissected == 0


def grid(k):
    """A k x k grid of points in a slanted plane and its edges (with diagonals: a triangulated square)."""
    i, j = np.divmod(np.arange(k * k), k)
    points = np.stack([i, j, 0.3 * i + 0.1 * j], 1).astype(float)
    right = np.flatnonzero(j < k - 1)
    up = np.flatnonzero(i < k - 1)
    diagonal = np.flatnonzero((i < k - 1) & (j < k - 1))
    edges = np.concatenate([np.stack([right, right + 1], 1), np.stack([up, up + k], 1),
                            np.stack([diagonal, diagonal + k + 1], 1)])
    return points, edges


def fill(edges, m, order):
    laplacian = sp.coo_matrix((np.full(len(edges), -1.0), (edges[:, 0], edges[:, 1])), shape=(m, m))
    laplacian = laplacian + laplacian.T
    matrix = (laplacian + sp.diags(1.0 - np.asarray(laplacian.sum(1)).ravel())).tocsc()
    matrix = matrix[order][:, order]
    lu = splu(matrix.tocsc(), permc_spec="NATURAL", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    return lu.L.nnz + lu.U.nnz


def test_nested_dissection_orders_a_grid_with_a_fraction_of_the_bands_fill():
    points, edges = grid(96)
    m = len(points)
    order = nested_dissection(points, edges)
    assert np.array_equal(np.sort(order), np.arange(m))
    # George: O(n log n) fill against the row-by-row band's O(n^1.5)
    assert fill(edges, m, order) < 0.4 * fill(edges, m, np.arange(m))
    # the last k vertices are the first separator (a line across the middle): without them the grid
    # falls into two halves, each ordered in one run before it
    from scipy.sparse.csgraph import connected_components

    rest = np.zeros(m, bool)
    rest[order[:-96]] = True
    kept = edges[rest[edges].all(1)]
    count, label = connected_components(sp.coo_matrix((np.ones(len(kept)), kept.T), shape=(m, m)), directed=False)
    halves = label[order[:-96]]
    assert count - 96 == 2 and np.count_nonzero(np.diff(halves)) == 1


def test_a_dissected_run_resumes_bit_identically(monkeypatch):
    """Every factorization dissected (the threshold lowered): a run resumed from a snapshot between two
    refactorizations orders and repeats them as the straight run does."""
    monkeypatch.setattr(shape, "DISSECTION_FROM", 50)
    assert_resumes_bit_identically(load_preset("P")[1], 45, 6)
