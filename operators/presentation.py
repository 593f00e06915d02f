"""``tpms.render_presentation``: a presentation picture of the active surface, written as PNG.

Everything it needs lives in a temporary scene that is removed afterwards: a copy of the surface
object (sharing its mesh, with the designer's modifiers; the copy's own stack modifier gets the
material, so the user's object is not touched), a camera framing what renders (the stack's render
level through every later modifier: an Array or Twist after the stack is in the frame) from the
picture's view, a key, fill and rim light, a world, the surface's own material where it has one, else
(or when the side colours are asked for) a material coloured by side (the two labyrinths: the face's
front or back on a bare surface, the ``tpms_side`` attribute on a thick one, rims grey), and optionally
the struts as tubes.  The user's scenes, objects, cameras and worlds are as they were.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from types import SimpleNamespace

import bpy
import numpy as np
from bpy.props import (BoolProperty, EnumProperty, FloatVectorProperty, IntProperty, IntVectorProperty,
                       StringProperty)
from mathutils import Matrix, Vector

from ..core.product.io import png_problem
from ..core.model.errors import SettingsError
from . import registry, stack
from .compat import BLEND_RELATIVE_PATH, eevee_engine, modifier_input, set_modifier_input
from .display import render_memory_message
from .props_settings import settings_from_props
from .surface import SurfaceOperator, active_surface, blend_path, unsaved_file_browser_path

ENGINES = [("CYCLES", "Cycles", "Path tracing (CPU), few samples, denoised where Blender has the denoiser"),
           ("EEVEE", "EEVEE", "Blender's real-time engine (needs a GPU context; not in every headless setup)"),
           ("WORKBENCH", "Workbench", "The viewport's solid shading: fastest, one colour")]
RIM_COLOUR = (0.75, 0.75, 0.72, 1.0)
LIGHTING = (0.92, 0.92, 0.93)  # the world's light on the surface: a light grey studio
VIEW = Vector((1.0, -1.35, 0.95)).normalized()  # camera direction from the centre: a three-quarter view
# view: (direction from the centre towards the camera, the camera's up, orthographic)
VIEW_AXES = {"THREE_QUARTER": (tuple(VIEW), (0.0, 0.0, 1.0), False),
             "FRONT": ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0), False),
             "TOP": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0), False),
             "AXONOMETRIC": ((1.0, -1.0, 1.0), (0.0, 0.0, 1.0), True)}
VIEWS = [("THREE_QUARTER", "Three-Quarter", "From the front right and above, in perspective"),
         ("FRONT", "Front", "Straight from the front (-Y), in perspective"),
         ("TOP", "Top", "Straight from above (+Z), in perspective"),
         ("AXONOMETRIC", "Axonometric", "Isometric, orthographic: parallel edges stay parallel"),
         ("SCENE_CAMERA", "Scene Camera", "The scene's active camera, where it stands, with its lens")]
COLOURS = [("SURFACE", "Surface's Material", "The surface's own material (its first slot); the side colours "
                                                 "where it has none"),
           ("SIDES", "Side Colours", "The two labyrinths in the two side colours, rims grey")]


@dataclass(frozen=True)
class Picture:
    """What the picture shows and how: the view, the background, the colours, the shadows."""

    view: str = "THREE_QUARTER"
    background: tuple = (0.41, 0.41, 0.42)  # linear RGB: a mid grey
    transparent: bool = False  # an RGBA PNG, the background's pixels with alpha 0
    colours: str = "SURFACE"
    side_colours: tuple = ((0.80, 0.36, 0.18), (0.16, 0.42, 0.72))  # the two labyrinths: terracotta, blue
    shadows: bool = True


PICTURES = {"STUDIO": Picture(),
            "BLUEPRINT": Picture(view="AXONOMETRIC", background=(0.02, 0.09, 0.25), shadows=False,
                                 side_colours=((0.90, 0.93, 0.97), (0.45, 0.65, 0.92))),
            "TRANSPARENT": Picture(transparent=True)}
PICTURE_PRESETS = [("STUDIO", "Studio", "Three-quarter view, grey background, terracotta and blue, shadows"),
                   ("BLUEPRINT", "Blueprint", "Axonometric, dark blue background, pale sides, no shadows"),
                   ("TRANSPARENT", "Transparent", "Three-quarter view on a transparent background (RGBA PNG)")]
STUDIO_LENS = SimpleNamespace(lens=50.0, sensor_width=36.0)  # the made camera's lens (mm), sensor fit AUTO
MAX_RESOLUTION = 8192
STRUT_SIDES = 8  # faces around a strut tube
STRUT_FACE_LIMIT = 4_000_000  # struts drawn as tubes at most (a fine net's lattice would be tens of millions)
MAX_SAMPLES = 4096


def _material(side_colours) -> bpy.types.Material:
    """Coloured by side: ``tpms_side`` -1 (a thick surface's - sheet) or a bare surface's back face in
    the second colour, rims (side 2) grey, the rest in the first colour."""
    side_colours = tuple((*(float(c) for c in colour), 1.0) for colour in side_colours)
    mat = bpy.data.materials.new("TPMS Presentation")
    mat.use_nodes = True
    mat.diffuse_color = side_colours[0]  # Workbench's colour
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
    colour = mix(math('GREATER_THAN', s, 1.5), mix(minus, *side_colours), RIM_COLOUR)
    L.new(colour, bsdf.inputs["Base Color"])
    return mat


def camera_axes(forward, up) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(forward, right, up) unit vectors of a camera that looks along -``forward`` with ``up`` above."""
    forward = np.asarray(forward, float) / np.linalg.norm(forward)
    right = np.cross(up, forward)
    right /= np.linalg.norm(right)
    return forward, right, np.cross(forward, right)


def framing_distance(points, cam_data, width: int, height: int, margin: float = 1.06, forward=VIEW,
                     up=(0.0, 0.0, 1.0)) -> tuple[float, np.ndarray]:
    """(distance along ``forward``, centre): where a perspective camera aimed at the centre of the
    points' box just fits all of them in the frame (with a margin)."""
    forward, right, up = camera_axes(forward, up)
    half = math.atan(cam_data.sensor_width / 2 / cam_data.lens)  # the wider side's half angle (sensor fit AUTO)
    tan_x = math.tan(half) if width >= height else math.tan(half) * width / height
    tan_y = math.tan(half) * height / width if width >= height else math.tan(half)
    points = np.asarray(points, float)
    centre = (points.min(axis=0) + points.max(axis=0)) / 2
    rel = points - centre
    need = np.maximum(np.abs(rel @ right) / tan_x, np.abs(rel @ up) / tan_y) + rel @ forward
    return float(need.max()) * margin, centre


def framing_scale(points, width: int, height: int, margin: float = 1.06, forward=VIEW,
                  up=(0.0, 0.0, 1.0)) -> tuple[float, np.ndarray]:
    """(orthographic scale, centre): the frame's wider side (sensor fit AUTO) that just fits the points
    seen along ``forward`` from the centre of their box (with a margin)."""
    forward, right, up = camera_axes(forward, up)
    points = np.asarray(points, float)
    centre = (points.min(axis=0) + points.max(axis=0)) / 2
    rel = points - centre
    half_x, half_y = np.abs(rel @ right).max(), np.abs(rel @ up).max()
    wide = max(half_x, half_y * width / height) if width >= height else max(half_x * height / width, half_y)
    return 2 * float(wide) * margin, centre


def box_corners(lo, hi) -> np.ndarray:
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])], float)


def rendered_box(scene, objects) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi): the world box around the evaluated geometry of ``objects`` in ``scene``, their
    instances included (each instance's box placed by its own matrix)."""
    with bpy.context.temp_override(scene=scene, view_layer=scene.view_layers[0]):
        depsgraph = bpy.context.evaluated_depsgraph_get()
    wanted = set(objects)
    corners = []
    for instance in depsgraph.object_instances:
        owner = instance.parent if instance.is_instance else instance.object
        if owner is None or owner.original not in wanted:
            continue
        shown = instance.object
        if shown.type == 'MESH' and not len(shown.data.vertices):
            continue  # an empty mesh's box is its origin, no geometry
        m = np.array(instance.matrix_world)
        corners.append(np.array(shown.bound_box) @ m[:3, :3].T + m[:3, 3])
    if not corners:
        raise SettingsError("the surface renders no geometry: nothing to frame")
    corners = np.concatenate(corners)
    return corners.min(axis=0), corners.max(axis=0)


def _evaluate_as_rendered(copy, ids) -> bpy.types.NodeTree | None:
    """Make the copy's viewport evaluation give the extent a render gives, for framing: the stack's
    render level (no face-count fallback), the modifiers shown in renders, and the instances realized
    before the designer's later modifiers (a render realizes them; the viewport hands a later modifier
    the empty mesh beside the instances).  Returns the node group of the realizing modifier it adds."""
    mod = copy.modifiers[stack.MODIFIER_NAME]
    for name in ("Module", "Lattice", "Weld", "Rims"):
        set_modifier_input(mod, ids[name], modifier_input(mod, ids["Render " + name]))
    for modifier in copy.modifiers:
        modifier.show_viewport = modifier.show_render
    after = list(copy.modifiers).index(mod) + 1
    if not any(m.show_render for m in copy.modifiers[after:]):
        return None
    nt = bpy.data.node_groups.new("TPMS Presentation realize", 'GeometryNodeTree')
    nt.interface.new_socket("Geometry", in_out='INPUT', socket_type='NodeSocketGeometry')
    nt.interface.new_socket("Geometry", in_out='OUTPUT', socket_type='NodeSocketGeometry')
    gi, go, realize = (nt.nodes.new(kind) for kind in ("NodeGroupInput", "NodeGroupOutput",
                                                        "GeometryNodeRealizeInstances"))
    nt.links.new(gi.outputs[0], realize.inputs[0])
    nt.links.new(realize.outputs[0], go.inputs[0])
    copy.modifiers.new(nt.name, 'NODES').node_group = nt
    copy.modifiers.move(len(copy.modifiers) - 1, after)
    return nt


def _camera_matrix(location, forward, up) -> Matrix:
    """A camera at ``location`` looking along -``forward`` (its local -Z) with ``up`` its local Y."""
    forward, right, up = camera_axes(forward, up)
    m = Matrix.Identity(4)
    for column, axis in enumerate((right, up, forward)):
        for row in range(3):
            m[row][column] = float(axis[row])
    m.translation = Vector(location)
    return m


def _place_camera(context, scene, picture, lo, hi, width: int, height: int, made) -> tuple[bpy.types.Object, float]:
    """The picture's camera, linked to ``scene``; returns it and its distance scale (for the lights)."""
    corners = box_corners(lo, hi)
    if picture.view == "SCENE_CAMERA":
        user = context.scene.camera
        if user is None:
            raise SettingsError("the scene has no camera: add one and make it active, or choose another view")
        camera = bpy.data.objects.new("TPMS Presentation camera", user.data)  # its lens, shared, not changed
        camera.matrix_world = user.matrix_world.copy()  # where it stands, parents and constraints evaluated
        forward = np.array(camera.matrix_world.col[2][:3])
        distance = framing_distance(corners, STUDIO_LENS, width, height, forward=forward,
                                    up=_light_up(forward))[0]
    else:
        forward, up, orthographic = VIEW_AXES[picture.view]
        cam_data = bpy.data.cameras.new("TPMS Presentation camera")
        made["cameras"].append(cam_data)
        cam_data.lens, cam_data.sensor_width, cam_data.sensor_fit = STUDIO_LENS.lens, STUDIO_LENS.sensor_width, 'AUTO'
        distance, centre = framing_distance(corners, cam_data, width, height, forward=forward, up=up)
        if orthographic:
            cam_data.type = 'ORTHO'
            cam_data.ortho_scale = framing_scale(corners, width, height, forward=forward, up=up)[0]
        cam_data.clip_start, cam_data.clip_end = distance * 1e-3, distance * 10
        camera = bpy.data.objects.new("TPMS Presentation camera", cam_data)
        camera.matrix_world = _camera_matrix(centre + camera_axes(forward, up)[0] * distance, forward, up)
    scene.collection.objects.link(camera)
    made["objects"].append(camera)
    scene.camera = camera
    return camera, distance


def _light_up(forward) -> tuple:
    """The world's up for lights around a view: +Z, or +Y for a view along Z."""
    forward = np.asarray(forward, float) / np.linalg.norm(forward)
    return (0.0, 1.0, 0.0) if abs(forward[2]) > 0.99 else (0.0, 0.0, 1.0)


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
                        samples: int = 12, struts: bool = False, picture: Picture = Picture()) -> str:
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
        _render_whole(context, obj, rendering, engine, width, height, samples, struts, picture)
        for step in ("render", "background"):
            problem = png_problem(rendering, width, height)
            if problem:
                raise SettingsError(f"the {engine.lower()} engine's picture for {path} is damaged: {problem}")
            if step == "render" and not picture.transparent:
                lay_on_background(rendering, picture.background)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(rendering, 0o666 & ~umask)  # mkstemp makes it private; a picture is the user's file
        os.replace(rendering, path)
    finally:
        if os.path.exists(rendering):
            os.remove(rendering)
    return path


def _render_whole(context, obj, path: str, engine: str, width: int, height: int, samples: int, struts: bool,
                  picture: Picture) -> None:
    """Render the presentation scene (made here, removed after) to the PNG ``path``."""
    sim, _ = registry.load_simulation(obj, settings_from_props(obj.tpms))
    stack.update_stack(obj, len(sim.state.triangles))

    made = {"objects": [], "meshes": [], "materials": [], "node_groups": [], "cameras": [], "lights": [],
            "worlds": []}
    scene = bpy.data.scenes.new("TPMS Presentation")
    try:
        copy = obj.copy()  # shares the mesh; its own modifiers (and no claim to be the surface)
        copy.tpms.is_surface, copy.tpms.uid = False, ""
        copy.visible_shadow = picture.shadows  # (Cycles and EEVEE) the surface casts shadows, or none
        scene.collection.objects.link(copy)
        made["objects"].append(copy)
        mod = copy.modifiers[stack.MODIFIER_NAME]
        ids = {item.name: item.identifier for item in mod.node_group.interface.items_tree
               if getattr(item, "item_type", "SOCKET") == 'SOCKET' and item.in_out == 'INPUT'}
        if picture.colours == "SIDES" or stack.surface_material(obj) is None:  # else the copy shows the surface's own
            mat = _material(picture.side_colours)
            made["materials"].append(mat)
            set_modifier_input(mod, ids["Use Material"], True)
            set_modifier_input(mod, ids["Material"], mat)
        too_much = render_memory_message(scene)
        if too_much:  # Blender would fail, or crash, part way: refused before it starts, and before framing
            raise SettingsError(f"{too_much}: not rendered; a smaller lattice or the module renders safely")
        realize = _evaluate_as_rendered(copy, ids)
        if realize is not None:
            made["node_groups"].append(realize)

        framed = [copy]
        if struts:
            strut_obj, nt, smat = _struts(scene, obj, sim, 0.06 * _mean_edge(sim))
            made["objects"].append(strut_obj)
            made["meshes"].append(strut_obj.data)
            made["node_groups"].append(nt)
            made["materials"].append(smat)
            framed.append(strut_obj)

        lo, hi = rendered_box(scene, framed)
        camera, distance = _place_camera(context, scene, picture, lo, hi, width, height, made)
        centre = Vector(((lo + hi) / 2).tolist())
        radius = float(np.linalg.norm(hi - lo)) / 2
        view = Vector(camera.matrix_world.col[2][:3]).normalized()  # towards the camera
        up = Vector(_light_up(view))
        side = view.cross(up).normalized()
        for name, energy, direction, size in (("key", 5.0, (-side * 0.8 + up * 1.2 + view * 0.6), 1.0),
                                              ("fill", 1.5, (side * 1.0 + up * 0.2 + view * 0.8), 1.5),
                                              ("rim", 3.0, (-view * 1.0 + up * 0.8), 0.8)):
            light = _light(scene, f"TPMS Presentation {name}", 'AREA', energy * (distance ** 2),
                           centre + direction.normalized() * distance * 1.5, centre, size=radius * size * 2)
            light.data.use_shadow = picture.shadows
            made["objects"].append(light)
            made["lights"].append(light.data)
        scene.world = _world()
        made["worlds"].append(scene.world)

        r = scene.render
        r.resolution_x, r.resolution_y, r.resolution_percentage = width, height, 100
        r.image_settings.file_format = 'PNG'
        r.image_settings.color_mode = 'RGBA'
        r.filepath = path
        r.film_transparent = True  # the background is laid under it after (Cycles' denoiser would shift its colour)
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
            shading.show_shadows = picture.shadows
            scene.display.render_aa = '8'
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


def _world() -> bpy.types.World:
    """The studio's light on the surface (the camera sees no world: the film is transparent, and the
    background is laid under the picture afterwards)."""
    world = bpy.data.worlds.new("TPMS Presentation world")
    world.color = LIGHTING
    world.use_nodes = True
    lighting = world.node_tree.nodes["Background"]
    lighting.inputs["Color"].default_value = (*LIGHTING, 1.0)
    lighting.inputs["Strength"].default_value = 0.45
    return world


def lay_on_background(path: str, background) -> None:
    """The transparent picture at ``path`` laid on the background colour (linear RGB), written back as
    an RGB PNG: the background's pixels are exactly that colour."""
    linear = np.asarray(background, np.float32)
    shown = np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)  # sRGB
    rendered = bpy.data.images.load(path)
    laid = None
    try:
        width, height = rendered.size
        px = np.empty(len(rendered.pixels), np.float32)
        rendered.pixels.foreach_get(px)  # a PNG's values as stored (sRGB), alpha straight
        px = px.reshape(-1, 4)
        px[:, :3] = px[:, :3] * px[:, 3:] + shown * (1 - px[:, 3:])
        px[:, 3] = 1.0
        laid = bpy.data.images.new("TPMS Presentation picture", width, height, alpha=False)
        laid.pixels.foreach_set(px.ravel())
        laid.filepath_raw, laid.file_format = path, 'PNG'
        laid.save()
    except RuntimeError as exc:
        raise SettingsError(f"cannot write {path}: {str(exc).strip().splitlines()[-1]}") from None
    finally:
        for img in (rendered, laid):
            if img is not None:
                bpy.data.images.remove(img)


def _mean_edge(sim) -> float:
    from ..core.model.mesh import edge_lengths

    return float(edge_lengths(sim.state.positions, sim.state.springs).mean()) if len(sim.state.springs) else 1.0


def _fill_picture(self, context) -> None:
    """A picture preset fills the options it names (which stay editable)."""
    picture = PICTURES[self.picture]
    self.view, self.background, self.transparent = picture.view, picture.background, picture.transparent
    self.colours, self.shadows = picture.colours, picture.shadows
    self.side_a, self.side_b = picture.side_colours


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
    picture: EnumProperty(name="Picture", items=PICTURE_PRESETS, default="STUDIO", update=_fill_picture,
                          description="A picture preset: fills the view, background, colours and shadows")
    view: EnumProperty(name="View", items=VIEWS, default=Picture.view, description="Where the camera looks from")
    background: FloatVectorProperty(name="Background", subtype='COLOR', size=3, min=0.0, max=1.0,
                                    default=Picture.background, description="The colour behind the surface")
    transparent: BoolProperty(name="Transparent", default=Picture.transparent,
                              description="No background: an RGBA PNG, transparent where no surface is")
    colours: EnumProperty(name="Colours", items=COLOURS, default=Picture.colours,
                          description="How the surface is coloured")
    side_a: FloatVectorProperty(name="Side A", subtype='COLOR', size=3, min=0.0, max=1.0,
                                default=Picture.side_colours[0], description="The first labyrinth's side")
    side_b: FloatVectorProperty(name="Side B", subtype='COLOR', size=3, min=0.0, max=1.0,
                                default=Picture.side_colours[1], description="The second labyrinth's side")
    shadows: BoolProperty(name="Shadows", default=Picture.shadows, description="The surface casts shadows")

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.prop(self, "picture")
        layout.prop(self, "view")
        row = layout.row()
        row.active = not self.transparent
        row.prop(self, "background")
        layout.prop(self, "transparent")
        layout.prop(self, "colours")
        for name in ("side_a", "side_b"):
            row = layout.row()
            row.active = self.colours == "SIDES" or stack.surface_material(active_surface(context)) is None
            row.prop(self, name)
        layout.prop(self, "shadows")
        for name in ("engine", "resolution", "samples", "struts"):
            layout.prop(self, name)

    def invoke(self, context, event):
        if context.window is None:
            return self.execute(context)
        self.filepath = unsaved_file_browser_path(self.filepath)
        context.window_manager.fileselect_add(self)  # pick the file first
        return {'RUNNING_MODAL'}

    def execute(self, context):
        obj = active_surface(context)
        try:
            picture = Picture(self.view, tuple(self.background), self.transparent, self.colours,
                              (tuple(self.side_a), tuple(self.side_b)), self.shadows)
            path = render_presentation(context, obj, self.filepath, self.engine, tuple(self.resolution),
                                       self.samples, self.struts, picture)
        except SettingsError as exc:
            return self.refuse(exc, obj)
        self.report({'INFO'}, f"rendered {path}")
        return {'FINISHED'}


classes = (TPMS_OT_render_presentation,)
