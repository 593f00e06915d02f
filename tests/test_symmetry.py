import numpy as np
import pytest

from tpms_grower.core.product.metrics import mesh_topology
from tpms_grower.core.product.symmetry import reflect


def reflected(sim, counts=(1, 1, 1)):
    st = sim.state
    return reflect(sim.cell, st, sim.size, counts)


def loop_faces(vertices, loop, a, lo, hi):
    """The cube faces (axis, side) a loop lies on."""
    pts = vertices[loop]
    out = set()
    for axis in range(3):
        for side, value in (("-", lo), ("+", hi)):
            if np.allclose(pts[:, axis], value, rtol=0, atol=1e-9 * a):
                out.add((axis, side))
    return out


def test_module_is_48_welded_copies_with_genus_3_topology(grown_thesis):
    sim = grown_thesis
    mesh = reflected(sim)
    assert len(mesh.faces) == 48 * len(sim.state.triangles)
    assert len({tuple(sorted(f)) for f in mesh.faces}) == len(mesh.faces), "no duplicate faces"
    topology = mesh_topology(len(mesh.vertices), mesh.faces)
    assert topology.manifold and topology.euler_characteristic == -4
    loops = topology.boundary_loops
    assert len(loops) == 6
    a = sim.size
    faces = [loop_faces(mesh.vertices, l, a, -a / 2, a / 2) for l in loops]
    assert all(len(f) == 1 for f in faces) and len(set.union(*faces)) == 6, "one loop on each cube face"
    # welding left no two vertices at one place (it joined exactly the seam copies)
    rounded = np.round(mesh.vertices / a, 9)
    assert len(np.unique(rounded, axis=0)) == len(mesh.vertices)
    # consistent orientation: every interior edge is used once in each direction
    directed = np.concatenate([mesh.faces[:, [0, 1]], mesh.faces[:, [1, 2]], mesh.faces[:, [2, 0]]])
    assert len(np.unique(directed, axis=0)) == len(directed)


def test_lattice_2x2x2_is_welded_with_loops_only_on_the_outer_faces(grown_thesis):
    sim = grown_thesis
    mesh = reflected(sim, (2, 2, 2))
    a = sim.size
    assert len(mesh.faces) == 8 * 48 * len(sim.state.triangles)
    topology = mesh_topology(len(mesh.vertices), mesh.faces)
    assert topology.manifold and topology.euler_characteristic == -32
    loops = topology.boundary_loops
    assert len(loops) == 24
    for loop in loops:
        assert len(loop_faces(mesh.vertices, loop, a, -a / 2, 1.5 * a)) == 1


@pytest.mark.parametrize("counts", [(3, 1, 1), (1, 2, 3)])
def test_lattice_euler_characteristic_scales_with_the_module_count(grown_thesis, counts):
    mesh = reflected(grown_thesis, counts)
    assert mesh_topology(len(mesh.vertices), mesh.faces).euler_characteristic == -4 * int(np.prod(counts))
