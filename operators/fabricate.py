"""Parts in Blender: ``tpms.rationalize`` (standard strut lengths on the surface), ``tpms.export_parts``
(the cut list's files as a folder of their own, written whole as the CLI's output is) and
``tpms.bake_parts`` (the struts as tubes, one material per class).

The kit is made by ``core.product.fabrication.make_kit`` from the surface's exact stored state, held
on the cell's fine reference surface (``core.product.reference.fine_reference``), so it is the
same after a save and reload (the labels with it); it is cached per surface until the state changes.
The surface itself is never moved: the rationalized net exists in the kit, the files and the baked
tubes.
"""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np
from bpy.props import FloatProperty, IntProperty, StringProperty

from ..core.model.errors import GROWTH_ERRORS, SettingsError
from ..core.product.fabrication import FabricationSettings, make_kit
from ..core.product.fabrication.export import SPECIAL, class_names, export_kit, strut_table
from ..core.product.folders import FolderError
from ..core.product.reference import fine_reference
from ..core.product.structure import triangle_mesh
from . import cache, registry
from .bake import face_cap, plain_mesh
from .compat import BLEND_RELATIVE_PATH
from .props_settings import settings_from_props, typed
from .surface import SurfaceOperator, active_surface, blend_path, unsaved_file_browser_path
from .units import object_placement, scene_length_unit

TUBE_SIDES = 6
CLASS_COLOURS = [(0.85, 0.2, 0.2), (0.2, 0.4, 0.85), (0.2, 0.7, 0.25), (0.8, 0.4, 0.8), (0.95, 0.6, 0.1),
                 (0.1, 0.7, 0.7), (0.6, 0.4, 0.2), (0.5, 0.5, 0.5)]
SPECIAL_COLOUR = (0.05, 0.05, 0.05)


PARTS_FIELDS = {"standard_lengths": "parts_lengths", "coverage": "parts_coverage", "tolerance": "parts_tolerance",
                "surface_tolerance": "parts_surface_tolerance", "starts": "parts_starts"}


def parts_settings(props, given: dict | None = None) -> FabricationSettings:
    """The surface's Fabrication settings (the N-panel's), with ``given`` ones (by property name)
    taking their place, validated."""
    value = {target: (given or {}).get(target, getattr(props, target)) for target in PARTS_FIELDS.values()}
    coverage = typed(value["parts_coverage"]) if value["parts_coverage"] > 0 else None
    return FabricationSettings(classes=None if coverage else int(value["parts_lengths"]), coverage=coverage,
                               tolerance=typed(value["parts_tolerance"]),
                               surface_tolerance=typed(value["parts_surface_tolerance"]),
                               starts=int(value["parts_starts"])).validated()


def surface_kit(obj, refresh: bool = False):
    """(kit, warning) of the surface's current state and Fabrication settings (cached)."""
    sim, message = registry.load_simulation(obj, settings_from_props(obj.tpms))
    settings = parts_settings(obj.tpms)
    uid = registry.ensure_uid(obj)
    cached = cache.get(uid, "kit")
    key = (sim.iteration, sim.state.positions.tobytes(), settings)
    if not refresh and cached is not None and cached[0] == key:
        return cached[1], message
    kit = make_kit(sim, settings, fine_reference(sim))
    cache.put(uid, "kit", (key, kit))
    return kit, message


def kit_status(kit) -> str:
    f = kit.figures()
    return (f"{f['classes']} lengths: {100 * f['share_within_1pct']:.1f} % of {f['struts']:,} struts within "
            f"+-1 %, {100 * f['share_within_3pct']:.1f} % within +-3 %, {f['special_struts']:,} specials; "
            f"surface moved {f['surface_distance_max_a']:.1e} a; joint types {f['joint_types']}")


class TPMS_OT_rationalize(SurfaceOperator, bpy.types.Operator):
    """Choose standard strut lengths and move the particles within the surface until the struts take them"""

    bl_idname = "tpms.rationalize"
    bl_label = "Rationalize"
    bl_options = {'REGISTER'}

    # each, when given, is also stored as the surface's Fabrication setting; no hard limits here,
    # so that a bad value is reported (one line), not clamped silently
    standard_lengths: IntProperty(name="Standard Lengths", default=6, soft_min=1, soft_max=64)
    coverage: FloatProperty(name="Coverage", default=0.0, soft_min=0.0, soft_max=1.0,
                            description="The fewest lengths that put this share within the tolerance (0: off)")
    tolerance: FloatProperty(name="Tolerance", default=0.01, soft_min=0.001, soft_max=0.1, precision=4)
    surface_tolerance: FloatProperty(name="Surface Tolerance", default=0.0, soft_min=0.0, soft_max=0.01, precision=6)
    starts: IntProperty(name="Starts", default=1, soft_min=1, soft_max=200)

    def execute(self, context):
        obj = active_surface(context)
        props = obj.tpms
        given = {target: getattr(self, name) for name, target in PARTS_FIELDS.items()
                 if self.properties.is_property_set(name)}
        try:
            parts_settings(props, given)  # refused before anything is stored
            for target, value in given.items():
                setattr(props, target, value)
            kit, message = surface_kit(obj, refresh=True)
        except GROWTH_ERRORS as exc:
            return self.refuse(exc, obj)
        if message:
            self.report({'WARNING'}, message)
        props.parts_status = kit_status(kit)
        self.report({'INFO'}, props.parts_status)
        return {'FINISHED'}


class TPMS_OT_export_parts(SurfaceOperator, bpy.types.Operator):
    """Write the rationalized module and its cut list (module.obj, cutlist.csv, cutlist_summary.csv, joints.csv, cutlist.svg) as the object stands in the scene, in the scene's length unit, as a folder of its own: an empty one, or an earlier export's, which it replaces whole"""

    bl_idname = "tpms.export_parts"
    bl_label = "Export Parts"
    bl_options = {'REGISTER'}

    directory: StringProperty(name="Folder", subtype='DIR_PATH', default="", options=BLEND_RELATIVE_PATH,
                              description="The kit's folder (// is the .blend's folder)")
    rings: bpy.props.BoolProperty(name="Rings", default=False, description="Also rings.csv (thesis 4.3)")
    hub_diameter: FloatProperty(name="Hub Strut Diameter", default=0.0, soft_min=0.0, subtype='DISTANCE', unit='LENGTH',
                                description="When above 0: also hubs/J001.stl ..., a printable hub per joint type "
                                            "for struts of this diameter (scene length units)")

    def invoke(self, context, event):
        self.directory = unsaved_file_browser_path(self.directory)
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def execute(self, context):
        obj = active_surface(context)
        try:
            if not self.directory:
                raise SettingsError("a folder is needed: pick one, or give directory=... (// is the .blend's folder)")
            folder = Path(blend_path(self.directory))
            if not folder.is_dir():
                raise SettingsError(f"the folder {folder} does not exist")
            placement = object_placement(obj, context.scene)
            kit, message = surface_kit(obj)
            ring_set = None
            if self.rings:
                from ..core.product.fabrication.rings import make_rings

                ring_set = make_rings(kit)
            a, unit = placement.scale * kit.size, placement.unit  # the cell's edge as placed
            hub_diameter = typed(self.hub_diameter) * scene_length_unit(context.scene)[1]
            if not 0 <= hub_diameter <= a:
                raise SettingsError(f"the hubs' strut diameter must be in [0, {a:g}] {unit} (0: no hubs), "
                                    f"got {hub_diameter!r}")
            written = export_kit(kit, folder, f"TPMS Grower, surface {obj.name} as placed in the scene, cube edge "
                                              f"{a:g} {unit}; Z up", ring_set, hub_diameter or None, placement)
        except OSError as exc:  # a write that failed: the earlier kit is as it was
            return self.refuse(FolderError(f"cannot write to {folder}: {exc.strerror or exc}"), obj)
        except (FolderError, *GROWTH_ERRORS) as exc:
            return self.refuse(exc, obj)
        if message:
            self.report({'WARNING'}, message)
        self.report({'INFO'}, f"wrote {', '.join(written)} into {folder}, lengths in {placement.unit}")
        return {'FINISHED'}


def strut_tubes(vertices: np.ndarray, edges: np.ndarray, radius: float, sides: int = TUBE_SIDES):
    """Open tubes round the edges: (vertices, triangles, the edge of each triangle)."""
    a, b = vertices[edges[:, 0]], vertices[edges[:, 1]]
    axis = b - a
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    helper = np.where(np.abs(axis[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u, axis=1)[:, None]
    v = np.cross(axis, u)
    angle = 2 * np.pi * np.arange(sides) / sides
    ring = radius * (np.cos(angle)[None, :, None] * u[:, None] + np.sin(angle)[None, :, None] * v[:, None])
    verts = np.concatenate([a[:, None] + ring, b[:, None] + ring], axis=1)  # (e, 2 sides, 3)
    base = (np.arange(len(edges)) * 2 * sides)[:, None]
    k = np.arange(sides)
    k1 = (k + 1) % sides
    quads = np.stack([k, k1, sides + k1, sides + k], axis=1)  # (sides, 4)
    tri = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])  # (2 sides, 3)
    faces = (base[:, None, :] + tri[None]).reshape(-1, 3)
    owner = np.repeat(np.arange(len(edges)), len(tri))
    return verts.reshape(-1, 3), faces, owner


def class_material(name: str, colour) -> bpy.types.Material:
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    mat.diffuse_color = (*colour, 1.0)  # the viewport's solid shading
    if mat.node_tree is None and hasattr(mat, "use_nodes"):
        mat.use_nodes = True
    bsdf = mat.node_tree.nodes.get("Principled BSDF") if mat.node_tree is not None else None
    if bsdf is not None:
        bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
    return mat


class TPMS_OT_bake_parts(SurfaceOperator, bpy.types.Operator):
    """Bake the rationalized module's struts as tubes, one material per length class (specials black)"""

    bl_idname = "tpms.bake_parts"
    bl_label = "Bake Struts"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        obj = active_surface(context)
        try:
            kit, message = surface_kit(obj)
            edges = kit.struts.edges
            faces, cap = len(edges) * 2 * TUBE_SIDES, face_cap()
            if faces > cap:
                raise SettingsError(f"the struts as tubes would make {faces:,} faces, more than the limit of "
                                    f"{cap:,} the available memory allows: rationalize a coarser net")
        except GROWTH_ERRORS as exc:
            return self.refuse(exc, obj)
        cls, _, actual, _ = strut_table(kit)
        radius = obj.tpms.parts_tube_radius * float(np.mean(actual))
        verts, tris, owner = strut_tubes(kit.struts.mesh.vertices, edges, radius)
        mesh = plain_mesh(f"{obj.name} struts", triangle_mesh(verts, tris))
        names = class_names(len(kit.rationalized.classes.nominal))
        for c, name in enumerate(names):
            mesh.materials.append(class_material(f"TPMS strut {name}", CLASS_COLOURS[c % len(CLASS_COLOURS)]))
        mesh.materials.append(class_material(f"TPMS strut {SPECIAL}", SPECIAL_COLOUR))
        index = np.where(cls < 0, len(names), cls)[owner].astype(np.int32)
        mesh.polygons.foreach_set("material_index", index)
        mesh.update()
        new = bpy.data.objects.new(mesh.name, mesh)
        new.matrix_world = obj.matrix_world.copy()
        collection = obj.users_collection[0] if obj.users_collection else context.scene.collection
        collection.objects.link(new)
        context.view_layer.objects.active = obj
        if message:
            self.report({'WARNING'}, message)
        self.report({'INFO'}, f"baked {new.name}: {len(edges):,} struts in {len(names)} classes and specials")
        return {'FINISHED'}


classes = (TPMS_OT_rationalize, TPMS_OT_export_parts, TPMS_OT_bake_parts)
