"""Blender-side operators: add a surface, grow it (modal), reset, bake, presets, the presentation render."""

import bpy

from . import add_surface, bake, fabricate, grow, presentation, presets, reset

classes: tuple = (*add_surface.classes, *grow.classes, *reset.classes, *bake.classes, *presets.classes,
                  *fabricate.classes, *presentation.classes)


register, unregister = bpy.utils.register_classes_factory(classes)
