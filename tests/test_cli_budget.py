"""Before the growth the command line estimates what it will write and render: files that would not
fit the free disk, or a render the memory cannot hold, are refused in one line and nothing is made."""

import os
import shutil
from collections import namedtuple

import pytest

from tpms_grower import cli
from tpms_grower.core.model.estimate import lattice_particles, patch_particles
from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.product.io import mesh_bytes

Usage = namedtuple("Usage", "total used free")


def grow(capsys, *args):
    code = cli.main(["grow", *args])
    return code, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize("fmt", ["obj", "ply"])
def test_a_lattice_the_disk_cannot_hold_is_refused_before_the_growth(tmp_path, monkeypatch, capsys, fmt):
    """A lattice of ten modules a side of default P is about a thousand modules: tens of GB."""
    monkeypatch.setattr(shutil, "disk_usage", lambda path: Usage(10**12, 10**12 - 10**9, 10**9))
    out = tmp_path / "deep/out"
    code, lines = grow(capsys, "--preset", "P", "--outputs", "lattice", "--lattice", "10", "--format", fmt,
                       "--out", str(out))
    assert code == 2 and len(lines) == 1, lines
    assert lines[0].startswith("tpms_grower: error: the outputs need about ") and "1.0 GB are free" in lines[0]
    assert not (tmp_path / "deep").exists()  # nothing made, not even the folder above


def test_a_parts_kit_the_disk_cannot_hold_is_refused_before_the_growth(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(shutil, "disk_usage", lambda path: Usage(10**9, 10**9 - 10**5, 10**5))
    code, lines = grow(capsys, "--preset", "P-thesis-draft", "--standard-lengths", "2", "--out", str(tmp_path / "o"))
    assert code == 2 and lines[0].startswith("tpms_grower: error: the outputs need about ") and len(lines) == 1
    assert list(tmp_path.iterdir()) == []


def test_outputs_that_fit_are_written(tmp_path, monkeypatch, capsys):
    settings = load_preset("P-thesis-draft")[1]
    need = sum(mesh_bytes("obj", v, 2 * v) for v in (patch_particles(settings), lattice_particles(settings, (1, 1, 1))))
    monkeypatch.setattr(shutil, "disk_usage", lambda path: Usage(10**12, 0, 2 * need))
    code, lines = grow(capsys, "--preset", "P-thesis-draft", "--out", str(tmp_path / "o"))
    assert code == 0 and lines[-1] == f"wrote {tmp_path / 'o'}/", lines
    written = os.path.getsize(tmp_path / "o/patch.obj") + os.path.getsize(tmp_path / "o/module.obj")
    assert 0.5 * written < need < 1.5 * written  # the estimate is of the right size


def test_a_render_the_memory_cannot_hold_is_refused_before_the_growth(tmp_path, monkeypatch, capsys):
    pytest.importorskip("bpy")
    from tpms_grower.core.model import estimate

    monkeypatch.setattr(estimate, "available_memory", lambda: 2**30)
    code, lines = grow(capsys, "--preset", "P", "--render", str(tmp_path / "p.png"), "--display", "lattice",
                       "--lattice", "10", "--thickness", "10", "--out", str(tmp_path / "o"))
    assert code == 2 and len(lines) == 1, lines
    assert lines[0].startswith("tpms_grower: error: --render: about ") and "1.0 GB of memory available" in lines[0]
    assert list(tmp_path.iterdir()) == []
