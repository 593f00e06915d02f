"""The welded display: the module (or lattice) welded by the seam map core knows, kept live.

``core.symmetry.reflect`` gives the welded faces and, for every welded vertex, which copy of which
patch vertex it is (module, group element, patch vertex).  That map only changes with the patch's
topology (or its seam masks, or the lattice counts); each tick only moves vertices:
``R_g p_v + t_g + m * period``, one gather and one einsum, written through the attribute API into a
helper mesh that the node group shows through Object Info.  No Merge by Distance anywhere.
"""

from __future__ import annotations

import bpy
import numpy as np

from . import cache


def helper_object(uid: str) -> bpy.types.Object:
    name = f"TPMS Welded {uid[:8]}"
    obj = bpy.data.objects.get(name)
    if obj is None or obj.type != 'MESH':
        obj = bpy.data.objects.new(name, bpy.data.meshes.new(name))
        obj.hide_render = True
    return obj


def _same(entry, state, counts) -> bool:
    return (entry is not None and entry["counts"] == counts
            and np.array_equal(entry["triangles"], state.triangles)
            and np.array_equal(entry["on_faces"], state.on_faces)
            and np.array_equal(entry["on_segments"], state.on_segments))


def update_welded(uid: str, sim, counts: tuple[int, int, int]) -> bpy.types.Object:
    """The helper object with the welded module/lattice of the simulation's current state."""
    from ..core.symmetry import reflect, symmetry_group

    obj = helper_object(uid)
    mesh = obj.data
    state = sim.state
    entry = cache.get(uid, "welded")
    group = symmetry_group(sim.cell)
    rebuild = not _same(entry, state, counts) or len(mesh.vertices) != len(entry["source"]) \
        or len(mesh.polygons) != len(entry["faces"])
    if rebuild:
        welded = reflect(sim.cell, state, sim.size, counts)
        modules = np.stack(np.unravel_index(np.arange(counts[0] * counts[1] * counts[2]), counts), axis=1)
        entry = {"counts": counts, "triangles": state.triangles.copy(), "on_faces": state.on_faces.copy(),
                 "on_segments": state.on_segments.copy(), "faces": welded.faces.astype(np.int32),
                 "source": welded.source,
                 "offset": (modules[welded.source[:, 0]] * sim.cell.lattice_period * sim.size
                            + group.matrices[welded.source[:, 1], :3, 3] * sim.size),
                 "flat": welded.source[:, 1] * len(state.positions) + welded.source[:, 2]}
        cache.put(uid, "welded", entry)
        faces = entry["faces"]
        mesh.clear_geometry()
        mesh.vertices.add(len(welded.vertices))
        mesh.loops.add(faces.size)
        mesh.polygons.add(len(faces))
        mesh.attributes["position"].data.foreach_set("vector", np.ascontiguousarray(welded.vertices, np.float32).ravel())
        mesh.attributes[".corner_vert"].data.foreach_set("value", faces.ravel())
        mesh.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3, dtype=np.int32))
        mesh.update(calc_edges=True)
        return obj
    rot = group.matrices[:, :3, :3]
    copies = np.einsum("gij,vj->gvi", rot, state.positions).reshape(-1, 3)
    vertices = copies[entry["flat"]] + entry["offset"]
    mesh.attributes["position"].data.foreach_set("vector", np.ascontiguousarray(vertices, np.float32).ravel())
    mesh.update()
    return obj

