"""Thickness on the live stack: the patch's shell and the rims where the shown structure ends.

Helper meshes per surface, kept up to date with the patch each time the stack is (read by the
node group through Object Info, never in a scene; those the shown levels do not use are removed):

- "Shell": the patch's two offset sheets (``core.shell.shell_patch``) in the patch's own space,
  with custom normals ``+n`` and ``-n`` (outwards on both) and the face attribute ``tpms_side``; the
  node group makes the copies from it, so every copy and every module is thick;
- "Rims" / "Render Rims": the rim quads (``core.shell.patch_rims``) of every copy whose neighbour
  across a seam is not shown (``core.shell.open_copies``), placed by the copy's operation and module
  offset in the surface's space, flat (custom normals the rim's plane normal).  One for the level the
  viewport shows, one for the level a render shows (they differ when the viewport falls back); none for
  a level shown welded (the welded solid has its own rims).
"""

from __future__ import annotations

import numpy as np

from ..core.model.mesh import triangle_cross
from ..core.product.shell import SIDE_RIM, open_copies, patch_rims, shell_patch, thickness_bound
from . import cache, registry
from ..core.product.symmetry import seam_normals, symmetry_group
from .mesh_sync import set_normals
from .weld import helper_object


def _write(mesh, vertices, faces, normals, side=None) -> None:
    """Vertices, triangles, custom normals and the side into a helper mesh (topology rebuilt when it differs)."""
    faces = np.ascontiguousarray(faces, np.int32)
    same = len(mesh.vertices) == len(vertices) and len(mesh.polygons) == len(faces)
    if same and len(faces):
        corner = np.empty(faces.size, np.int32)
        mesh.attributes[".corner_vert"].data.foreach_get("value", corner)
        same = np.array_equal(corner, faces.ravel())
    if not same:
        mesh.clear_geometry()
        mesh.vertices.add(len(vertices))
        mesh.loops.add(faces.size)
        mesh.polygons.add(len(faces))
        if len(faces):
            mesh.attributes[".corner_vert"].data.foreach_set("value", faces.ravel())
            mesh.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3, dtype=np.int32))
    if len(vertices):  # a mesh without vertices has no position attribute
        mesh.attributes["position"].data.foreach_set("vector", np.ascontiguousarray(vertices, np.float32).ravel())
    mesh.update(calc_edges=not same)
    if side is not None:
        a = mesh.attributes.get("tpms_side") or mesh.attributes.new("tpms_side", 'FLOAT', 'FACE')
        a.data.foreach_set("value", np.asarray(side, np.float32))
    if len(faces):
        set_normals(mesh, normals)


def update_shell(uid: str, sim, thickness: float) -> object:
    """The "Shell" helper: the patch's two sheets at the current state."""
    obj = helper_object(uid, "Shell")
    solid = shell_patch(sim.cell, sim.state, thickness)
    normals = seam_normals(sim.cell, sim.state)
    _write(obj.data, solid.vertices, solid.faces, np.concatenate([normals, -normals]), solid.side)
    return obj


def update_rims(uid: str, kind: str, sim, thickness: float, level: str, counts) -> object:
    """A "Rims" helper: the rims of the shown ``level`` ('PATCH', 'MODULE', 'LATTICE'), in the surface's space."""
    obj = helper_object(uid, kind)
    verts, tris, gen = patch_rims(sim.cell, sim.state, thickness)
    group = symmetry_group(sim.cell)
    rows = open_copies(sim.cell, counts, level)
    grid = np.stack(np.unravel_index(np.arange(int(np.prod(counts))), tuple(counts)), axis=1)
    pieces, faces = [], []
    offset = 0
    for m, g, s in rows:
        keep = np.flatnonzero(gen == s)
        if not len(keep):
            continue
        t = tris[keep]
        used, local = np.unique(t, return_inverse=True)
        mat = group.matrices[g]
        placed = verts[used] @ mat[:3, :3].T + mat[:3, 3] * sim.size + grid[m] * sim.cell.lattice_period * sim.size
        local = local.reshape(-1, 3)
        if np.linalg.det(mat[:3, :3]) < 0:  # a mirrored copy: the same rim wound the other way
            local = local[:, ::-1]
        pieces.append(placed)
        faces.append(local + offset)
        offset += len(placed)
    vertices = np.concatenate(pieces) if pieces else np.empty((0, 3))
    faces = np.concatenate(faces) if faces else np.empty((0, 3), np.int64)
    normals = np.zeros_like(vertices)
    if len(faces):
        cross = triangle_cross(vertices, faces)
        np.add.at(normals, faces.ravel(), np.repeat(cross, 3, axis=0))
        normals /= np.maximum(np.linalg.norm(normals, axis=1), 1e-300)[:, None]
    _write(obj.data, vertices, faces, normals, np.full(len(faces), SIDE_RIM))
    return obj


def bound(obj) -> float | None:
    """The largest thickness whose sheets cannot fold for the surface's current patch (None before a
    growth is cached or stored); computed once per state."""
    sim = registry.shown_simulation(obj)
    if sim is None or not len(sim.state.triangles):
        return None
    key = (sim.iteration, sim.state.particle_count, len(sim.state.triangles), sim.size)
    entry = cache.get(obj.tpms.uid, "thickness_bound")
    if entry is None or entry[0] != key:
        entry = (key, thickness_bound(sim.cell, sim.state, sim.size))
        cache.put(obj.tpms.uid, "thickness_bound", entry)
    return entry[1]
