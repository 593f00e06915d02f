"""Neovius C(P) and Schoen's batwing (P's cell K with b-c held), Schoen's I-WP (cell K, four sliding
corners) and F-RD (the tetrahedron |y| <= x <= z <= a/4), grown in the soap mode from a seed of a few
particles placed from cells.md's and catalogue.md's facts, and proved on the converged runs: area,
O(h^2), the corners, the mirrors, the topology on the cube and the 3-torus, embedding and the Hessian
index (0 for Neovius, a minimum; 1 for the batwing, I-WP and F-RD, saddles)."""

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import eigsh

from tpms_grower.core.model.cells import FIXED, load_cell
from tpms_grower.core.product.metrics import intersecting_triangle_pairs, mesh_topology
from tpms_grower.core.model.errors import SettingsError
from tpms_grower.core.model.settings import Settings, load_preset
from tpms_grower.core.product.simulation import Simulation
from tpms_grower.core.soap.shape import AreaNewton
from tpms_grower.core.product.symmetry import reflect
from test_soap import grown

# cells.md and catalogue.md: the corners (units of a) and their tolerance, area, fixed seed particles,
# copies in the module, topology (the module on the cube: Euler characteristic, boundary loops and where
# they lie; on the 3-torus), index; "half_turn" bounds the corner pair's half-turn residual (exact where
# the soap mode solves half the patch and unfolds it, I-WP solves it whole), None where no pair is checked;
# "ratio" bounds the area error's fall per halving of L (the batwing's first halving gives 3.5)
FACTS = {
    "NEOVIUS": dict(area=3.5104781, corners={"OF": (0, 0, 0.4094327), "EV": (0.5, 0.0905673, 0.5)}, corner_tol=1e-4,
                    fixed=["b", "c"], copies=48, cube_chi=-10, loops=12, loops_around="edge midpoints",
                    torus_chi=-16, index=0, seed=5, half_turn=1e-12, thesis="not a graph over", ratio=(3, 5)),
    "BATWING": dict(area=5.0055061, corners={"OF": (0, 0, 0.2556549), "EV": (0.5, 0.2443451, 0.5),
                                             "Ob": (0.1654922,) * 3, "bV": (0.3345078,) * 3}, corner_tol=1e-4,
                    fixed=["b", "c"], copies=48, cube_chi=-42, loops=12, loops_around="edge midpoints",
                    torus_chi=-48, index=1, seed=6, half_turn=1e-12, thesis="not a graph over", ratio=(3, 5)),
    # genus 7 (chi -12 on the 3-torus); on the cube one loop around each of its corners
    "IWP": dict(area=3.4641016, corners={"OF": (0, 0, 0.333333), "FV": (0.225216, 0.225216, 0.5),
                                         "EV": (0.5, 0.166667, 0.5), "OE": (0.274784, 0, 0.274784)}, corner_tol=1e-4,
                fixed=[], copies=48, cube_chi=-6, loops=8, loops_around="corners",
                torus_chi=-12, index=1, seed=5, half_turn=1e-5, thesis="springs hold no area term", ratio=(3.6, 4.4)),
    # genus 21 (chi -40); 192 copies of the tetrahedron |y| <= x <= z <= a/4 placed in the cube
    "FRD": dict(area=4.769965, corners={"OF'": (0, 0, 0.15690), "OV": (0.0765,) * 3, "VV'": (0.25, -0.0213, 0.25),
                                        "F'V'": (0.0605, -0.0605, 0.25)}, corner_tol=2e-4,
                fixed=[], copies=192, cube_chi=-32, loops=12, loops_around=None,
                torus_chi=-40, index=1, seed=5, half_turn=None, thesis="springs hold no area term", ratio=(3.6, 4.4)),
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


FAST = ["FRD", "IWP"]  # the cells with a -fast preset (curvature sizing, no spacing rounds)


@pytest.fixture(scope="module")
def fast_metrics():
    return {cell: grown(f"{cell}-fast").metrics() for cell in FAST}


@pytest.mark.parametrize("cell", FAST)
def test_the_fast_preset_reaches_the_default_presets_error(metrics, fast_metrics, cell):
    # the time it takes against Surface Evolver's is benchmarks/bench_cells.py's (docs/benchmarks.md)
    fast, default = fast_metrics[cell], metrics[cell]["default"]
    assert fast["converged"] is True and fast["finished"] is True
    assert 0 < fast["area_error"] <= default["area_error"], (fast["area_error"], default["area_error"])
    assert fast["hessian_index"] == FACTS[cell]["index"] and fast["mirror_angle_max_deg"] <= 1.5
    assert fast["corners_a"].keys() == FACTS[cell]["corners"].keys()
    for segment, exact in FACTS[cell]["corners"].items():
        assert np.abs(np.array(fast["corners_a"][segment]) - exact).max() <= FACTS[cell]["corner_tol"], segment


def module_of(sim, periodic=False):
    return reflect(sim.cell, sim.state, sim.size, periodic=periodic)


@pytest.mark.parametrize("cell", CELLS)
def test_the_seed_is_a_few_particles_from_the_cells_facts(cell):
    c = load_cell(cell)
    assert len(c.seed) == FACTS[cell]["seed"] <= 12
    assert [p.name for p in c.seed if p.kind == FIXED] == FACTS[cell]["fixed"]
    assert c.reference_area == FACTS[cell]["area"] and c.group_order == FACTS[cell]["copies"]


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
        assert FACTS[cell]["ratio"][0] <= coarse / fine <= FACTS[cell]["ratio"][1], errors


@pytest.mark.parametrize("cell,quality", [(c, q) for c in CELLS for q in ("default", "fine")])
def test_corners_at_their_positions(metrics, cell, quality):
    m = metrics[cell][quality]
    assert m["corners_a"].keys() == FACTS[cell]["corners"].keys()  # one particle on each, none elsewhere
    for segment, exact in FACTS[cell]["corners"].items():
        assert np.abs(np.array(m["corners_a"][segment]) - exact).max() <= FACTS[cell]["corner_tol"], segment
    if FACTS[cell]["half_turn"] is None:
        assert "half_turn_residual" not in m
    else:
        assert m["half_turn_residual"] <= FACTS[cell]["half_turn"]  # q1.z + q1'.y = a/2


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
    a, facts = sim.size, FACTS[cell]
    mesh = module_of(sim)
    assert len(mesh.faces) == facts["copies"] * len(sim.state.triangles)
    top = mesh_topology(len(mesh.vertices), mesh.faces)
    assert top.manifold and top.euler_characteristic == facts["cube_chi"] and len(top.boundary_loops) == facts["loops"]
    centres = np.array([mesh.vertices[loop].mean(axis=0) for loop in top.boundary_loops])
    if facts["loops_around"] == "edge midpoints":
        # one loop around each of the cube's 12 edge midpoints
        grid = np.array(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1])).reshape(3, -1).T
        midpoints = grid[np.count_nonzero(grid, axis=1) == 2] * a / 2
        nearest = np.linalg.norm(centres[:, None] - midpoints[None], axis=2).argmin(axis=1)
        assert sorted(nearest.tolist()) == list(range(12))
        # each loop is symmetric about the plane through its midpoint across its cube edge (the edge's axis is
        # the midpoint's zero coordinate)
        edge_axis = np.argmin(np.abs(midpoints[nearest]), axis=1)
        assert np.abs(centres[np.arange(12), edge_axis]).max() <= 1e-9 * a
    elif facts["loops_around"] == "corners":
        # one loop around each of the cube's 8 corners, centred on its body diagonal
        octants = {tuple(np.sign(c).astype(int)) for c in centres}
        assert len(octants) == 8 and np.ptp(np.abs(centres), axis=1).max() <= 1e-9 * a
    torus = module_of(sim, periodic=True)
    top = mesh_topology(len(torus.vertices), torus.faces)
    assert top.manifold and top.boundary_loops == [] and top.euler_characteristic == facts["torus_chi"]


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
def test_hessian_index_in_the_metrics(metrics, cell, quality):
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


def test_the_index_of_a_net_whose_factorization_pivots_is_counted_from_its_eigenvalues():
    # I-WP on P's first three levels (no saddle schedule): a 22-particle net whose LDL^T factorization
    # swaps a pivot, so U's diagonal gives no inertia; the index comes from the dense eigenvalues
    name, settings = load_preset("P")
    sim = Simulation(replace(settings, cell="IWP", length_levels=settings.length_levels[:3], subdivided_levels=0))
    sim.run()
    newton, values, matrix, X = hessian_of(sim)
    newton.factor(values, X)
    assert not np.array_equal(newton.lu.perm_r, newton.lu.perm_c)
    expected = int((np.linalg.eigvalsh(matrix.toarray()) < 0).sum())
    assert sim.metrics()["hessian_index"] == expected == newton.negative_eigenvalues(values, X)


@pytest.mark.parametrize("cell", CELLS)
def test_thesis_mode_is_refused_with_its_reason(tmp_path, cell):
    with pytest.raises(SettingsError, match=FACTS[cell]["thesis"]):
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
    for segment, exact in FACTS[cell]["corners"].items():
        assert np.abs(np.array(report["corners_a"][segment]) - exact).max() <= FACTS[cell]["corner_tol"], segment
    assert report["mirror_angle_max_deg"] <= 1.5
    assert (report["module_euler_characteristic"], report["module_boundary_loops"]) == (FACTS[cell]["cube_chi"],
                                                                                        FACTS[cell]["loops"])
    assert report["module_manifold"] is True
    assert report["module_triangles"] == FACTS[cell]["copies"] * report["triangles"]
    expected = json.loads(open(load_preset.__globals__["PRESET_DIR"] / f"{cell}.json").read())["expected_particles"]
    assert abs(report["particles"] - expected) <= 0.05 * expected
