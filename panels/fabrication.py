"""The sidebar's Fabrication section: standard strut lengths, the cut list's export, struts as tubes."""

from __future__ import annotations

import bpy

from .sidebar import TPMS_PT_sub, settings_layout, text_lines


class TPMS_PT_fabrication(TPMS_PT_sub, bpy.types.Panel):
    bl_idname = "TPMS_PT_fabrication"
    bl_label = "Fabrication"

    def draw(self, context):
        layout, props = settings_layout(self, context)
        row = layout.row()
        row.active = props.parts_coverage == 0
        row.prop(props, "parts_lengths")
        layout.prop(props, "parts_coverage")
        layout.prop(props, "parts_tolerance")
        layout.prop(props, "parts_surface_tolerance")
        layout.prop(props, "parts_starts")
        layout.operator("tpms.rationalize", icon='MOD_LENGTH')
        if props.parts_status:
            box = layout.box()
            for line in props.parts_status.split("; "):
                text_lines(box, context, line)
        layout.prop(props, "parts_tube_radius")
        layout.operator("tpms.bake_parts", icon='MESH_CYLINDER')
        layout.operator("tpms.export_parts", icon='EXPORT')


classes = (TPMS_PT_fabrication,)
