"""The extension in real bpy, headless: registration, add + grow, the stack, save/reopen, bake, plots, panels."""

import numpy as np
import pytest

import bpy  # noqa: I001
from blender_helpers import (add_surface, evaluated_faces, evaluated_positions, ext, extension, mesh_positions,  # noqa: F401
                             realized_faces, scene)


def grown_surface(steps=400, **kw):
    obj = add_surface(**kw)
    assert bpy.ops.tpms.grow(steps=steps) == {'FINISHED'}
    return obj


def test_register_unregister_three_times_leaves_nothing_behind(tmp_path):
    import addon_utils

    from blender_helpers import REPO

    (tmp_path / "tpms_grower").symlink_to(__import__("blender_helpers").ROOT, target_is_directory=True)
    repo = bpy.context.preferences.extensions.repos.new(name=REPO + "_r", module=REPO + "_r",
                                                        custom_directory=str(tmp_path), source='USER')
    module = f"bl_ext.{REPO}_r.tpms_grower"
    names = ("TPMS_OT_grow", "TPMS_OT_add_surface", "TPMS_OT_reset", "TPMS_OT_bake", "TPMS_OT_preset_apply",
             "TPMS_MT_presets", "TPMS_PT_main", "TPMS_PT_analysis", "TPMS_ObjectSettings")

    def handler_names():
        return [fn.__name__ for h in (bpy.app.handlers.load_pre, bpy.app.handlers.save_pre) for fn in h
                if fn.__name__.startswith("tpms_")]

    def menu_entries():
        return [fn for fn in bpy.types.VIEW3D_MT_mesh_add._dyn_ui_initialize() if "tpms" in fn.__module__]

    try:
        before_handlers = handler_names()
        for _ in range(3):
            addon_utils.enable(module, default_set=True, handle_error=None)
            assert hasattr(bpy.types.Object, "tpms") and hasattr(bpy.types, "TPMS_OT_grow")
            assert len(handler_names()) == len(before_handlers) + 2 and len(menu_entries()) >= 1
            bpy.ops.wm.read_homefile(use_empty=True)
            add_surface()
            addon_utils.disable(module, default_set=True, handle_error=None)
            assert not hasattr(bpy.types.Object, "tpms")
            assert not [n for n in names if hasattr(bpy.types, n)]
            assert handler_names() == before_handlers
            assert menu_entries() == []
            assert "tpms" not in dir(bpy.ops) or not hasattr(bpy.ops.tpms, "grow") or \
                not bpy.ops.tpms.grow.get_rna_type()
            assert sys_running(module) == []
    finally:
        bpy.context.preferences.extensions.repos.remove(repo)


def sys_running(module):
    import sys

    grow = sys.modules.get(module + ".operators.grow")
    return [] if grow is None else list(grow.RUNNING)


def test_add_surface_seeds_the_cell_at_the_cursor(scene):
    bpy.context.scene.cursor.location = (1.0, 2.0, 3.0)
    obj = add_surface()
    assert obj.tpms.is_surface and obj.tpms.cell == "P"
    assert len(obj.data.vertices) == 5 and len(obj.data.polygons) == 4
    assert tuple(obj.location) == (1.0, 2.0, 3.0)
    assert [m.type for m in obj.modifiers] == ['NODES']


@pytest.mark.parametrize("cell", ["P", "D"])
def test_grow_keeps_every_constraint_and_the_stack_has_exact_face_counts(scene, cell):
    obj = grown_surface(steps=500, cell=cell)
    registry = ext("operators.registry")
    assert obj.tpms.cell == cell and ext("operators.registry").cached(obj).cell.group_order == 48
    sim = registry.cached(obj)
    a = obj.tpms.size
    T = len(obj.data.polygons)
    assert len(obj.data.vertices) > 5 and T == len(sim.state.triangles)
    assert sim.constraints.residuals(sim.state).max() <= 1e-12 * a
    # the mesh is the float32 view of the state
    as_mesh = sim.state.copy()
    as_mesh.positions = mesh_positions(obj).astype(np.float64)
    assert sim.constraints.residuals(as_mesh).max() <= 1e-6 * a
    assert np.abs(as_mesh.positions - sim.state.positions).max() <= 1e-6 * a
    # mesh attributes: kinds, constraints, rest lengths on the springs (edges in the state's order)
    edges = np.empty(2 * len(obj.data.edges), np.int32)
    obj.data.attributes[".edge_verts"].data.foreach_get("value", edges)
    assert np.array_equal(edges.reshape(-1, 2), sim.state.springs)
    kind = np.empty(len(obj.data.vertices), np.int32)
    obj.data.attributes["tpms_kind"].data.foreach_get("value", kind)
    assert np.array_equal(kind, sim.state.kind)
    assert "tpms_rest_length" in obj.data.attributes and "tpms_constraint" in obj.data.attributes

    obj.tpms.display = 'PATCH'
    assert evaluated_faces(obj) == T
    obj.tpms.display = 'MODULE'
    assert evaluated_faces(obj) == 48 * T  # unrealized instances, counted through the depsgraph
    obj.tpms.lattice_x, obj.tpms.lattice_y, obj.tpms.lattice_z = 2, 3, 1
    obj.tpms.display = 'LATTICE'
    assert evaluated_faces(obj) == 48 * T * 6
    obj.tpms.weld = True  # realized and welded at the seams
    faces, verts = realized_faces(obj)
    lattice = ext("core.product.symmetry").reflect(sim.cell, sim.state, a, (2, 3, 1))
    assert faces == 48 * T * 6 and verts == len(lattice.vertices)
    obj.tpms.display = 'MODULE'
    faces, verts = realized_faces(obj)
    module = ext("core.product.symmetry").reflect(sim.cell, sim.state, a)
    assert faces == 48 * T and verts == len(module.vertices)  # every seam closed, nothing else merged
    # the welded view follows the growth tick by tick
    for steps in (1, 40):
        bpy.ops.tpms.grow(steps=steps)
        sim = registry.cached(obj)
        st = sim.state
        module = ext("core.product.symmetry").reflect(sim.cell, st, a)
        assert np.abs(evaluated_positions(obj) - module.vertices).max() < 1e-6 * a


def test_welded_module_is_consistently_oriented_and_live_normals_match_across_seams(scene):
    obj = grown_surface(steps=500)
    obj.tpms.weld = True
    dg = bpy.context.evaluated_depsgraph_get()
    mesh = obj.evaluated_get(dg).to_mesh()
    faces = np.empty(3 * len(mesh.polygons), np.int32)
    mesh.attributes[".corner_vert"].data.foreach_get("value", faces)
    obj.evaluated_get(dg).to_mesh_clear()
    from tpms_grower.core.model.mesh import edge_incidence

    assert not edge_incidence(faces.reshape(-1, 3))[2]
    assert "custom_normal" not in obj.data.attributes  # welded: Blender's own normals are smooth
    obj.tpms.weld = False
    # live: the patch's normals are the average of every copy's at the seams, in each mirror plane
    sim = ext("operators.registry").cached(obj)
    normals = ext("core.product.symmetry").seam_normals(sim.cell, sim.state)
    corner = np.empty(len(obj.data.loops) * 3, np.float32)
    obj.data.corner_normals.foreach_get("vector", corner)  # what Blender shades the patch with
    corner = corner.reshape(-1, 3)
    corner_vert = np.array([lp.vertex_index for lp in obj.data.loops])
    for s, (kind, element) in enumerate(sim.cell.generator_fixed):
        on = ext("core.product.symmetry").fixed_vertex_mask(sim.cell, sim.state.on_faces, sim.state.on_segments, s)
        assert np.abs(normals[on] @ sim.cell.face_normals[element]).max() < 1e-9
        seam_corners = on[corner_vert]
        assert seam_corners.any()
        assert np.abs(corner[seam_corners] @ sim.cell.face_normals[element]).max() < 1e-4  # 4.2-4.4: 16-bit
    assert np.abs(corner - normals[corner_vert]).max() < 1e-3  # the same normals everywhere


def test_the_stack_works_in_the_objects_own_space(scene):
    bpy.context.scene.cursor.location = (5.0, -3.0, 2.0)
    obj = grown_surface(steps=300)
    a = obj.tpms.size
    dg = bpy.context.evaluated_depsgraph_get()
    placed = [np.array(inst.matrix_world) for inst in dg.object_instances
              if inst.is_instance and inst.parent is not None and inst.parent.original == obj]
    assert len(placed) == 48
    group = ext("core.product.symmetry").symmetry_group(ext("core.model.cells").load_cell("P"))
    expected = sorted(tuple(np.round(m[:3, 3] * a + (5.0, -3.0, 2.0), 5)) for m in group.matrices)
    assert sorted(tuple(np.round(m[:3, 3], 5)) for m in placed) == expected
    obj.tpms.weld = True
    co = evaluated_positions(obj)
    assert len(co) and np.abs(co).max() <= a / 2 * (1 + 1e-6) and co.min(axis=0)[0] < -a / 4


def test_display_falls_back_when_the_face_count_is_too_high(scene, monkeypatch):
    obj = grown_surface(steps=300)
    monkeypatch.setitem(ext("operators.display").VIEW_FACE_LIMIT, False, 48 * len(obj.data.polygons) * 2)
    obj.tpms.lattice_x = obj.tpms.lattice_y = obj.tpms.lattice_z = 3
    obj.tpms.display = 'LATTICE'
    assert obj.tpms.display_effective == 'MODULE'
    assert evaluated_faces(obj) == 48 * len(obj.data.polygons)


@pytest.mark.parametrize("mode, first, then", [("THESIS", 230, 270), ("SOAP", 3, 4)])
def test_save_mid_growth_reopen_and_grow_on_is_bit_identical(scene, tmp_path, mode, first, then):
    obj = grown_surface(steps=first, mode=mode)
    path = str(tmp_path / "mid.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(use_empty=True)
    assert ext("operators.cache")._ENTRIES == {}  # the load_pre handler forgot the cached runs
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["TPMS P"]
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.tpms.grow(steps=then) == {'FINISHED'}
    resumed = ext("operators.registry").cached(obj)

    bpy.ops.wm.read_homefile(use_empty=True)
    straight = ext("core.product.simulation").Simulation(resumed.settings)
    straight.step(first + then)
    assert resumed.iteration == straight.iteration == first + then
    for name, arr in straight.snapshot().items():
        assert np.array_equal(arr, resumed.snapshot()[name]), name


def test_a_hand_edited_mesh_is_detected_on_load(scene, tmp_path):
    obj = grown_surface(steps=300)
    path = str(tmp_path / "edit.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["TPMS P"]
    pos = mesh_positions(obj)
    free = np.flatnonzero(np.array([a.value for a in obj.data.attributes["tpms_kind"].data]) == 0)[0]
    pos[free] += 0.01 * obj.tpms.size
    obj.data.attributes["position"].data.foreach_set("vector", pos.ravel())
    registry, props_settings = ext("operators.registry"), ext("operators.props_settings")
    sim, message = registry.load_simulation(obj, props_settings.settings_from_props(obj.tpms))
    assert "edited by hand" in message
    assert sim.constraints.residuals(sim.state).max() <= 1e-12 * obj.tpms.size  # re-projected
    assert np.allclose(sim.state.positions[free], pos[free], atol=1e-6 * obj.tpms.size)
    assert bpy.ops.tpms.grow(steps=20) == {'FINISHED'}

    # deleting vertices: still detected; the patch may no longer be a disk, then Reset is offered
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["TPMS P"]
    import bmesh

    bm = bmesh.new()
    bm.from_mesh(obj.data)
    bm.verts.ensure_lookup_table()
    bm.verts.remove(bm.verts[len(bm.verts) // 2])
    bm.to_mesh(obj.data)
    bm.free()
    try:
        _, message = registry.load_simulation(obj, props_settings.settings_from_props(obj.tpms))
        assert "edited by hand" in message
    except ext("core.model.errors").SettingsError as exc:
        assert "Reset" in str(exc)


def test_reset_returns_to_the_seed(scene):
    obj = grown_surface(steps=300)
    assert len(obj.data.vertices) > 5
    assert bpy.ops.tpms.reset() == {'FINISHED'}
    assert len(obj.data.vertices) == 5 and ext("operators.registry").cached(obj).iteration == 0


def test_a_setting_change_takes_effect_at_the_next_grow(scene):
    obj = grown_surface(steps=100)
    obj.tpms.k = 50.0
    bpy.ops.tpms.grow(steps=10)
    assert ext("operators.registry").cached(obj).settings.k == 50.0
    assert ext("operators.registry").cached(obj).iteration == 110


def test_bake_gives_plain_objects_with_the_expected_face_counts(scene):
    obj = grown_surface(steps=400)
    T = len(obj.data.polygons)
    before = set(bpy.data.objects)
    obj.tpms.bake_struts = True
    assert bpy.ops.tpms.bake() == {'FINISHED'}
    new = sorted(set(bpy.data.objects) - before, key=lambda o: o.name)
    module, struts = new
    assert len(module.modifiers) == 0 and len(module.data.polygons) == 48 * T
    assert not module.tpms.is_surface and "tpms_state" not in module
    assert len(struts.data.polygons) == 0 and len(struts.data.edges) > 0
    assert all(p.use_smooth for p in module.data.polygons)
    obj.tpms.bake_what = 'LATTICE'
    obj.tpms.bake_struts = False
    obj.tpms.lattice_x, obj.tpms.lattice_y, obj.tpms.lattice_z = 2, 1, 2
    before = set(bpy.data.objects)
    assert bpy.ops.tpms.bake() == {'FINISHED'}
    (lattice,) = set(bpy.data.objects) - before
    assert len(lattice.modifiers) == 0 and len(lattice.data.polygons) == 48 * T * 4
    assert len(obj.data.polygons) == T and len(obj.modifiers) == 1  # the surface stays as it was


def test_the_bake_cap_refuses_an_oversized_lattice(scene, monkeypatch):
    obj = grown_surface(steps=400)
    bake = ext("operators.bake")  # memory for 7 modules' faces: a 2x2x2 lattice does not fit
    monkeypatch.setattr(bake, "available_memory", lambda: 48 * len(obj.data.polygons) * 7 * bake.BYTES_PER_FACE
                        / bake.MEMORY_SHARE)
    obj.tpms.bake_what = 'LATTICE'
    obj.tpms.lattice_x = obj.tpms.lattice_y = obj.tpms.lattice_z = 2
    before = len(bpy.data.objects)
    with pytest.raises(RuntimeError, match="more than the .* the available memory allows"):
        bpy.ops.tpms.bake()
    assert len(bpy.data.objects) == before


def test_record_stages_keeps_bakeable_snapshots(scene):
    obj = add_surface()
    obj.tpms.record_stages = True
    obj.tpms.record_every = 2
    obj.tpms.substeps = 50
    bpy.ops.tpms.grow(steps=400)  # 8 ticks of 50 steps: 4 stages
    stages = bpy.data.collections[f"{obj.name} Stages"].objects
    assert len(stages) == 4
    counts = sorted(len(s.data.vertices) for s in stages)
    assert counts[0] <= counts[-1]
    stage = max(stages, key=lambda s: len(s.data.vertices))
    assert stage.tpms.is_surface and stage.tpms.uid != obj.tpms.uid
    stage.hide_set(False)
    bpy.context.view_layer.objects.active = stage
    before = set(bpy.data.objects)
    assert bpy.ops.tpms.bake() == {'FINISHED'}
    (baked,) = set(bpy.data.objects) - before
    assert len(baked.data.polygons) == 48 * len(stage.data.polygons)


def test_the_plots_change_as_growth_proceeds(scene):
    obj = grown_surface(steps=50)
    plots = ext("operators.plots")
    growth, lengths = plots.plot_images(obj)
    g0, l0 = np.array(growth.pixels[:]), np.array(lengths.pixels[:])
    bpy.ops.tpms.grow(steps=400)
    g1, l1 = np.array(growth.pixels[:]), np.array(lengths.pixels[:])
    assert tuple(growth.size) == (plots.WIDTH, plots.HEIGHT)
    assert np.abs(g1 - g0).max() > 0.1 and np.abs(l1 - l0).max() > 0.1
    assert (g1.reshape(-1, 4)[:, 2] > 0.9).sum() > 10  # the blue curve is drawn


class FakeLayout:
    """Records what a panel's draw code asks for; every ``prop`` must name an existing property."""

    def __init__(self, calls):
        self.calls = calls
        self.use_property_split = self.use_property_decorate = False
        self.active = self.enabled = True

    def _sub(self, *a, **k):
        return FakeLayout(self.calls)

    row = column = box = split = grid_flow = column_flow = _sub

    def prop(self, data, name, **kw):
        self.calls.append((data, name))
        assert name in data.bl_rna.properties, name

    def operator(self, idname, **kw):
        module, name = idname.split(".")
        assert hasattr(getattr(bpy.ops, module), name), idname
        return type("Props", (), {})()

    def menu(self, idname, **kw):
        assert hasattr(bpy.types, idname), idname

    def label(self, **kw):
        pass

    def separator(self, **kw):
        pass

    def template_icon(self, **kw):
        self.calls.append(("icon", kw["icon_value"]))

    def icon(self, data):
        return 1


def test_every_property_a_panel_draws_exists(scene):
    from types import SimpleNamespace

    sidebar = ext("panels.sidebar")
    calls = []
    empty = SimpleNamespace(active_object=None, object=None)
    sidebar.TPMS_PT_main.draw(SimpleNamespace(layout=FakeLayout(calls)), empty)
    obj = grown_surface(steps=100)
    ctx = SimpleNamespace(active_object=obj, object=obj)
    for cls in sidebar.classes:
        self = SimpleNamespace(layout=FakeLayout(calls))
        if hasattr(cls, "poll"):
            assert cls.poll(ctx)
        cls.draw(self, ctx)
        if hasattr(cls, "draw_header_preset"):
            cls.draw_header_preset(self, ctx)
    drawn = {name for data, name in calls if data != "icon"}
    assert {"cell", "size", "mode", "length_start", "k", "display", "lattice_x", "weld", "bake_what"} <= drawn
    assert sum(1 for data, _ in calls if data == "icon") == 2  # the two plots


def test_every_property_has_a_tooltip_with_what_it_does():
    props = ext("properties").TPMS_ObjectSettings.bl_rna.properties
    for prop in props:
        if prop.identifier in ("rna_type", "name"):
            continue
        assert len(prop.description) > 15, prop.identifier
    for prop in props:
        if prop.identifier not in ("rna_type", "name"):  # every tooltip ends with its unit or kind
            assert "(" in prop.description or " in " in prop.description, prop.identifier
    for name in ("size", "thickness"):
        assert "scene length units" in props[name].description and props[name].subtype == 'DISTANCE'
    assert "L/a" in props["length_start"].description and "milliseconds" in props["time_budget"].description


def test_add_menu_adds_every_cell_of_the_engine(scene):
    assert ext("core.model.cells").available_cells() == ["P", "BATWING", "CLP", "D", "FRD", "IWP", "NEOVIUS"]
    obj = add_surface(cell="D")
    # both menus list them so: the default cell first, then by name
    for rna in (obj.tpms.bl_rna, bpy.ops.tpms.add_surface.get_rna_type()):
        assert [item.identifier for item in rna.properties["cell"].enum_items] == ext("core.model.cells").available_cells()
    assert bpy.ops.tpms.grow(steps=200) == {'FINISHED'}
    assert len(obj.data.vertices) > 5
    obj.tpms.weld = True
    assert realized_faces(obj)[0] == 48 * len(obj.data.polygons)


@pytest.mark.parametrize("cell", ["P", "D"])
def test_soap_mode_when_the_engine_has_it(scene, cell):
    obj = add_surface(cell=cell)
    obj.tpms.mode = 'SOAP'
    bpy.ops.tpms.preset_apply(name=cell)  # the cell's soap preset
    assert obj.tpms.mode == 'SOAP'
    assert bpy.ops.tpms.grow(steps=20) == {'FINISHED'}
    sim = ext("operators.registry").cached(obj)
    assert len(obj.data.vertices) > 5 and sim.iteration == 20
    assert sim.constraints.residuals(sim.state).max() <= 1e-12 * obj.tpms.size
    assert evaluated_faces(obj) == 48 * len(obj.data.polygons)
    obj.tpms.weld = True
    assert realized_faces(obj)[0] == 48 * len(obj.data.polygons)
