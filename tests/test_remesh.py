"""The soap remeshing's edits one by one (core/soap/split.py, collapse.py, flip.py, relax.py) on small
hand-made nets in P's cell: a split keeps the constraint its edge's ends share, a collapse never moves a
fixed particle nor takes a constrained one off its element, a flip never flips a boundary or line edge
and keeps the net a disk, relaxation keeps mirror particles in their mirror and line particles on their
line; and the topology cache trusts only read-only triangle arrays."""

import numpy as np
import pytest

from tpms_grower.core.model.cells import FACE, FIXED, FREE, SEGMENT, load_cell
from tpms_grower.core.model.constraints import CellConstraints
from tpms_grower.core.model.engine import UNIT
from tpms_grower.core.model.state import Patch, element_masks
from tpms_grower.core.product.metrics import mesh_topology
from tpms_grower.core.soap.collapse import collapse_short
from tpms_grower.core.soap.edge_topology import EdgeTopology, TopologyCache
from tpms_grower.core.soap.flip import flip_length, flip_valence
from tpms_grower.core.soap.relax import relax_tangential
from tpms_grower.core.soap.shape import ElementGeometry
from tpms_grower.core.soap.split import split_long

CELL = load_cell("P")  # 0 <= y <= x <= z <= a/2; the mirror FEV is z = a/2, the surface line bc runs from b to c
GEO = ElementGeometry(CELL, CellConstraints(CELL, UNIT))
MIRROR = CELL.face_names.index("FEV")
LINE = CELL.segment_names.index("bc")
B, C = np.array([0.25, 0.25, 0.25]), np.array([0.25, 0.0, 0.5])
TOLERANCE = 1e-12  # relative to the cell edge a = 1


def patch_of(points, triangles) -> Patch:
    """A patch of ``points`` [(position, kind, constraint)], its masks derived as the engine does."""
    X = np.array([p for p, _, _ in points], np.float64)
    kind = np.array([k for _, k, _ in points], np.int8)
    constraint = np.array([c for _, _, c in points], np.int32)
    on_faces, on_segments = element_masks(CELL, kind, constraint, X)
    X = GEO.project(X, kind, constraint)
    return Patch(X, np.array(triangles, np.int32), kind, constraint, GEO.combined_mask(on_faces, on_segments))


def mirror_net() -> Patch:
    """Three rows of three particles: the first on the mirror z = a/2, the others free; 8 triangles."""
    rows = [(0.5, FACE, MIRROR), (0.45, FREE, -1), (0.40, FREE, -1)]
    points = [((x, 0.1 + 0.05 * r, z), kind, c) for r, (z, kind, c) in enumerate(rows) for x in (0.30, 0.36, 0.42)]
    triangles = []
    for r in range(2):
        for k in range(2):
            p, q, s, t = 3 * r + k, 3 * r + k + 1, 3 * r + k + 4, 3 * r + k + 3
            triangles += [(p, q, s), (p, s, t)]
    return patch_of(points, triangles)


def line_net(first=(SEGMENT, LINE), stretch=0.03, shear=0.0) -> Patch:
    """Four particles on the surface line bc (the first of kind ``first``), each with a free neighbour
    ``stretch`` a to either side across x (the right ones moved on by ``shear`` of a line edge): a strip
    of 12 triangles whose middle edges run along the line."""
    on_line = [B + t * (C - B) for t in (0.2, 0.4, 0.6, 0.8)]
    points = [(tuple(p), *(first if i == 0 else (SEGMENT, LINE))) for i, p in enumerate(on_line)]
    points += [(tuple(p + (stretch, 0, 0) + shear * 0.2 * (C - B)), FREE, -1) for p in on_line]  # right: 4..7
    points += [(tuple(p - (stretch, 0, 0)), FREE, -1) for p in on_line]  # left: 8..11
    triangles = []
    for k in range(3):
        s0, s1, r0, r1, l0, l1 = k, k + 1, 4 + k, 5 + k, 8 + k, 9 + k
        triangles += [(s0, s1, r1), (s0, r1, r0), (s0, l0, l1), (s0, l1, s1)]
    return patch_of(points, triangles)


def edge_flags(patch, pairs):
    """The ``select`` of split_long and collapse_short that flags exactly the edges ``pairs``."""
    wanted = {tuple(sorted(p)) for p in pairs}

    def select(X, topology, mask, target):
        flags = np.array([tuple(e) in wanted for e in topology.E.tolist()])
        assert flags.sum() == len(wanted)  # every asked edge is an edge
        return flags
    return select


def distance_to_line(X):
    u = (C - B) / np.linalg.norm(C - B)
    rel = X - B
    return np.linalg.norm(rel - np.outer(rel @ u, u), axis=1)


def edges_of(patch):
    return {tuple(e) for e in EdgeTopology(patch.triangles, len(patch.positions)).E.tolist()}


def assert_disk(patch):
    topology = mesh_topology(len(patch.positions), patch.triangles)
    assert topology.manifold and topology.euler_characteristic == 1 and len(topology.boundary_loops) == 1


# --- split ----------------------------------------------------------------------------------------
def test_a_split_mirror_edge_puts_its_particle_on_the_mirror_and_an_interior_edge_a_free_one():
    patch = mirror_net()
    out, splits = split_long(patch, GEO, 0.0, select=edge_flags(patch, [(0, 1), (4, 5)]))
    assert splits == 2 and len(out.positions) == 11 and len(out.triangles) == 8 + 1 + 2  # a boundary edge has one triangle
    new = {tuple(sorted(e)): 9 + i for i, e in enumerate(sorted([(0, 1), (4, 5)]))}
    on_mirror, inside = new[(0, 1)], new[(4, 5)]
    assert (out.kind[on_mirror], out.constraint[on_mirror], out.mask[on_mirror]) == (FACE, MIRROR, 1 << MIRROR)
    assert abs(out.positions[on_mirror, 2] - 0.5) <= TOLERANCE
    assert (out.kind[inside], out.constraint[inside], out.mask[inside]) == (FREE, -1, 0)
    assert_disk(out)


def test_a_split_line_edge_puts_its_particle_on_the_line():
    patch = line_net()
    out, splits = split_long(patch, GEO, 0.0, select=edge_flags(patch, [(1, 2)]))
    new = len(patch.positions)
    assert splits == 1 and len(out.positions) == new + 1
    assert (out.kind[new], out.constraint[new]) == (SEGMENT, LINE)
    assert out.mask[new] == patch.mask[1] == patch.mask[2] != 0
    assert distance_to_line(out.positions[new:])[0] <= TOLERANCE
    # on the line between its edge's ends: a straight line is not lifted to a curvature
    assert np.linalg.norm(out.positions[new] - 0.5 * (patch.positions[1] + patch.positions[2])) <= TOLERANCE
    assert_disk(out)


# --- collapse -------------------------------------------------------------------------------------
def test_a_collapse_never_moves_a_fixed_or_a_line_particle_off_its_place():
    patch = line_net(first=(FIXED, -1))
    fixed, on_line = 0, (patch.kind == SEGMENT)
    # every edge is short: as many collapses as the rules allow
    out, collapses = collapse_short(patch, GEO, 1.0, 1.0, rounds=3)
    assert collapses > 0
    kept = np.flatnonzero(np.isclose(out.positions, patch.positions[fixed], rtol=0, atol=0).all(axis=1))
    assert len(kept) == 1 and out.kind[kept[0]] == FIXED  # the fixed particle is there, where it was
    survivors = out.kind == SEGMENT
    assert survivors.any() and distance_to_line(out.positions[survivors]).max() <= TOLERANCE
    assert (out.mask[survivors] == patch.mask[on_line][0]).all()
    assert_disk(out)


def test_a_collapse_into_a_line_or_fixed_particle_leaves_it_where_it_was():
    patch = line_net(first=(FIXED, -1))
    # a free particle into a line one, a free one and a line one into the fixed one
    for stays, goes in ((1, 5), (0, 4), (0, 1)):
        out, collapses = collapse_short(patch, GEO, 0.0, 1.0, rounds=1, select=edge_flags(patch, [(stays, goes)]))
        assert collapses == 1 and len(out.positions) == len(patch.positions) - 1
        keep = np.arange(len(patch.positions)) != goes  # the one went, the other did not move
        assert np.array_equal(out.positions, patch.positions[keep])
        assert np.array_equal(out.kind, patch.kind[keep])


def test_a_collapse_never_joins_a_mirror_particle_to_a_free_one_off_the_mirror():
    patch = mirror_net()
    # a mirror particle would leave the mirror; the free one merges into it instead, on the mirror
    out, collapses = collapse_short(patch, GEO, 0.0, 1.0, rounds=1, select=edge_flags(patch, [(1, 4)]))
    assert collapses == 1
    assert np.array_equal(out.positions[:3], patch.positions[:3]) and (out.kind[:3] == FACE).all()
    # an interior edge joining two constrained particles is never collapsed (it would cut the net)
    line = line_net()
    _, across = collapse_short(line, GEO, 0.0, 1.0, rounds=1, select=edge_flags(line, [(0, 5)]))
    assert across == 1  # a free end: allowed
    chord = patch_of([((0.30, 0.1, 0.5), FACE, MIRROR), ((0.42, 0.1, 0.5), FACE, MIRROR),
                      ((0.36, 0.06, 0.5), FACE, MIRROR), ((0.36, 0.15, 0.45), FREE, -1)],
                     [(0, 2, 1), (0, 1, 3)])  # edge 0-1 is interior, both ends on the mirror
    assert not EdgeTopology(chord.triangles, 4).boundary[0]  # the edge 0-1 (the first key) has two triangles
    _, collapses = collapse_short(chord, GEO, 0.0, 1.0, rounds=1, select=edge_flags(chord, [(0, 1)]))
    assert collapses == 0


# --- flip -----------------------------------------------------------------------------------------
def test_flips_never_flip_a_line_or_boundary_edge_and_keep_the_net_a_disk():
    # a narrow sheared strip: each line edge's other diagonal is closer to the mean edge length
    patch = line_net(stretch=0.02, shear=0.2)
    line_edges = {(0, 1), (1, 2), (2, 3)}
    topology = EdgeTopology(patch.triangles, len(patch.positions))
    boundary = {tuple(e) for e in topology.E[topology.boundary].tolist()}
    out, flips = flip_length(patch, rounds=6, margin=0.0, cos_min=-1.0)
    assert flips == 4  # the free diagonals flip
    after = edges_of(out)
    assert line_edges <= after and boundary <= after
    assert_disk(out)
    out, flips = flip_valence(patch, rounds=6, cos_min=-1.0)
    assert line_edges <= edges_of(out) and boundary <= edges_of(out)
    assert_disk(out)


# --- relaxation -----------------------------------------------------------------------------------
@pytest.mark.parametrize("net", ["mirror", "line"])
def test_relaxation_keeps_mirror_particles_in_the_mirror_and_line_particles_on_the_line(net):
    patch = mirror_net() if net == "mirror" else line_net()
    # push the constrained particles along their element, so that the springs pull them back
    X = patch.positions.copy()
    constrained = np.flatnonzero(patch.kind != FREE)
    X[constrained[1]] += 0.4 * (X[constrained[2]] - X[constrained[1]])
    patch = patch.with_positions(X)
    out = relax_tangential(patch, GEO, 10)
    moved = np.linalg.norm(out.positions[constrained] - X[constrained], axis=1)
    assert moved.max() > 1e-3  # they slid
    if net == "mirror":
        assert np.abs(out.positions[constrained, 2] - 0.5).max() <= TOLERANCE * 0.5
    else:
        assert distance_to_line(out.positions[constrained]).max() <= TOLERANCE


# --- the topology cache ---------------------------------------------------------------------------
def test_the_topology_cache_reuses_a_topology_only_for_a_read_only_triangle_array():
    patch = mirror_net()
    cache = TopologyCache()
    T = patch.triangles.copy()
    assert cache.of(T, 9) is not cache.of(T, 9)  # writeable: it may have been edited in place
    out, _ = split_long(patch, GEO, 0.0, select=edge_flags(patch, [(4, 5)]), topologies=cache)
    assert not out.triangles.flags.writeable and not out.kind.flags.writeable  # an edit's arrays are frozen
    n = len(out.positions)
    assert cache.of(out.triangles, n) is cache.of(out.triangles, n)
    with pytest.raises(ValueError):
        out.triangles[0, 0] = 1
