"""reflect's welded mesh, one pass over the copies, against a graph of every copy's every vertex; and
the welded mesh's topology from the patch and the seam map against mesh_topology's full count."""

from dataclasses import replace

import numpy as np
import pytest

from tpms_grower.core.product.metrics import mesh_topology
from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.product.simulation import Simulation
from tpms_grower.core.product.symmetry import (copy_classes, fixed_vertex_mask, reflect, symmetry_group,
                                       welded_topology)


@pytest.fixture(scope="module", params=["P", "D", "P-fast", "D-fast"])  # the fast ones: curvature-line grids
def grown(request):
    sim = Simulation(load_preset(request.param)[1])
    sim.run()
    return sim


def graph_weld(cell, state, size, counts, periodic):
    """The welded mesh the obvious way: one graph node per copy of every patch vertex, joined by the
    seam relations, numbered by each component's lowest node."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    group = symmetry_group(cell)
    V, G = state.particle_count, group.order
    classes = copy_classes(cell, state.on_faces, state.on_segments, counts, periodic)
    modules, shape = classes.modules, np.array(counts)
    M = len(modules)
    rows, cols = [], []
    for g, s, h, t in group.relations:
        verts = np.flatnonzero(fixed_vertex_mask(cell, state.on_faces, state.on_segments, s))
        target = modules + group.translations[t]
        if periodic:
            target %= shape
        inside = ((target >= 0) & (target < shape)).all(axis=1)
        m_to = np.ravel_multi_index(target[inside].T, counts)
        rows.append(((np.flatnonzero(inside)[:, None] * G + g) * V + verts).ravel())
        cols.append(((m_to[:, None] * G + h) * V + verts).ravel())
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    _, labels = connected_components(coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(M * G * V,) * 2),
                                     directed=False)
    _, first, compact = np.unique(labels, return_index=True, return_inverse=True)
    m_of, g_of, v_of = np.unravel_index(first, (M, G, V))
    vertices = (np.einsum("nij,nj->ni", group.matrices[g_of, :3, :3], state.positions[v_of])
                + group.matrices[g_of, :3, 3] * size + modules[m_of] * cell.lattice_period * size)
    copy = np.arange(M * G)
    reverse = (group.parity[copy % G] ^ classes.flip[copy // G]).astype(bool)
    tris = np.where(reverse[:, None, None], state.triangles[None, :, ::-1], state.triangles[None])
    return vertices, compact[copy[:, None, None] * V + tris].reshape(-1, 3), compact.reshape(M * G, V)


@pytest.mark.parametrize("counts,periodic", [((1, 1, 1), False), ((2, 1, 1), True)])
def test_reflect_is_the_graph_weld_bit_for_bit(grown, counts, periodic):
    mesh = reflect(grown.cell, grown.state, grown.size, counts, periodic=periodic)
    vertices, faces, index = graph_weld(grown.cell, grown.state, grown.size, counts, periodic)
    assert mesh.vertices.tobytes() == vertices.tobytes()  # the signs of zeros too: the OBJ writes them
    assert np.array_equal(mesh.faces, faces) and np.array_equal(mesh.index, index)
    assert np.array_equal(mesh.vertices, mesh.vertices[mesh.index[mesh.source[:, 0] * 48 + mesh.source[:, 1],
                                                                  mesh.source[:, 2]]])


KNOWN = {("P", (1, 1, 1), False): (-4, 6, True), ("P", (2, 2, 2), False): (-32, 24, True),
         ("D", (1, 1, 1), False): (1, 1, True), ("D", (2, 2, 2), False): (-10, 2, True),
         ("P", (2, 2, 2), True): (-32, 0, True), ("D", (2, 2, 2), True): (-16, 0, True),
         ("D", (2, 1, 1), True): (-4, 0, False)}  # an odd D lattice on the torus: its sides do not close up


@pytest.mark.parametrize("counts,periodic", [((1, 1, 1), False), ((2, 2, 2), False), ((2, 2, 2), True),
                                             ((2, 1, 1), True)])
def test_welded_topology_is_the_full_count(grown, counts, periodic):
    mesh = reflect(grown.cell, grown.state, grown.size, counts, periodic=periodic)
    full = mesh_topology(len(mesh.vertices), mesh.faces)
    derived = welded_topology(grown.cell, grown.state, counts, periodic)
    assert (derived.euler_characteristic, derived.boundary_loops, derived.manifold) == \
        (full.euler_characteristic, len(full.boundary_loops), full.manifold)
    assert (derived.vertices, derived.faces) == (len(mesh.vertices), len(mesh.faces))
    known = KNOWN.get((grown.cell.name, counts, periodic))
    if known is not None:
        assert (derived.euler_characteristic, derived.boundary_loops, derived.manifold) == known


def damaged(state, how):
    """The patch with a hole away from the seams (each copy gets one), or a seam triangle turned over."""
    seam = ((state.on_faces != 0) | (state.on_segments != 0))[state.triangles].sum(axis=1)
    triangles = state.triangles.copy()
    if how == "hole":
        edges = np.sort(triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        _, inverse, uses = np.unique(edges, axis=0, return_inverse=True, return_counts=True)
        inner = (uses[inverse.reshape(-1)].reshape(-1, 3) == 2).all(axis=1)  # a hole inside the patch
        triangles = np.delete(triangles, int(np.flatnonzero(inner & (seam == 0))[0]), axis=0)
    else:
        t = int(np.flatnonzero(seam >= 2)[0])
        triangles[t] = triangles[t, ::-1]
    return replace(state, triangles=triangles)


@pytest.mark.parametrize("how", ["hole", "turned"])
def test_welded_topology_follows_a_damaged_patch(grown, how):
    state = damaged(grown.state, how)
    mesh = reflect(grown.cell, state, grown.size)
    full = mesh_topology(len(mesh.vertices), mesh.faces)
    derived = welded_topology(grown.cell, state)
    assert (derived.euler_characteristic, derived.boundary_loops, derived.manifold) == \
        (full.euler_characteristic, len(full.boundary_loops), full.manifold)
    chi, loops, _ = KNOWN[(grown.cell.name, (1, 1, 1), False)]
    if how == "hole":
        assert (derived.euler_characteristic, derived.boundary_loops, derived.manifold) == (chi - 48, loops + 48, True)
    else:
        assert not derived.manifold
