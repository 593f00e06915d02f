"""TPMS Grower: grow triply periodic minimal surfaces as self-organizing particle-spring nets.

This folder is both the Blender extension and the Python package ``tpms_grower``.  Blender's
modules are imported only inside :func:`register` and the Blender-side packages, so the engine
(``core``) and the command line (``python -m tpms_grower``) run without Blender.
"""


def register():
    from . import operators, panels

    operators.register()
    panels.register()


def unregister():
    from . import operators, panels

    panels.unregister()
    operators.unregister()
