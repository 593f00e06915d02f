"""The soap mode: true minimal surfaces, checked against the exact figures on converged runs."""

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from tpms_grower.core.model.cells import FIXED, FREE, FACE, SEGMENT, load_cell
from tpms_grower.core.model.mesh import edge_incidence
from tpms_grower.core.product.metrics import mesh_topology
from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.model.errors import SolverDiverged
from tpms_grower.core.product.simulation import Simulation
from tpms_grower.core.model.state import seed_state
from tpms_grower.core.model.group import group_closure
from tpms_grower.core.product.symmetry import reflect
from tpms_grower.core.model.disk import check_disk, spring_lengths

EXACT_T = 0.350181473514
SHAPE_KEYS = {"converged", "convergence_criterion", "mean_curvature_rms_a", "mean_curvature_max_a",
              "boundary_distance_max_a", "mirror_angle_max_deg"}


def grown(preset, target=None):
    settings = load_preset(preset)[1]
    if target is not None:
        settings = settings.with_target(target)
    sim = Simulation(settings)
    sim.run()
    return sim


@pytest.fixture(scope="session")
def soap_runs():
    """Every converged run the checks below share, grown once per session (about 5 s)."""
    return {
        "P": grown("P"), "P-fine": grown("P-fine"), "D": grown("D"), "D-fine": grown("D-fine"),
        "P-coarse": grown("P", 0.012), "D-coarse": grown("D", 0.012),
        "P-finer": grown("P", 0.003),  # the third resolution of the halving series 0.012, 0.006, 0.003
        "P-fast": grown("P-fast"), "D-fast": grown("D-fast"),
        "P-fast-coarse": grown("P-fast", 0.012), "P-fast-finer": grown("P-fast", 0.003),
    }


@pytest.fixture(scope="session")
def soap_metrics(soap_runs):
    return {name: sim.metrics() for name, sim in soap_runs.items()}


def reflected(sim, counts=(1, 1, 1)):
    st = sim.state
    return reflect(sim.cell, st, sim.size, counts)


# --- accuracy -----------------------------------------------------------------------------------
@pytest.mark.parametrize("name,tolerance", [("P", 1e-4), ("D", 1e-4), ("P-fine", 5e-6), ("D-fine", 7e-6),
                                            ("P-fast", 1e-4), ("D-fast", 1e-4)])
def test_area_per_unit_cell_is_within_the_preset_tolerance(soap_metrics, name, tolerance):
    m = soap_metrics[name]
    assert m["converged"] is True and m["finished"] is True
    assert abs(m["area_error"]) <= tolerance, m["area_error"]
    assert m["area_error"] > 0  # a discrete surface inscribed in the exact one has more area, not less


@pytest.mark.parametrize("runs", [("P-coarse", "P", "P-finer"), ("D-coarse", "D", "D-fine"),
                                  ("P-fast-coarse", "P-fast", "P-fast-finer")])
def test_area_error_falls_like_h_squared(soap_metrics, runs):
    errors = [soap_metrics[r]["area_error"] for r in runs]
    lengths = [soap_metrics[r]["ideal_length"] for r in runs]
    assert lengths[0] == pytest.approx(2 * lengths[1]) and lengths[1] == pytest.approx(2 * lengths[2])
    for coarse, fine in zip(errors, errors[1:]):
        assert 3 <= coarse / fine <= 5, errors


@pytest.mark.parametrize("name", ["P", "D", "P-fine", "D-fine", "P-fast", "D-fast"])
def test_a_preset_grows_the_particles_it_expects(soap_metrics, name):
    expected = json.loads(load_preset_path(name).read_text())["expected_particles"]
    assert abs(soap_metrics[name]["particles"] - expected) <= 0.02 * expected, soap_metrics[name]["particles"]


def test_p_corner_and_half_turn(soap_metrics):
    assert abs(soap_metrics["P"]["d_t"] - EXACT_T) <= 1e-4
    assert abs(soap_metrics["P-fine"]["d_t"] - EXACT_T) <= 1e-5
    for name in ("P", "P-fine"):
        assert soap_metrics[name]["half_turn_residual"] <= 1e-9


@pytest.mark.parametrize("name,angle", [("P", 1.5), ("D", 1.5), ("P-fine", 0.5), ("D-fine", 0.5), ("P-fast", 1.5),
                                        ("D-fast", 1.5)])
def test_boundary_particles_on_their_elements_and_mirrors_met_at_right_angles(soap_runs, soap_metrics, name, angle):
    m = soap_metrics[name]
    assert m["boundary_distance_max_a"] <= 1e-12
    assert m["constraint_residual_max_a"] <= 1e-12
    assert m["mirror_angle_max_deg"] <= angle
    assert m["mean_curvature_max_a"] <= 1e-6  # the solver's own residual, in curvature units


def test_the_state_is_the_whole_quadrilateral_with_b_c_as_interior_feature_line(soap_runs):
    sim = soap_runs["P"]
    st, cell = sim.state, sim.cell
    check_disk(cell, st, sim.size)  # a valid disk, not folded in the chart
    bc = cell.segment_index("bc")
    on_line = (st.on_segments >> bc) & 1 == 1
    ends = st.springs[on_line[st.springs[:, 0]] & on_line[st.springs[:, 1]]]
    # the springs along b-c chain b to c and are all interior (two triangles each)

    edges, counts, _ = edge_incidence(st.triangles)
    key = {tuple(e): c for e, c in zip(edges.tolist(), counts.tolist())}
    assert len(ends) == int(on_line.sum()) - 1 and all(key[tuple(e)] == 2 for e in ends.tolist())
    p0, p1 = sim.constraints.segments[bc]
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    v = st.positions[on_line] - p0
    assert np.abs(v - (v @ u)[:, None] * u).max() <= 1e-12 * sim.size
    # every corner of the quadrilateral is there: p_a on OE and d on FV, b and c fixed
    for seg in ("OE", "FV"):
        assert ((st.kind == SEGMENT) & (st.constraint == cell.segment_index(seg))).sum() == 1
    assert (st.kind == FIXED).sum() == 2


# --- topology of the reflected surface ----------------------------------------------------------
def on_box_faces(vertices, lo, hi, a):
    return (np.isclose(vertices, lo, rtol=0, atol=1e-9 * a) | np.isclose(vertices, hi, rtol=0, atol=1e-9 * a)).any(axis=1)


def test_p_module_and_lattice(soap_runs):
    sim = soap_runs["P-coarse"]  # the topology does not depend on the resolution; the coarse run is quick
    a = sim.size
    mesh = reflected(sim)
    topology = mesh_topology(len(mesh.vertices), mesh.faces)
    assert topology.manifold and topology.euler_characteristic == -4
    loops = topology.boundary_loops
    assert len(loops) == 6
    assert all(on_box_faces(mesh.vertices[l], -a / 2, a / 2, a).all() for l in loops)
    lattice = reflected(sim, (2, 2, 2))
    topology = mesh_topology(len(lattice.vertices), lattice.faces)
    assert topology.manifold and topology.euler_characteristic == -32
    loops = topology.boundary_loops
    assert len(loops) == 24
    assert all(on_box_faces(lattice.vertices[l], -a / 2, 1.5 * a, a).all() for l in loops)


@pytest.mark.parametrize("name", ["D-coarse", "D"])
def test_d_module_is_one_disk_in_the_cube_centred_at_c(soap_runs, name):
    sim = soap_runs[name]
    a = sim.size
    mesh = reflected(sim)
    assert len(mesh.faces) == 48 * len(sim.state.triangles)
    assert mesh.vertices.min() >= -a / 4 - 1e-9 * a and mesh.vertices.max() <= 3 * a / 4 + 1e-9 * a
    topology = mesh_topology(len(mesh.vertices), mesh.faces)
    assert topology.manifold and topology.euler_characteristic == 1
    loops = topology.boundary_loops
    assert len(loops) == 1
    assert on_box_faces(mesh.vertices[loops[0]], -a / 4, 3 * a / 4, a).all()
    rounded = np.round(mesh.vertices / a, 9)
    assert len(np.unique(rounded, axis=0)) == len(mesh.vertices), "welding joined every seam copy"


def test_d_lattice_has_no_interior_boundary_edge(soap_runs):
    sim = soap_runs["D-coarse"]
    a = sim.size
    lattice = reflected(sim, (2, 2, 2))
    assert mesh_topology(len(lattice.vertices), lattice.faces).manifold
    edges, counts, _ = edge_incidence(lattice.faces)
    boundary = edges[counts == 1]
    assert len(boundary)
    assert on_box_faces(lattice.vertices[boundary.ravel()], -a / 4, 7 * a / 4, a).all()
    # consistent winding across the modules, whose translations swap the surface's sides
    directed = np.concatenate([lattice.faces[:, [0, 1]], lattice.faces[:, [1, 2]], lattice.faces[:, [2, 0]]])
    assert len(np.unique(directed, axis=0)) == len(directed)


def test_the_triangles_stay_well_shaped(soap_runs):
    from tpms_grower.core.model.mesh import triangle_angles

    for name in ("P", "D", "P-fine", "D-fine", "P-fast", "D-fast"):
        sim = soap_runs[name]
        assert triangle_angles(sim.state.positions, sim.state.triangles).min() >= 10.0, name


def test_a_soap_target_length_keeps_the_schedule_halving():
    for preset, target in (("P", 0.002), ("P", 0.0031), ("D-fine", 0.012), ("P-fine", 0.00088)):
        settings = load_preset(preset)[1]
        levels = settings.with_target(target).length_levels
        assert levels[-1] == target
        assert np.allclose(np.array(levels[:-1]) / np.array(levels[1:]), 2.0, rtol=1e-12, atol=0)
        # the nearest first length to the preset's, unless doubling past 0.5 (the longest spring)
        assert 2**-0.5 <= levels[0] / settings.length_levels[0] <= 2**0.5 or 2 * levels[0] > 0.5


@pytest.mark.parametrize("preset", ["P", "P-fast", "D", "BATWING"])
def test_a_soap_target_length_never_starts_the_schedule_above_the_longest_spring(preset):
    """``--length 0.0079`` on P rounded its schedule up to start at L/a = 0.506, which the settings then
    refused (longer than 0.5): every target length from the preset's first level down is grown."""
    settings = load_preset(preset)[1]
    for target in np.geomspace(0.0075, 0.0099, 13):
        levels = settings.with_target(float(target)).validated().length_levels
        assert levels[-1] == target and levels[0] <= 0.5 and levels[0] >= settings.length_levels[0] / 2 ** 1.5


def test_a_subdivided_level_splits_every_edge_of_the_level_before_once():
    """subdivided_levels: the level's remeshing is one midpoint subdivision (each triangle into four, the
    old particles where they were), the spacing figures carried over, and Newton converges from it."""
    from tpms_grower.core.model.mesh import edge_lengths
    from tpms_grower.core.soap.edge_topology import EdgeTopology
    from tpms_grower.core.soap.remesh import subdivide

    settings = replace(load_preset("P")[1], subdivided_levels=1, final_spacing_rounds=0, final_relax_iterations=0)
    sim = Simulation(settings)
    while sim.level < len(sim.levels) - 1:
        sim.step(1)
    engine = sim.engine
    before = engine.patch
    edges = len(EdgeTopology(before.triangles, len(before.positions)).E)
    assert [stage.func for stage in engine.remesh_stages(sim)] == [subdivide]
    sim.step(1)
    after = engine.patch
    assert (len(after.positions), len(after.triangles)) == (len(before.positions) + edges, 4 * len(before.triangles))
    assert np.array_equal(after.positions[:len(before.positions)], before.positions)
    old, new = (edge_lengths(p.positions, EdgeTopology(p.triangles, len(p.positions)).E) for p in (before, after))
    assert abs(new.mean() / old.mean() - 0.5) < 0.01  # every length halved: the same spacing figures
    assert abs(new.std() / new.mean() - old.std() / old.mean()) < 0.01
    sim.run()
    m = sim.metrics()
    assert m["converged"] and 0 < m["area_error"] <= 1e-4 and m["hessian_index"] == 0


# --- the D cell as data -------------------------------------------------------------------------
def test_d_cell_seed_base_plane_and_group():
    cell = load_cell("D")
    st = seed_state(cell, 1.0, hold_feature_line=True, rest_length=0.2)
    assert st.particle_count == 5 and st.spring_count == 8
    assert sorted(st.kind.tolist()) == sorted([FIXED, FIXED, FIXED, FACE, FREE])
    check_disk(cell, st, 1.0)  # counter-clockwise on the base plane x = 0, no chart
    assert not cell.chart and np.array_equal(cell.base_normal, [1, 0, 0])
    assert cell.surface_lines == (1 << cell.segment_index("AB")) | (1 << cell.segment_index("BC"))
    group = group_closure(cell)
    assert group.order == 48
    assert np.array_equal(cell.module_box, [[-0.25] * 3, [0.75] * 3]) and cell.lattice_period == 1.0


# --- convergence --------------------------------------------------------------------------------
@pytest.mark.parametrize("preset", ["P", "D"])
def test_ten_times_and_100_iterations_after_convergence_change_nothing(preset):
    sim = grown(preset)
    assert sim.engine.converged
    area = sim.metrics()["patch_area"]
    done = sim.iteration
    more = max(10 * done, 100)
    since = sim.engine.since_factor
    sim.polish(more)
    assert sim.iteration == done + more and sim.engine.since_factor == since + more  # Newton steps, taken
    m = sim.metrics()
    # the acceptance bound, and a hundred-iteration window: the area changes by <= 1e-10 over (at least)
    # 100 iterations after the run stopped on its 2-iteration window
    assert abs(m["patch_area"] / area - 1) <= 1e-6
    assert abs(m["patch_area"] / area - 1) <= 1e-10
    assert m["converged"] is True


def test_a_diverging_solver_stops_and_keeps_the_last_good_state(monkeypatch):
    sim = Simulation(load_preset("P")[1])
    sim.step(8)
    from tpms_grower.core.soap import shape

    solve = shape.AreaNewton.solve
    monkeypatch.setattr(shape.AreaNewton, "solve", lambda self, g: np.full_like(g, np.nan))
    with pytest.raises(SolverDiverged, match=r"diverged at iteration \d+; kept the last state that passed the "
                                             r"disk check \(iteration \d+\)"):
        sim.step(50)  # the next Newton step, after the level's remeshing steps
    assert sim.iteration < 8 + 50 and np.isfinite(sim.state.positions).all()
    check_disk(sim.cell, sim.state, sim.size, chart=False)
    kept = sim.snapshot()
    monkeypatch.setattr(shape.AreaNewton, "solve", solve)
    sim.run()  # the kept state grows on to the end
    assert sim.metrics()["converged"] and abs(sim.metrics()["area_error"]) < 1e-4
    again = Simulation.from_snapshot(sim.settings, kept)  # and it is a state a run resumes from
    again.run()
    assert np.array_equal(again.state.positions, sim.state.positions)


@pytest.mark.parametrize("preset,first", [("P", 3), ("P", 8), ("D", 7)])
def test_soap_snapshot_resumes_bit_identically(preset, first):
    settings = load_preset(preset)[1]
    straight = Simulation(settings)
    straight.step(first)
    straight.step(4)
    part = Simulation(settings)
    part.step(first)
    arrays = {k: np.array(v) for k, v in part.snapshot().items()}
    resumed = Simulation.from_snapshot(settings, arrays)
    resumed.step(4)
    a, b = straight.snapshot(), resumed.snapshot()
    assert a.keys() == b.keys()
    for key in a:  # D has no neck: its history logs NaN for the thesis's radius deviation
        assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), key


def test_the_net_is_a_valid_disk_after_every_iteration():
    sim = Simulation(load_preset("D")[1])
    while not sim.finished:
        sim.step(1)
        check_disk(sim.cell, sim.state, sim.size, chart=False)
        assert np.array_equal(sim.state.springs, np.unique(sim.state.springs, axis=0))


# --- spacing ------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["P", "D", "P-fine", "D-fine"])
def test_spacing_coefficient_of_variation_with_the_area_criterion_met(soap_metrics, name):
    m = soap_metrics[name]  # all spring lengths, boundary included
    assert m["length_cv"] <= 0.08 and abs(m["area_error"]) <= 1e-4 and m["converged"]


# --- the thesis mode reports the same figures ---------------------------------------------------
def test_thesis_mode_reports_the_shape_figures(grown_thesis):
    m = grown_thesis.metrics()
    assert SHAPE_KEYS | {"d_t", "half_turn_residual"} <= m.keys()
    assert m["mean_curvature_rms_a"] > 0.1  # springs do not make a minimal surface, and it shows
    assert m["mirror_angle_max_deg"] > 1.5
    assert abs(m["d_t"] - EXACT_T) > 1e-3


# --- the command line ---------------------------------------------------------------------------
def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "tpms_grower", *args], capture_output=True, text=True, cwd=cwd)


@pytest.mark.parametrize("args,preset", [((), "P"), (("--cell", "P"), "P"),
                                         (("--cell", "d", "--quality", "fine", "--length", "0.012"), "D-fine"),
                                         (("--preset", "D-fast"), "D-fast")])
def test_cli_runs_soap_by_default(tmp_path, args, preset):
    result = run_cli("grow", *args, "--out", str(tmp_path / "o"))
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "o" / "report.json").read_text())
    assert report["mode"] == "soap" and report["preset"] == preset
    assert SHAPE_KEYS <= report.keys() and report["converged"] is True
    if preset.startswith("P"):
        assert {"d_t", "half_turn_residual"} <= report.keys()
        assert report["module_euler_characteristic"] == -4 and report["module_boundary_loops"] == 6
    else:
        assert report["module_euler_characteristic"] == 1 and report["module_boundary_loops"] == 1
    if "--length" not in args:
        expected = json.loads((load_preset_path(preset)).read_text())["expected_particles"]
        assert abs(report["particles"] - expected) <= 0.05 * expected


def load_preset_path(name):
    from tpms_grower.core.model.settings import PRESET_DIR

    return PRESET_DIR / f"{name}.json"


@pytest.mark.parametrize("args,message", [
    (("--cell", "D", "--mode", "thesis"), "no built-in preset for cell D, mode thesis, quality default"),
    (("--cell", "D", "--quality", "draft"), "no built-in preset for cell D, mode soap, quality draft"),
])
def test_bad_soap_input_gets_one_line_and_exit_2(tmp_path, args, message):
    result = run_cli("grow", *args, "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("changes,message", [
    ({"refactor_every": 0}, "refactor_every must be an integer in [1, 1000], got 0"),
    ({"relax_iterations": -1}, "relax_iterations must be an integer in [0, 10000], got -1"),
    ({"area_window": 1.5}, "area_window has the wrong type (float)"),
    ({"subdivided_levels": 7}, "subdivided_levels 7 must be below the schedule's 7 levels (the first grows from the seed)"),
    ({"subdivided_levels": 2, "length_levels": [0.384, 0.192, 0.096, 0.048, 0.024, 0.012, 0.008]},
     "subdivided_levels 2: a subdivided level halves L, but level 7 has L/a = 0.008 after 0.012"),
    ({"curvature_grid_levels": 2, "subdivided_levels": 2},
     "curvature_grid_levels and subdivided_levels exclude each other: a level is either a grid or a subdivision"),
    ({"cell": "BATWING", "curvature_grid_levels": 2},
     "cell BATWING has no curvature-line grid (no curvature_grid in its data): set curvature_grid_levels 0"),
])
def test_bad_soap_preset_is_rejected(tmp_path, changes, message):
    data = json.loads(load_preset_path("P").read_text())
    data.update(changes)
    path = tmp_path / "mine.json"
    path.write_text(json.dumps(data))
    result = run_cli("grow", "--preset", str(path), "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
