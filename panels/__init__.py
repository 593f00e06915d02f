"""Blender-side panels: the sidebar tab "TPMS" and its plots."""

import bpy

from . import sidebar

classes: tuple = sidebar.classes


register, unregister = bpy.utils.register_classes_factory(classes)
