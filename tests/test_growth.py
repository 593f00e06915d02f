from dataclasses import replace

import numpy as np
import pytest

from tpms_grower.core.model.cells import FACE, FIXED, SEGMENT
from tpms_grower.core.product.simulation import Simulation

from conftest import THESIS_TABLE, cell_inequality_violation


def assert_disk(sim):
    """The disk invariants, checked here independently of the engine's own check."""
    st = sim.state
    tris = st.triangles
    e = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    edges, counts = np.unique(e, axis=0, return_counts=True)
    assert np.array_equal(edges, st.springs)
    assert set(np.unique(counts)) <= {1, 2}
    assert st.particle_count - len(edges) + len(tris) == 1
    assert np.array_equal(np.unique(tris), np.arange(st.particle_count))
    boundary = edges[counts == 1]
    shared = st.on_faces[boundary[:, 0]] & st.on_faces[boundary[:, 1]]
    assert (shared != 0).all(), "every boundary spring lies on one cell face"
    assert set(np.bincount(boundary.ravel())[np.unique(boundary)]) == {2}


def assert_constraints(sim):
    st, a, cc = sim.state, sim.size, sim.constraints
    assert cell_inequality_violation(st.positions, a) <= 1e-12
    for f in range(4):
        on = (st.kind == FACE) & (st.constraint == f)
        np.testing.assert_allclose(st.positions[on] @ cc.normals[f], cc.offsets[f], rtol=0, atol=1e-12 * a)
    for s in np.unique(st.constraint[st.kind == SEGMENT]):
        p0, p1 = cc.segments[s]
        on = st.positions[(st.kind == SEGMENT) & (st.constraint == s)]
        d = (p1 - p0) / np.linalg.norm(p1 - p0)
        off_line = (on - p0) - np.outer((on - p0) @ d, d)
        assert np.abs(off_line).max(initial=0) <= 1e-12 * a
    fixed = st.positions[st.kind == FIXED]
    np.testing.assert_array_equal(np.sort(fixed, axis=0), np.sort(np.array([[0.25, 0.25, 0.25], [0.25, 0, 0.5]]) * a, axis=0))


def test_every_step_keeps_constraints_and_every_pass_keeps_a_disk(thesis_settings):
    sim = Simulation(thesis_settings)
    assert sim.state.particle_count == 5 and sim.state.spring_count == 8
    assert_disk(sim)
    passes = 0
    while not sim.finished:
        sim.step(1)
        assert_constraints(sim)
        if sim.level_iteration % sim.settings.topology_every == 0:  # a topology pass just ran
            assert_disk(sim)
            passes += 1
    assert passes >= 50


def test_particle_count_never_falls_from_level_to_level(grown_thesis):
    counts = [row["particles"] for row in grown_thesis.level_rows()]
    assert len(counts) == 6
    assert counts == sorted(counts)
    assert counts[-1] > 5


def test_counts_follow_the_thesis_table_within_30_percent(grown_thesis):
    rows = grown_thesis.level_rows()
    for (length, particles, springs), row in zip(THESIS_TABLE, rows):
        assert row["ideal_length"] == pytest.approx(length)
        assert abs(row["particles"] / particles - 1) <= 0.30, (length, row["particles"], particles)
        assert abs(row["springs"] / springs - 1) <= 0.30, (length, row["springs"], springs)


@pytest.mark.parametrize("size", [1.0, 6.5])
def test_counts_are_the_same_when_size_and_length_scale_together(grown_thesis, thesis_settings, size):
    sim = Simulation(replace(thesis_settings, size=size))
    sim.run()
    ref = [(r["particles"], r["springs"]) for r in grown_thesis.level_rows()]
    assert [(r["particles"], r["springs"]) for r in sim.level_rows()] == ref
    np.testing.assert_allclose(sim.state.positions * (650 / size), grown_thesis.state.positions, rtol=0, atol=1e-6)


def test_ideal_length_falls_level_by_level_to_the_target(grown_thesis):
    lengths = [r["ideal_length"] for r in grown_thesis.level_rows()]
    assert lengths == [150, 90, 60, 40, 25, 20]
    assert grown_thesis.finished
    assert grown_thesis.metrics()["constraint_residual_max_a"] <= 1e-12


THESIS_MULTI_TABLE = {100: (17, 38), 30: (67, 173), 25: (81, 211)}


def test_multiple_lengths_follow_the_thesis_within_30_percent():
    from tpms_grower.core.model.settings import load_preset

    sim = Simulation(load_preset("P-thesis-multi")[1])
    sim.run()
    rows = {round(r["ideal_length"]): r for r in sim.level_rows()}
    for length, (particles, springs) in THESIS_MULTI_TABLE.items():
        assert abs(rows[length]["particles"] / particles - 1) <= 0.30, (length, rows[length]["particles"])
        assert abs(rows[length]["springs"] / springs - 1) <= 0.30, (length, rows[length]["springs"])
    # every spring's ideal length is one of the six ring sums
    sums = {round(x + y, 9) for x in (0.5, 0.3, 0.2) for y in (0.5, 0.3, 0.2)}
    assert {round(r, 9) for r in sim.state.rest_lengths / sim.ideal_length} <= sums
    assert len(set(np.round(sim.state.rest_lengths / sim.ideal_length, 9))) >= 4
