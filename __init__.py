"""TPMS Grower: grow triply periodic minimal surfaces as self-organizing particle-spring nets.

This folder is both the Blender extension and the Python package ``tpms_grower``.  Blender's
modules are imported only inside :func:`register` and the Blender-side packages, so the engine
(``core``) and the command line (``python -m tpms_grower``) run without Blender.
"""

_handlers: list = []


def _make_handlers():
    import bpy

    from .operators import cache, converted, display, grow, stack, surface

    @bpy.app.handlers.persistent
    def tpms_load_pre(*_args):
        """A file is about to load: stop every running growth, forget the cached simulations."""
        grow.stop_all("a file was loaded: growth stopped")
        cache.clear()

    @bpy.app.handlers.persistent
    def tpms_save_pre(*_args):
        """Before saving: every running growth's exact state and status line go into its object."""
        for session in list(grow.RUNNING):
            try:
                session.keep()
                obj = session.object()
                if obj is not None:
                    obj.tpms.status = surface.figures(session.sim)
            except ReferenceError:
                pass

    @bpy.app.handlers.persistent
    def tpms_load_post(*_args):
        """A file was loaded: each surface's status line from its stored state."""
        for obj in bpy.data.objects:
            if obj.tpms.is_surface:
                obj.tpms.status = surface.stored_status(obj) or obj.tpms.status

    @bpy.app.handlers.persistent
    def tpms_depsgraph_update_post(*_args):
        """A surface that lost its TPMS modifier (Convert, Apply): repaired, what it showed baked; every
        surface's stack shows the material its slots hold."""
        converted.repair_converted()
        stack.sync_materials()

    @bpy.app.handlers.persistent
    def tpms_render_pre(scene, *_args):
        """Before a render: one line when its TPMS surfaces would need more memory than there is."""
        message = display.render_memory_message(scene)
        if message:
            print(f"TPMS: {message}: it may fail; a smaller lattice or the module renders safely")

    return [(bpy.app.handlers.load_pre, tpms_load_pre), (bpy.app.handlers.save_pre, tpms_save_pre),
            (bpy.app.handlers.load_post, tpms_load_post),
            (bpy.app.handlers.depsgraph_update_post, tpms_depsgraph_update_post),
            (bpy.app.handlers.render_init, tpms_render_pre)]


def _menu(self, context):
    from .operators.add_surface import menu_func

    menu_func(self, context)


def register():
    import bpy

    from . import operators, panels, properties
    from .core.model.settings import shadowed_data_files
    from .operators.presets import hidden_user_presets

    for cls in properties.classes:
        bpy.utils.register_class(cls)
    bpy.types.Object.tpms = bpy.props.PointerProperty(type=properties.TPMS_ObjectSettings,
                                                      name="TPMS", description="TPMS Grower settings")
    operators.register()
    panels.register()
    bpy.types.VIEW3D_MT_mesh_add.append(_menu)
    _handlers[:] = _make_handlers()
    for handlers, fn in _handlers:
        handlers.append(fn)
    for line in shadowed_data_files() + hidden_user_presets():  # once, at enabling: the menus leave these out
        print(f"TPMS: {line}")


def unregister():
    import bpy

    from . import operators, panels, properties
    from .operators import cache, grow

    grow.stop_all("TPMS Grower was disabled: growth stopped")
    for session in list(grow.RUNNING):
        session.remove_timer()
    grow.RUNNING.clear()
    cache.clear()
    for handlers, fn in _handlers:
        if fn in handlers:
            handlers.remove(fn)
    _handlers.clear()
    bpy.types.VIEW3D_MT_mesh_add.remove(_menu)
    panels.unregister()
    operators.unregister()
    del bpy.types.Object.tpms
    for cls in reversed(properties.classes):
        bpy.utils.unregister_class(cls)
