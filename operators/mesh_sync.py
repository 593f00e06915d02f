"""The surface's mesh as the float32 view of the state: written and read through the attribute API.

Vertices are particles, edges springs, faces triangles.  Point attributes ``tpms_kind``,
``tpms_constraint`` and ``tpms_seam`` (on a mirror or half-turn line: a seam of the module), edge
attribute ``tpms_rest_length``.  Positions go through the attribute API as float32 buffers;
topology is rebuilt only when it changed.  Also the writing of whole structures (bakes, the welded
helper) from their arrays, edges and corner edges included.
"""

from __future__ import annotations

import numpy as np

from ..core.product.shell import SIDE_RIM
from ..core.product.structure import StructureMesh
from ..core.product.symmetry import seam_normals, seam_vertex_mask
from .compat import FREE_NORMALS


def topology_matches(mesh, state) -> bool:
    """Whether the mesh has the state's counts and triangles."""
    if len(mesh.vertices) != state.particle_count or len(mesh.polygons) != len(state.triangles) \
            or len(mesh.edges) != state.spring_count or len(mesh.loops) != 3 * len(state.triangles):
        return False
    if len(state.triangles) == 0:
        return True
    corner = np.empty(len(mesh.loops), np.int32)
    mesh.attributes[".corner_vert"].data.foreach_get("value", corner)
    return bool(np.array_equal(corner, state.triangles.ravel()))


def read_positions(mesh) -> np.ndarray:
    out = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.attributes["position"].data.foreach_get("vector", out)
    return out.reshape(-1, 3)


def _attr(mesh, name, type_, domain):
    a = mesh.attributes.get(name)
    if a is None or a.data_type != type_ or a.domain != domain:
        if a is not None:
            mesh.attributes.remove(a)
        a = mesh.attributes.new(name, type_, domain)
    return a


def write_mesh(mesh, cell, state, force_topology: bool = False, normals: bool = True) -> bool:
    """The state into the mesh, with seam normals (``normals``) or none; True when the topology was rebuilt."""
    pos32 = np.ascontiguousarray(state.positions, np.float32)
    rebuild = force_topology or not topology_matches(mesh, state)
    if rebuild:
        mesh.clear_geometry()
        n, t = state.particle_count, len(state.triangles)
        mesh.vertices.add(n)
        mesh.edges.add(state.spring_count)
        mesh.loops.add(3 * t)
        mesh.polygons.add(t)
        mesh.attributes["position"].data.foreach_set("vector", pos32.ravel())
        mesh.attributes[".edge_verts"].data.foreach_set("value", np.ascontiguousarray(state.springs, np.int32).ravel())
        if t:
            mesh.attributes[".corner_vert"].data.foreach_set("value",
                                                             np.ascontiguousarray(state.triangles, np.int32).ravel())
            mesh.polygons.foreach_set("loop_start", np.arange(0, 3 * t, 3, dtype=np.int32))
        mesh.update(calc_edges=True)
        _attr(mesh, "tpms_kind", 'INT', 'POINT').data.foreach_set("value", state.kind.astype(np.int32))
        _attr(mesh, "tpms_constraint", 'INT', 'POINT').data.foreach_set("value", state.constraint.astype(np.int32))
        _attr(mesh, "tpms_seam", 'BOOLEAN', 'POINT').data.foreach_set("value", seam_vertex_mask(cell, state))
        sharp = mesh.attributes.get("sharp_face")
        if sharp is not None:
            mesh.attributes.remove(sharp)
        if len(mesh.edges) == state.spring_count:
            _attr(mesh, "tpms_rest_length", 'FLOAT', 'EDGE').data.foreach_set(
                "value", state.rest_lengths.astype(np.float32))
    else:
        mesh.attributes["position"].data.foreach_set("vector", pos32.ravel())
        if "tpms_rest_length" in mesh.attributes:
            mesh.attributes["tpms_rest_length"].data.foreach_set("value", state.rest_lengths.astype(np.float32))
        mesh.update()
    if normals and len(state.triangles):
        set_normals(mesh, seam_normals(cell, state, pos32))
    elif not normals:
        clear_normals(mesh)
    return rebuild


def read_net(mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(positions float64, kinds, constraint ids, triangles) of a mesh, its polygons fanned into triangles."""
    n = len(mesh.vertices)
    kind = np.zeros(n, np.int32)
    cid = np.full(n, -1, np.int32)
    for name, values in (("tpms_kind", kind), ("tpms_constraint", cid)):
        if name in mesh.attributes:
            mesh.attributes[name].data.foreach_get("value", values)
    tris = []
    for poly in mesh.polygons:
        v = list(poly.vertices)
        tris += [[v[0], v[i], v[i + 1]] for i in range(1, len(v) - 1)]
    return read_positions(mesh).astype(np.float64), kind, cid, np.array(tris, np.int32).reshape(-1, 3)


def clear_normals(mesh) -> None:
    a = mesh.attributes.get("custom_normal")
    if a is not None:
        mesh.attributes.remove(a)


def set_normals(mesh, normals: np.ndarray) -> None:
    """Per-vertex custom normals: a point attribute where Blender has free normals, else the old API."""
    normals = np.ascontiguousarray(normals, np.float32)
    if FREE_NORMALS:
        a = mesh.attributes.get("custom_normal")
        if a is None or a.domain != 'POINT' or a.data_type != 'FLOAT_VECTOR':
            if a is not None:
                mesh.attributes.remove(a)
            a = mesh.attributes.new("custom_normal", 'FLOAT_VECTOR', 'POINT')
        a.data.foreach_set("vector", normals.ravel())
    else:
        mesh.normals_split_custom_set_from_vertices(normals)


def write_structure(mesh, vertices: np.ndarray, edges: np.ndarray, faces: np.ndarray | None = None,
                    corner_edges: np.ndarray | None = None):
    """Arrays into an empty mesh through the attribute API (float32/int32 buffers, no edge search)."""
    mesh.vertices.add(len(vertices))
    mesh.attributes["position"].data.foreach_set("vector", np.ascontiguousarray(vertices, np.float32).ravel())
    mesh.edges.add(len(edges))
    mesh.attributes[".edge_verts"].data.foreach_set("value", np.ascontiguousarray(edges, np.int32).ravel())
    if faces is not None and len(faces):
        mesh.loops.add(faces.size)
        mesh.polygons.add(len(faces))
        mesh.attributes[".corner_vert"].data.foreach_set("value", np.ascontiguousarray(faces, np.int32).ravel())
        mesh.attributes[".corner_edge"].data.foreach_set("value", np.ascontiguousarray(corner_edges, np.int32).ravel())
        mesh.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3, dtype=np.int32))
    mesh.update()
    return mesh


def plain_mesh_attributes(mesh, structure: StructureMesh) -> None:
    """A solid's face attributes: ``tpms_side`` (which labyrinth a face looks into, 2 on rims) and flat rims."""
    for name in ("tpms_side", "sharp_face"):
        if name in mesh.attributes:
            mesh.attributes.remove(mesh.attributes[name])
    if structure.side is not None:
        mesh.attributes.new("tpms_side", 'FLOAT', 'FACE').data.foreach_set("value", structure.side.astype(np.float32))
        mesh.attributes.new("sharp_face", 'BOOLEAN', 'FACE').data.foreach_set("value", structure.side == SIDE_RIM)
