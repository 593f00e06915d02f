"""A cell's straight lines may lie on any number of bounding faces: Schwarz CLP grown either way.

The CLP patch is the minimal disk spanning the skew hexagon (0,0,0)-(0,0,1/2)-(1/2,0,1/2)-(1/2,0,0)-
(1/2,1/2,0)-(0,1/2,0) (units of a; core/model/cells/CLP.json): six fixed corners, six straight lines,
no mirror; the half-turns about the lines give 4 copies per cube of edge a.  The shipped cell is bounded
by the cube [0, a/2]^3, on whose faces each line lies on two; a test variant of it (a TPMS_DATA folder
built here from the shipped file) by the cube [-a/4, 3a/4]^3, on whose faces no line lies.
"""

import json
from dataclasses import replace

import numpy as np
import pytest

from tpms_grower.core.model.cells import CELL_DIR, FIXED, FREE, SEGMENT, load_cell
from tpms_grower.core.model.disk import check_disk
from tpms_grower.core.model.engine import UNIT
from tpms_grower.core.model.errors import TopologyError
from tpms_grower.core.model.settings import Settings
from tpms_grower.core.product.metrics import mesh_topology
from tpms_grower.core.product.simulation import Simulation
from tpms_grower.core.model.group import group_closure
from tpms_grower.core.product.symmetry import reflect

CLP_AREA = 1.7816507  # per cubic cell of edge 1 (catalogue.md: Surface Evolver, Richardson)
HEXAGON = {"H0": [0, 0, 0], "H1": [0, 0, 0.5], "H2": [0.5, 0, 0.5], "H3": [0.5, 0, 0], "H4": [0.5, 0.5, 0],
           "H5": [0, 0.5, 0]}
NO_FACE = "CLP_LINES_ON_NO_FACE"
VARIANTS = ["CLP", NO_FACE]  # the shipped cell (each line on two faces) and the test variant (on none)
# D's schedule, cut after four levels (a few seconds): about 960 particles at L/a = 0.024
SCHEDULE = dict(length_levels=(0.192, 0.096, 0.048, 0.024), split_threshold=4 / 3, collapse_threshold=0.65,
                level_step_cap=200, newton_per_level=1, refactor_every=3, relax_iterations=8, area_window=2,
                spacing_rounds=4, final_spacing_rounds=2)
AREA_TOLERANCE = 5e-4  # relative to CLP_AREA at L/a = 0.024 (measured: +3.79e-4; +1.47e-3 at 0.048)
LINE_TOLERANCE = 1e-9  # units of a


def clp_bounded_by(name: str, lo: float, hi: float) -> dict:
    """The shipped CLP cell with the cube [lo, hi]^3 (no face a mirror) bounding its free particles."""
    data = json.loads((CELL_DIR / "CLP.json").read_text())
    corner = lambda i, j, k: f"B{i}{j}{k}"
    points = {corner(i, j, k): [(lo, hi)[i], (lo, hi)[j], (lo, hi)[k]] for i in (0, 1) for j in (0, 1) for k in (0, 1)}
    faces = {f"{axis}{side}": [corner(*v) for v in square] for axis, side, square in (
        ("x", 0, [(0, 0, 0), (0, 1, 0), (0, 1, 1), (0, 0, 1)]), ("x", 1, [(1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 0, 1)]),
        ("y", 0, [(0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1)]), ("y", 1, [(0, 1, 0), (1, 1, 0), (1, 1, 1), (0, 1, 1)]),
        ("z", 0, [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]), ("z", 1, [(0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]))}
    data.update(name=name, title=f"Schwarz CLP, a test cell ({name})", points=points | HEXAGON,
                faces={face: {"points": square, "mirror": False} for face, square in faces.items()})
    return data


@pytest.fixture(scope="module")
def clp_data(tmp_path_factory):
    """TPMS_DATA set to a folder holding the test variant, for this module's tests."""
    folder = tmp_path_factory.mktemp("clp_data")
    (folder / "cells").mkdir()
    (folder / "cells" / f"{NO_FACE}.json").write_text(json.dumps(clp_bounded_by(NO_FACE, -0.25, 0.75)))
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("TPMS_DATA", str(folder))
        yield folder


_GROWN = {}


def grown(name: str) -> Simulation:
    """The variant ``name`` grown on SCHEDULE (once per session)."""
    if name not in _GROWN:
        sim = Simulation(Settings(cell=name, mode="soap", size=1.0, **SCHEDULE))
        sim.run()
        _GROWN[name] = sim
    return _GROWN[name]


def lines_per_face(cell) -> list[int]:
    """Per segment, how many of the cell's faces contain it (both ends on the plane)."""
    ends = cell.segment_ends
    on = np.abs(np.einsum("sej,fj->sef", ends, cell.face_normals) - cell.face_offsets) <= 1e-12
    return list(on.all(axis=1).sum(axis=1))


def test_the_variants_put_each_line_on_two_faces_and_on_none(clp_data):
    assert lines_per_face(load_cell("CLP")) == [2] * 6
    assert lines_per_face(load_cell(NO_FACE)) == [0] * 6
    for name in VARIANTS:
        assert group_closure(load_cell(name)).order == 4


def test_a_line_particle_knows_its_lines_and_no_bounding_face(clp_data):
    """The masks the remeshing and the welding read are the same whichever faces carry the lines."""
    seeds = [Simulation(Settings(cell=name, mode="soap", size=1.0, **SCHEDULE)).net for name in VARIANTS]
    for net in seeds:
        check_disk(load_cell(NO_FACE), net, UNIT, chart=False)
        assert list(net.kind) == [FIXED] * 6 + [FREE]
        assert (net.on_faces == 0).all()
        # each corner on its two lines: H0 on L50 and L01, ...
        assert [int(b) for b in net.on_segments[:6]] == [(1 << 5) | 1] + [3 << i for i in range(5)]
    np.testing.assert_array_equal(seeds[0].on_segments, seeds[1].on_segments)


def test_a_boundary_spring_on_no_mirror_and_no_line_is_refused(clp_data):
    net = Simulation(Settings(cell="CLP", mode="soap", size=1.0, **SCHEDULE)).net
    on_segments = net.on_segments.copy()
    on_segments[1] = 0  # H1 off its lines: the springs H0-H1 and H1-H2 lie on nothing
    net = replace(net, on_segments=on_segments)
    with pytest.raises(TopologyError, match="2 boundary springs lie on no mirror and no straight line"):
        check_disk(load_cell("CLP"), net, UNIT, chart=False)


@pytest.mark.parametrize("name", VARIANTS)
def test_clp_grows_with_its_lines_held(clp_data, name):
    sim = grown(name)
    net = sim.net
    assert np.isfinite(net.positions).all()
    m = sim.metrics()
    assert m["converged"] and m["hessian_index"] == 0
    assert sim.state.particle_count > 800
    assert 0 < m["area_error"] < AREA_TOLERANCE, m["area_error"]  # the discrete area is above the exact
    # the corners stay fixed, the other particles of the hexagon on their lines
    np.testing.assert_array_equal(net.positions[:6], np.array(list(HEXAGON.values()), float))
    for s, (p0, p1) in enumerate(sim.cell.segment_ends):
        on = net.positions[(net.kind == SEGMENT) & (net.constraint == s)]
        assert len(on) >= 15  # L/a = 0.024 on a line of a/2
        u = (p1 - p0) / np.linalg.norm(p1 - p0)
        off_line = (on - p0) - np.outer((on - p0) @ u, u)
        assert np.linalg.norm(off_line, axis=1).max() <= LINE_TOLERANCE
        assert ((on - p0) @ u >= 0).all() and ((on - p0) @ u <= 0.5).all()


def test_clp_has_the_same_area_whichever_faces_carry_its_lines(clp_data):
    two, none = (grown(name).metrics()["area_per_unit_cell"] for name in VARIANTS)
    # the variants hold the same particles on the same elements (measured: the same net, bit for bit)
    assert abs(two - none) <= 1e-3 * abs(two - CLP_AREA), (two, none)


@pytest.mark.parametrize("name", VARIANTS)
def test_the_welded_clp_module_is_one_disk(clp_data, name):
    """The four copies in [-a/2, a/2]^3 are welded along the lines they share (the half-turns' seams)."""
    sim = grown(name)
    mesh = reflect(sim.cell, sim.state, sim.size)
    assert len(mesh.faces) == 4 * len(sim.state.triangles)
    topology = mesh_topology(len(mesh.vertices), mesh.faces)
    assert topology.manifold and topology.euler_characteristic == 1 and len(topology.boundary_loops) == 1
