"""Parts: standard strut lengths on the surface, joints, rings and the cut list (core/fabrication)."""

import csv
import itertools
import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from tpms_grower.core.product.fabrication import FabricationSettings, make_kit
from tpms_grower.core.product.fabrication.classes import coverage_classes, nearest_class
from tpms_grower.core.product.fabrication.joints import star_types
from tpms_grower.core.product.fabrication.rings import linked, make_rings, pair_figures, ring_classes
from tpms_grower.core.product.fabrication.standard_lengths import LengthFit, Reference, reference_distance
from tpms_grower.core.product.fabrication.struts import module_struts
from tpms_grower.core.model.cells import FACE
from tpms_grower.core.product.io import read_obj
from tpms_grower.core.product.reference import fine_reference
from tpms_grower.core.model.mesh import edge_incidence
from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.product.simulation import Simulation
from tpms_grower.core.product.symmetry import reflect

PRESETS = Path(__file__).resolve().parent.parent / "presets"


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "tpms_grower", *args], capture_output=True, text=True, cwd=cwd)


@pytest.fixture(scope="module")
def grown_p():
    sim = Simulation(load_preset("P")[1])
    sim.run()
    return sim


@pytest.fixture(scope="module")
def kit_p(grown_p):
    return make_kit(grown_p, FabricationSettings(classes=6), fine_reference(grown_p))


@pytest.fixture(scope="module")
def kit_build():
    sim = Simulation(load_preset("P-build")[1])
    sim.run()
    return make_kit(sim, FabricationSettings(classes=6), fine_reference(sim))


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("parts")
    result = run_cli("grow", "--standard-lengths", "6", "--rings", "--hubs", "1.5", "--out", "out", cwd=cwd)
    assert result.returncode == 0, result.stderr
    return cwd / "out"


# --- length classes --------------------------------------------------------------------------
def brute_force_coverage(x, w, k, tol):
    best = 0.0
    ratio = (1 + tol) / (1 - tol)
    for starts in itertools.combinations_with_replacement(sorted(x), k):
        covered = np.zeros(len(x), bool)
        for s in starts:
            covered |= (x >= s) & (x <= s * ratio * (1 + 1e-15))
        best = max(best, w[covered].sum())
    return best / w.sum()


def test_coverage_classes_are_the_exact_optimum_and_every_covered_length_is_near_its_class():
    rng = np.random.default_rng(3)
    for _ in range(150):
        n, k = int(rng.integers(1, 9)), int(rng.integers(1, 4))
        x, w = rng.uniform(1.0, 1.3, n), rng.integers(1, 4, n).astype(float)
        classes = coverage_classes(x, w, k, 0.03)
        assert classes.covered == pytest.approx(brute_force_coverage(x, w, k, 0.03), abs=1e-12)
        _, deviation = nearest_class(x, classes.nominal)
        assert w[np.abs(deviation) <= 0.03 * (1 + 1e-12)].sum() / w.sum() >= classes.covered - 1e-12
        assert len(classes.nominal) <= k


def test_coverage_beats_k_means_on_the_grown_lengths(grown_p, kit_p):
    lengths, w = kit_p.rationalized.lengths_before, kit_p.rationalized.weights
    dp = coverage_classes(lengths, w, 6, 0.01).covered
    centres = np.quantile(lengths, np.linspace(0.1, 0.9, 6))  # Lloyd's 1-D k-means from quantiles
    for _ in range(50):
        label = np.argmin(np.abs(lengths[:, None] - centres[None]), axis=1)
        centres = np.array([np.average(lengths[label == c], weights=w[label == c]) for c in range(6)])
    _, dev = nearest_class(lengths, centres)
    k_means = w[np.abs(dev) <= 0.01].sum() / w.sum()
    assert dp > k_means + 0.2 and 0.55 < dp < 0.7, (dp, k_means)  # fabrication.md: 65 % on the a = 650 net


# --- the module's struts ---------------------------------------------------------------------
def test_every_module_strut_is_one_patch_spring_copy_and_seams_count_once(grown_p):
    st, cell = grown_p.state, grown_p.cell
    module = reflect(cell, st, grown_p.size)
    struts = module_struts(cell, st, module)
    module_edges, _, _ = edge_incidence(module.faces)  # the struts are exactly the module's edges
    assert np.array_equal(module_edges, struts.edges)
    edges, counts, _ = edge_incidence(st.triangles)
    common = st.on_faces[edges[:, 0]] & st.on_faces[edges[:, 1]]
    cube_face = 1 << cell.face_index("FEV")
    # a spring on a mirror inside the module is its own mirror image there: 24 struts; one on the
    # cube face FEV has its image in the next module: 48 in this one (the module's boundary loops)
    inner_mirror = (counts == 1) & (common & ~cube_face != 0)
    on_cube_face = (counts == 1) & (common == cube_face)
    assert (inner_mirror | on_cube_face)[counts == 1].all() and on_cube_face.any()
    assert set(struts.weights[inner_mirror]) == {24} and set(struts.weights[~inner_mirror]) == {48}
    assert struts.weights.sum() == len(struts.edges) == 325944
    labels = struts.strut_labels
    assert len(set(labels)) == len(labels) and labels[0] == "s00000.g00.m000"
    v = module.vertices
    length = np.linalg.norm(v[struts.edges[:, 1]] - v[struts.edges[:, 0]], axis=1)
    patch = np.linalg.norm(st.positions[st.springs[struts.spring, 1]] - st.positions[st.springs[struts.spring, 0]], axis=1)
    assert np.abs(length - patch).max() <= 1e-12 * grown_p.size


# --- rationalization: the acceptance figures --------------------------------------------------
def test_reference_distance_is_the_distance_to_the_triangles():
    grid = np.stack(np.meshgrid(np.arange(4.0), np.arange(4.0), indexing="ij"), -1).reshape(-1, 2)
    P = np.column_stack([grid, np.zeros(len(grid))])
    idx = np.arange(16).reshape(4, 4)
    T = np.concatenate([np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:]], -1).reshape(-1, 3),
                        np.stack([idx[:-1, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 3)])
    ref = Reference(P, T, np.zeros(16, np.int64), "plane")
    points = np.array([[1.2, 1.7, 0.3], [0.5, 0.5, -2e-6], [-1.0, 1.0, 0.0], [3.0, 3.0, 4.0]])
    assert reference_distance(ref, points) == pytest.approx([0.3, 2e-6, 1.0, 4.0], abs=1e-15)


def test_default_p_six_standard_lengths_on_the_held_surface(grown_p, kit_p):
    f = kit_p.figures()
    assert f["classes"] == 6 and len(f["standard_lengths"]) == 6
    assert f["share_within_1pct"] >= 0.90 and f["share_within_3pct"] >= 0.97, f
    assert f["share_before_within_tolerance"] < 0.7  # it was the rationalization
    # the surface held: every particle within 1e-5 a of the P-fine surface (itself within ~2e-6 a of
    # the exact one) and of the net as grown (a flat triangle misses the surface by up to ~1e-5 a)
    assert f["reference_surface"].startswith("preset P-fine grown")
    assert f["surface_distance_max_a"] <= 1e-5 and f["grown_distance_max_a"] <= 3e-5
    a = grown_p.size
    ref = kit_p.reference
    assert reference_distance(ref, kit_p.state.positions).max() <= 1e-5 * a
    assert abs(f["area_change"]) <= 1e-5
    assert grown_p.constraints.residuals(kit_p.state).max() <= 1e-12 * a
    assert f["module_manifold"] and f["module_euler_characteristic"] == -4 and f["module_boundary_loops"] == 6
    # the half-turn kept exactly: the second part of the state is the image of the first
    unfold = kit_p.unfold
    image = unfold.topology["image"]
    X = kit_p.state.positions
    half = len(X) - len(image)
    assert np.abs(X[half:] - (X[image] @ unfold.rotation.T + unfold.shift * a)).max() <= 1e-12 * a  # shift in units of a
    # struts outside the tolerance are specials; the rest are within it of their class
    r = kit_p.rationalized
    assert f["special_struts"] == int(r.weights[np.abs(r.deviation) > 0.01].sum()) > 0
    # even a special stays within about 1.5 times its grown length either way (no collapsing triangle)
    ratio = r.lengths / r.lengths_before
    assert 0.6 < ratio.min() and ratio.max() < 1.6
    # the grown simulation was not changed
    assert not np.shares_memory(grown_p.state.positions, X) and np.abs(grown_p.state.positions - X).max() > 0


def test_the_length_loss_weights_are_its_derivative_and_the_edge_term_starts_at_its_band():
    fit = LengthFit(None, None, None, np.ones(1), None)
    fit.scale = 0.01
    r = np.array([-0.08, -0.031, -0.02, 0.0, 0.004, 0.024, 0.026, 0.05])
    cauchy, cauchy_weight = fit.loss(r)
    fit.edge = (0.025, 0.02, 0.5)
    value, weight = fit.loss(r)
    inside = np.abs(r) <= 0.025
    # within the band the edge term adds nothing; beyond it, it does, and grows with |r|
    assert np.array_equal(value[inside], cauchy[inside]) and np.array_equal(weight[inside], cauchy_weight[inside])
    assert (value[~inside] > cauchy[~inside]).all() and (weight[~inside] > cauchy_weight[~inside]).all()
    # IRLS: the weight is loss'(r) / (2 r), the loss's derivative by central differences
    h = 1e-7
    slope = (fit.loss(r + h)[0] - fit.loss(r - h)[0]) / (2 * h)
    nonzero = r != 0
    assert slope[nonzero] == pytest.approx(2 * r[nonzero] * weight[nonzero], rel=1e-5)


def test_coverage_search_finds_the_fewest_lengths(grown_p):
    kit = make_kit(grown_p, FabricationSettings(classes=None, coverage=0.95, tolerance=0.01), fine_reference(grown_p))
    f = kit.figures()
    assert f["classes"] <= 12 and f["share_within_1pct"] >= 0.95
    assert f["surface_distance_max_a"] <= 1e-5 and abs(f["area_change"]) <= 1e-5
    tried = {s["classes"]: s["share_within_tolerance"] for s in f["search"]}
    assert tried[f["classes"]] >= 0.95 and tried.get(f["classes"] - 1, 0.0) < 0.95


def test_p_build_six_lengths_within_one_percent():
    name, settings = load_preset("P-build")
    assert (settings.size, settings.levels()[-1], settings.standard_lengths) == (2000.0, 0.096, 6)
    sim = Simulation(settings)
    sim.run()
    assert sim.state.particle_count == 20
    kit = make_kit(sim, FabricationSettings(classes=settings.standard_lengths, starts=settings.fabrication_starts),
                   fine_reference(sim))
    f = kit.figures()
    assert f["struts"] == 1800 and f["joints"] == 644
    assert f["share_within_1pct"] >= 0.85 and f["surface_distance_max_a"] <= 1e-5, f
    assert sim.constraints.residuals(kit.state).max() <= 1e-12 * sim.size
    assert f["module_manifold"] and f["module_euler_characteristic"] == -4


@pytest.mark.parametrize("preset", ["IWP", "FRD"])
def test_the_catalogue_cells_six_standard_lengths_within_one_percent(preset):
    # as `grow --preset IWP --standard-lengths 6`: the default preset's even spacing (CV about 0.07) lets six
    # lengths hold nine struts in ten within 1 % on the fine preset's surface
    sim = Simulation(load_preset(preset)[1])
    sim.run()
    kit = make_kit(sim, FabricationSettings(classes=6), fine_reference(sim))
    f = kit.figures()
    assert f["classes"] == 6 and f["share_within_1pct"] >= 0.90 and f["share_within_3pct"] >= 0.97, f
    assert f["surface_distance_max_a"] <= 1e-5 and abs(f["area_change"]) <= 1e-5
    assert f["module_manifold"] and sim.constraints.residuals(kit.state).max() <= 1e-12 * sim.size


def test_bad_fabrication_settings_are_one_line_errors():
    from tpms_grower.core.model.errors import SettingsError

    for kw, text in [({"classes": 0}, "from 1 to 64, got 0"), ({"classes": None, "coverage": 1.5}, "(0, 1]"),
                     ({"classes": None, "coverage": 0.0}, "(0, 1]"), ({"tolerance": 0.0}, "(0, 0.5]"),
                     ({"tolerance": -0.1}, "(0, 0.5]"), ({"surface_tolerance": 0.5}, "[0, 0.01]"),
                     ({"classes": 3, "coverage": 0.9}, "not both")]:
        with pytest.raises(SettingsError) as info:
            FabricationSettings(**kw).validated()
        assert text in str(info.value) and "\n" not in str(info.value)


# --- joints ----------------------------------------------------------------------------------
def chiral_star():
    angles = np.radians([0, 50, 130, 200, 260, 310])
    heights = np.array([0.3, -0.1, 0.2, -0.4, 0.1, -0.2])
    d = np.column_stack([np.cos(angles), np.sin(angles), heights])
    return d / np.linalg.norm(d, axis=1)[:, None]


def rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def test_joint_types_are_up_to_rotation_with_mirror_images_apart():
    star = chiral_star()
    turned = star @ rotation([1, 2, 3], 1.1).T
    bent = star.copy()
    bent[0] = (bent[0] + [0, 0, 0.1]) / np.linalg.norm(bent[0] + [0, 0, 0.1])  # about 5 degrees off
    types, valence = star_types([star, turned, bent], 2.0)
    # a star and its rotation are one type, its mirror images (the second half) another
    assert types[0] == types[1] and types[3] == types[4] and types[0] != types[3]
    assert types[2] not in (types[0], types[3])
    loose, _ = star_types([star, turned, bent], 10.0)
    assert loose[2] == loose[0]
    assert set(valence) == {6}


def test_joint_types_counted_in_the_report(cli_run):
    f = json.loads((cli_run / "report.json").read_text())["fabrication"]
    counts = f["joint_types"]
    assert set(counts) == {"1", "2", "5"} and counts["1"] > counts["2"] > counts["5"] >= 10
    assert f["joints"] == 109268


# --- rings -----------------------------------------------------------------------------------
def test_linked_and_overlap_on_hand_built_rings():
    z, x = np.array([[0.0, 0, 1]]), np.array([[1.0, 0, 0]])
    one = np.array([1.0])
    origin = np.zeros((1, 3))
    # a ring through the other's disk once (a chain link), one beside it, one through it twice
    assert linked(origin, z, one, np.array([[1.0, 0, 0]]), np.array([[0.0, 1, 0]]), one)[0]
    assert not linked(origin, z, one, np.array([[2.5, 0, 0]]), np.array([[0.0, 1, 0]]), one)[0]
    assert not linked(origin, z, one, np.array([[0.0, 0, 0]]), x, np.array([0.5]))[0]
    # two rings of radius 0.6 and 0.5 on a strut of length 1: overlap 0.1, linked when turned
    positions = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    normals = np.array([[0.0, 0, 1], [0.0, 1, 0]])
    f = pair_figures(positions, np.array([[0, 1]]), np.ones(1), np.array([0, 1]), np.array([0.6, 0.5, 0.2]),
                     normals, 0.1)
    assert f["overlap_mean"] == pytest.approx(0.1) and f["linked_share"] == 1.0 and f["overlapping_share"] == 1.0
    assert f["length_error_rms"] == pytest.approx(0.0, abs=1e-15)


def test_ring_classes_use_the_module_valence(kit_p):
    st = kit_p.grown
    patch_valence = np.bincount(st.springs.ravel(), minlength=st.particle_count)
    module_valence = np.array([len(s) for s in kit_p.stars])
    mirror = np.flatnonzero(st.kind == FACE)
    # a mirror particle has half its struts in the patch: valence 4 there, 6 in the module
    assert (patch_valence[mirror] < module_valence[mirror]).all()
    assert ((patch_valence[mirror] == 4) & (module_valence[mirror] == 6)).sum() > 100
    cls = ring_classes(module_valence)
    assert (cls[mirror][module_valence[mirror] == 6] == 0).all()
    assert (ring_classes(np.array([3, 4, 5, 6, 7, 12])) == [2, 2, 1, 0, 0, 0]).all()


def test_ring_optimization_reports_shares_before_and_after(kit_p):
    rings = make_rings(kit_p)
    f = rings.figures
    before, after = f["before"], f["after"]
    assert 0.3 < before["linked_share"] < 0.6 and after["linked_share"] > before["linked_share"] + 0.3
    assert after["length_error_rms"] < before["length_error_rms"]
    assert sum(f["rings_per_class"]) == 109268 and f["patch_valence_differs"] > 0
    assert len(f["radii_after"]) == 3 and f["radii_after"][0] > f["radii_after"][1] > f["radii_after"][2]


# --- the files -------------------------------------------------------------------------------
def test_cutlist_lengths_are_the_module_obj_edges(cli_run):
    vertices, faces = read_obj(cli_run / "module.obj")
    edges, _, _ = edge_incidence(faces)
    obj = np.sort(np.linalg.norm(vertices[edges[:, 1]] - vertices[edges[:, 0]], axis=1))
    with open(cli_run / "cutlist.csv") as f:
        rows = list(csv.DictReader(f))
    actual = np.sort([float(r["actual_length (scene units)"]) for r in rows])
    assert len(rows) == len(edges) == 325944
    assert np.abs(actual / obj - 1).max() <= 1e-9
    labels = [r["label"] for r in rows]
    assert len(set(labels)) == len(labels)
    for r in rows[:2000]:
        deviation = float(r["actual_length (scene units)"]) / float(r["nominal_length (scene units)"]) - 1
        assert deviation == pytest.approx(float(r["deviation"]), rel=1e-5, abs=1e-9)
        assert (abs(deviation) <= 0.01 + 1e-9) == (r["class"] != "special")
    with open(cli_run / "cutlist_summary.csv") as f:
        summary = list(csv.DictReader(f))
    assert sum(int(s["count"]) for s in summary) == len(rows)
    by_class = {s["class"]: int(s["count"]) for s in summary}
    assert set(by_class) == {"A", "B", "C", "D", "E", "F", "special"}
    assert by_class == {c: sum(r["class"] == c for r in rows) for c in by_class}
    joints = {r["joint_a"] for r in rows} | {r["joint_b"] for r in rows}
    with open(cli_run / "joints.csv") as f:
        joint_rows = list(csv.DictReader(f))
    assert len(joint_rows) == len(vertices) == 109268 and joints == {r["label"] for r in joint_rows}
    first = joint_rows[0]
    directions = np.array(first["directions"].split(), float).reshape(-1, 3)
    assert len(directions) == int(first["valence"]) and np.allclose(np.linalg.norm(directions, axis=1), 1, atol=1e-4)


def test_svg_and_rings_csv_parse(cli_run):
    root = ET.parse(cli_run / "cutlist.svg").getroot()
    texts = [t.text for t in root.iter("{http://www.w3.org/2000/svg}text")]
    assert {"A", "F", "special"} <= set(texts)
    assert len(list(root.iter("{http://www.w3.org/2000/svg}rect"))) == 40  # the histogram's bins
    with open(cli_run / "rings.csv") as f:
        rings = list(csv.DictReader(f))
    assert len(rings) == 109268 and {r["class"] for r in rings} == {"a", "b", "c"}
    report = json.loads((cli_run / "report.json").read_text())["fabrication"]
    assert "before" in report["rings"] and "after" in report["rings"]
    with open(cli_run / "ring_pairs.csv") as f:
        pairs = list(csv.DictReader(f))
    with open(cli_run / "cutlist.csv") as f:
        struts = [r["label"] for r in csv.DictReader(f)]
    assert [p["strut"] for p in pairs] == struts
    # the report's linked share is the share of these rows (of the module's struts)
    assert np.mean([p["linked"] == "1" for p in pairs]) == pytest.approx(report["rings"]["after"]["linked_share"],
                                                                          abs=1e-12)
    radius = {r["label"]: float(r["radius (scene units)"]) for r in rings}
    first = pairs[0]
    assert float(first["overlap (scene units)"]) < radius[first["ring_a"]] + radius[first["ring_b"]]


def read_stl(path):
    lines = path.read_text().splitlines()
    assert lines[0] == f"solid {path.stem}" and lines[-1] == f"endsolid {path.stem}"
    return np.array([[float(v) for v in l.split()[1:]] for l in lines if l.strip().startswith("vertex")]).reshape(-1, 3, 3)


def test_a_printable_hub_per_joint_type(cli_run):
    report = json.loads((cli_run / "report.json").read_text())["fabrication"]
    hubs = sorted((cli_run / "hubs").iterdir())
    assert [h.name for h in hubs] == [f"J{i + 1:03d}.stl" for i in range(report["joint_types"]["2"])]
    with open(cli_run / "joints.csv") as f:
        valence = {r["type"]: int(r["valence"]) for r in csv.DictReader(f)}
    for hub in hubs[:3] + hubs[-2:]:
        tris = read_stl(hub)
        k = valence[hub.stem]
        assert len(tris) == 20 + 32 * k  # the core and one closed 8-sided socket per strut
        sockets = tris[20:].reshape(k, 32, 3, 3)
        volume = np.einsum("sfi,sfi->sf", sockets[:, :, 0], np.cross(sockets[:, :, 1], sockets[:, :, 2])).sum(1) / 6
        # each socket: an octagon of diameter 1.5 (area 2 sqrt(2) r^2) 3.75 long, wound outwards
        assert volume == pytest.approx(np.full(k, 2 * np.sqrt(2) * 0.75**2 * 3.75), rel=1e-6)


def table(path, key=None):
    """A CSV's rows (dicts), or one column of numbers."""
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return rows if key is None else np.array([[float(x) for x in r[key].split()] for r in rows]).squeeze()


def test_the_command_lines_kit_names_its_length_unit_in_every_file(cli_run):
    unit = "(scene units)"  # the unit of the preset's size, as --size names it
    assert (cli_run / "cutlist.csv").open().readline().strip() == \
        f"label,class,nominal_length {unit},actual_length {unit},deviation,joint_a,joint_b"
    assert (cli_run / "cutlist_summary.csv").open().readline().strip() == \
        f"class,count,nominal_length {unit},total_length {unit},worst_deviation,shortest {unit},longest {unit}"
    assert (cli_run / "joints.csv").open().readline().strip() == f"label,type,valence,position {unit},directions"
    assert (cli_run / "rings.csv").open().readline().strip() == \
        f"label,class,radius {unit},rod_length {unit},centre {unit},normal"
    assert (cli_run / "ring_pairs.csv").open().readline().strip() == f"strut,ring_a,ring_b,overlap {unit},linked"
    head = [line for line in (cli_run / "module.obj").read_text(errors="replace")[:2000].splitlines()
            if line.startswith("#")]
    assert any("lengths in scene units" in line for line in head), head
    assert json.loads((cli_run / "report.json").read_text())["fabrication"]["length_unit"] == "scene units"


def test_a_placement_scales_turns_and_moves_every_file(kit_build, tmp_path):
    """The kit as an object scaled, turned (a mirror image too) and moved in a millimetre scene puts it."""
    from tpms_grower.core.product.fabrication.export import Placement, write_parts

    rings = make_rings(kit_build)
    turn = rotation([1, 2, 3], 0.7) @ np.diag([1.0, 1.0, -1.0])
    offset = np.array([5.0, -2.0, 30.0])
    own, placed = tmp_path / "own", tmp_path / "placed"
    own.mkdir()
    placed.mkdir()
    write_parts(kit_build, own, "kit", rings, 20.0)
    write_parts(kit_build, placed, "kit", rings, 2.0, placement=Placement("mm", 0.1, turn, offset))
    a = 0.1 * kit_build.size  # the placed cell's edge
    v0, f0 = read_obj(own / "module.obj")
    v1, f1 = read_obj(placed / "module.obj")
    assert np.array_equal(f0, f1) and np.abs(v1 - (0.1 * v0 @ turn.T + offset)).max() <= 1e-12 * a
    for name, key in [("cutlist.csv", "actual_length"), ("cutlist.csv", "nominal_length"),
                      ("cutlist_summary.csv", "total_length"), ("rings.csv", "radius"), ("rings.csv", "rod_length"),
                      ("ring_pairs.csv", "overlap")]:
        before, after = table(own / name, f"{key} (scene units)"), table(placed / name, f"{key} (mm)")
        assert np.abs(after - 0.1 * before).max() <= 1e-10 * a, (name, key)
    assert [r["class"] for r in table(own / "cutlist.csv")] == [r["class"] for r in table(placed / "cutlist.csv")]
    assert np.abs(table(own / "cutlist.csv", "deviation") - table(placed / "cutlist.csv", "deviation")).max() <= 1e-9
    before, after = table(own / "joints.csv", "position (scene units)"), table(placed / "joints.csv", "position (mm)")
    assert np.abs(after - (0.1 * before @ turn.T + offset)).max() <= 1e-8 * a  # written with 9 digits
    for before, after in zip(table(own / "joints.csv"), table(placed / "joints.csv")):
        d0 = np.array(before["directions"].split(), float).reshape(-1, 3)
        d1 = np.array(after["directions"].split(), float).reshape(-1, 3)
        assert np.abs(d1 - d0 @ turn.T).max() <= 2e-5  # written with 5 decimals
    centre0, centre1 = table(own / "rings.csv", "centre (scene units)"), table(placed / "rings.csv", "centre (mm)")
    assert np.abs(centre1 - (0.1 * centre0 @ turn.T + offset)).max() <= 1e-8 * a
    assert np.abs(table(placed / "rings.csv", "normal") - table(own / "rings.csv", "normal") @ turn.T).max() <= 2e-6
    # the hubs: sockets a tenth as wide (2 mm struts), pointing where the placed struts do
    for hub in sorted((own / "hubs").iterdir())[:3]:
        tips0 = read_stl(hub)[20:].reshape(-1, 32, 3, 3)[:, 3, 0]  # each socket's far end, 2.5 diameters out
        tips1 = read_stl(placed / "hubs" / hub.name)[20:].reshape(-1, 32, 3, 3)[:, 3, 0]
        assert np.abs(tips1 - 0.1 * tips0 @ turn.T).max() <= 1e-7 * 2.5 * 2.0


SVG = "{http://www.w3.org/2000/svg}"
A4 = (297.0, 210.0)  # mm, landscape
LEAST_TEXT = 2.5  # mm: the smallest text readable on the printed page


def sheet_faults(root, unit: str) -> list[str]:
    """What makes an assembly sheet hard to read printed on A4: text under 2.5 mm high or off the page,
    two texts' boxes overlapping (a box: its font size high above the baseline, 0.6 of it wide per
    character: monospace), a table column whose cells do not share one x, or the unit or the scale
    bar missing."""
    faults = []
    box = [float(v) for v in root.get("viewBox").split()]
    page = min(A4[0] / box[2], A4[1] / box[3])  # mm on the page per user unit, the sheet fitted to A4
    if (root.get("width"), root.get("height")) != (f"{A4[0]:g}mm", f"{A4[1]:g}mm"):
        faults.append(f"the sheet is {root.get('width')} x {root.get('height')}, not A4 landscape")
    boxes, texts = [], []
    for t in root.iter(f"{SVG}text"):
        text = "".join(t.itertext())
        size = float(t.get("font-size")) * page
        x, y = float(t.get("x")) * page, float(t.get("y")) * page
        w = 0.6 * size * len(text)
        x0 = {"start": x, "middle": x - w / 2, "end": x - w}[t.get("text-anchor", "start")]
        if size < LEAST_TEXT - 1e-9:
            faults.append(f"{text!r} is {size:.2f} mm high")
        if x0 < -1e-9 or x0 + w > A4[0] + 1e-9 or y - size < -1e-9 or y > A4[1] + 1e-9:
            faults.append(f"{text!r} leaves the page")
        boxes.append((x0, y - size, x0 + w, y))
        texts.append(text)
    b = np.array(boxes)
    lo, hi = b[:, None], b[None, :]
    hit = (lo[..., 0] < hi[..., 2] - 1e-9) & (hi[..., 0] < lo[..., 2] - 1e-9) & \
          (lo[..., 1] < hi[..., 3] - 1e-9) & (hi[..., 1] < lo[..., 3] - 1e-9)
    for i, j in zip(*np.nonzero(np.triu(hit, 1))):
        faults.append(f"{texts[i]!r} overlaps {texts[j]!r}")
    blocks = root.findall(f".//{SVG}g[@class='table-block']")
    if not blocks:
        faults.append("no class table")
    for block in blocks:
        columns = {}
        for t in block.iter(f"{SVG}text"):
            columns.setdefault(t.get("class"), set()).add(t.get("x"))
        if len(columns) != 5 or any(len(xs) != 1 for xs in columns.values()):
            faults.append(f"the table's columns do not line up: {columns}")
    if sum(unit in text for text in texts) < 3:  # the title, the table's lengths, the scale bar
        faults.append(f"the unit {unit!r} is named {sum(unit in text for text in texts)} times")
    bar = root.find(f".//{SVG}g[@id='scale-bar']")
    if bar is None or not any(t.endswith(f" {unit}") for t in bar.itertext()):
        faults.append("no scale bar")
    return faults


def test_the_default_p_sheet_reads_at_a4(cli_run):
    root = ET.parse(cli_run / "cutlist.svg").getroot()
    assert sheet_faults(root, "scene units") == []
    texts = ["".join(t.itertext()) for t in root.iter(f"{SVG}text")]
    # 6 864 springs: labelled by class colour, as the table's swatches say, not one by one
    assert not any(t.startswith(("s0 ", "p0")) for t in texts)
    assert "too many to label" in " ".join(texts)  # the caption, in lines


def test_p_builds_sheet_labels_every_spring_and_particle_and_its_scale_bar_is_true(kit_build, tmp_path):
    from tpms_grower.core.product.fabrication.export import Placement, write_svg

    write_svg(kit_build, tmp_path / "cutlist.svg", Placement("mm", 0.1))
    root = ET.parse(tmp_path / "cutlist.svg").getroot()
    assert sheet_faults(root, "mm") == []
    st = kit_build.state
    text = {"".join(t.itertext()): t for t in root.iter(f"{SVG}text")}
    assert {f"p{i}" for i in range(st.particle_count)} <= set(text)
    assert sum(t.startswith("s") and t.split()[0][1:].isdigit() for t in text) == len(st.springs)
    assert "TPMS Grower cut list: cell P, a = 200 mm" in text
    # the bar's length on the page is its label's length at the drawing's scale (from two particles)
    bar = root.find(f".//{SVG}g[@id='scale-bar']")
    first = bar.find(f"{SVG}line")
    label = float("".join(bar.find(f"{SVG}text").itertext()).split()[0])
    uv = np.stack([st.positions @ kit_build.cell.base_u, st.positions @ kit_build.cell.base_v], axis=1)
    i, j = 0, int(np.argmax(np.linalg.norm(uv - uv[0], axis=1)))
    page = np.hypot(*(np.array([float(text[f"p{j}"].get(k)) - float(text[f"p{i}"].get(k)) for k in "xy"])))
    per_mm = page / (0.1 * np.linalg.norm(uv[j] - uv[i]))
    assert float(first.get("x2")) - float(first.get("x1")) == pytest.approx(label * per_mm, rel=1e-3)


def grown_sheet(preset: str, classes: int | None = None, unit: str = "scene units") -> str:
    """The assembly sheet of a preset's grown patch, its springs put in classes as the grown lengths
    give them (coverage_classes: the sheet's layout is the kit's, without the kit's long fit)."""
    from tpms_grower.core.product.fabrication.export import assembly_sheet, class_names, table_rows

    settings = load_preset(preset)[1]
    sim = Simulation(settings)
    sim.run()
    st = sim.state
    lengths = np.linalg.norm(st.positions[st.springs[:, 1]] - st.positions[st.springs[:, 0]], axis=1)
    if classes is None:
        nominal = coverage_classes(lengths, np.ones(len(lengths)), settings.standard_lengths or 6, 0.01).nominal
    else:
        nominal = np.quantile(lengths, (np.arange(classes) + 0.5) / classes)
    cls, deviation = nearest_class(lengths, nominal)
    cls = np.where(np.abs(deviation) <= 0.01, cls, -1)
    names = class_names(len(nominal))
    rows = table_rows(names, nominal, cls, lengths, deviation)
    uv = np.stack([st.positions @ sim.cell.base_u, st.positions @ sim.cell.base_v], axis=1)
    return assembly_sheet(f"TPMS Grower cut list: cell {sim.cell.name}, a = {sim.size:g} {unit}",
                          f"{len(lengths)} springs; lengths in {unit}", rows, 100 * deviation, uv, st.springs, cls,
                          names, 1.0, unit)


@pytest.mark.parametrize("preset", sorted(p.stem for p in PRESETS.glob("*.json")))
def test_every_presets_sheet_reads_at_a4(preset):
    assert sheet_faults(ET.fromstring(grown_sheet(preset)), "scene units") == []


def test_a_sheet_of_64_lengths_in_blender_units_reads_at_a4():
    root = ET.fromstring(grown_sheet("P-thesis-fine", classes=64, unit="Blender units"))
    assert sheet_faults(root, "Blender units") == []
    assert len(root.findall(f".//{SVG}g[@class='table-block']")) == 2  # the table goes on beside itself


@pytest.mark.parametrize("args,message", [
    (["--standard-lengths", "0"], "from 1 to 64, got 0"),
    (["--standard-lengths", "6", "--hubs", "0"], "--hubs must be a strut diameter in (0, a = 650], got 0.0"),
    (["--hubs", "5"], "--hubs needs --standard-lengths K or --coverage C"),
    (["--standard-lengths", "abc"], "invalid int value"),
    (["--coverage", "1.5"], "the coverage must be a share in (0, 1], got 1.5"),
    (["--coverage", "0"], "the coverage must be a share in (0, 1], got 0.0"),
    (["--standard-lengths", "6", "--tolerance", "0"], "the length tolerance must be in (0, 0.5]"),
    (["--standard-lengths", "6", "--tolerance", "-0.01"], "the length tolerance must be in (0, 0.5]"),
    (["--standard-lengths", "6", "--coverage", "0.9"], "not both"),
    (["--tolerance", "0.01"], "--tolerance needs --standard-lengths K or --coverage C"),
    (["--standard-lengths", "6", "--surface-tolerance", "1"], "the surface tolerance must be in [0, 0.01]"),
])
def test_bad_parts_input_gets_one_line_and_exit_2(tmp_path, args, message):
    result = run_cli("grow", "--preset", "P-thesis-draft", *args, "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tpms_grower: error: ") and message in lines[0], result.stderr
    assert list(tmp_path.iterdir()) == []


def test_unwritable_parts_folder_leaves_nothing(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    result = run_cli("grow", "--preset", "P-thesis-draft", "--standard-lengths", "2", "--out", str(blocker / "out"))
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_a_thesis_net_is_put_on_the_minimal_surface(grown_thesis):
    kit = make_kit(grown_thesis, FabricationSettings(classes=3), fine_reference(grown_thesis))
    f = kit.figures()
    assert f["reference_surface"].startswith("preset P-fine grown")
    assert f["surface_distance_max_a"] <= 1e-5 and f["grown_distance_max_a"] > 1e-3  # the springs' error
    assert f["area_change"] < 0  # towards the minimal surface's area
    assert f["share_within_1pct"] > f["share_before_within_tolerance"]
    assert f["module_manifold"] and f["constraint_residual_max_a"] <= 1e-12


def test_schwarz_d_six_standard_lengths():
    sim = Simulation(load_preset("D")[1])
    sim.run()
    f = make_kit(sim, FabricationSettings(classes=6), fine_reference(sim)).figures()
    assert f["reference_surface"].startswith("preset D-fine grown")
    assert f["share_within_1pct"] >= 0.85 and f["share_within_3pct"] >= 0.95, f
    assert f["surface_distance_max_a"] <= 1e-5 and abs(f["area_change"]) <= 1e-5
    assert f["module_manifold"] and f["module_euler_characteristic"] == 1 and f["constraint_residual_max_a"] <= 1e-12


@pytest.mark.parametrize("tolerance", [1e-4, 0.25, 0.5])
def test_every_length_tolerance_the_settings_accept_rationalizes(tolerance):
    """The class windows widen in the first rounds: at the top of the accepted range (0.5) a window
    must still span a finite ratio of lengths."""
    sim = Simulation(load_preset("P-thesis-draft")[1])
    sim.run()
    kit = make_kit(sim, FabricationSettings(classes=2, tolerance=tolerance), fine_reference(sim))
    nominal = kit.rationalized.classes.nominal
    # a window as wide as 0.5 may cover every strut with one class
    assert 1 <= len(nominal) <= 2 and np.isfinite(nominal).all() and (nominal > 0).all()
    assert np.isfinite(kit.strut_lengths()).all()
