"""``tpms.reset``: the active surface back to its cell's seed (5 particles for P), settings kept."""

from __future__ import annotations

import bpy

from ..core.model.errors import GROWTH_ERRORS
from . import registry
from .grow import stop_runs
from .props_settings import settings_from_props
from .surface import GrowthOperator, active_surface, figures, refresh


class TPMS_OT_reset(GrowthOperator, bpy.types.Operator):
    """Return the active TPMS surface to its seed; the settings stay as they are"""

    bl_idname = "tpms.reset"
    bl_label = "Reset"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        obj = active_surface(context)
        stop_runs(obj, "the surface was reset")
        try:
            settings = settings_from_props(obj.tpms)
        except GROWTH_ERRORS as exc:
            return self.refuse(exc)
        sim = registry.reset_simulation(obj, settings)
        refresh(obj, sim)
        obj.tpms.status = "reset to the seed: " + figures(sim)
        self.report({'INFO'}, obj.tpms.status)
        return {'FINISHED'}


classes = (TPMS_OT_reset,)
