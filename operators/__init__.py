"""Blender-side operators: add a surface, grow it (modal), reset, bake, presets."""

import bpy

from . import add_surface, bake, fabricate, grow, presets, reset

classes: tuple = (*add_surface.classes, *grow.classes, *reset.classes, *bake.classes, *presets.classes,
                  *fabricate.classes)


register, unregister = bpy.utils.register_classes_factory(classes)
