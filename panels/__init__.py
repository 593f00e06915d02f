"""Blender-side panels: the sidebar tab "TPMS" and its plots."""

import bpy

from . import sidebar

classes: tuple = sidebar.classes


def register():
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
