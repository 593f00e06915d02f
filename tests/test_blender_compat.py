"""operators/compat.py: each difference between Blender versions, checked against the running Blender.

A flag that is wrong for the Blender in hand fails here: the suite runs on 4.2.0, 5.0.1 and the newest
bpy (``./tpms test --all-blenders``).
"""

import re
from pathlib import Path

import numpy as np

import bpy  # noqa: I001
from blender_helpers import ROOT, ext, extension, scene  # noqa: F401


def tilted_quad():
    """Two triangles with per-vertex custom normals tilted off their face normal (0, 0, 1)."""
    mesh = bpy.data.meshes.new("compat")
    mesh.from_pydata([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], [], [(0, 1, 2), (0, 2, 3)])
    normals = np.array([(0.3, 0, 1), (0, 0.3, 1), (-0.3, 0, 1), (0, -0.3, 1)], np.float32)
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    return mesh, normals


def corner_normals(mesh) -> np.ndarray:
    out = np.empty(3 * len(mesh.loops), np.float32)
    mesh.corner_normals.foreach_get("vector", out)
    return out.reshape(-1, 3)


def corner_verts(mesh) -> np.ndarray:
    return np.array([loop.vertex_index for loop in mesh.loops])


def test_free_normals_is_whether_a_custom_normal_attribute_is_what_blender_shades_with(scene):
    compat = ext("operators.compat")
    mesh, normals = tilted_quad()
    a = mesh.attributes.new("custom_normal", 'FLOAT_VECTOR', 'POINT')
    a.data.foreach_set("vector", normals.ravel())
    mesh.update()
    shaded_by_attribute = np.allclose(corner_normals(mesh), normals[corner_verts(mesh)], atol=1e-4)
    assert shaded_by_attribute == compat.FREE_NORMALS
    # the extension's writer takes the API this Blender has: the same shading either way
    mesh, normals = tilted_quad()
    ext("operators.mesh_sync").set_normals(mesh, normals)
    mesh.update()
    assert np.allclose(corner_normals(mesh), normals[corner_verts(mesh)], atol=1e-3)


def test_flip_faces_negates_custom_normals_exactly_where_they_are_not_free(scene):
    compat = ext("operators.compat")
    mesh, normals = tilted_quad()
    ext("operators.mesh_sync").set_normals(mesh, normals)
    obj = bpy.data.objects.new("compat", mesh)
    bpy.context.scene.collection.objects.link(obj)
    tree = bpy.data.node_groups.new("compat flip", 'GeometryNodeTree')
    tree.interface.new_socket("Geometry", in_out='INPUT', socket_type='NodeSocketGeometry')
    tree.interface.new_socket("Geometry", in_out='OUTPUT', socket_type='NodeSocketGeometry')
    gi, go = tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")
    flip = tree.nodes.new("GeometryNodeFlipFaces")
    tree.links.new(gi.outputs[0], flip.inputs["Mesh"])
    tree.links.new(flip.outputs[0], go.inputs[0])
    obj.modifiers.new("flip", 'NODES').node_group = tree
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    flipped = ev.to_mesh()
    shaded = corner_normals(flipped)[:, 2]  # every custom normal has z > 0.9
    ev.to_mesh_clear()
    # 4.5+: kept as they are (the stack negates them itself); 4.2-4.4: turned with the faces
    assert (shaded > 0.9).all() if compat.FREE_NORMALS else (shaded < -0.9).all()


def test_realize_instances_keeps_custom_normals_exactly_where_the_flag_says(scene):
    compat = ext("operators.compat")
    mesh, normals = tilted_quad()
    ext("operators.mesh_sync").set_normals(mesh, normals)
    obj = bpy.data.objects.new("compat", mesh)
    bpy.context.scene.collection.objects.link(obj)
    tree = bpy.data.node_groups.new("compat realize", 'GeometryNodeTree')
    tree.interface.new_socket("Geometry", in_out='INPUT', socket_type='NodeSocketGeometry')
    tree.interface.new_socket("Geometry", in_out='OUTPUT', socket_type='NodeSocketGeometry')
    gi, go = tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")
    instance = tree.nodes.new("GeometryNodeGeometryToInstance")
    realize = tree.nodes.new("GeometryNodeRealizeInstances")
    tree.links.new(gi.outputs[0], instance.inputs[0])
    tree.links.new(instance.outputs[0], realize.inputs[0])
    tree.links.new(realize.outputs[0], go.inputs[0])
    obj.modifiers.new("realize", 'NODES').node_group = tree
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    realized = ev.to_mesh()
    kept = np.allclose(corner_normals(realized), normals[corner_verts(realized)], atol=1e-3)
    flat = np.allclose(corner_normals(realized), (0, 0, 1), atol=1e-4)  # the faces' own normals
    ev.to_mesh_clear()
    assert (kept, flat) == ((True, False) if compat.REALIZE_KEEPS_CUSTOM_NORMALS else (False, True))


def test_modifier_inputs_are_read_and_written_through_the_api_this_blender_has(scene):
    compat = ext("operators.compat")
    obj = bpy.data.objects.new("compat", bpy.data.meshes.new("compat"))
    bpy.context.scene.collection.objects.link(obj)
    tree = bpy.data.node_groups.new("compat inputs", 'GeometryNodeTree')
    tree.interface.new_socket("Geometry", in_out='INPUT', socket_type='NodeSocketGeometry')
    tree.interface.new_socket("Geometry", in_out='OUTPUT', socket_type='NodeSocketGeometry')
    sockets = {t: tree.interface.new_socket(t, in_out='INPUT', socket_type=f"NodeSocket{t}").identifier
               for t in ("Float", "Int", "Bool", "Object")}
    mod = obj.modifiers.new("inputs", 'NODES')
    mod.node_group = tree
    values = {"Float": 2.5, "Int": 7, "Bool": True, "Object": obj}
    for t, value in values.items():
        compat.set_modifier_input(mod, sockets[t], value)
    for t, value in values.items():
        assert compat.modifier_input(mod, sockets[t]) == value
    # the other API is not there: the flag names the one that works
    try:
        mod.get(sockets["Float"])
        id_properties = True
    except TypeError:
        id_properties = False
    assert id_properties != compat.MODIFIER_INPUTS_AS_RNA


def test_eevee_engine_is_the_id_this_blender_renders_eevee_with(scene):
    engine = ext("operators.compat").eevee_engine()
    items = bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items.keys()
    assert engine in items and {engine, "BLENDER_EEVEE", "BLENDER_EEVEE_NEXT"} & set(items) == {engine}
    bpy.context.scene.render.engine = engine
    assert bpy.context.scene.render.engine == engine


def test_version_checks_live_only_in_the_compatibility_module():
    offenders = [f"{p.relative_to(ROOT)}" for p in [*ROOT.glob("*.py"), *(ROOT / "operators").glob("*.py"),
                                                   *(ROOT / "panels").glob("*.py"), *(ROOT / "tests").glob("*.py")]
                 if p.name != "compat.py" and p != Path(__file__) and re.search(r"app\.version\b", p.read_text())]
    assert offenders == []
