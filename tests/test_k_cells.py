"""Neovius C(P) and Schoen's batwing: P's cell K with b-c held, grown in the soap mode from a seed
of a few particles placed from cells.md's facts, and proved on the converged runs: area, O(h^2), the
corners, the mirrors, the topology on the cube and the 3-torus, embedding and the Hessian index (0 for
Neovius, a minimum; 1 for the batwing, a saddle)."""

import json
import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import eigsh

from tpms_grower.core.model.cells import FIXED, load_cell
from tpms_grower.core.product.metrics import intersecting_triangle_pairs, mesh_topology
from tpms_grower.core.model.errors import SettingsError
from tpms_grower.core.model.settings import Settings, load_preset
from tpms_grower.core.soap.shape import AreaNewton
from tpms_grower.core.product.symmetry import reflect
from test_soap import grown

# cells.md: the corners (units of a), area, topology, index
FACTS = {
    "NEOVIUS": dict(area=3.5104781, corners={"OF": (0, 0, 0.4094327), "EV": (0.5, 0.0905673, 0.5)},
                    cube_chi=-10, torus_chi=-16, index=0, seed=5),
    "BATWING": dict(area=5.0055061, corners={"OF": (0, 0, 0.2556549), "EV": (0.5, 0.2443451, 0.5),
                                             "Ob": (0.1654922,) * 3, "bV": (0.3345078,) * 3},
                    cube_chi=-42, torus_chi=-48, index=1, seed=6),
}
CELLS = sorted(FACTS)


@pytest.fixture(scope="module")
def runs():
    """Per cell the halving series L/a = 0.0112, 0.0056, 0.0028 (the default preset), 0.0014 (fine)."""
    return {cell: {"coarser": grown(cell, 0.0112), "coarse": grown(cell, 0.0056), "default": grown(cell),
                   "fine": grown(f"{cell}-fine")} for cell in CELLS}


@pytest.fixture(scope="module")
def metrics(runs):
    return {cell: {name: sim.metrics() for name, sim in series.items()} for cell, series in runs.items()}


def module_of(sim, periodic=False):
    return reflect(sim.cell, sim.state, sim.size, periodic=periodic)


@pytest.mark.parametrize("cell", CELLS)
def test_the_seed_is_a_few_particles_from_the_cells_facts(cell):
    c = load_cell(cell)
    assert len(c.seed) == FACTS[cell]["seed"] <= 12
    assert [p.name for p in c.seed if p.kind == FIXED] == ["b", "c"]
    assert c.reference_area == FACTS[cell]["area"] and c.group_order == 48


@pytest.mark.parametrize("cell,quality,tolerance", [(c, q, t) for c in CELLS for q, t in (("default", 1e-4),
                                                                                             ("fine", 1e-5))])
def test_area_per_unit_cell_within_the_preset_tolerance(metrics, cell, quality, tolerance):
    m = metrics[cell][quality]
    assert m["converged"] is True and m["finished"] is True
    assert 0 < m["area_error"] <= tolerance, m["area_error"]


@pytest.mark.parametrize("cell", CELLS)
def test_area_error_falls_like_h_squared(metrics, cell):
    names = ["coarse", "default", "fine"]
    lengths = [metrics[cell][n]["ideal_length"] for n in names]
    assert lengths[0] == pytest.approx(2 * lengths[1]) and lengths[1] == pytest.approx(2 * lengths[2])
    errors = [metrics[cell][n]["area_error"] for n in names]
    for coarse, fine in zip(errors, errors[1:]):
        assert 3 <= coarse / fine <= 5, errors


@pytest.mark.parametrize("cell,quality", [(c, q) for c in CELLS for q in ("default", "fine")])
def test_corners_at_their_positions(metrics, cell, quality):
    m = metrics[cell][quality]
    assert m["corners_a"].keys() == FACTS[cell]["corners"].keys()  # one particle on each, none elsewhere
    for segment, exact in FACTS[cell]["corners"].items():
        assert np.abs(np.array(m["corners_a"][segment]) - exact).max() <= 1e-4, segment
    assert m["half_turn_residual"] <= 1e-12  # q1.z + q1'.y = a/2


@pytest.mark.parametrize("cell,quality", [(c, q) for c in CELLS for q in ("default", "fine")])
def test_boundary_on_the_mirrors_at_right_angles(metrics, cell, quality):
    # the angle falls like the edge length times the curvature (about 16/a at Neovius's neck by c and
    # the batwing's lobe tip, P's: about 4/a): the presets' curvature sizing (the batwing) or curvature-line
    # grid (Neovius) shortens the edges there
    m = metrics[cell][quality]
    assert m["boundary_distance_max_a"] <= 1e-12 and m["constraint_residual_max_a"] <= 1e-12
    assert m["mirror_angle_max_deg"] <= (1.5 if quality == "default" else 0.5)
    assert m["mean_curvature_max_a"] <= 1e-6


@pytest.mark.parametrize("cell", CELLS)
def test_module_on_the_cube_and_on_the_3_torus(runs, cell):
    sim = runs[cell]["coarser"]  # the topology does not depend on the resolution
    a = sim.size
    mesh = module_of(sim)
    assert len(mesh.faces) == 48 * len(sim.state.triangles)
    top = mesh_topology(len(mesh.vertices), mesh.faces)
    assert top.manifold and top.euler_characteristic == FACTS[cell]["cube_chi"] and len(top.boundary_loops) == 12
    # one loop around each of the cube's 12 edge midpoints
    grid = np.array(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1])).reshape(3, -1).T
    midpoints = grid[np.count_nonzero(grid, axis=1) == 2] * a / 2
    centres = np.array([mesh.vertices[loop].mean(axis=0) for loop in top.boundary_loops])
    nearest = np.linalg.norm(centres[:, None] - midpoints[None], axis=2).argmin(axis=1)
    assert sorted(nearest.tolist()) == list(range(12))
    # each loop is symmetric about the plane through its midpoint across its cube edge (the edge's axis is
    # the midpoint's zero coordinate)
    edge_axis = np.argmin(np.abs(midpoints[nearest]), axis=1)
    assert np.abs(centres[np.arange(12), edge_axis]).max() <= 1e-9 * a
    torus = module_of(sim, periodic=True)
    top = mesh_topology(len(torus.vertices), torus.faces)
    assert top.manifold and top.boundary_loops == [] and top.euler_characteristic == FACTS[cell]["torus_chi"]


@pytest.mark.parametrize("cell", CELLS)
def test_module_is_embedded(runs, cell):
    sim = runs[cell]["coarser"]
    mesh = module_of(sim)
    assert len(intersecting_triangle_pairs(mesh.vertices, mesh.faces)) == 0
    # the check finds intersections: a copy of the patch moved by about a mean edge crosses it
    st = sim.state
    shifted = np.concatenate([st.positions, st.positions + np.array([0.013, 0.005, 0.009]) * sim.size])
    both = np.concatenate([st.triangles, st.triangles + st.particle_count])
    assert len(intersecting_triangle_pairs(shifted, both)) > 0


def hessian_of(sim):
    eng = sim.engine
    p = eng.patch
    X, T, kind, cid = p.positions, p.triangles, p.kind, p.constraint
    newton = AreaNewton(eng.geometry, T, kind, cid, 1.0)
    values = newton.hessian(newton.gradient(X)[3])
    return newton, values, sp.csc_matrix((values, newton.indices, newton.indptr), shape=(newton.m, newton.m)), X


@pytest.mark.parametrize("cell,quality", [(c, q) for c in CELLS for q in ("default", "fine")])
def test_hessian_index_with_b_c_held(metrics, cell, quality):
    assert metrics[cell][quality]["hessian_index"] == FACTS[cell]["index"]


@pytest.mark.parametrize("cell", CELLS)
def test_the_inertia_count_agrees_with_the_eigenvalues(runs, cell):
    # on the coarser run the Hessian is small enough for a dense eigensolver: an independent count
    newton, values, matrix, X = hessian_of(runs[cell]["coarser"])
    eigenvalues = np.linalg.eigvalsh(matrix.toarray())
    assert int((eigenvalues < 0).sum()) == FACTS[cell]["index"] == newton.negative_eigenvalues(values, X)
    # and on the default run, shift-invert Lanczos: the lowest eigenvalues, negative ones included
    newton, values, matrix, X = hessian_of(runs[cell]["default"])
    lowest = eigsh(matrix, k=4, sigma=min(1.5 * eigenvalues.min(), -1e-9), which="LM", return_eigenvectors=False)
    assert int((lowest < 0).sum()) == FACTS[cell]["index"] and (np.sort(lowest)[FACTS[cell]["index"]:] > 0).all()
    # a shift past the next eigenvalues adds exactly as many to the count
    shift = 0.5 * np.sort(lowest)[FACTS[cell]["index"]:][1:3].sum()
    diagonal = newton.indices == np.repeat(np.arange(newton.m), np.diff(newton.indptr))
    assert newton.negative_eigenvalues(values - shift * diagonal, X) == FACTS[cell]["index"] + 2


@pytest.mark.parametrize("cell", CELLS)
def test_thesis_mode_is_refused_with_its_reason(tmp_path, cell):
    with pytest.raises(SettingsError, match="not a graph over"):
        Settings(cell=cell, mode="thesis").validated()
    result = subprocess.run([sys.executable, "-m", "tpms_grower", "grow", "--cell", cell.lower(), "--mode", "thesis",
                             "--out", str(tmp_path / "out")], capture_output=True, text=True)
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
    assert f"thesis mode is not available for cell {cell}" in result.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("cell", CELLS)
def test_cli_grows_the_default_preset(tmp_path, cell):
    out = tmp_path / "o"
    result = subprocess.run([sys.executable, "-m", "tpms_grower", "grow", "--cell", cell, "--out", str(out)],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    report = json.loads((out / "report.json").read_text())
    assert (report["cell"], report["preset"], report["converged"]) == (cell, cell, True)
    assert 0 < report["area_error"] <= 1e-4 and report["hessian_index"] == FACTS[cell]["index"]
    assert abs(report["corners_a"]["OF"][2] - FACTS[cell]["corners"]["OF"][2]) <= 1e-4
    assert report["mirror_angle_max_deg"] <= 1.5
    assert (report["module_euler_characteristic"], report["module_boundary_loops"]) == (FACTS[cell]["cube_chi"], 12)
    assert report["module_manifold"] is True and report["module_triangles"] == 48 * report["triangles"]
    expected = json.loads(open(load_preset.__globals__["PRESET_DIR"] / f"{cell}.json").read())["expected_particles"]
    assert abs(report["particles"] - expected) <= 0.05 * expected
