"""The CLI's mesh files: --format obj|ply, --outputs, the module streamed copy by copy and byte for
byte what the line-by-line writer gives, sizes announced, and the topology figures of the report."""

import json
import os

import numpy as np
import pytest

from tpms_grower import cli
from tpms_grower.core.product import io
from tpms_grower.core.product.metrics import mesh_topology
from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.product.symmetry import reflect

from test_io import reference_obj


@pytest.fixture(scope="module", params=["P", "D"])
def grown(request, tmp_path_factory):
    """A growth written by the CLI's own run_growth: every mesh, in both formats."""
    name = request.param
    folders = {}
    for fmt in io.MESH_FORMATS:
        folders[fmt] = tmp_path_factory.mktemp(f"{name}-{fmt}")
        meshes = cli.MESHES if fmt == "ply" else cli.DEFAULT_OUTPUTS  # a lattice OBJ is slow to read back
        report, sim = cli.run_growth(name, load_preset(name)[1], folders[fmt], mesh_format=fmt, meshes=meshes,
                                     lattice=(2, 2, 2))
    return sim, report, folders


def test_module_obj_is_byte_identical_to_the_line_by_line_writer(grown):
    sim, report, folders = grown
    module = reflect(sim.cell, sim.state, sim.size)
    header = f"TPMS Grower, cell {sim.cell.name}, preset {report['preset']}, cube edge {sim.size:g}; Z up"
    assert (folders["obj"] / "module.obj").read_text() == reference_obj(module.vertices, module.faces,
                                                                        header + "\nwelded module")
    lattice = reflect(sim.cell, sim.state, sim.size, (2, 2, 2))
    v, f = io.read_ply(folders["ply"] / "lattice.ply")
    assert v.tobytes() == lattice.vertices.tobytes() and np.array_equal(f, lattice.faces)


@pytest.mark.parametrize("mesh", cli.DEFAULT_OUTPUTS)
def test_the_ply_holds_the_obj_geometry_exactly(grown, mesh):
    _, _, folders = grown
    obj_v, obj_f = io.read_obj(folders["obj"] / f"{mesh}.obj")
    ply_v, ply_f = io.read_ply(folders["ply"] / f"{mesh}.ply")
    assert ply_v.shape == obj_v.shape and np.array_equal(ply_v, obj_v) and np.array_equal(ply_f, obj_f)
    header = (folders["ply"] / f"{mesh}.ply").read_bytes()[:400].split(b"end_header")[0].decode()
    assert "format binary_little_endian 1.0" in header and "property double x" in header
    comment = "\n".join(line[len("comment "):] for line in header.splitlines() if line.startswith("comment "))
    assert os.path.getsize(folders["ply"] / f"{mesh}.ply") == io.mesh_bytes("ply", len(ply_v), len(ply_f), comment)


def test_the_report_counts_the_written_meshes(grown):
    sim, report, folders = grown
    for fmt, folder in folders.items():
        data = json.loads((folder / "report.json").read_text())
        meshes = cli.MESHES if fmt == "ply" else cli.DEFAULT_OUTPUTS
        assert set(data["files"]) == {"growth.csv", "report.json"} | {f"{m}.{fmt}" for m in meshes}
    v, f = io.read_ply(folders["ply"] / "module.ply")
    full = mesh_topology(len(v), f)
    assert (report["module_euler_characteristic"], report["module_boundary_loops"], report["module_manifold"],
            report["module_triangles"]) == (full.euler_characteristic, len(full.boundary_loops), full.manifold, len(f))
    v, f = io.read_ply(folders["ply"] / "lattice.ply")
    full = mesh_topology(len(v), f)
    assert (report["lattice_euler_characteristic"], report["lattice_boundary_loops"], report["lattice_manifold"],
            report["lattice_triangles"], report["lattice_counts"]) == \
        (full.euler_characteristic, len(full.boundary_loops), full.manifold, len(f), [2, 2, 2])
    assert (report["module_euler_characteristic"], report["lattice_euler_characteristic"]) == \
        {"P": (-4, -32), "D": (1, -10)}[sim.cell.name]


def run(tmp_path, capsys, *args):
    code = cli.main(["grow", "--preset", "P-thesis", "--out", str(tmp_path / "out"), *args])
    return code, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize("args,message", [
    (["--outputs", "patch,modul"], "--outputs patch,modul: unknown output 'modul'; available: patch, module, lattice"),
    (["--outputs", ""], "--outputs : unknown output ''"),
    (["--format", "stl"], "--format stl: unknown format; available: obj, ply"),
    (["--outputs", "lattice", "--lattice", "11"], "--lattice 11: must be 1 to 10"),
    (["--format", "ply", "--standard-lengths", "4"], "--format and --outputs choose the grown surface's meshes"),
    (["--format", "ply", "--outputs", "lattice", "--lattice", "10", "--length", "0.0008", "--preset", "P"],
     "vertices estimated in the largest mesh, more than a PLY's 2,147,483,647 (int32 indices)"),
])
def test_bad_output_options_get_one_line_and_exit_2(tmp_path, capsys, args, message):
    code, lines = run(tmp_path, capsys, *args)
    assert code == 2 and len(lines) == 1 and lines[0].startswith("tpms_grower: error: ") and message in lines[0]
    assert list(tmp_path.iterdir()) == []


def test_outputs_choose_the_meshes_and_large_files_are_announced(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cli, "SIZE_NOTICE", 10_000)  # bytes: P-thesis's module PLY (235 KB) is above it
    code, lines = run(tmp_path, capsys, "--format", "PLY", "--outputs", "Module, lattice", "--lattice", "1")
    assert code == 0
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == ["growth.csv", "lattice.ply", "module.ply", "report.json"]
    for name in ("module", "lattice"):
        size = os.path.getsize(out / f"{name}.ply")
        assert f"writing {name}.ply: {size / 1e6:,.0f} MB" in lines
    assert lines.index("writing module.ply: 0 MB") < len(lines) - 1  # said before the end
    assert (out / "module.ply").read_bytes() == (out / "lattice.ply").read_bytes().replace(
        b"welded lattice of 1x1x1 modules", b"welded module")


IMPORTS = ("import os, runpy, sys\n"
           "sys.argv = ['tpms_grower', 'grow', '--preset', 'P', '--outputs', 'patch,module', '--out', sys.argv[1]]\n"
           "try:\n    runpy.run_module('tpms_grower', run_name='__main__')\n"
           "except SystemExit as exc:\n    assert exc.code == 0, exc.code\n"
           "print(os.environ['OPENBLAS_NUM_THREADS'], os.environ['OMP_NUM_THREADS'], ' '.join(sorted(m for m in sys.modules"
           " if m.startswith(('scipy.spatial', 'scipy.optimize', 'scipy.interpolate', 'scipy.stats', 'bpy',"
           " 'tpms_grower.core.product.fabrication', 'tpms_grower.headless')))))")


@pytest.mark.parametrize("threads", [None, "2"])
def test_a_plain_growth_imports_only_what_it_uses_on_one_blas_thread_unless_asked(tmp_path, threads):
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    if threads:
        env["OPENBLAS_NUM_THREADS"] = threads
    out = subprocess.run([sys.executable, "-c", IMPORTS, str(tmp_path / "out")], capture_output=True, text=True,
                         env=env, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == [threads or "1", "1"]  # nothing heavier than the growth needs was imported
