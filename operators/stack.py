"""The reflect-to-array modifier stack: one Geometry Nodes group for every cell, operations as data.

The patch (the surface object's own mesh) is instanced on the points of a small "operations" mesh
whose ``FLOAT4X4`` point attribute ``tpms_matrix`` holds the cell's symmetry operations (from
``core.symmetry.group_closure``, translations scaled by the cell size).  Set Instance Transform
places each copy: the module, as unrealized instances.  The lattice nests the module on three Mesh
Lines (X, Y, Z), still instances.  Realizing happens only for the welded display, for render (Is
Viewport) and for bake.

Orientation.  Core orients copy ``g`` as its transformed patch with the winding reversed where
``parity[g]`` (and, in a lattice, where a module's translation swaps the surface's sides:
``core.symmetry.module_flips``), so every seam joins faces wound the same way.  Blender does not
orient instances that way by itself:

- a mirrored copy (det -1) keeps its winding through Realize Instances, so its faces turn against
  its normals; drawn as an instance, the viewport's negative-scale handling keeps them agreeing;
- a half-turn about a line of the surface (D, det +1) turns the copy's side over: its normals and
  winding agree, but point the other way from its neighbours'.

So each operation point also carries ``tpms_turn`` (parity XOR det < 0: the copy shows the turned
patch, faces flipped and custom normals negated) and ``tpms_mirror`` (det < 0: after Realize, Flip
Faces).  The lattice places the module or the turned module per position through the "Flip X/Y/Z"
inputs (the module flips per unit step).  Measured in 4.2 and 5.0: Flip Faces negates the custom
normals in 4.2-4.4 (stored relative to the faces, to about a degree) and leaves them in 4.5+ (a free
``custom_normal`` attribute, negated here explicitly); Realize Instances and Transform keep the
winding of a negative-determinant copy in both; 4.2 drops custom normals in Realize Instances, so
there the realized copies shade with their own normals (within about a degree at the seams).

Thickness (operators/thickness.py): with it on, the copies are made of the "Shell" helper instead of
the patch (both offset sheets, outward custom normals, ``tpms_side`` per face); its turned variant only
swaps the sides, since a solid is not turned inside out.  The rims where the shown level ends come from
the "Rims" helper, already placed in the surface's space.

Render-true display: the viewport shows the level after the face-count fallback (Module, Lattice,
Weld, Rims), a render the level asked for (Render Module, Render Lattice, Render Weld, Render Rims),
through the Is Viewport switch.

Welding uses the seam map core knows (``core.symmetry.reflect``), never Merge by Distance: weld.py
keeps a helper mesh welded live (topology only when the patch's changes, positions each tick) and
the group shows it through a second Object Info when Weld is on.  The live, unwelded view
is smooth across seams too: the patch's normals are set so that they agree with every copy's
(core.symmetry.seam_normals).

Apply.  Blender applies a Geometry Nodes modifier only when its result holds a mesh, and the live
module and lattice are instances alone: so they are joined with an empty mesh (Object Info of the
empty "TPMS Empty Mesh" object; an empty mesh made by nodes is no mesh at all).  Applying then works
at every display, and converted.py makes what was shown into '<name> converted'.

Helpers not in use (the welded mesh with Weld off, the shell and rims without a thickness or where the
welded solid is shown, the operations of another cell or size) are unlinked from the modifier and
removed, so that a saved file holds only what the surface shows.

Materials.  The helpers' meshes (welded, shell, rims) carry no material, so each piece the group shows
(the patch or its shell before the copies are made, the welded helper, the rims) gets the surface's own
one by Set Material (its first slot, mesh data or object link: the "Material" input, kept equal to the
slots by update_stack and after every depsgraph update): every level, welded or thick, live or rendered,
shows it, and the joined result lists it alone (Set Material after a join would keep the join's empty slot
first, and Convert would give the surface that slot).  Without one the faces keep none.  The presentation
render sets its own on a copy.

Only node settings common to Blender 4.2-5.0 are used (no Mode of Merge by Distance or Transform
Geometry, which became sockets in 5.0, are needed; Realize Instances' extra 5.0 inputs are left at
their defaults).
"""

from __future__ import annotations

import bpy
import numpy as np

from ..core.model.cells import load_cell
from ..core.product.symmetry import copy_orientation, symmetry_group
from . import cache, registry, thickness, weld
from .compat import FREE_NORMALS, modifier_input, set_modifier_input
from .display import effective_display
from .props_settings import settings_from_props

GROUP_NAME = "TPMS Reflect"
GROUP_VERSION = 7  # a group of another version is rebuilt
MODIFIER_NAME = "TPMS Reflect"
EMPTY_MESH_NAME = "TPMS Empty Mesh"
SOLIDIFY_NAME = "TPMS Thickness"  # the Solidify modifier earlier versions added (removed: it skipped instances)
# The inputs that read a surface's own helper objects: each unlinked and removed when not in use.
HELPER_INPUTS = ("Welded", "Shell", "Rims", "Render Rims")
# Attributes of the operation points that instancing carries onto the copies; removed once used.
OPERATION_ATTRIBUTES = ("tpms_matrix", "tpms_turn", "tpms_mirror")

INPUTS = (
    ("Operations", "NodeSocketObject", None),
    ("Module", "NodeSocketBool", False),
    ("Lattice", "NodeSocketBool", False),
    ("Weld", "NodeSocketBool", False),
    ("Welded", "NodeSocketObject", None),
    ("Period", "NodeSocketFloat", 1.0),
    ("Count X", "NodeSocketInt", 1),
    ("Count Y", "NodeSocketInt", 1),
    ("Count Z", "NodeSocketInt", 1),
    ("Flip X", "NodeSocketBool", False),
    ("Flip Y", "NodeSocketBool", False),
    ("Flip Z", "NodeSocketBool", False),
    ("Render Module", "NodeSocketBool", False),
    ("Render Lattice", "NodeSocketBool", False),
    ("Render Weld", "NodeSocketBool", False),
    ("Thickness", "NodeSocketBool", False),
    ("Shell", "NodeSocketObject", None),
    ("Rims", "NodeSocketObject", None),
    ("Render Rims", "NodeSocketObject", None),
    ("Use Material", "NodeSocketBool", False),
    ("Material", "NodeSocketMaterial", None),
)


def _build_group() -> bpy.types.NodeTree:
    nt = bpy.data.node_groups.new(GROUP_NAME, 'GeometryNodeTree')
    nt["tpms_version"] = GROUP_VERSION
    nt["tpms_free_normals"] = FREE_NORMALS
    iface = nt.interface
    iface.new_socket("Geometry", in_out='INPUT', socket_type='NodeSocketGeometry')
    for name, socket_type, default in INPUTS:
        item = iface.new_socket(name, in_out='INPUT', socket_type=socket_type)
        if default is not None:
            item.default_value = default
        if socket_type == "NodeSocketInt":
            item.min_value = 1
    iface.new_socket("Geometry", in_out='OUTPUT', socket_type='NodeSocketGeometry')

    N, L = nt.nodes, nt.links
    gi = N.new("NodeGroupInput")
    go = N.new("NodeGroupOutput")
    patch = gi.outputs["Geometry"]

    def node(kind, **settings):
        n = N.new(kind)
        for key, value in settings.items():
            setattr(n, key, value)
        return n

    def named(name, data_type, output="Attribute"):
        n = node("GeometryNodeInputNamedAttribute", data_type=data_type)
        n.inputs["Name"].default_value = name
        return n.outputs[output]

    def switch(flag, false, true, input_type='GEOMETRY'):
        n = node("GeometryNodeSwitch", input_type=input_type)
        L.new(flag, n.inputs["Switch"])
        L.new(false, n.inputs["False"])
        L.new(true, n.inputs["True"])
        return n.outputs[0]

    def pick(points, choices, turned):
        """Instances on the points: the first choice where ``turned`` is off, the second where it is on.

        (Two Instance on Points and a Join rather than Pick Instance: the order of the links into a
        multi-input socket, which Pick Instance's index would depend on, differs in 4.2 and 5.0.)
        """
        join = node("GeometryNodeJoinGeometry")
        inverted = node("FunctionNodeBooleanMath", operation='NOT')
        L.new(turned, inverted.inputs[0])
        for choice, selection in zip(choices, (inverted.outputs[0], turned)):
            n = node("GeometryNodeInstanceOnPoints")
            L.new(points, n.inputs["Points"])
            L.new(selection, n.inputs["Selection"])
            L.new(choice, n.inputs["Instance"])
            L.new(n.outputs["Instances"], join.inputs["Geometry"])
        return join.outputs[0]

    # The turned patch: faces flipped, custom normals negated (4.5+: Flip Faces keeps them as they are).
    flipped = node("GeometryNodeFlipFaces")
    L.new(patch, flipped.inputs["Mesh"])
    turned = flipped.outputs[0]
    if FREE_NORMALS:
        negated = node("ShaderNodeVectorMath", operation='SCALE')
        L.new(named("custom_normal", 'FLOAT_VECTOR'), negated.inputs[0])
        negated.inputs["Scale"].default_value = -1.0
        normal = node("GeometryNodeInputNormal")  # no custom normals: the flipped mesh's own
        store = node("GeometryNodeStoreNamedAttribute", data_type='FLOAT_VECTOR', domain='POINT')
        store.inputs["Name"].default_value = "custom_normal"
        L.new(turned, store.inputs["Geometry"])
        L.new(switch(named("custom_normal", 'FLOAT_VECTOR', "Exists"), normal.outputs["Normal"],
                     negated.outputs["Vector"], 'VECTOR'), store.inputs["Value"])
        turned = store.outputs[0]

    def dressed(geometry):
        """The piece in the Material input's material, where Use Material is on."""
        n = node("GeometryNodeSetMaterial")
        L.new(geometry, n.inputs["Geometry"])
        L.new(gi.outputs["Material"], n.inputs["Material"])
        return switch(gi.outputs["Use Material"], geometry, n.outputs[0])

    # Thickness: the copies are made of the shell (both sheets, normals outwards on each); the
    # turned shell is the same geometry with its sides swapped (a solid is not turned inside out).
    shell = node("GeometryNodeObjectInfo")
    L.new(gi.outputs["Shell"], shell.inputs["Object"])
    swapped = node("ShaderNodeMath", operation='MULTIPLY')
    L.new(named("tpms_side", 'FLOAT'), swapped.inputs[0])
    swapped.inputs[1].default_value = -1.0
    shell_turned = node("GeometryNodeStoreNamedAttribute", data_type='FLOAT', domain='FACE')
    shell_turned.inputs["Name"].default_value = "tpms_side"
    L.new(shell.outputs["Geometry"], shell_turned.inputs["Geometry"])
    L.new(swapped.outputs[0], shell_turned.inputs["Value"])
    patch = dressed(switch(gi.outputs["Thickness"], patch, shell.outputs["Geometry"]))
    turned = dressed(switch(gi.outputs["Thickness"], turned, shell_turned.outputs[0]))

    info = node("GeometryNodeObjectInfo")
    L.new(gi.outputs["Operations"], info.inputs["Object"])
    turn = named("tpms_turn", 'BOOLEAN')

    def placed(choices):
        n = node("GeometryNodeSetInstanceTransform")
        L.new(pick(info.outputs["Geometry"], choices, turn), n.inputs["Instances"])
        L.new(named("tpms_matrix", 'FLOAT4X4'), n.inputs["Transform"])
        return n.outputs[0]

    module, module_turned = placed((patch, turned)), placed((turned, patch))

    lattice, lattice_turned = module, module_turned
    for axis, count, flip in zip("XYZ", ("Count X", "Count Y", "Count Z"), ("Flip X", "Flip Y", "Flip Z")):
        line = node("GeometryNodeMeshLine")
        L.new(gi.outputs[count], line.inputs["Count"])
        offset = node("ShaderNodeCombineXYZ")
        L.new(gi.outputs["Period"], offset.inputs[axis])
        L.new(offset.outputs[0], line.inputs["Offset"])
        odd = node("ShaderNodeMath", operation='MODULO')  # the turned one at odd steps when the axis flips
        L.new(node("GeometryNodeInputIndex").outputs[0], odd.inputs[0])
        odd.inputs[1].default_value = 2.0
        step_turns = node("FunctionNodeBooleanMath", operation='AND')
        L.new(odd.outputs[0], step_turns.inputs[0])
        L.new(gi.outputs[flip], step_turns.inputs[1])
        turns = step_turns.outputs[0]
        lattice, lattice_turned = (pick(line.outputs[0], (lattice, lattice_turned), turns),
                                   pick(line.outputs[0], (lattice_turned, lattice), turns))

    # Instances joined with an empty mesh: a result Blender's Apply takes (it refuses instances alone).
    empty = node("GeometryNodeObjectInfo")
    empty.inputs["Object"].default_value = empty_mesh_object()
    module, lattice = (join_geometry(N, L, copies, empty.outputs["Geometry"]) for copies in (module, lattice))

    welded = node("GeometryNodeObjectInfo")  # the helper mesh that weld.py keeps welded (original space)
    L.new(gi.outputs["Welded"], welded.inputs["Object"])
    welded_geometry = dressed(welded.outputs["Geometry"])

    def level(module_flag, lattice_flag, weld_flag, rims):
        """The shown level, and the rims where it ends (a helper in the surface's space)."""
        module_out = switch(gi.outputs[weld_flag], module, welded_geometry)
        lattice_out = switch(gi.outputs[weld_flag], lattice, welded_geometry)
        join = node("GeometryNodeJoinGeometry")
        rim = node("GeometryNodeObjectInfo")
        L.new(gi.outputs[rims], rim.inputs["Object"])
        nothing = node("GeometryNodeMeshLine")  # no rims without a thickness
        nothing.inputs["Count"].default_value = 0
        L.new(switch(gi.outputs["Thickness"], nothing.outputs[0], dressed(rim.outputs["Geometry"])),
              join.inputs["Geometry"])
        L.new(switch(gi.outputs[lattice_flag], switch(gi.outputs[module_flag], patch, module_out), lattice_out),
              join.inputs["Geometry"])
        return join.outputs[0]

    # The viewport shows its level (which may fall back); a render always the level asked for.
    shown = level("Module", "Lattice", "Weld", "Rims")
    shown_render = level("Render Module", "Render Lattice", "Render Weld", "Render Rims")

    # Render: realized, the mirrored copies' faces flipped back to agree with their normals.
    viewport = node("GeometryNodeIsViewport")
    render = node("GeometryNodeRealizeInstances")
    L.new(shown_render, render.inputs[0])
    unmirror = node("GeometryNodeFlipFaces")
    L.new(render.outputs[0], unmirror.inputs["Mesh"])
    L.new(named("tpms_mirror", 'BOOLEAN'), unmirror.inputs["Selection"])
    realized = unmirror.outputs[0]
    for name in OPERATION_ATTRIBUTES:
        remove = node("GeometryNodeRemoveAttribute")
        L.new(realized, remove.inputs["Geometry"])
        remove.inputs["Name"].default_value = name
        realized = remove.outputs[0]
    L.new(switch(viewport.outputs[0], realized, shown), go.inputs[0])
    for i, n in enumerate(N):
        n.location = (200 * (i % 8), -150 * (i // 8))
    return nt


def join_geometry(N, L, *geometries):
    join = N.new("GeometryNodeJoinGeometry")
    for geometry in geometries:
        L.new(geometry, join.inputs["Geometry"])
    return join.outputs[0]


def empty_mesh_object() -> bpy.types.Object:
    """A mesh object without vertices (never in a scene): Object Info of it is an empty mesh."""
    obj = bpy.data.objects.get(EMPTY_MESH_NAME)
    if obj is None or obj.type != 'MESH' or len(obj.data.vertices):
        obj = bpy.data.objects.new(EMPTY_MESH_NAME, bpy.data.meshes.new(EMPTY_MESH_NAME))
        obj.hide_render = True
    return obj


def ensure_group() -> bpy.types.NodeTree:
    nt = bpy.data.node_groups.get(GROUP_NAME)
    if nt is not None and nt.get("tpms_version") == GROUP_VERSION \
            and bool(nt.get("tpms_free_normals")) == FREE_NORMALS:
        return nt
    if nt is not None:
        nt.name = GROUP_NAME + " (old)"
    return _build_group()


def operations_object(cell_name: str, size: float) -> bpy.types.Object:
    """The mesh of points carrying the cell's operations (matrices in scene units), shared per cell and size."""
    name = f"TPMS Operations {cell_name} {size:.9g}"
    obj = bpy.data.objects.get(name)
    if obj is not None and obj.type == 'MESH' and all(a in obj.data.attributes for a in OPERATION_ATTRIBUTES):
        return obj
    cell = load_cell(cell_name)
    group = symmetry_group(cell)
    turn, mirror, _ = copy_orientation(cell)
    mats = group.matrices.copy()
    mats[:, :3, 3] *= size
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(mats))
    mesh.attributes["position"].data.foreach_set("vector", np.ascontiguousarray(mats[:, :3, 3], np.float32).ravel())
    # Blender stores 4x4 matrices column by column
    mesh.attributes.new("tpms_matrix", 'FLOAT4X4', 'POINT').data.foreach_set(
        "value", np.ascontiguousarray(mats.transpose(0, 2, 1), np.float32).ravel())
    mesh.attributes.new("tpms_turn", 'BOOLEAN', 'POINT').data.foreach_set("value", turn)
    mesh.attributes.new("tpms_mirror", 'BOOLEAN', 'POINT').data.foreach_set("value", mirror)
    if obj is None:
        obj = bpy.data.objects.new(name, mesh)
    else:
        obj.data = mesh
    obj.hide_render = True
    return obj


def _identifiers(nt):
    return {item.name: item.identifier for item in nt.interface.items_tree
            if getattr(item, "item_type", "SOCKET") == 'SOCKET' and item.in_out == 'INPUT'}


def ensure_stack(obj) -> bpy.types.Modifier:
    mod = obj.modifiers.get(MODIFIER_NAME)
    if mod is None or mod.type != 'NODES':
        mod = obj.modifiers.new(MODIFIER_NAME, 'NODES')
        obj.modifiers.move(len(obj.modifiers) - 1, 0)  # first: the designer's modifiers act on what it shows
    nt = ensure_group()
    if mod.node_group is not nt:
        mod.node_group = nt
    old = obj.modifiers.get(SOLIDIFY_NAME)
    if old is not None and old.type == 'SOLIDIFY':
        obj.modifiers.remove(old)
    return mod


def _simulation(obj):
    """The surface's simulation for its helpers (None when its settings cannot be used)."""
    sim = registry.cached(obj)
    if sim is None:
        try:
            sim, _ = registry.load_simulation(obj, settings_from_props(obj.tpms))
        except Exception:  # settings that cannot be used: no helpers
            return None
    return sim


def _thickness(props) -> float:
    return float(props.thickness) if props.use_solidify and props.thickness > 0 else 0.0


def welded_objects(obj, shown: str) -> dict:
    """The welded helper for the shown level, brought up to date (None: its settings cannot be used, the
    helper is left as it is); nothing where no welded level is shown."""
    props = obj.tpms
    if not props.weld or shown == "PATCH" or not props.uid:
        return {}
    sim = _simulation(obj)
    if sim is None:
        return {"Welded": None}
    counts = (props.lattice_x, props.lattice_y, props.lattice_z) if shown == "LATTICE" else (1, 1, 1)
    return {"Welded": weld.update_welded(props.uid, sim, counts, _thickness(props))}


def thickness_objects(obj, shown: str, shown_render: str, welded_render: bool) -> dict:
    """The shell and rim helpers the shown levels use, for the node group's inputs: the welded solid has
    its own sheets and rims, so a level shown welded needs neither."""
    props = obj.tpms
    t = _thickness(props)
    sim = _simulation(obj) if t > 0 and props.uid else None
    if sim is None:
        return {"Thickness": False}
    counts = (props.lattice_x, props.lattice_y, props.lattice_z)
    welded_view = props.weld and shown != "PATCH"
    helpers = {"Thickness": True}
    if not (welded_view and welded_render):
        helpers["Shell"] = thickness.update_shell(props.uid, sim, t)
    if not welded_view:
        helpers["Rims"] = thickness.update_rims(props.uid, "Rims", sim, t, shown, counts)
    if not welded_render:
        helpers["Render Rims"] = thickness.update_rims(props.uid, "Render Rims", sim, t, shown_render, counts)
    return helpers


def surface_material(obj):
    """The material the designer gave the surface: its first slot's (mesh data or object link), or None."""
    return obj.material_slots[0].material if len(obj.material_slots) else None


def show_material(obj, mod, ids) -> bool:
    """The stack's material inputs set to the surface's own material (none: its faces keep no material);
    whether they changed."""
    material = surface_material(obj)
    changed = False
    for name, value in (("Use Material", material is not None), ("Material", material)):
        if modifier_input(mod, ids[name]) != value:
            set_modifier_input(mod, ids[name], value)
            changed = True
    return changed


def sync_materials() -> None:
    """Every surface's stack set to show the material its slots now hold (run after each depsgraph update:
    assigning a material does not touch the surface's settings)."""
    for obj in bpy.data.objects:
        mod = obj.modifiers.get(MODIFIER_NAME) if obj.type == 'MESH' and obj.tpms.is_surface else None
        if mod is None or mod.type != 'NODES' or mod.node_group is None or obj.library is not None \
                or not obj.is_editable:
            continue
        ids = _identifiers(mod.node_group)
        if "Material" in ids and show_material(obj, mod, ids):
            obj.update_tag()


def _release(helper) -> None:
    """A helper object no modifier reads any more, and its mesh: removed, so that no file keeps them."""
    if helper.users:
        return  # another surface still shows it (a duplicate)
    mesh = helper.data
    bpy.data.objects.remove(helper)
    if mesh is not None and not mesh.users:
        bpy.data.meshes.remove(mesh)


def update_stack(obj, triangles: int | None = None) -> str:
    """Set the stack's inputs from the object's properties; returns the display level shown."""
    props = obj.tpms
    mod = ensure_stack(obj)
    ids = _identifiers(mod.node_group)
    if triangles is None:
        triangles = len(obj.data.polygons)
    shown = effective_display(props, triangles)
    shown_render = props.display  # a render never falls back
    welded_render = bool(props.weld) and shown_render == shown and shown != "PATCH"
    size = float(props.size)
    cell = load_cell(props.cell)
    values = {
        "Render Module": shown_render in ("MODULE", "LATTICE"),
        "Render Lattice": shown_render == "LATTICE",
        "Render Weld": welded_render,
        "Operations": operations_object(props.cell, size),
        "Module": shown in ("MODULE", "LATTICE"),
        "Lattice": shown == "LATTICE",
        "Weld": bool(props.weld),
        "Period": cell.lattice_period * size,
        "Count X": int(props.lattice_x),
        "Count Y": int(props.lattice_y),
        "Count Z": int(props.lattice_z),
    }
    values.update(zip(("Flip X", "Flip Y", "Flip Z"), copy_orientation(load_cell(props.cell))[2]))
    values.update(welded_objects(obj, shown))
    values.update(thickness_objects(obj, shown, shown_render, welded_render))
    if "Welded" not in values:
        cache.drop(props.uid, "welded")
    changed = False
    for name, value in values.items():
        key = ids[name]
        if value is None:
            continue
        current = modifier_input(mod, key)
        if isinstance(value, float):
            same = current is not None and abs(float(current) - value) <= 1e-12 * max(1.0, abs(value))
        else:
            same = current == value
        if not same:
            set_modifier_input(mod, key, value)
            changed = True
            if isinstance(current, bpy.types.Object):  # no longer read (the operations of another cell or size)
                _release(current)
    changed = show_material(obj, mod, ids) or changed
    for name in HELPER_INPUTS:  # helpers the shown levels do not use
        current = modifier_input(mod, ids[name])
        if name not in values and current is not None:
            set_modifier_input(mod, ids[name], None)
            changed = True
            _release(current)
    seams = not props.weld and shown != "PATCH"
    if seams != ("custom_normal" in obj.data.attributes):
        sim = registry.cached(obj)
        if sim is not None and registry.mesh_matches_written(obj, sim):
            registry.write(obj, sim)  # sets or clears the seam normals
    if props.display_effective != shown:
        props.display_effective = shown
    if changed:
        obj.update_tag()
    return shown
