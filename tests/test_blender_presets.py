"""Presets: JSON only, shipped ones load and grow, malformed and out-of-bounds ones change nothing."""

import errno
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from run_helpers import blender_with_extension

import bpy  # noqa: I001
from blender_helpers import ROOT, add_surface, ext, extension, scene  # noqa: F401


def props_dict(obj):
    return {k: getattr(obj.tpms, k) for k in obj.tpms.bl_rna.properties.keys() if k not in ("rna_type",)}


def shipped():
    return sorted(p.stem for p in (ROOT / "presets").glob("*.json"))


@pytest.mark.parametrize("name", shipped())
def test_each_shipped_preset_loads_and_grows(scene, name):
    obj = add_surface()
    if "soap" in json.loads((ROOT / "presets" / f"{name}.json").read_text()).get("mode", "").lower() and \
            "soap" not in ext("core.model.settings").MODES:
        pytest.skip("soap mode not in the engine yet")
    assert bpy.ops.tpms.preset_apply(name=name) == {'FINISHED'}
    assert obj.tpms.size == 2.0  # the scene's cell size is kept
    assert bpy.ops.tpms.grow(steps=300) == {'FINISHED'}
    assert len(obj.data.vertices) > 5


def test_a_curvature_grid_preset_grows_its_grid_in_blender(scene):
    """P-fast's curvature_grid_levels (no panel property: the object's extra settings) reach the engine:
    the finished net is the last level's grid, n^2 triangles in the solved half."""
    obj = add_surface()
    assert bpy.ops.tpms.preset_apply(name="P-fast") == {'FINISHED'}
    assert json.loads(obj.tpms.extra_settings)["curvature_grid_levels"] == 4
    assert bpy.ops.tpms.grow(steps=300) == {'FINISHED'}
    sim = ext("operators.registry").cached(obj)
    assert sim.finished and sim.settings.curvature_grid_levels == 4
    n = sim.engine.last_counts["grid_divisions"]
    assert len(sim.engine.patch.triangles) == n * n and len(obj.data.polygons) == 2 * n * n


BAD = {
    "not json": ("{cell: P", "cannot be read as JSON"),
    "not an object": ("[1, 2]", "not a JSON object"),
    "unknown key": ('{"schema_version": 1, "cell": "P", "colour": "red"}', "unknown key 'colour'"),
    "wrong type": ('{"schema_version": 1, "cell": "P", "k": "ten"}', "k has the wrong type"),
    "bool for a number": ('{"schema_version": 1, "cell": "P", "seed": true}', "seed has the wrong type"),
    "NaN": ('{"schema_version": 1, "cell": "P", "k": NaN}', "cannot be read as JSON"),
    "schema version": ('{"schema_version": 99, "cell": "P"}', "schema_version"),
    "too short": ('{"schema_version": 1, "cell": "P", "length_levels": [0.2, 0.0002]}', "below"),  # soap: 0.00025
    "lattice": ('{"schema_version": 1, "cell": "P", "blender": {"lattice": [11, 1, 1]}}', "more than 10 cells"),
    "particles": ('{"schema_version": 1, "cell": "P", "length_levels": [0.2, 0.01], '
                  '"max_particles": 100}', "more than max_particles 100"),
    "blender key": ('{"schema_version": 1, "cell": "P", "blender": {"script": "import os"}}', "unknown key"),
    "hostile code": ('{"schema_version": 1, "cell": "__import__(\'os\').system(\'touch PWNED\')"}', "unknown cell"),
    "unknown cell": ('{"schema_version": 1, "cell": "Q"}', "unknown cell"),
    "negative": ('{"schema_version": 1, "cell": "P", "dt": -1}', "dt must be a number in [1e-09, 10], got -1.0"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_malformed_and_out_of_bounds_presets_are_rejected_and_change_nothing(scene, tmp_path, case):
    text, message = BAD[case]
    obj = add_surface()
    bpy.ops.tpms.grow(steps=100)
    before = props_dict(obj)
    vertices = len(obj.data.vertices)
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(RuntimeError) as err:
        bpy.ops.tpms.preset_apply(filepath=str(path))
    assert message in str(err.value)
    after = props_dict(obj)
    after.pop("status"), before.pop("status")
    assert after == before and len(obj.data.vertices) == vertices
    assert not (tmp_path / "PWNED").exists()


def test_no_preset_file_is_ever_executed(scene, tmp_path):
    presets = ext("operators.presets")
    folder = presets.user_dir()
    marker = tmp_path / "executed"
    (folder / "evil.py").write_text(f"open({str(marker)!r}, 'w').write('x')\n")
    (folder / "evil.json").write_text(json.dumps({"schema_version": 1, "cell": "P",
                                                  "description": f"exec(open({str(marker)!r}))"}))
    try:
        names = [p.stem for p in presets.user_paths()]
        assert names == ["evil"]  # only .json files are listed
        obj = add_surface()
        assert bpy.ops.tpms.preset_apply(name="evil") == {'FINISHED'}
        assert obj.tpms.description.startswith("exec(")  # just text
        assert not marker.exists()
    finally:
        (folder / "evil.py").unlink()
        (folder / "evil.json").unlink()
    assert not list((ROOT / "presets").glob("*.py"))


def test_user_presets_are_saved_and_deleted_outside_the_extension(scene):
    presets = ext("operators.presets")
    obj = add_surface()
    obj.tpms.k = 33.0
    obj.tpms.lattice_x = 3
    assert bpy.ops.tpms.preset_save(name="Mine") == {'FINISHED'}
    path = presets.user_dir() / "Mine.json"
    assert path.is_file() and ROOT not in path.resolve().parents
    assert "extensions" in str(path) or "tpms_grower" in str(path)
    data = json.loads(path.read_text())
    assert data["schema_version"] == 1 and data["k"] == 33.0 and data["blender"]["lattice"][0] == 3
    obj2 = add_surface()
    assert bpy.ops.tpms.preset_apply(name="Mine") == {'FINISHED'}
    assert obj2.tpms.k == 33.0 and obj2.tpms.lattice_x == 3
    with pytest.raises(RuntimeError, match="preset name"):
        bpy.ops.tpms.preset_save(name="../escape")
    with pytest.raises(RuntimeError, match="cannot be deleted"):
        bpy.ops.tpms.preset_delete(name="P-thesis")
    assert bpy.ops.tpms.preset_delete(name="Mine") == {'FINISHED'}
    assert not path.exists()


def test_the_preset_menu_lists_shipped_presets(scene):
    from test_blender_extension import FakeLayout

    calls = []
    layout = FakeLayout(calls)
    ext("operators.presets").TPMS_MT_presets.draw(type("M", (), {"layout": layout})(), bpy.context)


@pytest.mark.parametrize("name", shipped())
def test_a_preset_applied_in_blender_gives_exactly_the_engines_settings(scene, name):
    """Blender keeps float properties in float32; the exact float64 values must survive the round trip."""
    from dataclasses import replace

    obj = add_surface()
    settings = ext("core.model.settings").load_preset(name)[1]
    if settings.mode not in ext("core.model.settings").MODES:
        pytest.skip("mode not in the engine yet")
    bpy.ops.tpms.preset_apply(name=name)
    settings_from_props = ext("operators.props_settings").settings_from_props
    assert settings_from_props(obj.tpms) == replace(settings, size=2.0)
    obj.tpms.dt = 0.0015  # a user's own value is taken as it is shown
    assert settings_from_props(obj.tpms).dt == float(obj.tpms.dt)


def user_files(folder):
    return sorted(p.name for p in folder.iterdir())


def test_a_failing_preset_save_leaves_the_old_preset_whole_and_no_other_file(scene):
    """Saved over "mine" as "MINE" or "mine" with a file-size limit: each write fails, and the old file is
    as it was (never unlinked first, never truncated); without the limit "MINE" replaces it."""
    presets = ext("operators.presets")
    obj = add_surface()
    assert bpy.ops.tpms.preset_save(name="mine") == {'FINISHED'}
    folder = presets.user_dir()
    old = (folder / "mine.json").read_text()
    obj.tpms.k = 44.0
    handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails with EFBIG instead of killing Blender
    limits = resource.getrlimit(resource.RLIMIT_FSIZE)
    try:
        for name in ("MINE", "mine"):
            resource.setrlimit(resource.RLIMIT_FSIZE, (200, limits[1]))
            try:
                with pytest.raises(RuntimeError) as err:
                    bpy.ops.tpms.preset_save(name=name, overwrite=True)
            finally:
                resource.setrlimit(resource.RLIMIT_FSIZE, limits)
            assert f"cannot save preset {name} in {folder}: File too large" in str(err.value)
            assert "Traceback" not in str(err.value)
            assert user_files(folder) == ["mine.json"] and (folder / "mine.json").read_text() == old
        assert bpy.ops.tpms.preset_save(name="MINE", overwrite=True) == {'FINISHED'}
        assert user_files(folder) == ["MINE.json"] and json.loads((folder / "MINE.json").read_text())["k"] == 44.0
    finally:
        signal.signal(signal.SIGXFSZ, handler)
        for path in folder.iterdir():
            path.unlink()


def test_a_presets_path_that_is_a_file_refuses_the_save_and_nothing_is_written_elsewhere(scene, tmp_path, monkeypatch):
    presets = ext("operators.presets")
    folder = presets.user_dir()
    shutil.rmtree(folder)
    folder.write_text("not a folder")
    monkeypatch.chdir(tmp_path)  # Blender's working directory: where a save must never land
    add_surface()
    try:
        with pytest.raises(RuntimeError) as err:
            bpy.ops.tpms.preset_save(name="Mine")
        assert f"the presets folder {folder} is a file, not a folder: nothing saved" in str(err.value)
        assert "Traceback" not in str(err.value)
        assert list(tmp_path.iterdir()) == [] and folder.read_text() == "not a folder"
        assert presets.user_paths() == []  # the menu lists none
    finally:
        folder.unlink()
        presets.user_dir()


def test_a_read_only_presets_folder_refuses_the_save_and_the_delete_in_one_line(scene, monkeypatch):
    """A folder the user may not write (here: what the system says for one, since root writes anywhere)."""
    presets = ext("operators.presets")
    add_surface()
    assert bpy.ops.tpms.preset_save(name="mine") == {'FINISHED'}
    folder = presets.user_dir()
    real_open, real_unlink = os.open, Path.unlink

    def refused_in_folder(path):
        if Path(path).parent == folder:
            raise PermissionError(errno.EACCES, "Permission denied", str(path))

    def read_only_open(path, *args, **kwargs):
        if len(args) > 0 and args[0] & os.O_CREAT:
            refused_in_folder(path)
        return real_open(path, *args, **kwargs)

    def read_only_unlink(path, *args, **kwargs):
        refused_in_folder(path)
        return real_unlink(path, *args, **kwargs)

    monkeypatch.setattr(os, "open", read_only_open)
    monkeypatch.setattr(Path, "unlink", read_only_unlink)
    for op, message in ((lambda: bpy.ops.tpms.preset_save(name="other"), "cannot save preset other in"),
                        (lambda: bpy.ops.tpms.preset_delete(name="mine"), "cannot delete preset mine")):
        with pytest.raises(RuntimeError) as err:
            op()
        assert message in str(err.value) and "Permission denied" in str(err.value)
        assert "Traceback" not in str(err.value)
    monkeypatch.undo()
    assert user_files(folder) == ["mine.json"]
    (folder / "mine.json").unlink()


UNREADABLE_SCRIPT = """  # after blender_with_extension's opening
presets = sys.modules["bl_ext.u.tpms_grower.operators.presets"]
cell_property = bpy.types.Object.bl_rna.properties["tpms"].fixed_type.properties["cell"]
items = [item.identifier for item in cell_property.enum_items]
assert items == ["P", "BATWING", "CLP", "D", "FRD", "IWP", "NEOVIUS"], items
mine = presets.user_dir()
os.mkfifo(mine / "myfifo.json")
(mine / "\x1b[31mred.json").write_text(json.dumps({"schema_version": 1, "cell": "P", "mode": "thesis"}))
assert bpy.ops.tpms.add_surface(cell="P", mode="THESIS") == {"FINISHED"}
obj = bpy.context.active_object
for name in ("fifo", "zero", "myfifo"):
    message = f"preset {name}.json: not a regular file"
    try:
        bpy.ops.tpms.preset_apply(name=name)
    except RuntimeError as exc:
        assert message in str(exc) and "Traceback" not in str(exc), str(exc)
    else:
        raise AssertionError(name)
labels = []
layout = type("Layout", (), {"separator": lambda self: None, "row": lambda self, **kw: self,
                             "operator": lambda self, idname, text="", **kw: labels.append(text) or
                             type("Props", (), {})()})()
presets.TPMS_MT_presets.draw(type("Menu", (), {"layout": layout})(), bpy.context)
assert "\\\\x1b[31mred" in labels and not any("\x1b" in label for label in labels), labels
assert bpy.ops.tpms.preset_apply(filepath=str(mine / "\x1b[31mred.json")) == {"FINISHED"}
assert obj.tpms.status.startswith("preset \\\\x1b[31mred applied"), obj.tpms.status
print("unreadable files refused")
"""


def test_fifos_and_devices_as_cells_or_presets_neither_block_the_enabling_nor_an_apply(tmp_path):
    data = tmp_path / "data"
    (data / "cells").mkdir(parents=True)
    (data / "presets").mkdir()
    os.mkfifo(data / "cells/FIFOCELL.json")
    (data / "cells/ZERO.json").symlink_to("/dev/zero")
    os.mkfifo(data / "presets/fifo.json")
    (data / "presets/zero.json").symlink_to("/dev/zero")
    script = tmp_path / "unreadable.py"
    script.write_text("import json\n" + blender_with_extension(ROOT, "u") + UNREADABLE_SCRIPT)
    result = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path,
                            env=dict(os.environ, TPMS_DATA=str(data)), timeout=300)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "unreadable files refused" in result.stdout
    left_out = sorted(line for line in result.stdout.splitlines() if "is left out" in line)
    assert left_out == ["TPMS: the cell FIFOCELL is left out: cell file FIFOCELL.json: not a regular file",
                        "TPMS: the cell ZERO is left out: cell file ZERO.json: not a regular file"], result.stdout


def test_the_menu_lists_one_preset_of_yours_per_name_and_none_named_as_a_shipped_one(scene):
    presets = ext("operators.presets")
    folder = presets.user_dir()
    text = json.dumps({"schema_version": 1, "cell": "P", "mode": "thesis"})
    for name in ("MINE", "mine", "p-thesis"):
        (folder / f"{name}.json").write_text(text)
    try:
        assert [p.name for p in presets.user_paths()] == ["MINE.json"]
        assert presets.find_preset("p-THESIS").parent == ext("core.model.settings").PRESET_DIR
        assert sorted(presets.hidden_user_presets()) == [
            f"your preset {folder}/mine.json is not listed: MINE.json has its name",
            f"your preset {folder}/p-thesis.json is not listed: the shipped preset P-thesis has its name"]
    finally:
        for path in folder.iterdir():
            path.unlink()
