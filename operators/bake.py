"""``tpms.bake``: the current state as new, plain, editable mesh objects; and recorded stages.

The welded module or lattice (``core.structure.structure_mesh``: welded by the seam map, every
copy wound alike; with a thickness the closed solid of two sheets and rims) is written through the
attribute API from numpy buffers, its edges and corner edges included, so Blender searches no edges
and nothing runs per face in Python; it carries the surface's materials.  Struts are a second object:
the surface's edges.  A bake is a :class:`BakeJob` of a few steps; from the interface it runs as a
modal operator with progress in the status bar, and Esc between steps cancels it, removing what it
made (objects are linked into the scene only at the last step).  The surface itself is not touched.
"""

from __future__ import annotations

import bpy
import numpy as np
from bpy.props import EnumProperty

from ..core.model.cells import load_cell
from ..core.model.errors import GROWTH_ERRORS, SettingsError
from ..core.product.structure import StructureMesh, structure_mesh
from ..core.product.symmetry import reflect
from . import registry, stack
from .display import available_memory
from .mesh_sync import plain_mesh_attributes, write_structure
from .props_settings import settings_from_props
from .stored_state import store_state
from .surface import SurfaceOperator, active_surface

# Peak memory of a bake per baked face (numpy's arrays and Blender's mesh together), measured by
# benchmarks/bench_bake.py; the cap is the share of the available memory that this many bytes per
# face allows, so the cap follows the machine.
BYTES_PER_FACE = 250
MEMORY_SHARE = 0.75


def face_cap() -> int:
    """The most faces one bake may make on this machine now."""
    return int(MEMORY_SHARE * available_memory() / BYTES_PER_FACE)


def bake_face_count(cell_name: str, triangles: int, counts, thick: bool) -> int:
    """Faces a bake makes (an upper bound with a thickness: two sheets and at most a rim on every copy's boundary)."""
    faces = triangles * load_cell(cell_name).group_order * int(np.prod(counts))
    return 2 * faces + faces // 2 if thick else faces


def carry_materials(source, mesh) -> None:
    """The surface's materials, slot by slot (mesh data or object link), onto a mesh made from it: its faces
    use the first, as the surface's do."""
    for slot in source.material_slots:
        mesh.materials.append(slot.material)


def plain_mesh(name: str, structure: StructureMesh):
    """The structure as a new mesh: shaded smooth, rims flat; ``tpms_side`` on a solid's faces."""
    mesh = write_structure(bpy.data.meshes.new(name), structure.vertices, structure.edges, structure.faces,
                           structure.corner_edges)
    plain_mesh_attributes(mesh, structure)
    return mesh


class BakeJob:
    """One bake in steps: :meth:`steps` yields (fraction done, what comes next); objects are made
    and linked only in the last step, and :meth:`cancel` removes whatever data an unfinished job made."""

    def __init__(self, obj, sim, what: str, struts: bool, thickness: float):
        props = obj.tpms
        self.obj, self.sim, self.struts, self.thickness = obj, sim, struts, thickness
        self.counts = (props.lattice_x, props.lattice_y, props.lattice_z) if what == 'LATTICE' else (1, 1, 1)
        faces = bake_face_count(sim.settings.cell, len(sim.state.triangles), self.counts, thickness > 0)
        cap = face_cap()
        if faces > cap:
            raise SettingsError(f"baking this {what.lower()} would make about {faces:,} faces, more than the "
                                f"{cap:,} the available memory allows ({BYTES_PER_FACE} bytes per face): "
                                f"bake the module or a smaller lattice")
        self.label = "module" if what == 'MODULE' else f"lattice {self.counts[0]}x{self.counts[1]}x{self.counts[2]}"
        self.meshes: list = []
        self.made: list = []

    def steps(self):
        sim, obj = self.sim, self.obj
        yield 0.0, "welding"
        welded = reflect(sim.cell, sim.state, sim.size, self.counts)
        yield 0.3, "building the mesh arrays"
        structure = structure_mesh(sim.cell, sim.state, sim.size, self.counts, self.thickness, welded)
        del welded
        yield 0.6, "writing the mesh"
        name = f"{obj.name} {self.label}" + (" solid" if self.thickness > 0 else "")
        self.meshes.append(plain_mesh(name, structure))
        carry_materials(obj, self.meshes[-1])
        if self.struts:
            yield 0.85, "writing the struts"
            strut_mesh = bpy.data.meshes.new(f"{obj.name} {self.label} struts")
            self.meshes.append(write_structure(strut_mesh, structure.surface_vertices,
                                               structure.edges[:structure.surface_edges]))
        del structure
        collection = obj.users_collection[0] if obj.users_collection else bpy.context.scene.collection
        for mesh in self.meshes:
            new = bpy.data.objects.new(mesh.name, mesh)
            new.matrix_world = obj.matrix_world.copy()
            collection.objects.link(new)
            self.made.append(new)
        yield 1.0, "done"

    def cancel(self) -> None:
        for new in self.made:
            bpy.data.objects.remove(new)
        for mesh in self.meshes:
            bpy.data.meshes.remove(mesh)
        self.made, self.meshes = [], []


def bake_objects(obj, sim, what: str, struts: bool, thickness: float = 0.0) -> list:
    """A bake run to its end (scripts, headless): the new objects."""
    job = BakeJob(obj, sim, what, struts, thickness)
    for _ in job.steps():
        pass
    return job.made


def _copy_props(source, target) -> None:
    for name in source.bl_rna.properties.keys():
        if name in ("rna_type", "name", "uid") or source.bl_rna.properties[name].is_readonly:
            continue
        setattr(target, name, getattr(source, name))


def record_stage(obj, sim) -> bpy.types.Object:
    """A copy of the current state as a surface of its own (bakeable, in the surface's materials) in the
    collection '<name> Stages', a child of the surface's collection, hidden in the viewport and left out of
    renders until shown."""
    coll_name = f"{obj.name} Stages"
    coll = bpy.data.collections.get(coll_name)
    if coll is None:
        coll = bpy.data.collections.new(coll_name)
        parent = obj.users_collection[0] if obj.users_collection else bpy.context.scene.collection
        parent.children.link(coll)
        coll.hide_viewport = True
        coll.hide_render = True
    mesh = bpy.data.meshes.new(f"{obj.name} stage {sim.iteration}")
    carry_materials(obj, mesh)
    stage = bpy.data.objects.new(mesh.name, mesh)
    coll.objects.link(stage)
    _copy_props(obj.tpms, stage.tpms)
    stage.tpms.record_stages = False
    stage.matrix_world = obj.matrix_world.copy()
    registry.ensure_uid(stage)
    registry.write(stage, sim, force_topology=True)
    store_state(stage, sim)
    stack.ensure_stack(stage)
    stack.update_stack(stage, len(sim.state.triangles))
    return stage


class TPMS_OT_bake(SurfaceOperator, bpy.types.Operator):
    """Turn the current state of the active TPMS surface into new plain mesh objects (no modifiers)"""

    bl_idname = "tpms.bake"
    bl_label = "Bake"
    bl_options = {'REGISTER', 'UNDO'}

    what: EnumProperty(name="Bake", items=[("SETTING", "As Set", "What the surface's Bake setting says"),
                                            ("MODULE", "Module", "The welded module"),
                                            ("LATTICE", "Lattice", "The welded, realized lattice")],
                       default="SETTING", description="What to bake")

    def _start(self, context):
        """The job for the active surface (and None with a report when it cannot be made)."""
        obj = active_surface(context)
        try:
            sim, message = registry.load_simulation(obj, settings_from_props(obj.tpms))
            if message:
                self.report({'WARNING'}, message)
            what = obj.tpms.bake_what if self.what == 'SETTING' else self.what
            thickness = float(obj.tpms.thickness) if obj.tpms.use_solidify else 0.0
            return BakeJob(obj, sim, what, obj.tpms.bake_struts, thickness)
        except GROWTH_ERRORS as exc:
            self.refuse(exc, obj)
            return None

    def _finish(self, context, job) -> set:
        context.view_layer.objects.active = job.obj
        names = ", ".join(o.name for o in job.made)
        self.report({'INFO'}, f"baked {names}: {sum(len(o.data.polygons) for o in job.made):,} faces")
        return {'FINISHED'}

    def execute(self, context):
        job = self._start(context)
        if job is None:
            return {'CANCELLED'}
        wm = context.window_manager
        wm.progress_begin(0.0, 1.0)
        try:
            for fraction, _ in job.steps():
                wm.progress_update(fraction)
        except BaseException:
            job.cancel()
            raise
        finally:
            wm.progress_end()
        return self._finish(context, job)

    def invoke(self, context, event):
        if context.window is None:  # headless: no event loop to step a modal in
            return self.execute(context)
        self._job = self._start(context)
        if self._job is None:
            return {'CANCELLED'}
        self._steps = self._job.steps()
        wm = context.window_manager
        wm.progress_begin(0.0, 1.0)
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def _status(self, context, text):
        if context.workspace is not None:
            context.workspace.status_text_set(text)

    def _end(self, context) -> None:
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        self._status(context, None)

    def modal(self, context, event):
        if event.type == 'ESC' and event.value == 'PRESS':
            self._job.cancel()
            self._end(context)
            self.report({'INFO'}, "bake cancelled: nothing was made")
            return {'CANCELLED'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        try:
            fraction, what = next(self._steps)
        except StopIteration:
            self._end(context)
            return self._finish(context, self._job)
        except BaseException:
            self._job.cancel()
            self._end(context)
            raise
        context.window_manager.progress_update(fraction)
        self._status(context, f"TPMS bake: {100 * fraction:.0f} %, {what} (Esc cancels)")
        return {'RUNNING_MODAL'}

    def cancel(self, context):
        """A file load or the window closing mid-bake: remove what the job made."""
        self._job.cancel()
        self._end(context)


classes = (TPMS_OT_bake,)
