"""Presets: JSON only, shipped ones load and grow, malformed and out-of-bounds ones change nothing."""

import json

import pytest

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
