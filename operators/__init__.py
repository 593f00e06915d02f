"""Blender-side operators: add a surface, grow it (modal), reset, bake, presets."""

import bpy

from . import add_surface, bake, grow, presets, reset

classes: tuple = (*add_surface.classes, *grow.classes, *reset.classes, *bake.classes, *presets.classes)


register, unregister = bpy.utils.register_classes_factory(classes)
