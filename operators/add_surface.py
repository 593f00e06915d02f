"""``tpms.add_surface``: a new surface at the 3D cursor, seeded with its cell's particles, with its stack."""

from __future__ import annotations

import bpy
from bpy.props import EnumProperty, FloatProperty

from ..core.model.cells import DEFAULT_CELL
from ..core.model.errors import GROWTH_ERRORS
from ..core.model.settings import DEFAULT_MODE, check_cell_and_mode
from ..properties import CELL_ITEMS, DISPLAY_ITEMS, MODE_ITEMS, bounded
from . import registry, stack
from .cell_size import default_size, default_thickness
from .props_settings import apply_settings, applying, default_settings, keep_size, settings_from_props


def new_surface(context, cell: str, size: float, mode: str | None = None, display: str = "MODULE"):
    """A surface object (linked to the active collection, made active), seeded; raises SettingsError."""
    mode = (mode or DEFAULT_MODE).lower()
    check_cell_and_mode(cell, mode)
    mesh = bpy.data.meshes.new(f"TPMS {cell}")
    obj = bpy.data.objects.new(f"TPMS {cell}", mesh)
    context.collection.objects.link(obj)
    scene = context.scene
    obj.location = scene.cursor.location
    props = obj.tpms
    props.is_surface = True
    with applying():
        settings = default_settings(cell, mode)
        apply_settings(props, settings)
        props.cell, props.mode, props.display = cell, mode.upper(), display
        keep_size(props, size, settings)
        props.thickness = default_thickness(size)
    registry.ensure_uid(obj)
    registry.reset_simulation(obj, settings_from_props(props))
    stack.ensure_stack(obj)
    stack.update_stack(obj)
    for other in context.view_layer.objects:
        other.select_set(False)
    obj.select_set(True)
    context.view_layer.objects.active = obj
    return obj


class TPMS_OT_add_surface(bpy.types.Operator):
    """Add a triply periodic minimal surface at the 3D cursor, seeded with its cell's particles"""

    bl_idname = "tpms.add_surface"
    bl_label = "TPMS Surface"
    bl_options = {'REGISTER', 'UNDO'}

    cell: EnumProperty(name="Cell", items=CELL_ITEMS, default=DEFAULT_CELL, description="Which surface to grow")
    size: FloatProperty(name="Cell Size", default=2.0, **bounded("size"), soft_max=100.0, subtype='DISTANCE',
                        unit='LENGTH', options={'SKIP_SAVE'},
                        description="Edge a of the cubic cell, in scene length units; unless given, 2 m in the "
                                    "scene's unit (2000 mm in a millimetre scene), with a wall of 1 % of it")
    mode: EnumProperty(name="Mode", items=MODE_ITEMS, default=DEFAULT_MODE.upper(),
                       description="Which model moves the particles")
    display: EnumProperty(name="Display", items=DISPLAY_ITEMS, default="MODULE",
                          description="What the viewport shows: the patch, the module or the lattice")

    def execute(self, context):
        if context.mode != 'OBJECT' and bpy.ops.object.mode_set.poll():
            bpy.ops.object.mode_set(mode='OBJECT')
        if not self.properties.is_property_set("size"):
            self.size = default_size(context.scene)
        try:
            obj = new_surface(context, self.cell, self.size, self.mode, self.display)
        except GROWTH_ERRORS as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        self.report({'INFO'}, f"added {obj.name}: {len(obj.data.vertices)} particles; press Grow")
        return {'FINISHED'}


def menu_func(self, context):
    self.layout.operator(TPMS_OT_add_surface.bl_idname, text="TPMS Surface", icon='MESH_ICOSPHERE')


classes = (TPMS_OT_add_surface,)
