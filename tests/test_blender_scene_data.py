"""A surface among the designer's own data: Blender's Apply, linked duplicates, what a saved file keeps."""

import pytest

import bpy  # noqa: I001
from blender_helpers import add_surface, evaluated_faces, ext, extension, scene  # noqa: F401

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
