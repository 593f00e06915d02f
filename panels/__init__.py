"""Blender-side panels: the sidebar tab "TPMS" and its plots."""

import bpy

from . import fabrication, sidebar

classes: tuple = (*sidebar.classes, *fabrication.classes)


register, unregister = bpy.utils.register_classes_factory(classes)
