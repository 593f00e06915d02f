"""The live (unwelded) reflect-to-array stack shades consistently: winding, normals and seams agree.

Two views of the same stack, both evaluated headless in real bpy:

- render: the realized output (Realize Instances behind the Is Viewport switch) as a render engine
  receives it, read from the render depsgraph by a minimal RenderEngine;
- viewport: the unrealized instances through the viewport depsgraph, each copy taken as Blender
  draws it (its matrix applied; for a negative determinant the front face is the other winding).

For each: every face's winding normal agrees with its corner (custom) normals, and after merging
coincident vertices (1e-6·a) every interior edge is used once in each direction -- the copies are
wound alike across every seam, and the merge closes exactly the seams core's welded module closes --
and the copies meeting at a seam vertex agree on its normal (exactly in 4.5+, see seam_degrees).
"""

import numpy as np
import pytest

import bpy  # noqa: I001
from blender_helpers import add_surface, ext, extension, iterations_to_level, scene  # noqa: F401

STEPS = 150
STEPS_OF = {cell: iterations_to_level(cell, 5) for cell in ("NEOVIUS", "BATWING")}  # a few hundred particles
MODE = "SOAP"


def grown(cell, display, counts=(1, 1, 1)):
    obj = add_surface(cell=cell, mode=MODE)
    obj.tpms.lattice_x, obj.tpms.lattice_y, obj.tpms.lattice_z = counts
    obj.tpms.display = display
    assert bpy.ops.tpms.grow(steps=STEPS_OF.get(cell, STEPS)) == {'FINISHED'}
    assert obj.tpms.display_effective == display and not obj.tpms.weld
    return obj


def mesh_arrays(mesh):
    """(positions, triangles, corner normals (t, 3, 3)) of an all-triangle mesh."""
    co = np.empty(3 * len(mesh.vertices), np.float32)
    mesh.attributes["position"].data.foreach_get("vector", co)
    corner = np.empty(len(mesh.loops), np.int32)
    mesh.attributes[".corner_vert"].data.foreach_get("value", corner)
    normals = np.empty(3 * len(mesh.loops), np.float32)
    mesh.corner_normals.foreach_get("vector", normals)
    assert len(mesh.loops) == 3 * len(mesh.polygons)
    return co.reshape(-1, 3).astype(np.float64), corner.reshape(-1, 3), normals.reshape(-1, 3, 3).astype(np.float64)


class _Capture(bpy.types.RenderEngine):
    """Reads the surface's mesh from the render depsgraph; renders nothing."""

    bl_idname = "TPMS_TEST_CAPTURE"
    bl_label = "TPMS test capture"
    target = ""
    captured = None

    def render(self, depsgraph):
        cls = type(self)
        assert depsgraph.mode == 'RENDER'
        ev = bpy.data.objects[cls.target].evaluated_get(depsgraph)
        mesh = ev.to_mesh()
        cls.captured = (mesh_arrays(mesh), np.array(ev.matrix_world))
        ev.to_mesh_clear()


@pytest.fixture
def capture(scene):
    bpy.utils.register_class(_Capture)
    yield _Capture
    bpy.utils.unregister_class(_Capture)
    _Capture.captured = None


def rendered(obj, engine):
    """The realized stack as the render engine gets it: positions (world), triangles, corner normals."""
    sc = bpy.context.scene
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    sc.collection.objects.link(cam)
    sc.camera = cam
    sc.render.engine = engine.bl_idname
    sc.render.resolution_x = sc.render.resolution_y = 8
    engine.target, engine.captured = obj.name, None
    bpy.ops.render.render()
    (co, tris, normals), world = engine.captured
    return co @ world[:3, :3].T + world[:3, 3], tris, normals


def drawn(obj):
    """The viewport's instances as drawn: each copy placed, wound front-facing, its normals transformed."""
    dg = bpy.context.evaluated_depsgraph_get()
    parts, offset = [], 0
    for inst in dg.object_instances:
        if not (inst.is_instance and inst.parent is not None and inst.parent.original == obj):
            continue
        m = np.array(inst.matrix_world)
        co, tris, normals = mesh_arrays(inst.object.data)
        lin = m[:3, :3]
        if np.linalg.det(lin) < 0:  # Blender draws a negative-scale copy with the front face reversed
            tris, normals = tris[:, ::-1], normals[:, ::-1]
        normals = normals @ np.linalg.inv(lin)  # the normal matrix (inverse transpose) applied
        parts.append((co @ lin.T + m[:3, 3], tris + offset, normals))
        offset += len(co)
    assert parts, "no instances in the viewport"
    return tuple(np.concatenate(p) for p in zip(*parts))


def winding_normals(co, tris):
    a, b, c = co[tris[:, 0]], co[tris[:, 1]], co[tris[:, 2]]
    n = np.cross(b - a, c - a)
    return n / np.linalg.norm(n, axis=1)[:, None]


def merged(co, tris, tolerance):
    """Triangles with coincident vertices (closer than ``tolerance``) merged; the merged vertex count."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(co).query_pairs(tolerance, output_type='ndarray')
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(co), len(co)))
    count, labels = connected_components(graph, directed=False)
    return labels[tris], count


def edge_uses(tris):
    """Per undirected edge: uses in its (low, high) direction and in the other."""
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]).astype(np.int64)
    assert (e[:, 0] != e[:, 1]).all(), "a merge collapsed a face"
    lo, hi = e.min(axis=1), e.max(axis=1)
    keys, inverse = np.unique(lo * (int(e.max()) + 1) + hi, return_inverse=True)
    forward = np.bincount(inverse, weights=e[:, 0] < e[:, 1], minlength=len(keys))
    backward = np.bincount(inverse, weights=e[:, 0] > e[:, 1], minlength=len(keys))
    return forward, backward


# How far the copies meeting at a seam vertex may disagree on its normal, in degrees: float32 where
# custom normals are a free attribute (4.5+); 4.2-4.4 store them relative to the faces (Flip Faces, which
# turns the half-turn copies of D over, moves them up to about 1.2 degrees) and Realize Instances drops
# them (realized copies shade with their own normals, about 0.8 degrees off at the seams here).
def seam_degrees() -> float:
    return 0.1 if ext("operators.compat").FREE_NORMALS else 2.0


def assert_consistently_oriented(obj, co, tris, normals, counts, smooth_seams=True):
    a = obj.tpms.size
    sim = ext("operators.registry").cached(obj)
    st = sim.state
    T = len(st.triangles)
    assert len(tris) == 48 * T * int(np.prod(counts))
    # every face wound as its (custom) normals point
    wind = winding_normals(co, tris)
    dots = np.einsum("fk,fck->fc", wind, normals)
    assert dots.min() > 0, f"{int((dots <= 0).any(axis=1).sum())} of {len(tris)} faces wound against their normals"
    # across the seams: merged by distance, every interior edge once each way, every seam closed
    welded = ext("core.product.symmetry").reflect(sim.cell, st, a, counts)
    faces, count = merged(co, tris, 1e-6 * a)
    assert count == len(welded.vertices), "the merge did not close exactly the module's seams"
    forward, backward = edge_uses(faces)
    assert (forward <= 1).all() and (backward <= 1).all(), "copies wound against each other across a seam"
    interior = (forward + backward) == 2
    assert interior.any() and (forward[interior] == 1).all()
    welded_uses = np.add(*edge_uses(welded.faces))
    assert len(forward) == len(welded_uses) and int((~interior).sum()) == int((welded_uses == 1).sum())
    if not smooth_seams:
        return
    # and shaded smooth across them: the copies meeting at a vertex agree on its normal
    unit = normals.reshape(-1, 3) / np.linalg.norm(normals.reshape(-1, 3), axis=1)[:, None]
    mean = np.zeros((count, 3))
    np.add.at(mean, faces.ravel(), unit)
    mean /= np.linalg.norm(mean, axis=1)[:, None]
    assert np.degrees(np.arccos(np.clip((unit * mean[faces.ravel()]).sum(axis=1), -1, 1))).max() < seam_degrees()


CASES = [("P", "MODULE", (1, 1, 1)), ("D", "MODULE", (1, 1, 1)),
         ("P", "LATTICE", (2, 2, 2)), ("D", "LATTICE", (2, 2, 2)),
         ("NEOVIUS", "MODULE", (1, 1, 1)), ("BATWING", "MODULE", (1, 1, 1)), ("BATWING", "LATTICE", (2, 1, 1))]


@pytest.mark.parametrize("cell, display, counts", CASES)
def test_the_realized_stack_for_render_is_wound_with_its_normals_and_across_the_seams(capture, cell, display,
                                                                                      counts):
    obj = grown(cell, display, counts)
    # where Realize Instances drops custom normals (4.2.0) each copy shades with its own: the seams are
    # only as smooth as the net is fine (P and D within 2 degrees, Neovius and the batwing 9 here)
    assert_consistently_oriented(obj, *rendered(obj, capture), counts,
                                 smooth_seams=ext("operators.compat").REALIZE_KEEPS_CUSTOM_NORMALS)


@pytest.mark.parametrize("cell, display, counts", CASES)
def test_the_viewport_instances_are_drawn_wound_with_their_normals_and_across_the_seams(scene, cell, display,
                                                                                        counts):
    obj = grown(cell, display, counts)
    assert_consistently_oriented(obj, *drawn(obj), counts)


def test_the_operations_carry_the_winding_of_each_copy(scene):
    stack = ext("operators.stack")
    symmetry, load_cell = ext("core.product.symmetry"), ext("core.model.cells").load_cell
    for cell in ("P", "D", "NEOVIUS", "BATWING", "IWP", "FRD"):
        group = symmetry.symmetry_group(load_cell(cell))
        turn, mirror, axes = symmetry.copy_orientation(load_cell(cell))
        assert np.array_equal(mirror, np.linalg.det(group.matrices[:, :3, :3]) < 0)
        assert np.array_equal(turn ^ mirror, group.parity.astype(bool))  # core's winding parity
        ops = stack.operations_object(cell, 2.0).data
        for name, expected in (("tpms_turn", turn), ("tpms_mirror", mirror)):
            values = np.zeros(len(ops.vertices), bool)
            ops.attributes[name].data.foreach_get("value", values)
            assert np.array_equal(values, expected)
    p_turn, _, p_axes = symmetry.copy_orientation(load_cell("P"))
    d_turn, _, d_axes = symmetry.copy_orientation(load_cell("D"))
    assert not p_turn.any() and p_axes == (False, False, False)
    assert d_turn.any() and d_axes == (True, True, True)
