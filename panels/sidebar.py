"""The sidebar tab "TPMS": Cell, Growth, Solver, Reflect & Lattice, Analysis, Bake; presets in the header."""

from __future__ import annotations

import textwrap

import bpy

from ..core.model import estimate
from ..core.model.errors import SettingsError
from ..core.model.settings import MODE_FIELDS, mode_unavailable
from ..operators import plots, registry, thickness
from ..operators.grow import running_session
from ..operators.presets import size_note
from ..operators.props_settings import settings_from_props
from ..operators.surface import active_surface, length_text




CHARACTER_WIDTH = 7  # pixels of an average character of the interface's font at scale 1


def text_lines(layout, context, text: str, icon: str = 'NONE') -> None:
    """A text of any length as labels of the lines the panel's width holds (one label cuts it off)."""
    region = getattr(context, "region", None)
    width = region.width if region is not None else 300  # a panel drawn without a window
    scale = bpy.context.preferences.system.ui_scale or 1.0  # 0 without a window
    per_line = max(20, int(width / (CHARACTER_WIDTH * scale)))
    for i, line in enumerate(textwrap.wrap(text, per_line) or [""]):
        layout.label(text=line, icon=icon if i == 0 else 'BLANK1' if icon != 'NONE' else 'NONE')


def settings_layout(panel, context):
    """The panel's layout, set for label-and-value rows, and the active surface's settings."""
    layout = panel.layout
    layout.use_property_split = True
    return layout, active_surface(context).tpms


def toggled(layout, props, flag: str, value: str, heading: str, **kw) -> None:
    """One row: a checkbox and the value it enables, greyed out while the box is off."""
    row = layout.row(heading=heading)
    row.prop(props, flag, text="")
    sub = row.row()
    sub.active = getattr(props, flag)
    sub.prop(props, value, **kw)


class TPMS_PT_base:
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "TPMS"


class TPMS_PT_main(TPMS_PT_base, bpy.types.Panel):
    bl_idname = "TPMS_PT_main"
    bl_label = "TPMS Grower"

    def draw_header_preset(self, context):
        if active_surface(context) is not None:
            self.layout.menu("TPMS_MT_presets", text="Presets", icon='PRESET')

    def draw(self, context):
        layout = self.layout
        obj = active_surface(context)
        if obj is None:
            layout.label(text="No TPMS surface is active")
            layout.operator("tpms.add_surface", icon='ADD')
            return
        row = layout.row(align=True)
        session = running_session(obj)
        if session is None:
            row.operator("tpms.grow", text="Grow", icon='PLAY')
            row.operator("tpms.reset", icon='FILE_REFRESH')
            layout.operator("tpms.revert_run", icon='LOOP_BACK')
        else:
            row.operator("tpms.grow_pause", text="Resume" if session.paused else "Pause",
                         icon='PLAY' if session.paused else 'PAUSE')
            row.operator("tpms.grow_stop", icon='SNAP_FACE')
        if obj.tpms.status:
            text_lines(layout, context, obj.tpms.status, icon='INFO')


class TPMS_PT_sub(TPMS_PT_base):
    bl_parent_id = "TPMS_PT_main"

    @classmethod
    def poll(cls, context):
        return active_surface(context) is not None


class TPMS_PT_cell(TPMS_PT_sub, bpy.types.Panel):
    bl_idname = "TPMS_PT_cell"
    bl_label = "Cell"

    def draw(self, context):
        layout, props = settings_layout(self, context)
        layout.prop(props, "cell")
        layout.prop(props, "size")
        layout.prop(props, "mode")
        refusal = mode_unavailable(props.cell, props.mode.lower())
        if refusal:
            layout.label(text=refusal, icon='ERROR')
        if props.description:
            text_lines(layout, context, " ".join(filter(None, (props.description, size_note(props)))))


class TPMS_PT_growth(TPMS_PT_sub, bpy.types.Panel):
    bl_idname = "TPMS_PT_growth"
    bl_label = "Growth"

    def draw(self, context):
        layout, props = settings_layout(self, context)
        layout.prop(props, "length_levels")
        explicit = bool(props.length_levels.strip())
        col = layout.column(align=True)
        col.active = not explicit  # one source of the schedule: the explicit levels win
        col.prop(props, "length_start")
        col.prop(props, "length_target")
        col.prop(props, "length_rate")
        if explicit:
            layout.label(text="The levels above are the schedule: start, target and rate are not used",
                         icon='INFO')
        if props.mode == 'THESIS':
            layout.prop(props, "lengths")
            if props.lengths == 'MULTIPLE':
                layout.prop(props, "ring_radii")
        col = layout.column(align=True)
        col.prop(props, "substeps")
        col.prop(props, "time_budget")
        col.prop(props, "tick_interval")
        try:
            settings = settings_from_props(props)
            box = layout.box()
            box.label(text=f"Estimated: {estimate.patch_particles(settings):,} particles in the patch, "
                           f"{estimate.patch_particles(settings) * estimate.module_copies(settings):,} in the module")
            box.label(text=f"Mean strut, estimated: {length_text(estimate.mean_strut(settings))} "
                           f"(L {length_text(estimate.strut_length(settings))}, L/a {min(settings.levels()):.4g})")
            sim = registry.shown_simulation(active_surface(context))
            if sim is not None and sim.history:
                box.label(text=f"Mean strut, measured: {length_text(sim.last_row()['mean_length'])} at level "
                               f"{min(sim.level + 1, len(sim.lengths))}")
        except SettingsError as exc:
            text_lines(layout, context, str(exc), icon='ERROR')


class TPMS_PT_solver(TPMS_PT_sub, bpy.types.Panel):
    bl_idname = "TPMS_PT_solver"
    bl_label = "Solver"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout, props = settings_layout(self, context)
        for name in MODE_FIELDS[props.mode.lower()]:  # each mode's own settings only
            if name in props.bl_rna.properties:
                layout.prop(props, name)


class TPMS_PT_reflect(TPMS_PT_sub, bpy.types.Panel):
    bl_idname = "TPMS_PT_reflect"
    bl_label = "Reflect & Lattice"

    def draw(self, context):
        layout, props = settings_layout(self, context)
        layout.prop(props, "display")
        col = layout.column(align=True)
        col.prop(props, "lattice_x")
        col.prop(props, "lattice_y")
        col.prop(props, "lattice_z")
        layout.prop(props, "weld")
        toggled(layout, props, "use_solidify", "thickness", "Thickness", text="")
        limit = thickness.bound(active_surface(context))
        if props.use_solidify and limit is not None:
            over = props.thickness > limit
            layout.label(text=f"{'Over' if over else 'Within'} the fold bound: thickness ≤ {length_text(limit)}",
                         icon='ERROR' if over else 'CHECKMARK')
        if props.display_effective and props.display_effective != props.display:
            layout.label(text=f"Viewport shows the {props.display_effective.lower()}: too many faces "
                              f"(renders show the {props.display.lower()})", icon='INFO')


class TPMS_PT_analysis(TPMS_PT_sub, bpy.types.Panel):
    bl_idname = "TPMS_PT_analysis"
    bl_label = "Analysis"

    def draw(self, context):
        layout = self.layout
        obj = active_surface(context)
        sim = registry.shown_simulation(obj)
        if sim is None or not sim.history:
            layout.label(text=f"{len(obj.data.vertices)} particles, {len(obj.data.edges)} springs")
        else:  # the last history row: logged by the run, nothing measured on a redraw
            row = sim.last_row()
            col = layout.column(align=True)
            col.label(text=f"Particles {row['particles']:,}   Springs {row['springs']:,}")
            col.label(text=f"Ideal length {length_text(row['ideal_length'])}   Iteration {row['iteration']}")
            col.label(text=f"Area error {100 * row['area_error']:+.3f} %   Spread {100 * row['length_cv']:.2f} %")
        growth, lengths = plots.plot_images(obj)
        for title, img in (("Growth: particles (blue), |area error| (orange)", growth),
                           ("Spring length / L (0–2)", lengths)):
            if img is not None:
                layout.label(text=title)
                layout.template_icon(icon_value=layout.icon(img), scale=6.0)


class TPMS_PT_bake(TPMS_PT_sub, bpy.types.Panel):
    bl_idname = "TPMS_PT_bake"
    bl_label = "Bake"

    def draw(self, context):
        layout, props = settings_layout(self, context)
        layout.prop(props, "bake_what")
        layout.prop(props, "bake_struts")
        toggled(layout, props, "record_stages", "record_every", "Record Stages")
        layout.operator("tpms.bake", icon='MESH_DATA')
        layout.operator("tpms.render_presentation", icon='RENDER_STILL')


classes = (TPMS_PT_main, TPMS_PT_cell, TPMS_PT_growth, TPMS_PT_solver, TPMS_PT_reflect, TPMS_PT_analysis,
           TPMS_PT_bake)
