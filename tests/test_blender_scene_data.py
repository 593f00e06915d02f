"""A surface among the designer's own data: Blender's Apply, linked duplicates, what a saved file keeps."""

import os

import pytest

import bpy  # noqa: I001
from blender_helpers import add_surface, evaluated_faces, ext, extension, scene  # noqa: F401

HELPER_KINDS = ("Welded", "Shell", "Rims", "Render Rims")


def cached(obj):
    return ext("operators.registry").cached(obj)


def grown(display="MODULE", weld=False, thick=False, counts=(1, 1, 1), steps=300):
    obj = add_surface()
    assert bpy.ops.tpms.grow(steps=steps) == {'FINISHED'}
    obj.tpms.display = display
    obj.tpms.lattice_x, obj.tpms.lattice_y, obj.tpms.lattice_z = counts
    obj.tpms.weld = weld
    obj.tpms.use_solidify = thick
    bpy.context.view_layer.update()
    return obj


def helpers_of(obj) -> list[str]:
    """The names of the surface's helper objects that exist in the file's data."""
    names = {f"TPMS {kind} {obj.tpms.uid[:8]}" for kind in HELPER_KINDS}
    return sorted(o.name for o in bpy.data.objects if o.name in names)


# --- Apply of the TPMS modifier: at every display, what was shown ---------------------------------------------
@pytest.mark.parametrize("display, weld, thick, counts", [
    ("PATCH", False, False, (1, 1, 1)), ("MODULE", False, False, (1, 1, 1)), ("MODULE", True, False, (1, 1, 1)),
    ("LATTICE", False, False, (2, 1, 1)), ("LATTICE", True, False, (2, 1, 1)), ("MODULE", False, True, (1, 1, 1)),
    ("LATTICE", True, True, (2, 1, 1))])
def test_applying_the_tpms_modifier_gives_what_was_shown_at_every_display(scene, display, weld, thick, counts):
    obj = grown(display, weld, thick, counts)
    name, particles, iteration = obj.name, len(obj.data.vertices), cached(obj).iteration
    shown = evaluated_faces(obj)
    assert bpy.ops.object.modifier_apply(modifier=ext("operators.stack").MODIFIER_NAME) == {'FINISHED'}
    bpy.context.view_layer.update()  # the depsgraph handler repairs the surface
    converted = bpy.data.objects[f"{name} converted"]
    assert len(converted.data.polygons) == shown and not converted.modifiers and not converted.tpms.is_surface
    obj = bpy.data.objects[name]
    assert len(obj.data.vertices) == particles and ext("operators.stack").MODIFIER_NAME in obj.modifiers
    assert evaluated_faces(obj) == shown  # the surface shows what it showed
    assert bpy.ops.tpms.grow(steps=10) == {'FINISHED'}
    assert cached(obj).iteration == iteration + 10  # the growth went on, not from the seed


def test_applying_the_tpms_modifier_keeps_it_first_before_the_designer_s_modifiers(scene):
    obj = grown()
    obj.modifiers.new("Array", 'ARRAY')
    assert bpy.ops.object.modifier_apply(modifier=ext("operators.stack").MODIFIER_NAME) == {'FINISHED'}
    bpy.context.view_layer.update()
    assert [m.name for m in obj.modifiers] == [ext("operators.stack").MODIFIER_NAME, "Array"]


# --- Linked duplicates (Alt+D): the shared mesh's growth is refused, no surface loses its exact state --------
def test_a_linked_duplicate_is_refused_in_one_line_and_the_original_keeps_its_exact_state(scene):
    original = grown()
    iteration = cached(original).iteration
    assert bpy.ops.object.duplicate(linked=True) == {'FINISHED'}
    twin = bpy.context.active_object
    assert twin is not original and twin.data == original.data
    for obj, other in ((twin, original), (original, twin)):
        bpy.context.view_layer.objects.active = obj
        for call in (lambda: bpy.ops.tpms.grow(steps=10), bpy.ops.tpms.reset, bpy.ops.tpms.revert_run,
                     lambda: bpy.ops.tpms.preset_apply(name="P-thesis")):
            with pytest.raises(RuntimeError) as refused:
                call()
            message = str(refused.value).strip().splitlines()[-1]
            assert message.endswith(f"{obj.name!r} shares its mesh with {other.name!r} (a linked duplicate): "
                                    "make it single user (Object > Relations > Make Single User) to grow it"), message
    assert cached(original).iteration == iteration
    bpy.ops.object.select_all(action='DESELECT')
    twin.select_set(True)
    bpy.context.view_layer.objects.active = twin
    assert bpy.ops.object.make_single_user(object=True, obdata=True) == {'FINISHED'}
    assert bpy.ops.tpms.grow(steps=20) == {'FINISHED'}
    ext("operators.cache").clear()  # as after reopening the file: each from its stored exact state
    for obj, grown_by in ((twin, 20), (original, 0)):
        bpy.context.view_layer.objects.active = obj
        assert bpy.ops.tpms.grow(steps=10) == {'FINISHED'}
        assert cached(obj).iteration == iteration + grown_by + 10
        assert "by hand" not in obj.tpms.status, obj.tpms.status


def test_a_live_growth_stops_in_one_line_when_its_mesh_gets_a_linked_duplicate(scene):
    from test_blender_modal import modal, start

    obj, session, op = start()
    assert modal(op, 'TIMER', 'NOTHING') == {'RUNNING_MODAL'}
    assert bpy.ops.object.duplicate(linked=True) == {'FINISHED'}
    twin = bpy.context.active_object
    positions = ext("operators.registry").cached(obj).state.positions.copy()
    assert modal(op, 'TIMER', 'NOTHING') == {'CANCELLED'}
    assert obj.tpms.status.startswith(f"{obj.name!r} shares its mesh with {twin.name!r} (a linked duplicate)")
    assert (cached(obj).state.positions == positions).all()  # stopped before the shared mesh was written
    stored = ext("operators.stored_state").stored_snapshot
    exact = cached(obj).snapshot()["positions"]
    for each in (obj, twin):  # both hold the exact state of the mesh they share
        assert (stored(each)[0]["positions"] == exact).all()


# --- What a saved file keeps: the helpers in use, never those turned off ----------------------------------------
def test_helpers_turned_off_are_not_kept_or_saved(scene, tmp_path):
    obj = grown("LATTICE", thick=True, counts=(2, 2, 2), steps=600)
    name = obj.name
    assert helpers_of(obj) == sorted(f"TPMS {k} {obj.tpms.uid[:8]}" for k in ("Shell", "Rims", "Render Rims"))
    before = tmp_path / "before.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(before), copy=True, compress=False)
    obj.tpms.weld = True
    bpy.context.view_layer.update()
    assert helpers_of(obj) == [f"TPMS Welded {obj.tpms.uid[:8]}"]  # welded: its own rims, no shell
    welded_faces = evaluated_faces(obj)
    obj.tpms.weld = False
    bpy.context.view_layer.update()
    assert f"TPMS Welded {obj.tpms.uid[:8]}" not in helpers_of(obj)
    after = tmp_path / "after.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(after), copy=True, compress=False)
    assert os.path.getsize(after) <= 1.01 * os.path.getsize(before)  # uncompressed: the same data
    obj.tpms.use_solidify = False
    bpy.context.view_layer.update()
    assert helpers_of(obj) == []
    off = tmp_path / "off.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(off))
    bpy.ops.wm.open_mainfile(filepath=str(off))
    obj = bpy.data.objects[name]
    assert helpers_of(obj) == [] and not [m for m in bpy.data.meshes if m.name.startswith("TPMS Welded")]
    obj.tpms.use_solidify = True
    obj.tpms.weld = True
    bpy.context.view_layer.update()
    assert evaluated_faces(obj) == welded_faces  # turned on again, the helper comes back
