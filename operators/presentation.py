"""``tpms.render_presentation``: a presentation picture of the active surface, written as PNG.

Everything it needs lives in a temporary scene that is removed afterwards: a copy of the surface
object (sharing its mesh; the copy's own modifier gets the material, so the user's object is not
touched), a camera framing what is displayed (patch, module or lattice) from a three-quarter view,
a key, fill and rim light, a world, the surface's own material where it has one, else (or when the side
colours are asked for) a material coloured by side (the two labyrinths: the face's front or back on a
bare surface, the ``tpms_side`` attribute on a thick one, rims grey), and optionally the struts as
tubes.  The user's scenes, objects, cameras and worlds are as they were.
"""

from __future__ import annotations

import math
import os
import tempfile

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, IntProperty, IntVectorProperty, StringProperty
from mathutils import Matrix, Vector

from ..core.product.io import png_problem
from ..core.product.symmetry import symmetry_group
from ..core.model.errors import SettingsError
from . import registry, stack
from .compat import BLEND_RELATIVE_PATH, eevee_engine, set_modifier_input
from .display import render_memory_message
from .props_settings import settings_from_props
from .surface import SurfaceOperator, active_surface, blend_path, unsaved_file_browser_path

ENGINES = [("CYCLES", "Cycles", "Path tracing (CPU), few samples, denoised where Blender has the denoiser"),
           ("EEVEE", "EEVEE", "Blender's real-time engine (needs a GPU context; not in every headless setup)"),
           ("WORKBENCH", "Workbench", "The viewport's solid shading: fastest, one colour")]
COLOURS = [("SURFACE", "Surface's Material", "The surface's own material (its first slot); the side colours "
                                                 "where it has none"),
           ("SIDES", "Side Colours", "The two labyrinths in two colours, rims grey")]
SIDE_COLOURS = ((0.80, 0.36, 0.18, 1.0), (0.16, 0.42, 0.72, 1.0))  # the two labyrinths: terracotta, blue
RIM_COLOUR = (0.75, 0.75, 0.72, 1.0)
BACKGROUND = (0.92, 0.92, 0.93)  # the world's colour: a light grey studio
VIEW = Vector((1.0, -1.35, 0.95)).normalized()  # camera direction from the centre: a three-quarter view
MAX_RESOLUTION = 8192
STRUT_SIDES = 8  # faces around a strut tube
STRUT_FACE_LIMIT = 4_000_000  # struts drawn as tubes at most (a fine net's lattice would be tens of millions)
MAX_SAMPLES = 4096


def _material() -> bpy.types.Material:
    """Coloured by side: ``tpms_side`` -1 (a thick surface's - sheet) or a bare surface's back face in
    the second colour, rims (side 2) grey, the rest in the first colour."""
    mat = bpy.data.materials.new("TPMS Presentation")
    mat.use_nodes = True
    mat.diffuse_color = SIDE_COLOURS[0]  # Workbench's colour
    N, L = mat.node_tree.nodes, mat.node_tree.links
    bsdf = N.get("Principled BSDF")
    bsdf.inputs["Roughness"].default_value = 0.45
    side = N.new("ShaderNodeAttribute")
    side.attribute_name = "tpms_side"  # reads 0 where a bare surface has none

    def math(operation, a, b):
        n = N.new("ShaderNodeMath")
        n.operation = operation
        for socket, value in zip(n.inputs, (a, b)):
            if isinstance(value, float):
                socket.default_value = value
            else:
                L.new(value, socket)
        return n.outputs[0]

    def mix(factor, a, b):
        n = N.new("ShaderNodeMix")
        n.data_type = 'RGBA'
        L.new(factor, n.inputs["Factor"])
        for socket, value in zip((n.inputs["A"], n.inputs["B"]), (a, b)):
            if isinstance(value, tuple):
                socket.default_value = value
            else:
                L.new(value, socket)
        return n.outputs["Result"]

    s = side.outputs["Fac"]
    bare = math('LESS_THAN', math('ABSOLUTE', s, 0.0), 0.5)
    minus = math('MAXIMUM', math('LESS_THAN', s, -0.5),
                 math('MULTIPLY', bare, N.new("ShaderNodeNewGeometry").outputs["Backfacing"]))
    colour = mix(math('GREATER_THAN', s, 1.5), mix(minus, *SIDE_COLOURS), RIM_COLOUR)
    L.new(colour, bsdf.inputs["Base Color"])
    return mat


def shown_points(obj, sim) -> np.ndarray:
    """(k, 3) world points whose extent is that of what the surface displays (the render level): the
    patch, the module's copies of it, or those copies in the lattice's eight corner modules."""
    props = obj.tpms
    group = symmetry_group(sim.cell)
    x = sim.state.positions
    if props.display == "PATCH":
        points = x
    else:
        points = (np.einsum("gij,vj->gvi", group.matrices[:, :3, :3], x)
                  + group.matrices[:, None, :3, 3] * sim.size).reshape(-1, 3)
        if props.display == "LATTICE":
            far = (np.array([props.lattice_x, props.lattice_y, props.lattice_z]) - 1) * sim.cell.lattice_period * sim.size
            corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)]) * far
            points = (points[None] + corners[:, None]).reshape(-1, 3)
    m = np.array(obj.matrix_world)
    return points @ m[:3, :3].T + m[:3, 3]


def framing_distance(points, cam_data, width: int, height: int, margin: float = 1.06) -> tuple[float, np.ndarray]:
    """(distance along VIEW, centre): where a camera aimed at the centre of the points' box just fits
    all of them in the frame (with a margin)."""
    forward = np.array(VIEW)  # towards the camera
    right = np.cross([0.0, 0.0, 1.0], forward)
    right /= np.linalg.norm(right)
    up = np.cross(forward, right)
    half = math.atan(cam_data.sensor_width / 2 / cam_data.lens)  # the wider side's half angle (sensor fit AUTO)
    tan_x = math.tan(half) if width >= height else math.tan(half) * width / height
    tan_y = math.tan(half) * height / width if width >= height else math.tan(half)
    points = np.asarray(points, float)
    centre = (points.min(axis=0) + points.max(axis=0)) / 2
    rel = points - centre
    need = np.maximum(np.abs(rel @ right) / tan_x, np.abs(rel @ up) / tan_y) + rel @ forward
    return float(need.max()) * margin, centre


def _look_at(location: Vector, target: Vector) -> Matrix:
    return Matrix.Translation(location) @ (target - location).to_track_quat('-Z', 'Y').to_matrix().to_4x4()


def _light(scene, name, kind, energy, location, target, size=None):
    data = bpy.data.lights.new(name, kind)
    data.energy = energy
    if size is not None:
        data.size = size
    light = bpy.data.objects.new(name, data)
    light.matrix_world = _look_at(location, target)
    scene.collection.objects.link(light)
    return light


def _struts(scene, obj, sim, radius: float):
    """The struts of what is displayed as tubes: an edge mesh turned into curves with a round profile."""
    from ..core.product.structure import structure_mesh
    from .mesh_sync import write_structure

    props = obj.tpms
    counts = {"PATCH": None, "MODULE": (1, 1, 1)}.get(props.display, (props.lattice_x, props.lattice_y,
                                                                       props.lattice_z))
    if counts is None:
        vertices, edges = sim.state.positions, sim.state.springs
    else:
        s = structure_mesh(sim.cell, sim.state, sim.size, counts)
        vertices, edges = s.surface_vertices, s.edges[:s.surface_edges]
    if len(edges) * STRUT_SIDES > STRUT_FACE_LIMIT:
        raise SettingsError(f"{len(edges):,} struts are too many to draw as tubes ({STRUT_FACE_LIMIT:,} faces at "
                            f"most): render the patch or module with struts, or a coarser net")
    mesh = bpy.data.meshes.new("TPMS Presentation struts")
    write_structure(mesh, vertices, edges)
    struts = bpy.data.objects.new(mesh.name, mesh)
    struts.matrix_world = obj.matrix_world.copy()
    scene.collection.objects.link(struts)
    nt = bpy.data.node_groups.new("TPMS Presentation tubes", 'GeometryNodeTree')
    nt.interface.new_socket("Geometry", in_out='INPUT', socket_type='NodeSocketGeometry')
    nt.interface.new_socket("Geometry", in_out='OUTPUT', socket_type='NodeSocketGeometry')
    gi, go = nt.nodes.new("NodeGroupInput"), nt.nodes.new("NodeGroupOutput")
    to_curve, to_mesh = nt.nodes.new("GeometryNodeMeshToCurve"), nt.nodes.new("GeometryNodeCurveToMesh")
    circle = nt.nodes.new("GeometryNodeCurvePrimitiveCircle")
    circle.inputs["Resolution"].default_value = STRUT_SIDES
    circle.inputs["Radius"].default_value = radius
    nt.links.new(gi.outputs[0], to_curve.inputs["Mesh"])
    nt.links.new(to_curve.outputs[0], to_mesh.inputs["Curve"])
    nt.links.new(circle.outputs["Curve"], to_mesh.inputs["Profile Curve"])
    nt.links.new(to_mesh.outputs[0], go.inputs[0])
    struts.modifiers.new("tubes", 'NODES').node_group = nt
    mat = bpy.data.materials.new("TPMS Presentation struts")
    mat.diffuse_color = (0.12, 0.12, 0.13, 1.0)
    mat.use_nodes = True
    mat.node_tree.nodes.get("Principled BSDF").inputs["Base Color"].default_value = (0.08, 0.08, 0.09, 1.0)
    mesh.materials.append(mat)
    return struts, nt, mat


def render_presentation(context, obj, filepath: str, engine: str = "CYCLES", resolution=(800, 600),
                        samples: int = 12, struts: bool = False, colours: str = "SURFACE") -> str:
    """Render the surface's presentation picture to ``filepath`` (PNG); returns the path written.
    Raises SettingsError (one line) when the input cannot be used or the engine cannot render."""
    width, height = (int(v) for v in resolution)
    if not (16 <= width <= MAX_RESOLUTION and 16 <= height <= MAX_RESOLUTION):
        raise SettingsError(f"resolution {width}x{height}: each side must be 16 to {MAX_RESOLUTION} pixels")
    if not 1 <= int(samples) <= MAX_SAMPLES:
        raise SettingsError(f"samples {samples}: must be 1 to {MAX_SAMPLES}")
    path = blend_path(filepath)
    if not path.lower().endswith(".png"):
        path += ".png"
    if not os.path.isdir(os.path.dirname(path)):
        raise SettingsError(f"cannot write {path}: its folder does not exist")
    try:  # rendered beside it and renamed into place when whole: a failed render leaves what was there
        handle, rendering = tempfile.mkstemp(prefix=".tpms-render-", suffix=".png", dir=os.path.dirname(path))
        os.close(handle)
    except OSError as exc:
        raise SettingsError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        _render_whole(context, obj, rendering, engine, width, height, samples, struts, colours)
        problem = png_problem(rendering, width, height)
        if problem:
            raise SettingsError(f"the {engine.lower()} engine's picture for {path} is damaged: {problem}")
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(rendering, 0o666 & ~umask)  # mkstemp makes it private; a picture is the user's file
        os.replace(rendering, path)
    finally:
        if os.path.exists(rendering):
            os.remove(rendering)
    return path


def _render_whole(context, obj, path: str, engine: str, width: int, height: int, samples: int, struts: bool,
                  colours: str) -> None:
    """Render the presentation scene (made here, removed after) to the PNG ``path``."""
    sim, _ = registry.load_simulation(obj, settings_from_props(obj.tpms))
    stack.update_stack(obj, len(sim.state.triangles))

    made = {"objects": [], "meshes": [], "materials": [], "node_groups": [], "cameras": [], "lights": [],
            "worlds": []}
    scene = bpy.data.scenes.new("TPMS Presentation")
    try:
        copy = obj.copy()  # shares the mesh; its own modifier (and no claim to be the surface)
        copy.tpms.is_surface, copy.tpms.uid = False, ""
        scene.collection.objects.link(copy)
        made["objects"].append(copy)
        if colours == "SIDES" or stack.surface_material(obj) is None:  # else the copy shows the surface's own
            mat = _material()
            made["materials"].append(mat)
            mod = copy.modifiers[stack.MODIFIER_NAME]
            ids = {item.name: item.identifier for item in mod.node_group.interface.items_tree
                   if getattr(item, "item_type", "SOCKET") == 'SOCKET' and item.in_out == 'INPUT'}
            set_modifier_input(mod, ids["Use Material"], True)
            set_modifier_input(mod, ids["Material"], mat)

        points = shown_points(obj, sim)
        radius = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0))) / 2
        cam_data = bpy.data.cameras.new("TPMS Presentation camera")
        made["cameras"].append(cam_data)
        cam_data.lens, cam_data.sensor_fit = 50.0, 'AUTO'
        distance, centre = framing_distance(points, cam_data, width, height)
        centre = Vector(centre.tolist())
        cam_data.clip_start, cam_data.clip_end = distance * 1e-3, distance * 10
        camera = bpy.data.objects.new("TPMS Presentation camera", cam_data)
        camera.matrix_world = _look_at(centre + VIEW * distance, centre)
        scene.collection.objects.link(camera)
        made["objects"].append(camera)
        scene.camera = camera

        up = Vector((0, 0, 1))
        side = VIEW.cross(up).normalized()
        for name, energy, direction, size in (("key", 5.0, (-side * 0.8 + up * 1.2 + VIEW * 0.6), 1.0),
                                              ("fill", 1.5, (side * 1.0 + up * 0.2 + VIEW * 0.8), 1.5),
                                              ("rim", 3.0, (-VIEW * 1.0 + up * 0.8), 0.8)):
            light = _light(scene, f"TPMS Presentation {name}", 'AREA', energy * (distance ** 2),
                           centre + direction.normalized() * distance * 1.5, centre, size=radius * size * 2)
            made["objects"].append(light)
            made["lights"].append(light.data)
        world = bpy.data.worlds.new("TPMS Presentation world")
        made["worlds"].append(world)
        world.color = BACKGROUND
        world.use_nodes = True
        world.node_tree.nodes["Background"].inputs["Color"].default_value = (*BACKGROUND, 1.0)
        world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.45
        scene.world = world

        if struts:
            strut_obj, nt, smat = _struts(scene, obj, sim, 0.06 * _mean_edge(sim))
            made["objects"].append(strut_obj)
            made["meshes"].append(strut_obj.data)
            made["node_groups"].append(nt)
            made["materials"].append(smat)

        r = scene.render
        r.resolution_x, r.resolution_y, r.resolution_percentage = width, height, 100
        r.image_settings.file_format = 'PNG'
        r.image_settings.color_mode = 'RGB'
        r.filepath = path
        r.film_transparent = False
        scene.view_settings.view_transform = 'Standard'
        if engine == "CYCLES":
            r.engine = 'CYCLES'
            scene.cycles.device = 'CPU'
            scene.cycles.samples = int(samples)
            scene.cycles.use_adaptive_sampling = True
            scene.cycles.max_bounces = 3
            scene.cycles.adaptive_threshold = 0.05
            scene.cycles.use_denoising = True
            scene.cycles.denoiser = 'OPENIMAGEDENOISE'
        elif engine == "EEVEE":
            r.engine = eevee_engine()
            scene.eevee.taa_render_samples = int(samples)
        else:
            r.engine = 'BLENDER_WORKBENCH'
            shading = scene.display.shading
            shading.light, shading.color_type = 'STUDIO', 'MATERIAL'
            shading.show_cavity = True
            shading.background_type = 'WORLD'
            scene.display.render_aa = '8'
        too_much = render_memory_message(scene)
        if too_much:  # Blender would fail, or crash, part way: refused before it starts
            raise SettingsError(f"{too_much}: not rendered; a smaller lattice or the module renders safely")
        try:
            result = bpy.ops.render.render(write_still=True, scene=scene.name)
        except RuntimeError as exc:
            raise SettingsError(f"the {engine.lower()} engine could not render here: "
                                f"{str(exc).strip().splitlines()[-1]}") from None
        if result != {'FINISHED'} or not os.path.isfile(path):
            raise SettingsError(f"the {engine.lower()} engine wrote no picture")
    finally:
        bpy.data.scenes.remove(scene)
        for kind, items in made.items():
            collection = getattr(bpy.data, kind)
            for item in items:
                try:
                    collection.remove(item)
                except ReferenceError:  # removed with its user already
                    pass


def _mean_edge(sim) -> float:
    from ..core.model.mesh import edge_lengths

    return float(edge_lengths(sim.state.positions, sim.state.springs).mean()) if len(sim.state.springs) else 1.0


class TPMS_OT_render_presentation(SurfaceOperator, bpy.types.Operator):
    """Render a presentation picture of the active surface (own camera, lights and world; the scene is left as it was)"""

    bl_idname = "tpms.render_presentation"
    bl_label = "Presentation Render"
    bl_options = {'REGISTER'}

    filepath: StringProperty(name="File", subtype='FILE_PATH', default="//tpms.png", options=BLEND_RELATIVE_PATH,
                             description="Where the PNG goes (a path ending in .png; // is the .blend's folder)")
    engine: EnumProperty(name="Engine", items=ENGINES, default="CYCLES", description="The render engine")
    resolution: IntVectorProperty(name="Resolution", size=2, default=(800, 600), min=16, max=MAX_RESOLUTION,
                                  description="Width and height of the picture, in pixels")
    samples: IntProperty(name="Samples", default=12, min=1, max=MAX_SAMPLES,
                         description="Samples per pixel (Cycles: denoised; EEVEE: anti-aliasing samples)")
    struts: BoolProperty(name="Struts", default=False, description="Also show the springs as dark tubes")
    colours: EnumProperty(name="Colours", items=COLOURS, default="SURFACE", description="How the surface is coloured")

    def invoke(self, context, event):
        if context.window is None:
            return self.execute(context)
        self.filepath = unsaved_file_browser_path(self.filepath)
        context.window_manager.fileselect_add(self)  # pick the file first
        return {'RUNNING_MODAL'}

    def execute(self, context):
        obj = active_surface(context)
        try:
            path = render_presentation(context, obj, self.filepath, self.engine, tuple(self.resolution),
                                       self.samples, self.struts, self.colours)
        except SettingsError as exc:
            return self.refuse(exc, obj)
        self.report({'INFO'}, f"rendered {path}")
        return {'FINISHED'}


classes = (TPMS_OT_render_presentation,)
