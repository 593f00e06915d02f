"""Schwarz CLP: the minimal disk on the skew hexagon of six straight lines (core/model/cells/CLP.json),
grown in the soap mode with D's schedule from its seven-particle seed and proved on the converged runs:
area, O(h^2), the fixed corners and the lines, the module on the cube and on the 3-torus, embedding,
the Hessian index, and the command line's report with six standard lengths."""

import json
import subprocess
import sys

import numpy as np
import pytest

from tpms_grower.core.model.cells import FIXED, FREE, SEGMENT, load_cell
from tpms_grower.core.model.group import group_closure
from tpms_grower.core.model.mesh import edge_incidence
from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.product.metrics import intersecting_triangle_pairs, mesh_topology
from tpms_grower.core.product.symmetry import reflect
from test_soap import grown

AREA = 1.7816507  # per cubic cell of edge 1 (catalogue.md: Surface Evolver, Richardson)
HEXAGON = np.array([[0, 0, 0], [0, 0, 0.5], [0.5, 0, 0.5], [0.5, 0, 0], [0.5, 0.5, 0], [0, 0.5, 0]])
LINE_TOLERANCE = 1e-12  # units of a


class Runs(dict):
    """The halving series L/a = 0.024, 0.012 (the default preset), 0.006, 0.003 (the fine preset), each
    grown when a test first asks for it (the fine one takes about 13 s: its tests are in the slow list)."""

    SERIES = {"coarse": ("CLP", 0.024), "default": ("CLP", None), "finer": ("CLP", 0.006), "fine": ("CLP-fine", None)}

    def __missing__(self, name):
        self[name] = grown(*self.SERIES[name])
        return self[name]


@pytest.fixture(scope="module")
def runs():
    return Runs()


def test_the_seed_is_the_hexagon_and_its_centre():
    cell = load_cell("CLP")
    assert cell.title == "Schwarz CLP" and cell.reference_area == AREA and cell.copies_per_unit_cell == 4
    assert [p.kind for p in cell.seed] == [FIXED] * 6 + [FREE]
    np.testing.assert_array_equal([p.position for p in cell.seed[:6]], HEXAGON)
    assert list(cell.segment_names) == ["L01", "L12", "L23", "L34", "L45", "L50"] and not cell.face_is_mirror.any()
    assert group_closure(cell).order == cell.group_order == 4
    assert cell.thesis_unavailable is None and cell.curvature_grid is None


@pytest.mark.parametrize("quality,tolerance", [("default", 1e-4), ("fine", 1e-5)])
def test_area_per_unit_cell_within_the_preset_tolerance(runs, quality, tolerance):
    m = runs[quality].metrics()
    assert m["converged"] is True and m["finished"] is True
    assert 0 < m["area_error"] <= tolerance, m["area_error"]  # the discrete area is above the exact


def test_area_error_falls_like_h_squared(runs):
    names = ["coarse", "default", "finer", "fine"]
    lengths = [runs[n].metrics()["ideal_length"] for n in names]
    assert all(coarse == pytest.approx(2 * fine) for coarse, fine in zip(lengths, lengths[1:]))
    errors = [runs[n].metrics()["area_error"] for n in names]
    for coarse, fine in zip(errors, errors[1:]):  # measured: 4.13, 4.02, 4.00
        assert 3.6 <= coarse / fine <= 4.4, errors


@pytest.mark.parametrize("quality", ["default", "fine"])
def test_corners_exact_and_the_lines_held(runs, quality):
    sim = runs[quality]
    net, a = sim.net, sim.size
    assert list(net.kind[:6]) == [FIXED] * 6 and (net.kind[6:] != FIXED).all()
    np.testing.assert_array_equal(net.positions[:6], HEXAGON)  # in units of a: exact
    np.testing.assert_array_equal(sim.state.positions[:6], HEXAGON * a)
    for s, (p0, p1) in enumerate(sim.cell.segment_ends):
        on = net.positions[(net.kind == SEGMENT) & (net.constraint == s)]
        assert len(on) >= 40  # L/a = 0.012 on a line of a/2
        u = (p1 - p0) / np.linalg.norm(p1 - p0)
        off_line = (on - p0) - np.outer((on - p0) @ u, u)
        assert np.linalg.norm(off_line, axis=1).max() <= LINE_TOLERANCE
    m = sim.metrics()
    assert m["constraint_residual_max_a"] <= LINE_TOLERANCE and m["mean_curvature_max_a"] <= 1e-6
    assert m["corners_a"] == {}  # no cell edge holds a single sliding corner


@pytest.mark.parametrize("quality", ["default", "fine"])
def test_hessian_index_is_zero(runs, quality):
    assert runs[quality].metrics()["hessian_index"] == 0


def test_module_on_the_cube_and_on_the_3_torus(runs):
    sim = runs["coarse"]  # the topology does not depend on the resolution
    mesh = reflect(sim.cell, sim.state, sim.size)
    assert len(mesh.faces) == 4 * len(sim.state.triangles)
    top = mesh_topology(len(mesh.vertices), mesh.faces)
    assert top.manifold and top.euler_characteristic == 1 and len(top.boundary_loops) == 1
    # modulo a: closed, every edge on two triangles, but the translations by a swap the sides (as D's),
    # so the copies' windings disagree: a non-orientable quotient with chi = -2
    torus = reflect(sim.cell, sim.state, sim.size, periodic=True)
    _, uses, disagree = edge_incidence(torus.faces)
    assert (uses == 2).all() and disagree
    assert mesh_topology(len(torus.vertices), torus.faces).euler_characteristic == -2
    # modulo 2a the windings agree: a closed orientable surface of chi = -16 (genus 9), 8 times the
    # quotient's; the side-preserving lattice's cell is twice the cube: chi = -4, genus 3
    torus = reflect(sim.cell, sim.state, sim.size, (2, 2, 2), periodic=True)
    top = mesh_topology(len(torus.vertices), torus.faces)
    assert top.manifold and top.boundary_loops == [] and top.euler_characteristic == -16


def test_module_is_embedded(runs):
    sim = runs["default"]
    mesh = reflect(sim.cell, sim.state, sim.size)
    assert len(intersecting_triangle_pairs(mesh.vertices, mesh.faces)) == 0
    # the check finds intersections: a copy of the patch moved by about a mean edge crosses it
    st = sim.state
    shifted = np.concatenate([st.positions, st.positions + np.array([0.011, 0.004, 0.007]) * sim.size])
    both = np.concatenate([st.triangles, st.triangles + st.particle_count])
    assert len(intersecting_triangle_pairs(shifted, both)) > 0


def test_cli_grows_the_default_preset_with_six_standard_lengths(tmp_path):
    out = tmp_path / "o"
    result = subprocess.run([sys.executable, "-m", "tpms_grower", "grow", "--preset", "CLP", "--standard-lengths", "6",
                             "--out", str(out)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    report = json.loads((out / "report.json").read_text())
    assert (report["cell"], report["preset"], report["converged"]) == ("CLP", "CLP", True)
    assert 0 < report["area_error"] <= 1e-4 and report["hessian_index"] == 0
    assert (report["module_euler_characteristic"], report["module_boundary_loops"]) == (1, 1)
    assert report["module_manifold"] is True and report["module_triangles"] == 4 * report["triangles"]
    expected = json.loads(open(load_preset.__globals__["PRESET_DIR"] / "CLP.json").read())["expected_particles"]
    assert abs(report["particles"] - expected) <= 0.05 * expected
    f = report["fabrication"]
    assert f["reference_surface"].startswith("preset CLP-fine grown")
    # measured 0.914 and 0.981: the preset's tighter spacing (CV 0.091; 0.879 with D's spacing settings)
    assert f["share_within_1pct"] >= 0.90 and f["share_within_3pct"] >= 0.95, f
    # the kit stays on the fine surface; its area moves by less than the net's own error (measured
    # -1.7e-6 on numpy 1.26, +1.3e-5 on numpy 2.5, whose net has 4 393 particles, not 4 510)
    assert f["surface_distance_max_a"] <= 1e-5 and abs(f["area_change"]) <= report["area_error"], f


def test_the_thesis_grows_it_too(tmp_path):
    """The disk is a graph over the plane normal to (0, 1, 1) (its boundary projects one to one onto the
    rectangle's: Rado), so the thesis's projected Delaunay triangulates it: CLP-thesis."""
    out = tmp_path / "o"
    result = subprocess.run([sys.executable, "-m", "tpms_grower", "grow", "--cell", "clp", "--mode", "thesis",
                             "--out", str(out)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    report = json.loads((out / "report.json").read_text())
    assert (report["preset"], report["mode"], report["converged"]) == ("CLP-thesis", "thesis", True)
    assert 0 < report["area_error"] <= 0.025  # the springs' error at L/a = 0.062 (measured +1.77 %)
    assert (report["module_euler_characteristic"], report["module_boundary_loops"], report["module_manifold"]) == \
        (1, 1, True)
    assert report["constraint_residual_max_a"] <= 1e-12
