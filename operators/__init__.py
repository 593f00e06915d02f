"""Blender-side operators: add a surface, grow it (modal), reset, bake, presets."""

import bpy

from . import add_surface, bake, grow, presets, reset

classes: tuple = (*add_surface.classes, *grow.classes, *reset.classes, *bake.classes, *presets.classes)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
