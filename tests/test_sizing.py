"""Curvature sizing of the soap remeshing (core/sizing.py): the target factors' own facts, what a sized net
looks like, and that the sized runs resume bit for bit and gain accuracy per triangle."""

from dataclasses import replace

import numpy as np
import pytest

from tpms_grower.core.model.errors import SettingsError
from tpms_grower.core.model.mesh import triangle_cross
from tpms_grower.core.soap.edge_topology import EdgeTopology
from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.product.simulation import Simulation
from tpms_grower.core.soap.sizing import CurvatureSizing, sizing_of

from run_helpers import SIZED_NEOVIUS

COARSE = 0.0112  # L/a: about 4 000 particles, enough to resolve Neovius's curvature


def grown(settings):
    sim = Simulation(settings)
    sim.run()
    return sim


@pytest.fixture(scope="module")
def neovius():
    """Neovius at L/a 0.0056, sized (exponent 0.5) and uniform (exponent 0)."""
    sized = replace(load_preset("NEOVIUS")[1], **SIZED_NEOVIUS).with_target(0.0056)
    return {"sized": grown(sized), "uniform": grown(replace(sized, sizing_exponent=0.0))}


def test_factors_are_scale_free_normalised_clipped_and_graded(neovius):
    patch = neovius["uniform"].engine.patch
    X, T = patch.positions, patch.triangles
    sizing = CurvatureSizing(0.5, 4.0, 1.2)
    tp = EdgeTopology(T, len(X))
    s = sizing.factors(X, tp)
    assert np.allclose(sizing.factors(X * 650, tp), s, rtol=1e-9, atol=0)  # units never matter (to rounding)
    weight = np.bincount(T.ravel(), np.repeat(np.linalg.norm(triangle_cross(X, T), axis=1), 3), minlength=len(X))
    assert (weight / s**2).sum() / weight.sum() == pytest.approx(1.0, rel=1e-12)  # as many triangles as uniform
    assert s.max() / s.min() <= 4.0 * (1 + 1e-12) and s.max() / s.min() > 2.0
    ratio = s[tp.E[:, 0]] / s[tp.E[:, 1]]
    assert np.maximum(ratio, 1 / ratio).max() <= 1.2 * (1 + 1e-12)
    # the factor falls where the normal turns faster: at the neck by c
    near_c = np.linalg.norm(X - [0.25, 0.0, 0.5], axis=1) < 0.05  # c (cells.md); the engine's net is in units of a
    assert s[near_c].mean() < 0.8 < s.mean()


def test_uniform_settings_have_no_sizing():
    assert sizing_of(load_preset("P")[1]) is None and load_preset("P-fine")[1].sizing_exponent == 0


def test_a_sized_net_has_shorter_edges_where_the_surface_bends_more(neovius):
    ratios = {}
    for name, sim in neovius.items():
        X, springs = sim.state.positions / sim.size, sim.state.springs
        length = np.linalg.norm(X[springs[:, 0]] - X[springs[:, 1]], axis=1)
        mid = 0.5 * (X[springs[:, 0]] + X[springs[:, 1]])
        near_c = np.linalg.norm(mid - [0.25, 0.0, 0.5], axis=1) < 0.05  # c, cells.md
        ratios[name] = length[near_c].mean() / length.mean()
    assert ratios["uniform"] > 0.9 and ratios["sized"] < 0.75, ratios


def test_sizing_gains_accuracy_per_triangle(neovius):
    m = {name: sim.metrics() for name, sim in neovius.items()}
    cost = {name: v["area_error"] * v["triangles"] for name, v in m.items()}
    assert all(v["converged"] and v["area_error"] > 0 for v in m.values())
    assert cost["sized"] <= 0.85 * cost["uniform"], cost
    assert m["sized"]["mirror_angle_max_deg"] <= 0.7 * m["uniform"]["mirror_angle_max_deg"]


def test_a_sized_run_resumes_bit_identically_within_a_level():
    settings = replace(load_preset("NEOVIUS")[1], **SIZED_NEOVIUS).with_target(COARSE)
    straight = Simulation(settings)
    while straight.engine.patch is None or straight.engine.patch.target is None or \
            straight.engine.patch.target.std() == 0 or straight.level_iteration != 2:  # within a sized remeshing
        straight.step(1)
    arrays = {k: np.array(v) for k, v in straight.snapshot().items()}
    resumed = Simulation.from_snapshot(settings, arrays)
    straight.step(12)
    resumed.step(12)
    a, b = straight.snapshot(), resumed.snapshot()
    assert a.keys() == b.keys()
    for key in a:
        assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), key


@pytest.mark.parametrize("name,value,message", [
    ("sizing_exponent", -0.5, "sizing_exponent must be a number in [0, 2], got -0.5"),
    ("sizing_ratio", 0.5, "sizing_ratio must be a number in [1, 100], got 0.5"),
    ("sizing_gradation", 1.0, "sizing_gradation must be a number in [1.01, 4], got 1.0"),
])
def test_bad_sizing_settings_are_refused_in_one_line(name, value, message):
    with pytest.raises(SettingsError, match=r"^" + message.replace("[", r"\[").replace(".", r"\.") + "$"):
        replace(load_preset("NEOVIUS")[1], **{name: value}).validated()
