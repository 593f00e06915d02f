"""Parts in Blender: tpms.rationalize, tpms.export_parts, tpms.bake_parts and the Fabrication panel."""

import csv
import errno
import json
import os

import bpy  # noqa: I001 -- bpy first: it puts Blender's own modules on the path
import numpy as np
import pytest

from blender_helpers import add_surface, evaluated_positions, ext, extension, scene  # noqa: F401 -- fixtures

FILES = {"module.obj", "cutlist.csv", "cutlist_summary.csv", "joints.csv", "cutlist.svg", "tpms_parts.json"}


def built_surface():
    """A P-build surface grown to the end (20 particles: rationalized in well under a second)."""
    obj = add_surface(mode="SOAP")
    assert bpy.ops.tpms.preset_apply(name="P-build") == {'FINISHED'}
    assert bpy.ops.tpms.grow(steps=400) == {'FINISHED'}
    assert ext("operators.registry").cached(obj).finished
    return obj


def tree(folder):
    """Every file under ``folder`` by its relative path, with its bytes."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def labels(folder):
    with open(folder / "cutlist.csv") as f:
        rows = csv.DictReader(f)
        actual = next(c for c in rows.fieldnames if c.startswith("actual_length ("))  # its unit the scene's
        return [(r["label"], r["class"], r[actual]) for r in rows]


def test_the_operators_and_the_panel_are_registered(scene):
    for name in ("TPMS_OT_rationalize", "TPMS_OT_export_parts", "TPMS_OT_bake_parts", "TPMS_PT_fabrication"):
        assert hasattr(bpy.types, name), name


def test_rationalize_stores_its_settings_and_reports_the_figures(scene):
    obj = built_surface()
    assert bpy.ops.tpms.rationalize(standard_lengths=6, starts=10) == {'FINISHED'}
    props = obj.tpms
    assert (props.parts_lengths, props.parts_starts) == (6, 10)
    assert props.parts_status.startswith("6 lengths: ") and "of 1,800 struts within +-1 %" in props.parts_status
    kit, _ = ext("operators.fabricate").surface_kit(obj)
    f = kit.figures()
    assert f["share_within_1pct"] >= 0.85 and f["surface_distance_max_a"] <= 1e-5
    # the surface itself is not moved
    sim = ext("operators.registry").cached(obj)
    assert np.abs(sim.state.positions - kit.state.positions).max() > 0
    assert np.array_equal(kit.grown.positions, sim.state.positions)


def test_a_preset_fills_the_fabrication_panel_with_its_fit(scene):
    obj = add_surface(mode="SOAP")
    props = obj.tpms
    props.parts_lengths, props.parts_coverage, props.parts_starts = 3, 0.5, 7
    props.parts_tolerance, props.parts_surface_tolerance = 0.05, 0.001
    assert bpy.ops.tpms.preset_apply(name="P-build") == {'FINISHED'}
    preset = ext("core.model.settings").load_preset("P-build")[1]
    assert (props.parts_lengths, props.parts_starts) == (preset.standard_lengths, preset.fabrication_starts) == (6, 40)
    assert (props.parts_coverage, props.parts_surface_tolerance) == (0.0, 0.0)
    fabrication = ext("core.product.fabrication")
    # the command line's fit of the preset's growth (its lengths and starts, the core's tolerances)
    cli_fit = fabrication.FabricationSettings(classes=6, starts=40).validated()
    assert ext("operators.fabricate").parts_settings(props) == cli_fit
    assert bpy.ops.tpms.grow(steps=400) == {'FINISHED'} and ext("operators.registry").cached(obj).finished
    assert bpy.ops.tpms.rationalize() == {'FINISHED'}
    kit, _ = ext("operators.fabricate").surface_kit(obj)
    assert kit.settings == cli_fit and kit.figures()["share_within_1pct"] == 1656 / 1800  # the command line's 92 %
    assert props.parts_status.startswith("6 lengths: 92.0 % of 1,800 struts within +-1 %")
    # a preset that names no fit gives the core's: one start
    assert bpy.ops.tpms.preset_apply(name="P") == {'FINISHED'}
    assert (props.parts_lengths, props.parts_starts) == (6, 1)
    assert ext("operators.fabricate").parts_settings(props) == fabrication.FabricationSettings().validated()


def test_a_saved_preset_carries_the_fabrication_panels_fit(scene):
    obj = add_surface(mode="SOAP")
    settings_from_props = ext("operators.props_settings").settings_from_props
    presets = ext("operators.presets")
    assert bpy.ops.tpms.preset_apply(name="P-build") == {'FINISHED'}
    obj.tpms.parts_lengths, obj.tpms.parts_starts = 8, 12
    settings = settings_from_props(obj.tpms)
    assert (settings.standard_lengths, settings.fabrication_starts) == (8, 12)
    data = presets.preset_dict(obj, "mine")
    assert (data["standard_lengths"], data["fabrication_starts"]) == (8, 12)
    assert bpy.ops.tpms.preset_apply(name="P") == {'FINISHED'}
    settings = settings_from_props(obj.tpms)
    assert (settings.standard_lengths, settings.fabrication_starts) == (0, 1)  # P makes no parts
    obj.tpms.parts_starts = 5
    assert settings_from_props(obj.tpms).standard_lengths == 0 and presets.preset_dict(obj, "x")["fabrication_starts"] == 5


@pytest.mark.parametrize("kw,message", [
    ({"standard_lengths": 0}, "from 1 to 64, got 0"),
    ({"tolerance": 0.0}, "the length tolerance must be in (0, 0.5] (relative), got 0.0"),
    ({"coverage": 1.5}, "the coverage must be a share in (0, 1], got 1.5"),
    # float32 properties are said as typed, not as float32 holds them (0.699999988079071)
    ({"tolerance": 0.7}, "(relative), got 0.7"),
    ({"coverage": 1.1}, "(0, 1], got 1.1"),
    ({"surface_tolerance": 0.3}, "(times a), got 0.3"),
])
def test_bad_parts_input_is_one_line_and_changes_nothing(scene, kw, message):
    obj = built_surface()
    before = (obj.tpms.parts_lengths, obj.tpms.parts_tolerance, obj.tpms.parts_coverage)
    with pytest.raises(RuntimeError) as info:
        bpy.ops.tpms.rationalize(**kw)
    assert str(info.value).strip().endswith(message) and len(str(info.value).strip().splitlines()) == 1
    assert (obj.tpms.parts_lengths, obj.tpms.parts_tolerance, obj.tpms.parts_coverage) == before
    assert obj.tpms.parts_status == ""


def test_exported_labels_are_stable_across_a_save_and_reload(scene, tmp_path):
    obj = built_surface()
    obj.tpms.parts_starts = 5
    first, second = tmp_path / "first", tmp_path / "second"
    first.mkdir()
    second.mkdir()
    assert bpy.ops.tpms.export_parts(directory=str(first)) == {'FINISHED'}
    assert {p.name for p in first.iterdir()} == FILES
    path = str(tmp_path / "parts.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["TPMS P"]
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.tpms.export_parts(directory=str(second), rings=True) == {'FINISHED'}
    assert labels(first) == labels(second) and len(labels(first)) == 1800
    assert len({label for label, _, _ in labels(first)}) == 1800
    assert (second / "rings.csv").is_file()
    # exporting again into the same folder replaces what the export wrote (with hubs, twice)
    for _ in range(2):
        assert bpy.ops.tpms.export_parts(directory=str(first), hub_diameter=0.01) == {'FINISHED'}
    types = ext("operators.fabricate").surface_kit(obj)[0].figures()["joint_types"]["2"]
    assert len(list((first / "hubs").iterdir())) == types
    assert {p.name for p in first.iterdir()} == FILES | {"hubs"}
    with pytest.raises(RuntimeError) as info:
        bpy.ops.tpms.export_parts(directory=str(first), hub_diameter=-0.3)
    assert str(info.value).strip().endswith("(0: no hubs), got -0.3")


def test_export_never_replaces_a_file_it_did_not_write(scene, tmp_path):
    built_surface()
    (tmp_path / "cutlist.csv").write_text("someone else's\n")
    with pytest.raises(RuntimeError) as info:
        bpy.ops.tpms.export_parts(directory=str(tmp_path))
    assert "holds files this program did not write" in str(info.value)
    assert (tmp_path / "cutlist.csv").read_text() == "someone else's\n"
    assert [p.name for p in tmp_path.iterdir()] == ["cutlist.csv"]
    with pytest.raises(RuntimeError) as info:
        bpy.ops.tpms.export_parts(directory=str(tmp_path / "missing"))
    assert "does not exist" in str(info.value)


def test_an_export_without_a_folder_says_one_is_needed(scene):
    built_surface()
    with pytest.raises(RuntimeError) as info:
        bpy.ops.tpms.export_parts()
    assert "a folder is needed" in str(info.value) and "''" not in str(info.value)


def test_a_path_in_the_blend_s_folder_is_refused_in_one_line_in_a_file_never_saved(scene, tmp_path, monkeypatch):
    """// in a file never saved has no folder: refused, nothing written into the working folder; once
    the file is saved, // is its folder."""
    built_surface()
    monkeypatch.chdir(tmp_path)
    with pytest.raises(RuntimeError) as info:
        bpy.ops.tpms.export_parts(directory="//")
    assert "this file has not been saved" in str(info.value) and len(str(info.value).strip().splitlines()) == 1
    with pytest.raises(RuntimeError) as info:
        bpy.ops.tpms.preset_apply(filepath="//mine.json")
    assert "this file has not been saved" in str(info.value)
    assert list(tmp_path.iterdir()) == []
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "saved.blend"))
    (tmp_path / "parts").mkdir()
    assert bpy.ops.tpms.export_parts(directory="//parts") == {'FINISHED'}
    assert {p.name for p in (tmp_path / "parts").iterdir()} == FILES


def test_the_path_properties_take_the_blend_s_folder_without_a_warning(scene):
    """Every path an operator resolves with // says so to Blender (4.5+ marks a // path without the
    option as unsupported: the presentation's own default would be shown as a warning)."""
    compat = ext("operators.compat")
    paths = [(op, prop) for op in dir(bpy.ops.tpms)
             for prop in getattr(bpy.ops.tpms, op).get_rna_type().properties if prop.subtype in {'FILE_PATH', 'DIR_PATH'}]
    assert {op for op, _ in paths} == {"render_presentation", "export_parts", "preset_apply"}
    for op, prop in paths:
        supports = getattr(prop, "is_path_supports_blend_relative", None)
        assert supports is (True if compat.BLEND_RELATIVE_PATH else None), (op, prop.identifier)


def test_the_operators_lengths_are_shown_in_the_scene_s_unit(scene):
    hub = bpy.ops.tpms.export_parts.get_rna_type().properties["hub_diameter"]
    assert (hub.subtype, hub.unit) == ('DISTANCE', 'LENGTH')


def test_an_export_replaces_the_earlier_kit_whole(scene, tmp_path):
    built_surface()
    kit = tmp_path / "kit"
    kit.mkdir()
    assert bpy.ops.tpms.export_parts(directory=str(kit), rings=True, hub_diameter=0.01) == {'FINISHED'}
    assert {"rings.csv", "ring_pairs.csv", "hubs/J001.stl"} <= set(tree(kit))
    assert bpy.ops.tpms.export_parts(directory=str(kit)) == {'FINISHED'}
    assert {p.name for p in kit.iterdir()} == FILES  # none of the first kit's rings or hubs
    manifest = json.loads((kit / "tpms_parts.json").read_text())
    assert manifest["written_by"] == "tpms_grower" and manifest["files"] == sorted(tree(kit))
    assert [p.name for p in tmp_path.iterdir()] == ["kit"]


def test_export_never_removes_a_users_file_in_the_kit(scene, tmp_path):
    built_surface()
    assert bpy.ops.tpms.export_parts(directory=str(tmp_path), hub_diameter=0.01) == {'FINISHED'}
    (tmp_path / "hubs" / "my_notes.txt").write_text("mine")
    before = tree(tmp_path)
    with pytest.raises(RuntimeError) as info:
        bpy.ops.tpms.export_parts(directory=str(tmp_path))
    assert "holds files this program did not write" in str(info.value)
    assert tree(tmp_path) == before


def test_a_move_into_the_kit_that_fails_leaves_the_earlier_kit_whole(scene, tmp_path, monkeypatch):
    obj = built_surface()
    kit = tmp_path / "kit"
    kit.mkdir()
    assert bpy.ops.tpms.export_parts(directory=str(kit), rings=True, hub_diameter=0.01) == {'FINISHED'}
    before = tree(kit)
    moves = []

    def failing(real):
        def move(src, dst, **kw):  # the second move of a folder or file into the kit fails
            if os.path.realpath(dst) == str(kit) or os.path.realpath(dst).startswith(f"{kit}/"):
                moves.append(dst)
                if len(moves) == 2:
                    raise OSError(errno.EIO, "Input/output error", str(dst))
            return real(src, dst, **kw)
        return move

    obj.name = "TPMS renamed"  # every file's header names the surface: each file of the new kit differs
    monkeypatch.setattr(os, "rename", failing(os.rename))
    monkeypatch.setattr(os, "replace", failing(os.replace))
    with pytest.raises(RuntimeError) as info:
        bpy.ops.tpms.export_parts(directory=str(kit), hub_diameter=0.02)
    monkeypatch.undo()
    assert "Input/output error" in str(info.value) and len(str(info.value).strip().splitlines()) == 1
    assert tree(kit) == before and [p.name for p in tmp_path.iterdir()] == ["kit"]


def test_bake_makes_tubes_with_one_material_per_class(scene):
    obj = built_surface()
    obj.tpms.parts_starts = 5
    assert bpy.ops.tpms.rationalize(standard_lengths=4) == {'FINISHED'}
    assert bpy.ops.tpms.bake_parts() == {'FINISHED'}
    tubes = bpy.data.objects[f"{obj.name} struts"]
    mesh = tubes.data
    names = [m.name for m in mesh.materials]
    assert names == ["TPMS strut A", "TPMS strut B", "TPMS strut C", "TPMS strut D", "TPMS strut special"]
    sides = ext("operators.fabricate").TUBE_SIDES
    assert len(mesh.polygons) == 1800 * 2 * sides and len(mesh.vertices) == 1800 * 2 * sides
    index = np.empty(len(mesh.polygons), np.int32)
    mesh.polygons.foreach_get("material_index", index)
    kit, _ = ext("operators.fabricate").surface_kit(obj)
    cls = ext("core.product.fabrication.export").strut_table(kit)[0]
    expected = np.where(cls < 0, 4, cls)
    assert np.array_equal(np.bincount(index, minlength=5), 2 * sides * np.bincount(expected, minlength=5))
    assert len(tubes.modifiers) == 0 and not tubes.tpms.is_surface


def test_the_fabrication_panel_draws_its_settings_and_operators(scene):
    from types import SimpleNamespace

    from test_blender_extension import FakeLayout

    obj = built_surface()
    assert bpy.ops.tpms.rationalize(standard_lengths=3) == {'FINISHED'}
    panel = ext("panels.fabrication").TPMS_PT_fabrication
    ctx = SimpleNamespace(active_object=obj, object=obj)
    assert panel.poll(ctx)
    calls = []
    panel.draw(SimpleNamespace(layout=FakeLayout(calls)), ctx)
    assert {name for _, name in calls} == {"parts_lengths", "parts_coverage", "parts_tolerance",
                                            "parts_surface_tolerance", "parts_starts", "parts_tube_radius"}


def column(path, key):
    with open(path) as f:
        return np.array([float(r[key]) for r in csv.DictReader(f) if r[key]])


def obj_vertices_and_comment(path):
    lines = path.read_text().splitlines()
    vertices = np.array([[float(x) for x in line.split()[1:4]] for line in lines if line.startswith("v ")])
    return vertices, " ".join(line for line in lines if line.startswith("#"))


def test_export_writes_the_object_as_placed_in_the_scenes_length_unit(scene, tmp_path):
    units = bpy.context.scene.unit_settings
    units.system, units.length_unit, units.scale_length = 'METRIC', 'MILLIMETERS', 0.001
    obj = add_surface(mode="SOAP")
    assert bpy.ops.tpms.preset_apply(name="P-build") == {'FINISHED'}
    obj.tpms.size = 200.0  # a 200 mm cell
    assert bpy.ops.tpms.grow(steps=400) == {'FINISHED'}
    folder = {name: tmp_path / name for name in ("own", "placed", "metres", "uneven", "plain")}
    for path in folder.values():
        path.mkdir()
    assert bpy.ops.tpms.export_parts(directory=str(folder["own"])) == {'FINISHED'}
    obj.scale = (2.0, 2.0, 2.0)
    obj.rotation_euler = (0.0, 0.0, np.pi / 2)
    obj.location = (10.0, 20.0, 30.0)
    bpy.context.view_layer.update()
    assert bpy.ops.tpms.export_parts(directory=str(folder["placed"]), rings=True) == {'FINISHED'}
    # the lengths are the placed object's, in millimetres, and every file says so
    own = column(folder["own"] / "cutlist_summary.csv", "nominal_length (mm)")
    placed = column(folder["placed"] / "cutlist_summary.csv", "nominal_length (mm)")
    assert len(own) == 6 and np.abs(placed / own - 2).max() <= 1e-9
    actual = column(folder["placed"] / "cutlist.csv", "actual_length (mm)")
    assert np.abs(actual / column(folder["own"] / "cutlist.csv", "actual_length (mm)") - 2).max() <= 1e-9
    v0, comment0 = obj_vertices_and_comment(folder["own"] / "module.obj")
    v1, comment1 = obj_vertices_and_comment(folder["placed"] / "module.obj")
    turned = np.column_stack([-v0[:, 1], v0[:, 0], v0[:, 2]])  # a quarter turn about Z
    assert np.abs(v1 - (2 * turned + [10.0, 20.0, 30.0])).max() <= 1e-6 * 400
    assert "cube edge 200 mm" in comment0 and "cube edge 400 mm" in comment1 and "lengths in mm" in comment1
    obj.tpms.weld = True  # the module as the viewport shows it, realized, where the files put it
    shown = evaluated_positions(obj) @ np.array(obj.matrix_world)[:3, :3].T + [10.0, 20.0, 30.0]
    assert np.abs(np.concatenate([shown.min(0) - v1.min(0), shown.max(0) - v1.max(0)])).max() <= 1e-3 * 400
    positions = np.array([[float(x) for x in r["position (mm)"].split()]
                          for r in csv.DictReader(open(folder["placed"] / "joints.csv"))])
    assert np.abs(positions - v1).max() <= 1e-6 * 400  # joints.csv writes 9 digits
    assert "radius (mm)" in (folder["placed"] / "rings.csv").read_text().splitlines()[0]
    sheet = (folder["placed"] / "cutlist.svg").read_text()
    assert "a = 400 mm" in sheet and "(mm)" in sheet and " mm</text>" in sheet  # the title, the table, the scale bar
    assert json.loads((folder["placed"] / "tpms_parts.json").read_text())["length_unit"] == "mm"
    # metres: the same object, its lengths a thousandth
    units.length_unit = 'METERS'
    assert bpy.ops.tpms.export_parts(directory=str(folder["metres"])) == {'FINISHED'}
    metres = column(folder["metres"] / "cutlist_summary.csv", "nominal_length (m)")
    assert np.abs(metres / placed - 1e-3).max() <= 1e-12
    # a non-uniform world scale: one line, nothing written
    obj.scale = (1.0, 2.0, 1.0)
    bpy.context.view_layer.update()
    with pytest.raises(RuntimeError) as info:
        bpy.ops.tpms.export_parts(directory=str(folder["uneven"]))
    assert "scaled unevenly" in str(info.value) and len(str(info.value).strip().splitlines()) == 1
    assert list(folder["uneven"].iterdir()) == []
    # no unit system: Blender units, unscaled
    obj.scale = (1.0, 1.0, 1.0)
    units.system = 'NONE'
    bpy.context.view_layer.update()
    assert bpy.ops.tpms.export_parts(directory=str(folder["plain"])) == {'FINISHED'}
    assert np.abs(column(folder["plain"] / "cutlist_summary.csv", "nominal_length (Blender units)") / own - 1).max() \
        <= 1e-12
