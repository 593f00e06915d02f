"""The area Hessian's factorization ordered by size (shape.AreaNewton.factor): MMD_AT_PLUS_A on small
nets, COLAMD from shape.COLAMD_FROM dofs; both are symmetric permutations without pivoting, so the
Newton step and the LDL^T inertia (the Hessian index) do not depend on the choice."""

import numpy as np
import pytest

from tpms_grower.core import shape
from tpms_grower.core.settings import load_preset
from tpms_grower.core.simulation import Simulation


@pytest.fixture(scope="module")
def newton_at_the_end():
    sim = Simulation(load_preset("P")[1])
    sim.run()
    eng = sim.engine
    p = eng.patch
    newton = shape.AreaNewton(eng.geometry, p.triangles, p.kind, p.constraint, eng.mean_edge)
    return newton, newton.gradient(p.positions)


def factored(newton, gradient, colamd_from, monkeypatch):
    monkeypatch.setattr(shape, "COLAMD_FROM", colamd_from)
    _, g, _, terms = gradient
    values = newton.hessian(terms)
    newton.factor(values)
    return newton.lu, newton.solve(g), newton.negative_eigenvalues(values)


def test_both_orderings_give_the_same_step_and_inertia(newton_at_the_end, monkeypatch):
    newton, gradient = newton_at_the_end
    assert newton.m < shape.COLAMD_FROM  # P's default net: the minimum-degree ordering
    mmd, step_mmd, index_mmd = factored(newton, gradient, shape.COLAMD_FROM, monkeypatch)
    colamd, step_colamd, index_colamd = factored(newton, gradient, 0, monkeypatch)
    assert not np.array_equal(mmd.perm_c, colamd.perm_c)  # the orderings differ
    assert np.array_equal(colamd.perm_r, colamd.perm_c)  # and both are symmetric, unpivoted
    assert np.abs(step_colamd - step_mmd).max() <= 1e-12 * np.abs(step_mmd).max()
    assert index_mmd == index_colamd == 0
