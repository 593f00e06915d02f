import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tpms_grower.core.product.io import read_obj

REPORT_KEYS = {"cell", "mode", "preset", "size", "particles", "springs", "triangles", "module_triangles",
               "iterations", "seconds", "area_per_unit_cell", "area_error", "length_cv", "valence_histogram",
               "thesis_radius_deviation"}


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "tpms_grower", *args], capture_output=True, text=True, cwd=cwd)


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("cli")
    result = run_cli("grow", "--preset", "P-thesis", cwd=cwd)
    assert result.returncode == 0, result.stderr
    return cwd / "tpms_out" / "P-thesis", result


def test_default_run_writes_every_output(default_run):
    out, result = default_run
    assert sorted(p.name for p in out.iterdir()) == ["growth.csv", "module.obj", "patch.obj", "report.json"]
    assert "level 6/6" in result.stderr  # progress
    report = json.loads((out / "report.json").read_text())
    assert REPORT_KEYS <= report.keys()
    assert (report["cell"], report["mode"], report["preset"], report["size"]) == ("P", "thesis", "P-thesis", 650.0)
    assert report["module_triangles"] == 48 * report["triangles"]
    assert sum(report["valence_histogram"].values()) == report["particles"]
    assert report["module_euler_characteristic"] == -4 and report["module_boundary_loops"] == 6
    assert 0 < report["seconds"] < 60
    patch_v, patch_f = read_obj(out / "patch.obj")
    module_v, module_f = read_obj(out / "module.obj")
    assert len(patch_v) == report["particles"] and len(patch_f) == report["triangles"]
    assert len(module_f) == report["module_triangles"]
    assert np.abs(module_v).max() <= 325 + 1e-9


def test_growth_csv_starts_with_the_seed_and_logs_every_level(default_run):
    out, _ = default_run
    rows = list(csv.DictReader((out / "growth.csv").open()))
    assert list(rows[0].keys())[:6] == ["iteration", "level", "ideal_length", "particles", "springs", "triangles"]
    assert {"mean_length_deviation", "patch_area", "length_cv", "area_error", "thesis_radius_deviation"} <= rows[0].keys()
    assert (rows[0]["iteration"], rows[0]["particles"], rows[0]["springs"]) == ("0", "5", "8")
    ends = [r for r in rows if r["level_end"] == "1"]
    assert [float(r["ideal_length"]) for r in ends] == [150, 90, 60, 40, 25, 20]


def test_obj_coordinates_round_trip_exactly(default_run):
    out, _ = default_run
    v, _ = read_obj(out / "patch.obj")
    assert np.isclose(v[:, 0].max(), 325) or v[:, 2].max() == 325.0  # the face z = a/2 is exact
    line = next(l for l in (out / "patch.obj").read_text().splitlines() if l.startswith("v "))
    assert float(line.split()[1]) == v[0, 0]


def test_options_override_the_preset_and_enums_ignore_case(tmp_path):
    result = run_cli("grow", "--cell", "p", "--mode", "THESIS", "--quality", "Draft", "--size", "2",
                     "--seed", "3", "--k", "50", "--out", str(tmp_path / "o"))
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "o" / "report.json").read_text())
    assert report["preset"] == "P-thesis-draft" and report["size"] == 2.0
    assert report["settings"]["seed"] == 3 and report["settings"]["k"] == 50.0
    result = run_cli("grow", "--mode", "thesis", "--quality", "draft", "--length", "0.1", "--out", str(tmp_path / "l"))
    report = json.loads((tmp_path / "l" / "report.json").read_text())
    assert [r["ideal_length"] for r in report["levels"]] == pytest.approx([150, 90, 65])


def write_preset(path: Path, **changes) -> Path:
    data = json.loads((Path(__file__).parents[1] / "presets" / "P-thesis.json").read_text())
    data.update(changes)
    path.write_text(json.dumps(data))
    return path


BAD = [
    (["--size", "0"], "size must be a number in [1e-06, 1e+06], got 0.0"),
    (["--size", "-650"], "size must be a number in [1e-06, 1e+06], got -650.0"),
    (["--size", "nan"], "size must be a number in [1e-06, 1e+06], got nan"),
    (["--length", "0"], "--length must be a positive number, got 0.0"),
    (["--length", "nan"], "--length must be a positive number, got nan"),
    (["--length", "-0.1"], "--length must be a positive number, got -0.1"),
    (["--length", "0.0002"], "ideal length L/a = 0.0002 is below the smallest supported 0.00025"),
    (["--mode", "thesis", "--length", "0.001"], "ideal length L/a = 0.001 is below the smallest supported 0.002"),
    (["--k", "0"], "k must be a number in [1e-09, 1e+06], got 0.0"),
    (["--k", "inf"], "k must be a number in [1e-09, 1e+06], got inf"),
    (["--cell", "Q"], "unknown cell 'q'; available: P, BATWING, CLP, D, FRD, IWP, NEOVIUS"),
    (["--mode", "magic"], "unknown mode 'magic'; available: thesis, soap"),
    (["--quality", "ultra"], "unknown quality 'ultra'; available: draft, default, fine"),
    (["--preset", "nope"], "unknown preset 'nope'"),
    (["--size", "abc"], "argument --size: invalid float value: 'abc'"),
    (["--bogus"], "unrecognized arguments: --bogus"),
]


@pytest.mark.parametrize("args,message", BAD)
def test_bad_input_gets_one_line_and_exit_2(tmp_path, args, message):
    result = run_cli("grow", *args, "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tpms_grower: error: ") and message in lines[0], result.stderr
    assert not (tmp_path / "out").exists()
    assert list(tmp_path.iterdir()) == [], "no half-written folder is left"


@pytest.mark.parametrize("changes,message", [
    ({"collapse_threshold": 1.6}, "collapse_threshold must be a number in [0.001, 0.99], got 1.6"),
    ({"collapse_threshold": 0.8}, "must be below half the split_threshold"),
    ({"colour": "red"}, "unknown key 'colour'"),
    ({"k": "ten"}, "k has the wrong type (str)"),
    ({"cell": "X"}, "unknown cell 'X'"),
    ({"schema_version": 7}, "schema_version must be 1"),
    ({"length_levels": [0.1, 0.2]}, "length_levels must decrease"),
    ({"damping": 1.0}, "damping must be a number in [0, 0.999], got 1.0"),
])
def test_bad_preset_files_are_rejected(tmp_path, changes, message):
    preset = write_preset(tmp_path / "mine.json", **changes)
    result = run_cli("grow", "--preset", str(preset), "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "preset mine.json: " in lines[0] and message in lines[0], result.stderr
    assert not (tmp_path / "out").exists()


def test_malformed_json_preset_is_rejected(tmp_path):
    bad = tmp_path / "broken.json"
    bad.write_text("{ not json")
    result = run_cli("grow", "--preset", str(bad))
    assert result.returncode == 2 and "preset broken.json: cannot be read as JSON" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_unwritable_output_folder_is_rejected(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    result = run_cli("grow", "--out", str(blocker / "out"))
    assert result.returncode == 2
    assert result.stderr.strip().startswith("tpms_grower: error: cannot write to ")
    assert len(result.stderr.strip().splitlines()) == 1
    result = run_cli("grow", "--out", str(blocker))
    assert result.returncode == 2 and "exists and is not a folder" in result.stderr


def test_a_rerun_replaces_the_previous_output(tmp_path):
    out = tmp_path / "o"
    for seed in ("1", "2"):
        assert run_cli("grow", "--mode", "thesis", "--quality", "draft", "--seed", seed, "--out", str(out)).returncode == 0
    assert json.loads((out / "report.json").read_text())["settings"]["seed"] == 2
    assert [p.name for p in tmp_path.iterdir()] == ["o"]


@pytest.mark.parametrize("args,message", [
    (["--render", "{tmp}/x.jpg"], "the picture is a PNG, its name must end in .png"),
    (["--render", "{tmp}/no/x.png"], "does not exist"),
    (["--render", "{tmp}/x.png", "--resolution", "big"], "--resolution big: expected WxH"),
    (["--render", "{tmp}/x.png", "--resolution", "8x8"], "each side must be 16 to 8192 pixels"),
    (["--render", "{tmp}/x.png", "--samples", "0"], "--samples 0: must be 1 to 4096"),
    (["--render", "{tmp}/x.png", "--lattice", "11"], "--lattice 11: must be 1 to 10"),
    (["--render", "{tmp}/x.png", "--thickness", "nan"], "--thickness nan: must be at least 0"),
    (["--render", "{tmp}/x.png", "--engine", "povray"], "argument --engine: invalid choice"),
    (["--render", "{tmp}/x.png", "--view", "side"], "argument --view: invalid choice"),
    (["--render", "{tmp}/x.png", "--picture", "sepia"], "argument --picture: invalid choice"),
])
def test_bad_render_options_get_one_line_and_exit_2_before_growing(tmp_path, args, message):
    result = run_cli("grow", "--preset", "P-thesis-draft", *[a.format(tmp=tmp_path) for a in args],
                     "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tpms_grower: error: ") and message in lines[0], result.stderr
    assert list(tmp_path.iterdir()) == [], "no output folder, no picture"


def test_grow_render_takes_the_picture_and_the_view(tmp_path):
    bpy = pytest.importorskip("bpy")
    picture = tmp_path / "P.png"
    result = run_cli("grow", "--preset", "P-thesis", "--render", str(picture), "--resolution", "64x48",
                     "--samples", "1", "--picture", "transparent", "--view", "top", "--out", str(tmp_path / "out"))
    assert result.returncode == 0, result.stderr[-2000:]
    assert picture.read_bytes()[25] == 6  # the PNG's colour type: RGBA
    img = bpy.data.images.load(str(picture))
    px = np.empty(64 * 48 * 4, np.float32)
    img.pixels.foreach_get(px)
    alpha = px.reshape(48, 64, 4)[..., 3]
    assert alpha[0, 0] == 0 and alpha[-1, -1] == 0 and (alpha > 0.99).mean() > 0.08
    # seen from the top, the P module's square outline: its opaque box is as wide as it is high
    rows, cols = np.flatnonzero((alpha > 0.5).any(axis=1)), np.flatnonzero((alpha > 0.5).any(axis=0))
    assert abs((rows[-1] - rows[0]) - (cols[-1] - cols[0])) <= 2


def test_grow_render_writes_a_presentation_png_headless(tmp_path):
    bpy = pytest.importorskip("bpy")
    picture = tmp_path / "P.png"
    result = run_cli("grow", "--preset", "P-thesis", "--render", str(picture), "--resolution", "160x120",
                     "--samples", "4", "--out", str(tmp_path / "out"))
    assert result.returncode == 0, result.stderr[-2000:]
    assert f"wrote {picture}" in result.stderr and (tmp_path / "out" / "report.json").exists()
    # only the command's own lines: nothing Blender says to a user of its interface ("press Grow")
    lines = (result.stdout + result.stderr).splitlines()
    assert lines and all(re.match(r"(level \d+/\d+  L = |wrote )", line) for line in lines), lines
    img = bpy.data.images.load(str(picture))
    assert tuple(img.size) == (160, 120)
    px = np.empty(160 * 120 * 4, np.float32)
    img.pixels.foreach_get(px)
    rgb = px.reshape(120, 160, 4)[..., :3]
    structure = np.abs(rgb - rgb[0, 0]).max(axis=2) > 0.1
    assert 0.08 < structure.mean() < 0.9  # not blank, framed
