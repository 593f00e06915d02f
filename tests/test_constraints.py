import numpy as np

from tpms_grower.core.model.cells import FACE, FIXED, SEGMENT, load_cell
from tpms_grower.core.model.constraints import CellConstraints
from tpms_grower.core.model.mesh import closest_on_segment

from conftest import cell_inequality_violation

A = 650.0


def test_face_projection_is_exact_and_bounded_to_its_polygon():
    cell = load_cell("P")
    cc = CellConstraints(cell, A)
    rng = np.random.default_rng(1)
    points = rng.uniform(-0.2 * A, 0.7 * A, size=(2000, 3))
    for f, face in enumerate(cc.faces):
        q = face.closest(points)
        np.testing.assert_allclose(q @ cc.normals[f], cc.offsets[f], atol=1e-12 * A)
        assert cell_inequality_violation(q, A) <= 1e-12
        # the clamp is the closest point: no polygon vertex is closer than the projection
        for v in face.polygon:
            assert (np.linalg.norm(q - points, axis=1) <= np.linalg.norm(v - points, axis=1) + 1e-9 * A).all()


def test_point_inside_a_face_polygon_is_only_projected_on_its_plane():
    cc = CellConstraints(load_cell("P"), A)
    face = cc.faces[load_cell("P").face_index("FEV")]  # z = a/2
    p = np.array([[0.3 * A, 0.1 * A, 0.6 * A]])
    np.testing.assert_array_equal(face.closest(p), [[0.3 * A, 0.1 * A, 0.5 * A]])


def test_segment_projection_clamps_to_the_segment():
    p0, p1 = np.zeros(3), np.array([0.5, 0.5, 0.5]) * A  # OV, the 60 degree edge
    q = closest_on_segment(np.array([[A, A, A], [-A, 0, 0], [0.1 * A, 0.2 * A, 0.3 * A]]), p0, p1)
    np.testing.assert_allclose(q, [p1, p0, [0.2 * A] * 3], atol=1e-12 * A)


def test_free_points_are_clamped_into_the_cell():
    cc = CellConstraints(load_cell("P"), A)
    rng = np.random.default_rng(2)
    points = rng.uniform(-A, A, size=(5000, 3))
    q = cc.clamp_into_cell(points)
    assert cell_inequality_violation(q, A) <= 1e-12
    x, y, z = points.T
    was_inside = (0 <= y) & (y <= x) & (x <= z) & (z <= A / 2)
    np.testing.assert_array_equal(q[was_inside], points[was_inside])


def test_the_grouped_and_the_vectorized_projections_agree(grown_thesis):
    """The thesis mode's grouped projection and the soap mode's vectorized one put every particle at
    the same place (to rounding) on its face polygon, segment, in the cell, or where it is (fixed)."""
    sim = grown_thesis
    st = sim.state
    rng = np.random.default_rng(3)
    proposed = st.positions + rng.normal(scale=0.05 * sim.size, size=st.positions.shape)
    grouped = sim.constraints.project(st, proposed)
    vectorized = sim.constraints.project_arrays(proposed, st.kind, st.constraint)
    movable = st.kind != FIXED
    assert movable.sum() > 50 and (st.kind == FACE).sum() > 10 and (st.kind == SEGMENT).sum() >= 2
    assert np.abs(grouped[movable] - vectorized[movable]).max() <= 1e-12 * sim.size
    assert np.array_equal(grouped[~movable], st.positions[~movable])
