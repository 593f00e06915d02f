"""The welded display: the module (or lattice) welded by the seam map core knows, kept live.

``core.symmetry.reflect`` gives the welded faces and, for every welded vertex, which copy of which
patch vertex it is (module, group element, patch vertex).  That map only changes with the patch's
topology (or its seam masks, the lattice counts, or thickness on/off); each tick only moves
vertices: ``R_g p_v + t_g + m * period``, one gather and one einsum, written through the attribute
API into a helper mesh that the node group shows through Object Info.  No Merge by Distance
anywhere.  With a thickness the helper is the closed solid (``core.structure.structure_mesh``):
each tick moves its sheets to ``x ± (t/2)·sign·R_g n_v`` with the patch's seam normals ``n``.
"""

from __future__ import annotations

import bpy
import numpy as np

from . import cache


def helper_object(uid: str, kind: str = "Welded") -> bpy.types.Object:
    """A helper mesh object of a surface (never in a scene; the node group reads it by Object Info)."""
    name = f"TPMS {kind} {uid[:8]}"
    obj = bpy.data.objects.get(name)
    if obj is None or obj.type != 'MESH':
        obj = bpy.data.objects.new(name, bpy.data.meshes.new(name))
        obj.hide_render = True
    return obj


def _same(entry, state, size, counts, thick) -> bool:
    return (entry is not None and entry["counts"] == counts and entry["thick"] == thick and entry["size"] == size
            and np.array_equal(entry["triangles"], state.triangles)
            and np.array_equal(entry["on_faces"], state.on_faces)
            and np.array_equal(entry["on_segments"], state.on_segments))


def update_welded(uid: str, sim, counts: tuple[int, int, int], thickness: float = 0.0) -> bpy.types.Object:
    """The helper object with the welded module/lattice (a solid with ``thickness`` > 0) of the current state."""
    from ..core.product.shell import copy_signs
    from ..core.product.structure import structure_mesh
    from ..core.product.symmetry import reflect, seam_normals, symmetry_group
    from .mesh_sync import plain_mesh_attributes, write_structure

    obj = helper_object(uid)
    mesh = obj.data
    state = sim.state
    thick = thickness > 0
    entry = cache.get(uid, "welded")
    group = symmetry_group(sim.cell)
    rebuild = not _same(entry, state, sim.size, counts, thick) or len(mesh.vertices) != entry["vertices"] \
        or len(mesh.polygons) != entry["faces"]
    if rebuild:
        welded = reflect(sim.cell, state, sim.size, counts)
        structure = structure_mesh(sim.cell, state, sim.size, counts, thickness, welded)
        modules = np.stack(np.unravel_index(np.arange(counts[0] * counts[1] * counts[2]), counts), axis=1)
        m, g, v = welded.source.T
        entry = {"counts": counts, "thick": thick, "size": sim.size, "triangles": state.triangles.copy(),
                 "on_faces": state.on_faces.copy(), "on_segments": state.on_segments.copy(),
                 "vertices": len(structure.vertices), "faces": len(structure.faces),
                 "offset": (modules[m] * sim.cell.lattice_period * sim.size + group.matrices[g, :3, 3] * sim.size),
                 "flat": g * len(state.positions) + v,
                 "sign": copy_signs(sim.cell, state, counts)[m * group.order + g]}
        cache.put(uid, "welded", entry)
        mesh.clear_geometry()
        write_structure(mesh, structure.vertices, structure.edges, structure.faces, structure.corner_edges)
        plain_mesh_attributes(mesh, structure)
        return obj
    rot = group.matrices[:, :3, :3]
    copies = np.einsum("gij,vj->gvi", rot, state.positions).reshape(-1, 3)
    vertices = copies[entry["flat"]] + entry["offset"]
    if thick:
        normals = np.einsum("gij,vj->gvi", rot, seam_normals(sim.cell, state)).reshape(-1, 3)[entry["flat"]]
        half = (0.5 * thickness * entry["sign"])[:, None] * normals
        vertices = np.concatenate([vertices + half, vertices - half])
    mesh.attributes["position"].data.foreach_set("vector", np.ascontiguousarray(vertices, np.float32).ravel())
    mesh.update()
    return obj
