"""``tpms.bake``: the current state as new, plain, editable mesh objects; and recorded stages.

The welded module or lattice comes from ``core.symmetry.reflect`` (the seam map: exact welds, the
winding of each copy made consistent), written through the attribute API, shaded smooth, with no
modifiers and no data of the extension.  The surface itself is not touched.
"""

from __future__ import annotations

import bpy
import numpy as np
from bpy.props import EnumProperty

from ..core.cells import load_cell
from ..core.errors import GROWTH_ERRORS, SettingsError
from ..core.mesh import edges_of
from ..core.symmetry import reflect
from . import registry, stack
from .props_settings import settings_from_props
from .stored_state import store_state
from .surface import SurfaceOperator, active_surface

BAKE_FACE_LIMIT = 4_000_000  # faces one bake may create at most (about 1 GB of mesh in Blender)


def plain_mesh(name: str, vertices: np.ndarray, faces: np.ndarray | None, edges: np.ndarray | None = None):
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(vertices))
    mesh.attributes["position"].data.foreach_set("vector", np.ascontiguousarray(vertices, np.float32).ravel())
    if edges is not None and len(edges):
        mesh.edges.add(len(edges))
        mesh.attributes[".edge_verts"].data.foreach_set("value", np.ascontiguousarray(edges, np.int32).ravel())
    if faces is not None and len(faces):
        mesh.loops.add(faces.size)
        mesh.polygons.add(len(faces))
        mesh.attributes[".corner_vert"].data.foreach_set("value", np.ascontiguousarray(faces, np.int32).ravel())
        mesh.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3, dtype=np.int32))
    mesh.update(calc_edges=True)
    mesh.validate(clean_customdata=False)
    return mesh


def bake_objects(obj, sim, what: str, struts: bool) -> list:
    props = obj.tpms
    counts = (props.lattice_x, props.lattice_y, props.lattice_z) if what == 'LATTICE' else (1, 1, 1)
    cell = load_cell(sim.settings.cell)
    faces = len(sim.state.triangles) * cell.group_order * counts[0] * counts[1] * counts[2]
    if faces > BAKE_FACE_LIMIT:
        raise SettingsError(f"baking this {what.lower()} would make {faces:,} faces, more than the limit of "
                            f"{BAKE_FACE_LIMIT:,}: bake the module or a smaller lattice")
    st = sim.state
    welded = reflect(cell, st, sim.size, counts)
    label = "module" if what == 'MODULE' else f"lattice {counts[0]}x{counts[1]}x{counts[2]}"
    made = []
    collection = obj.users_collection[0] if obj.users_collection else bpy.context.scene.collection
    mesh = plain_mesh(f"{obj.name} {label}", welded.vertices, welded.faces)
    made.append(bpy.data.objects.new(mesh.name, mesh))
    if struts:
        edges = edges_of(welded.faces.astype(np.int32))
        smesh = plain_mesh(f"{obj.name} {label} struts", welded.vertices, None, edges)
        made.append(bpy.data.objects.new(smesh.name, smesh))
    for new in made:
        new.matrix_world = obj.matrix_world.copy()
        collection.objects.link(new)
    return made


def _copy_props(source, target) -> None:
    for name in source.bl_rna.properties.keys():
        if name in ("rna_type", "name", "uid") or source.bl_rna.properties[name].is_readonly:
            continue
        setattr(target, name, getattr(source, name))


def record_stage(obj, sim) -> bpy.types.Object:
    """A copy of the current state as a surface of its own (bakeable) in the collection '<name> Stages', a
    child of the surface's collection, hidden in the viewport and left out of renders until shown."""
    coll_name = f"{obj.name} Stages"
    coll = bpy.data.collections.get(coll_name)
    if coll is None:
        coll = bpy.data.collections.new(coll_name)
        parent = obj.users_collection[0] if obj.users_collection else bpy.context.scene.collection
        parent.children.link(coll)
        coll.hide_viewport = True
        coll.hide_render = True
    mesh = bpy.data.meshes.new(f"{obj.name} stage {sim.iteration}")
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

    def execute(self, context):
        obj = active_surface(context)
        try:
            sim, message = registry.load_simulation(obj, settings_from_props(obj.tpms))
            if message:
                self.report({'WARNING'}, message)
            what = obj.tpms.bake_what if self.what == 'SETTING' else self.what
            made = bake_objects(obj, sim, what, obj.tpms.bake_struts)
        except GROWTH_ERRORS as exc:
            return self.refuse(exc, obj)
        context.view_layer.objects.active = obj
        names = ", ".join(o.name for o in made)
        self.report({'INFO'}, f"baked {names}: {sum(len(o.data.polygons) for o in made):,} faces")
        return {'FINISHED'}


classes = (TPMS_OT_bake,)
