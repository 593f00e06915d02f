"""The thick solid (core/shell.py): closed, welded, outward-wound, its volume area x t, no folds below the bound."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from tpms_grower.core.model.mesh import edge_incidence, total_area, triangle_cross
from tpms_grower.core.product.metrics import mesh_topology
from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.product.shell import open_copies, patch_rims, shell_patch, thickness_bound
from tpms_grower.core.product.structure import structure_mesh
from tpms_grower.core.product.simulation import Simulation
from tpms_grower.core.product.symmetry import reflect


@pytest.fixture(scope="module", params=["P", "D"])
def grown(request):
    sim = Simulation(load_preset(request.param)[1])
    sim.run()
    return sim


def signed_volume(vertices, faces):
    v = vertices[faces]
    return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0)


@pytest.mark.parametrize("counts", [(1, 1, 1), (2, 1, 1), (2, 2, 2)])
def test_the_thick_structure_is_one_closed_outward_wound_solid_of_volume_area_times_t(grown, counts):
    sim = grown
    a, t = sim.size, 1e-3 * sim.size
    solid = structure_mesh(sim.cell, sim.state, a, counts, t)
    welded = reflect(sim.cell, sim.state, a, counts)
    assert_edges_are_the_faces_edges(solid)
    _, uses, repeated = edge_incidence(solid.faces)
    assert (uses == 2).all() and not repeated  # every edge in two faces, run once each way
    topology = mesh_topology(len(solid.vertices), solid.faces)
    assert topology.manifold and not topology.boundary_loops
    # the solid's surface is the double of the welded surface: chi = 2 chi(surface)
    chi = mesh_topology(len(welded.vertices), welded.faces).euler_characteristic
    assert topology.euler_characteristic == 2 * chi
    if sim.cell.name == "P" and counts == (1, 1, 1):
        assert topology.euler_characteristic == -8  # the genus-3 module with six openings, doubled: genus 5
    area = total_area(welded.vertices, welded.faces)
    assert abs(signed_volume(solid.vertices, solid.faces) / (area * t) - 1) < 0.01  # positive: outward
    _, welded_uses, _ = edge_incidence(welded.faces)
    assert len(solid.faces) == 2 * len(welded.faces) + 2 * int((welded_uses == 1).sum())  # rims: 2 per open edge


def assert_edges_are_the_faces_edges(mesh):
    """The edges built from the patch are exactly the faces' edges, and each corner names its own."""
    edges, _, _ = edge_incidence(mesh.faces)
    assert np.array_equal(np.sort(np.sort(mesh.edges, axis=1).view("i4,i4").ravel()), edges.astype(np.int32).view("i4,i4").ravel())
    ends = mesh.edges[mesh.corner_edges]  # (f, 3, 2)
    a, b = mesh.faces, np.roll(mesh.faces, -1, axis=1)
    assert np.array_equal(np.minimum(a, b), ends.min(axis=2)) and np.array_equal(np.maximum(a, b), ends.max(axis=2))


@pytest.mark.parametrize("counts", [(1, 1, 1), (2, 2, 1)])
def test_the_surface_structure_has_the_welded_faces_and_their_edges(grown, counts):
    sim = grown
    mesh = structure_mesh(sim.cell, sim.state, sim.size, counts)
    welded = reflect(sim.cell, sim.state, sim.size, counts)
    assert np.array_equal(mesh.faces, welded.faces) and mesh.side is None
    assert mesh.surface_edges == len(mesh.edges)
    assert_edges_are_the_faces_edges(mesh)


def test_no_fold_and_no_self_intersection_up_to_the_stated_bound(grown):
    sim = grown
    a = sim.size
    bound = thickness_bound(sim.cell, sim.state, a)
    assert 0.01 * a < bound < a
    solid = structure_mesh(sim.cell, sim.state, a, (1, 1, 1), bound)
    welded = reflect(sim.cell, sim.state, a, (1, 1, 1))
    f = len(welded.faces)
    original = triangle_cross(welded.vertices, welded.faces)
    for sheet in (solid.faces[:f], solid.faces[f:2 * f, ::-1]):
        offset = triangle_cross(solid.vertices, sheet)
        assert (np.einsum("ij,ij->i", offset, original) > 0).all()  # no triangle turned over
    # every offset vertex is t/2 from the surface: nearer to no other part of it (an intersection would be)
    tree = cKDTree(welded.vertices)
    dist, _ = tree.query(solid.vertices)
    edge = np.sqrt(np.mean(np.sum((welded.vertices[welded.faces[:, 0]] - welded.vertices[welded.faces[:, 1]]) ** 2, 1)))
    assert dist.min() >= bound / 2 - edge  # vertex sampling of the surface: within an edge length


def test_the_patch_shell_and_its_rims_close_the_patch(grown):
    sim = grown
    t = 0.01 * sim.size
    sheets = shell_patch(sim.cell, sim.state, t)
    verts, tris, gen = patch_rims(sim.cell, sim.state, t)
    assert len(sheets.faces) == 2 * len(sim.state.triangles)
    assert (gen >= 0).all()  # every boundary edge of the patch lies on a seam
    # sheets and rims joined at coincident points form a closed solid (all rims: the patch alone)
    points = np.concatenate([sheets.vertices, verts])
    _, inverse = np.unique(np.round(points / (1e-9 * sim.size)).astype(np.int64), axis=0, return_inverse=True)
    faces = inverse.ravel()[np.concatenate([sheets.faces, tris + len(sheets.vertices)])]
    _, uses, repeated = edge_incidence(faces)
    assert (uses == 2).all() and not repeated
    # the patch alone is open on every generator
    assert len(open_copies(sim.cell, (1, 1, 1), "PATCH")) == len(sim.cell.generators)


def test_the_patch_mesh_has_the_patch_and_its_edges(grown):
    from tpms_grower.core.product.structure import patch_mesh

    mesh = patch_mesh(grown.state)
    assert np.array_equal(mesh.faces, grown.state.triangles)
    assert_edges_are_the_faces_edges(mesh)


@pytest.mark.parametrize("name", ["NEOVIUS", "BATWING", "IWP", "FRD"])
def test_the_cells_of_k_thicken_into_closed_solids_too(name):
    sim = Simulation(load_preset(name)[1])
    sim.run()
    a, t = sim.size, 1e-3 * sim.size
    solid = structure_mesh(sim.cell, sim.state, a, (1, 1, 1), t)
    welded = reflect(sim.cell, sim.state, a, (1, 1, 1))
    _, uses, repeated = edge_incidence(solid.faces)
    assert (uses == 2).all() and not repeated
    chi = mesh_topology(len(welded.vertices), welded.faces).euler_characteristic
    assert mesh_topology(len(solid.vertices), solid.faces).euler_characteristic == 2 * chi
    assert abs(signed_volume(solid.vertices.astype(float), solid.faces) / (total_area(welded.vertices, welded.faces) * t)
               - 1) < 0.01
    assert 0 < thickness_bound(sim.cell, sim.state, a) < a
