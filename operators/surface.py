"""What the operators acting on the active surface share: finding it, refusing, its figures, refreshing."""

from __future__ import annotations

import os

import bpy

from ..core.model.errors import SettingsError
from ..core.product.simulation import Simulation
from . import plots, stack


def active_surface(context):
    obj = getattr(context, "active_object", None) or getattr(context, "object", None)
    if obj is not None and obj.type == 'MESH' and obj.tpms.is_surface:
        return obj
    return None


MAKE_LOCAL = ": make it local (Object > Relations > Make Local) to change it"


def library_problem(obj) -> str:
    """Why the surface's object or mesh cannot be changed here ("" when both can): linked from another
    .blend, or a library override whose mesh is not its own (an override keeps no geometry edits)."""
    if obj.library is not None:
        return f"{obj.name!r} is linked from {_path(obj.library)}{MAKE_LOCAL}"
    if not obj.is_editable:
        return f"{obj.name!r} is a library override that cannot be edited{MAKE_LOCAL}"
    mesh = obj.data
    if mesh.library is not None or mesh.override_library is not None:
        source = mesh.library or (mesh.override_library.reference and mesh.override_library.reference.library)
        where = f" from {_path(source)}" if source is not None else ""
        return f"the mesh of {obj.name!r} is library data{where}{MAKE_LOCAL}"
    return ""


def _path(library) -> str:
    """A library's file as an absolute path (a saved file stores it relative to itself, as //)."""
    return bpy.path.abspath(library.filepath, library=library.library)


def blend_path(path: str) -> str:
    """An operator's file or folder as an absolute path: "//" is the .blend's folder.  A file never saved
    has none, and SettingsError says so (rather than writing into the process's working folder)."""
    if path.startswith("//") and not bpy.data.filepath:
        raise SettingsError(f"{path} is in the .blend's folder (//), and this file has not been saved: "
                            f"save it first, or give an absolute path")
    return os.path.abspath(bpy.path.abspath(path))


def unsaved_file_browser_path(path: str) -> str:
    """Where an operator's file browser opens for ``path``: in a file never saved, a "//" path is put in
    the home folder, so that the browser shows the place it would write to."""
    if path.startswith("//") and not bpy.data.filepath:
        return os.path.join(os.path.expanduser("~"), path[2:])
    return path


def poll_editable(cls, obj) -> bool:
    """A poll's answer for a surface the operator changes: refused, with the reason as the poll message,
    when it is library data."""
    problem = library_problem(obj)
    if problem:
        cls.poll_message_set(problem)
    return not problem


def linked_duplicates(obj) -> list:
    """The other surfaces that share the surface's mesh (linked duplicates, Alt+D)."""
    mesh = obj.data
    if mesh is None or mesh.users < 2:
        return []
    return [other for other in bpy.data.objects if other.data == mesh and other != obj and other.tpms.is_surface]


def linked_duplicate_problem(obj) -> str:
    """Why the surface cannot grow ("" when it can): its mesh is shared with another surface, whose exact
    state would no longer match the mesh a growth writes."""
    twins = linked_duplicates(obj)
    if not twins:
        return ""
    return (f"{obj.name!r} shares its mesh with {twins[0].name!r} (a linked duplicate): "
            "make it single user (Object > Relations > Make Single User) to grow it")


def poll_growable(cls, obj) -> bool:
    """A poll's answer for an operator that changes the surface's growth (its mesh and exact state):
    refused, with the reason as the poll message, for library data and for a linked duplicate."""
    if not poll_editable(cls, obj):
        return False
    problem = linked_duplicate_problem(obj)
    if problem:
        cls.poll_message_set(problem)
    return not problem


class SurfaceOperator:
    """A mixin for operators on the active surface: available in Object Mode only, on a surface that is
    not library data."""

    @classmethod
    def poll(cls, context):
        obj = active_surface(context)
        return obj is not None and obj.mode == 'OBJECT' and poll_editable(cls, obj)

    def refuse(self, exc: Exception, obj=None) -> set:
        """Report why the operator cannot run (and show it as the surface's status); it is cancelled."""
        self.report({'ERROR'}, str(exc))
        if obj is not None:
            obj.tpms.status = str(exc)
        return {'CANCELLED'}


class GrowthOperator(SurfaceOperator):
    """A mixin for operators that change the active surface's growth: as SurfaceOperator, and not on a
    linked duplicate."""

    @classmethod
    def poll(cls, context):
        obj = active_surface(context)
        return obj is not None and obj.mode == 'OBJECT' and poll_growable(cls, obj)


def length_text(value: float, scene=None) -> str:
    """A length in scene units as the scene's unit system writes it ("7.94 cm"); a plain number where
    the scene has no unit system."""
    scene = scene or bpy.context.scene
    units = scene.unit_settings if scene is not None else None  # no scene while a file loads
    if units is None or units.system == 'NONE':
        return f"{value:.4g}"
    return bpy.utils.units.to_string(units.system, 'LENGTH', value * units.scale_length, precision=4)


def figures(sim: Simulation) -> str:
    """The status line of a growth: the counts now, the figures of the last history row (logged at
    every level's end: nothing is measured for a status line)."""
    row = sim.last_row()
    text = (f"TPMS: {sim.state.particle_count} particles, {sim.state.spring_count} springs, L {length_text(sim.ideal_length)}, "
            f"area error {100 * row['area_error']:+.2f} %, spacing spread {100 * row['length_cv']:.1f} %, "
            f"iteration {sim.iteration}, level {min(sim.level + 1, len(sim.lengths))}/{len(sim.lengths)}")
    return text + (" (finished)" if sim.finished else "")


def stored_status(obj) -> str:
    """The status line of a surface from its stored state alone (a reopened file); "" when it has none."""
    from ..core.product.simulation import HISTORY_COLUMNS, Counters
    from .stored_state import StoredStateError, stored_snapshot

    try:
        stored = stored_snapshot(obj)
    except StoredStateError as exc:
        return f"the stored state could not be read ({exc}); Grow continues from the mesh"
    if stored is None:
        return ""
    arrays, settings = stored
    try:
        row = dict(zip(HISTORY_COLUMNS, arrays["history"][-1]))
        counters = Counters.from_array(arrays["counters"])
        iteration, level, finished = counters.iteration, counters.level, counters.finished
        particles, springs = len(arrays["positions"]), len(arrays["springs"])
        levels = settings.level_count()
    except (KeyError, IndexError, TypeError, ValueError, ZeroDivisionError):  # damaged, or another version's
        return "the stored state could not be read; Grow continues from the mesh"
    return (f"TPMS: {particles} particles, {springs} springs, area error {100 * row['area_error']:+.2f} %, "
            f"iteration {iteration}, level {level + (0 if finished else 1)}/{levels}"
            + (" (finished)" if finished else "") + " (as saved)")


def refresh(obj, sim: Simulation) -> None:
    """After a write: the stack's inputs and the plots."""
    stack.update_stack(obj, len(sim.state.triangles))
    plots.update_plots(obj, sim)
