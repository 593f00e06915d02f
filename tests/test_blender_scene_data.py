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
