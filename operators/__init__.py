"""Blender-side classes of this package (filled by the Blender extension issue)."""

import bpy

classes: tuple = ()


def register():
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
