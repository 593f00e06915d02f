"""Thickness as a shell on the live stack, render-true display, and fast bakes, in real bpy."""

from types import SimpleNamespace

import numpy as np
import pytest

import bpy  # noqa: I001
from blender_helpers import Event, Reports, add_surface, evaluated_faces, ext, extension, scene  # noqa: F401

from tpms_grower.core.model.mesh import edge_incidence, total_area


def grown_p(display="MODULE", cell="P", **props):
    obj = add_surface(cell=cell, mode="SOAP")
    for key, value in props.items():
        setattr(obj.tpms, key, value)
    obj.tpms.display = display
    assert bpy.ops.tpms.grow(steps=200) == {'FINISHED'}
    assert ext("operators.registry").cached(obj).finished
    return obj


def core_counts(obj, counts):
    """(welded faces, open boundary edges) of the welded structure, from core (independent of the stack)."""
    sim = ext("operators.registry").cached(obj)
    welded = ext("core.product.symmetry").reflect(sim.cell, sim.state, sim.size, counts)
    _, uses, _ = edge_incidence(welded.faces)
    return len(welded.faces), int((uses == 1).sum())


class _Capture(bpy.types.RenderEngine):
    """Reads the surface's mesh from the render depsgraph (world positions, triangles, corner normals,
    the side of each face); renders nothing."""

    bl_idname = "TPMS_TEST_FACES"
    bl_label = "TPMS test faces"
    target = ""
    faces = None
    arrays = None

    def render(self, depsgraph):
        assert depsgraph.mode == 'RENDER'
        ev = bpy.data.objects[type(self).target].evaluated_get(depsgraph)
        mesh = ev.to_mesh()
        type(self).faces = len(mesh.polygons)
        co, tris, normals = mesh_arrays_with_normals(mesh)
        world = np.array(ev.matrix_world)
        type(self).arrays = (co @ world[:3, :3].T + world[:3, 3], tris, normals, face_side(mesh))
        ev.to_mesh_clear()


def mesh_arrays_with_normals(mesh):
    from test_blender_stack import mesh_arrays as stack_arrays

    return stack_arrays(mesh)


def face_side(mesh):
    side = np.zeros(len(mesh.polygons), np.float32)
    if "tpms_side" in mesh.attributes:
        mesh.attributes["tpms_side"].data.foreach_get("value", side)
    return side


def render_faces(obj):
    bpy.utils.register_class(_Capture)
    try:
        sc = bpy.context.scene
        cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
        sc.collection.objects.link(cam)
        sc.camera = cam
        sc.render.engine = _Capture.bl_idname
        sc.render.resolution_x = sc.render.resolution_y = 8
        _Capture.target, _Capture.faces, _Capture.arrays = obj.name, None, None
        bpy.ops.render.render()
        return _Capture.faces
    finally:
        bpy.utils.unregister_class(_Capture)


@pytest.mark.parametrize("display, counts", [("MODULE", (1, 1, 1)), ("LATTICE", (2, 1, 2))])
def test_thickness_gives_two_sheets_per_copy_and_rims_only_where_the_structure_ends(scene, display, counts):
    obj = grown_p(display, lattice_x=counts[0], lattice_y=counts[1], lattice_z=counts[2])
    thin = evaluated_faces(obj)
    obj.tpms.use_solidify = True
    obj.tpms.thickness = 0.01 * obj.tpms.size
    faces, open_edges = core_counts(obj, counts)
    assert thin == faces and open_edges > 0
    expected = 2 * faces + 2 * open_edges  # both sheets of every copy, a rim quad on every open edge
    assert evaluated_faces(obj) == expected
    assert render_faces(obj) == expected
    assert [m.type for m in obj.modifiers] == ['NODES']


def test_a_render_shows_the_level_asked_for_where_the_viewport_falls_back(scene, monkeypatch):
    obj = grown_p("MODULE")
    T = len(obj.data.polygons)
    monkeypatch.setitem(ext("operators.display").VIEW_FACE_LIMIT, False, 48 * T * 2)
    obj.tpms.lattice_x = obj.tpms.lattice_y = obj.tpms.lattice_z = 3
    obj.tpms.display = 'LATTICE'
    assert obj.tpms.display_effective == 'MODULE' and evaluated_faces(obj) == 48 * T
    assert render_faces(obj) == 27 * 48 * T
    obj.tpms.weld = True  # the same with Weld: the viewport's welded module, the render's full lattice
    assert render_faces(obj) == 27 * 48 * T


def mesh_arrays(mesh):
    co = np.empty(3 * len(mesh.vertices), np.float32)
    mesh.attributes["position"].data.foreach_get("vector", co)
    corner = np.empty(len(mesh.loops), np.int32)
    mesh.attributes[".corner_vert"].data.foreach_get("value", corner)
    return co.reshape(-1, 3).astype(np.float64), corner.reshape(-1, 3)


def baked(obj, **props):
    for key, value in props.items():
        setattr(obj.tpms, key, value)
    before = set(bpy.data.objects)
    assert bpy.ops.tpms.bake() == {'FINISHED'}
    return sorted(set(bpy.data.objects) - before, key=lambda o: o.name)


def test_a_thick_bake_is_one_closed_welded_outward_solid_of_volume_area_times_t(scene):
    obj = grown_p()
    a = obj.tpms.size
    t = 1e-3 * a
    (thin,) = baked(obj)
    (solid,) = baked(obj, use_solidify=True, thickness=t)
    assert not solid.data.validate()  # nothing for Blender to fix: edges and corners as built
    co, faces = mesh_arrays(solid.data)
    thin_co, thin_faces = mesh_arrays(thin.data)
    _, uses, repeated = edge_incidence(faces)
    assert (uses == 2).all() and not repeated  # closed, consistently wound
    assert len(solid.data.edges) == len(uses)
    # P's module: genus 3 with six cube-face openings (chi -4); its solid's surface is the double: chi -8
    assert len(co) - len(solid.data.edges) + len(faces) == -8
    v = co[faces]
    volume = np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6
    assert abs(volume / (total_area(thin_co, thin_faces) * t) - 1) < 0.01
    assert set(np.unique([d.value for d in solid.data.attributes["tpms_side"].data])) == {-1.0, 1.0, 2.0}


def test_the_3x3x3_lattice_of_the_default_p_bakes_with_struts(scene):
    obj = grown_p()
    T = len(obj.data.polygons)
    lattice, struts = baked(obj, bake_what='LATTICE', lattice_x=3, lattice_y=3, lattice_z=3, bake_struts=True)
    assert len(lattice.data.polygons) == 27 * 48 * T > 5_000_000
    assert len(struts.data.polygons) == 0 and len(struts.data.edges) == len(lattice.data.edges)
    assert len(lattice.modifiers) == 0 and len(obj.modifiers) == 1


def modal_bake(obj):
    """The bake operator's modal as the viewport would drive it (the operator instance is a stand-in)."""
    bake = ext("operators.bake")
    op = SimpleNamespace(report=Reports(), what='SETTING')
    for name in ("_start", "_finish", "_status", "_end"):
        setattr(op, name, getattr(bake.TPMS_OT_bake, name).__get__(op))
    op._job = op._start(bpy.context)
    op._steps = op._job.steps()
    wm = bpy.context.window_manager
    wm.progress_begin(0.0, 1.0)
    op._timer = wm.event_timer_add(0.01)
    return op, lambda kind, value='PRESS': bake.TPMS_OT_bake.modal(op, bpy.context, Event(kind, value))


def test_esc_cancels_a_bake_and_leaves_nothing(scene):
    obj = grown_p()
    obj.tpms.use_solidify, obj.tpms.thickness, obj.tpms.bake_struts = True, 0.01 * obj.tpms.size, True
    objects, meshes = len(bpy.data.objects), len(bpy.data.meshes)
    op, modal = modal_bake(obj)
    for _ in range(5):  # welding, arrays, the mesh, the struts: made, not yet linked
        assert modal('TIMER', 'NOTHING') == {'RUNNING_MODAL'}
    assert len(bpy.data.meshes) == meshes + 2
    assert modal('MOUSEMOVE') == {'PASS_THROUGH'}
    assert modal('ESC') == {'CANCELLED'}
    assert (len(bpy.data.objects), len(bpy.data.meshes)) == (objects, meshes)
    assert "cancelled" in op.report[-1][1]


def test_a_modal_bake_runs_to_the_end_by_timer_events(scene):
    obj = grown_p()
    objects = len(bpy.data.objects)
    op, modal = modal_bake(obj)
    results = [modal('TIMER', 'NOTHING')]
    while results[-1] == {'RUNNING_MODAL'} and len(results) < 10:
        results.append(modal('TIMER', 'NOTHING'))
    assert results[-1] == {'FINISHED'} and len(results) == 5  # welding, arrays, mesh, objects, done
    assert len(bpy.data.objects) == objects + 1 and "baked" in op.report[-1][1]


def test_a_render_over_the_memory_budget_is_announced_in_one_line(scene, monkeypatch, capsys):
    obj = grown_p("LATTICE", lattice_x=3, lattice_y=3, lattice_z=3)
    display = ext("operators.display")
    faces = display.render_faces(obj.tpms, len(obj.data.polygons))
    assert faces == 27 * 48 * len(obj.data.polygons)
    monkeypatch.setattr(display, "available_memory", lambda: faces * display.RENDER_BYTES_PER_FACE)
    assert display.render_memory_message(bpy.context.scene) == ""
    monkeypatch.setattr(display, "available_memory", lambda: faces * display.RENDER_BYTES_PER_FACE // 2)
    message = display.render_memory_message(bpy.context.scene)
    assert f"{faces:,} faces" in message and "more than" in message and "\n" not in message
    obj.tpms.use_solidify = True
    assert display.render_faces(obj.tpms, len(obj.data.polygons)) == 2 * faces


def test_a_presentation_render_over_the_memory_budget_is_refused_before_it_starts(scene, monkeypatch, tmp_path):
    """Blender fails, or crashes, part way through a render it has no memory for: the presentation
    render is refused in one line, nothing written."""
    obj = grown_p("LATTICE", lattice_x=2, lattice_y=2, lattice_z=2)
    display = ext("operators.display")
    faces = display.render_faces(obj.tpms, len(obj.data.polygons))
    monkeypatch.setattr(display, "available_memory", lambda: faces * display.RENDER_BYTES_PER_FACE // 2)
    with pytest.raises(RuntimeError, match=rf"realizes {faces:,} faces .* not rendered; a smaller lattice"):
        bpy.ops.tpms.render_presentation(filepath=str(tmp_path / "big.png"), engine='WORKBENCH', resolution=(32, 24))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("cell, display, counts", [("P", "MODULE", (1, 1, 1)), ("D", "MODULE", (1, 1, 1)),
                                                   ("D", "LATTICE", (2, 1, 1))])
def test_the_thick_render_is_one_closed_solid_wound_outwards_and_smooth_across_seams(scene, cell, display, counts):
    """Merged by distance, the realized thick stack closes into exactly the baked solid: every edge
    once each way; every face wound as its normals point; the sheets' copies agree on each seam
    vertex's normal (the rims are flat, apart)."""
    from test_blender_stack import edge_uses, merged, seam_degrees, winding_normals

    obj = grown_p(display, cell=cell, lattice_x=counts[0], lattice_y=counts[1], lattice_z=counts[2])
    a = obj.tpms.size
    obj.tpms.use_solidify, obj.tpms.thickness = True, 0.02 * a
    render_faces(obj)
    co, tris, normals, side = _Capture.arrays
    wind = winding_normals(co, tris)
    assert np.einsum("fk,fck->fc", wind, normals).min() > 0  # no face wound against its normals
    sim = ext("operators.registry").cached(obj)
    solid = ext("core.product.structure").structure_mesh(sim.cell, sim.state, a, counts, 0.02 * a)
    faces, count = merged(co, tris, 1e-6 * a)
    assert count == len(solid.vertices)  # the merge closes exactly the baked solid's welds
    forward, backward = edge_uses(faces)
    assert (forward == 1).all() and (backward == 1).all()  # closed, wound alike across every seam
    sheet = np.repeat(np.abs(side) == 1, 3)
    unit = normals.reshape(-1, 3)[sheet]
    unit /= np.linalg.norm(unit, axis=1)[:, None]
    at = faces.ravel()[sheet]
    mean = np.zeros((count, 3))
    np.add.at(mean, at, unit)
    mean /= np.maximum(np.linalg.norm(mean, axis=1), 1e-300)[:, None]
    assert np.degrees(np.arccos(np.clip((unit * mean[at]).sum(axis=1), -1, 1))).max() < seam_degrees()
