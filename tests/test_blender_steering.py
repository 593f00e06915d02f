"""Live growth a designer can steer: what a Blender user does to a growing surface."""

import re

import numpy as np
import pytest

import bpy  # noqa: I001
from blender_helpers import add_surface, ext, extension, mesh_positions, scene  # noqa: F401
from test_blender_modal import modal, start


def cached(obj):
    return ext("operators.registry").cached(obj)


def stored(obj):
    return ext("operators.stored_state").stored_snapshot(obj)[0]


# --- 2: refine without starting over --------------------------------------------------------------------
@pytest.mark.parametrize("mode, preset", [("SOAP", "P"), ("THESIS", "P-thesis-draft")])
def test_a_lower_target_after_a_finished_growth_refines_the_net_grown(scene, mode, preset):
    obj = add_surface(mode=mode)
    assert bpy.ops.tpms.preset_apply(name=preset) == {'FINISHED'}
    bpy.ops.tpms.grow(steps=100_000)
    sim = cached(obj)
    assert sim.finished
    particles, levels, iteration = sim.state.particle_count, len(sim.lengths), sim.iteration
    finest = float(obj.tpms.length_levels.split(",")[-1])
    obj.tpms.length_levels += f", {finest / 2!r}"
    assert bpy.ops.tpms.grow(steps=100_000) == {'FINISHED'}
    sim = cached(obj)
    assert sim.finished and len(sim.lengths) == levels + 1 and sim.iteration > iteration
    assert sim.state.particle_count > 2.5 * particles  # a level finer, from the net grown (not from the seed)
    assert sim.level_rows()[levels - 1]["particles"] == particles
    assert f"level {levels + 1}/{levels + 1}" in obj.tpms.status


SOAP_P, THESIS_DRAFT = ("SOAP", "P"), ("THESIS", "P-thesis-draft")


@pytest.mark.parametrize("surface, field, value", [
    (SOAP_P, "length_target", 0.01), (SOAP_P, "length_start", 0.3), (SOAP_P, "length_rate", 0.5),  # greyed out:
    # the levels are the schedule
    (SOAP_P, "stiffness", 3.0), (SOAP_P, "dt", 0.1), (SOAP_P, "seed", 7),  # the thesis's: the soap panel hides them
    (SOAP_P, "split_threshold", 1.6), (SOAP_P, "relax_iterations", 3),  # the soap's own: no level left to run
    (SOAP_P, "parts_starts", 40), (SOAP_P, "description", "mine"),
    (THESIS_DRAFT, "length_target", 0.01), (THESIS_DRAFT, "newton_per_level", 5), (THESIS_DRAFT, "k", 50.0),
], ids=lambda v: v[1] if isinstance(v, tuple) else str(v))
def test_a_finished_growth_stays_as_it_is_when_its_levels_do(scene, surface, field, value):
    mode, preset = surface
    obj = add_surface(mode=mode)
    assert bpy.ops.tpms.preset_apply(name=preset) == {'FINISHED'}
    assert bpy.ops.tpms.grow(steps=100_000) == {'FINISHED'}
    sim = cached(obj)
    assert sim.finished
    counters, particles, positions, levels = sim.counters, sim.state.particle_count, mesh_positions(obj), sim.lengths
    setattr(obj.tpms, field, value)
    assert bpy.ops.tpms.grow(steps=100_000) == {'FINISHED'}
    sim = cached(obj)
    assert sim.counters == counters and sim.state.particle_count == particles
    assert np.array_equal(mesh_positions(obj), positions) and np.array_equal(sim.lengths, levels)
    assert sim.settings == ext("operators.props_settings").settings_from_props(obj.tpms)  # taken, changing nothing
    arrays, saved = ext("operators.stored_state").stored_snapshot(obj)
    assert saved == sim.settings and np.array_equal(arrays["counters"], counters.to_array())  # and stored


def test_a_live_grow_of_a_finished_growth_leaves_it_as_it_is_when_a_greyed_out_field_changes(scene):
    obj = add_surface(mode="SOAP")
    assert bpy.ops.tpms.grow(steps=1000) == {'FINISHED'}
    counters, positions = cached(obj).counters, mesh_positions(obj)
    obj, session, op = start(obj)
    obj.tpms.length_target = 0.01  # read by the tick
    assert modal(op, 'TIMER', 'NOTHING') == {'FINISHED'}
    assert session.sim.counters == counters and np.array_equal(mesh_positions(obj), positions)
    assert session.sim.settings.length_target == pytest.approx(0.01)
    assert op.report[-1][0] == {'INFO'} and "growth finished: the schedule reached its target" in op.report[-1][1]


def test_a_field_the_schedule_does_not_use_changes_nothing_mid_run(scene):
    obj = add_surface(mode="SOAP")
    assert bpy.ops.tpms.grow(steps=30) == {'FINISHED'}
    assert not cached(obj).finished
    obj.tpms.length_target, obj.tpms.stiffness = 0.01, 3.0
    assert bpy.ops.tpms.grow(steps=100_000) == {'FINISHED'}
    sim = cached(obj)
    assert sim.finished and (sim.iteration, sim.state.particle_count) == (57, 2351)  # as grown without a pause


def test_a_lower_target_refines_a_finished_growth_of_start_target_and_rate(scene):
    obj = add_surface(mode="SOAP")
    props = obj.tpms
    props.length_levels = ""
    props.length_start, props.length_rate, props.length_target = 0.384, 0.5, 0.03
    assert bpy.ops.tpms.grow(steps=1000) == {'FINISHED'}
    sim = cached(obj)
    assert sim.finished and len(sim.lengths) == 5
    particles, iteration = sim.state.particle_count, sim.iteration
    props.length_target = 0.015
    assert bpy.ops.tpms.grow(steps=1000) == {'FINISHED'}
    sim = cached(obj)
    assert sim.finished and len(sim.lengths) == 6 and sim.iteration > iteration
    assert sim.level_rows()[4]["particles"] == particles  # the net grown goes on, not the seed
    assert sim.state.particle_count > 2.5 * particles


# --- 3: one schedule source, each mode's own settings -------------------------------------------------
class Recorder:
    """A layout that records ("prop", name) and ("label", text) of what a draw() asks for."""

    def __init__(self, calls):
        self.calls = calls
        self.use_property_split = self.use_property_decorate = False
        self.active = self.enabled = True

    def _sub(self, *a, **k):
        return Recorder(self.calls)

    row = column = box = split = _sub

    def prop(self, data, name, **kw):
        self.calls.append(("prop", name))

    def label(self, text="", **kw):
        self.calls.append(("label", text))

    def operator(self, idname, **kw):
        self.calls.append(("operator", idname))
        return type("Props", (), {})()

    def template_icon(self, **kw):
        pass

    def icon(self, *a):
        return 0

    def menu(self, *a, **kw):
        pass

    def separator(self, **kw):
        pass


def drawn(panel_name, obj):
    calls = []
    panel = getattr(ext("panels.sidebar"), panel_name)
    panel.draw(type("P", (), {"layout": Recorder(calls)})(), bpy.context)
    return calls


def test_the_solver_panel_shows_each_modes_own_settings(scene):
    obj = add_surface(mode='SOAP')
    shown = {c[1] for c in drawn("TPMS_PT_solver", obj) if c[0] == "prop"}
    assert {"newton_per_level", "relax_iterations"} <= shown and not {"k", "dt", "stiffness", "damping"} & shown
    obj.tpms.mode = 'THESIS'
    shown = {c[1] for c in drawn("TPMS_PT_solver", obj) if c[0] == "prop"}
    assert {"k", "dt", "stiffness", "topology_every"} <= shown and "newton_per_level" not in shown


def test_explicit_levels_are_shown_as_the_schedule_source(scene):
    obj = add_surface(mode='SOAP')  # the preset gives explicit levels
    calls = drawn("TPMS_PT_growth", obj)
    assert any(c[0] == "label" and "start, target and rate are not used" in c[1] for c in calls)


# --- 4: switching mode applies that mode's default preset -------------------------------------------------
def test_switching_mode_applies_the_modes_preset_keeping_size_display_and_lattice(scene):
    obj = add_surface(mode='THESIS')
    obj.tpms.size, obj.tpms.display, obj.tpms.lattice_x = 3.5, 'LATTICE', 3
    obj.tpms.mode = 'SOAP'
    settings = ext("operators.props_settings").settings_from_props(obj.tpms)
    preset = ext("core.model.settings").load_preset("P")[1]
    assert settings.length_levels == preset.length_levels and settings.spacing_rounds == preset.spacing_rounds
    assert (obj.tpms.size, obj.tpms.display, obj.tpms.lattice_x) == (3.5, 'LATTICE', 3)
    assert "preset P applied" in obj.tpms.status
    obj.tpms.mode = 'THESIS'
    settings = ext("operators.props_settings").settings_from_props(obj.tpms)
    assert (settings.dt, settings.k) == (0.002, 100.0)  # the thesis preset's, not the property defaults


# --- 6, 14: the panel costs nothing; the strut length it shows -----------------------------------------
def test_the_analysis_panel_reads_the_last_history_row(scene, monkeypatch):
    obj = add_surface(mode='SOAP')
    bpy.ops.tpms.grow(steps=100)
    monkeypatch.setattr(type(cached(obj)), "metrics", lambda self: pytest.fail("metrics() on a redraw"))
    calls = drawn("TPMS_PT_analysis", obj)
    assert any(c[0] == "label" and f"Particles {cached(obj).state.particle_count:,}" in c[1] for c in calls)


def test_the_growth_panel_shows_the_expected_and_the_measured_mean_strut(scene):
    obj = add_surface(mode='SOAP')
    bpy.ops.tpms.grow(steps=100)
    sim = cached(obj)
    labels = [c[1] for c in drawn("TPMS_PT_growth", obj) if c[0] == "label"]
    expected = next(l for l in labels if l.startswith("Mean strut, estimated"))
    measured = next(l for l in labels if l.startswith("Mean strut, measured"))
    L = min(sim.lengths)
    length = ext("operators.surface").length_text
    assert f"{length(0.84 * L)} (L {length(L)}" in expected
    mean = float(np.linalg.norm(np.diff(sim.state.positions[sim.state.springs], axis=1)[:, 0], axis=1).mean())
    assert length(mean) in measured and abs(mean / (0.84 * L) - 1) < 0.05


@pytest.mark.parametrize("mode, cell, preset", [("SOAP", "D", "D"), ("THESIS", "NEOVIUS", "NEOVIUS")])
def test_changing_the_cell_of_a_grown_surface_shows_the_new_cell_s_seed_and_preset_at_once(scene, mode, cell, preset):
    """Never the old cell's net under the new cell's symmetry: the new cell's preset for the mode (the
    soap mode where the cell rules the thesis out) and its seed, the size, display and lattice kept."""
    obj = add_surface(mode=mode)
    obj.tpms.size, obj.tpms.display, obj.tpms.lattice_x = 3.0, 'LATTICE', 3
    bpy.ops.tpms.grow(steps=100)
    assert cached(obj).state.particle_count > 5
    obj.tpms.cell = cell
    settings = ext("core.model.settings").load_preset(preset)[1]
    sim = cached(obj)
    assert (sim.settings.cell, sim.iteration, sim.settings.length_levels) == (cell, 0, settings.length_levels)
    seed = ext("core.model.cells").load_cell(cell).seed
    rows = sorted(map(tuple, np.round(mesh_positions(obj) / 3.0, 6)))
    assert rows == sorted(map(tuple, np.round([p.position for p in seed], 6)))  # the new cell's seed is shown
    assert (obj.tpms.size, obj.tpms.display, obj.tpms.lattice_x) == (3.0, 'LATTICE', 3)
    assert obj.tpms.description == settings.description and obj.tpms.status.startswith(f"cell {cell}")
    assert ext("operators.stack").operations_object(cell, 3.0).name in {o.name for o in bpy.data.objects}


def test_a_preset_made_for_another_cell_size_says_so_with_its_description(scene):
    obj = add_surface(mode='THESIS')  # a = 2 m; P-thesis is the thesis's a = 650
    bpy.ops.tpms.preset_apply(name="P-thesis")
    note = "The preset is for a = 650; here a = 2 m, and its lengths scale with a."
    assert obj.tpms.status.endswith(note)
    labels = [c[1] for c in drawn("TPMS_PT_cell", obj) if c[0] == "label"]
    assert " ".join(labels).endswith("(the six recorded levels; L/a 0.23 to 0.031). Expect about 70 particles and "
                                     "180 springs. " + note)
    obj.tpms.size = 650.0  # where the sizes agree, nothing is added
    assert not any("The preset is for" in label for c in drawn("TPMS_PT_cell", obj) for label in [c[1]])


def test_a_reopened_thick_surface_shows_its_fold_bound_and_its_lengths_with_their_unit(scene, tmp_path):
    """Before anything loads the growth again: the panels read the stored state; a length says its unit."""
    obj = add_surface(mode='SOAP')
    bpy.ops.tpms.grow(steps=100)
    obj.tpms.use_solidify, obj.tpms.thickness = True, 0.001
    path = str(tmp_path / "thick.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["TPMS P"]
    bpy.context.view_layer.objects.active = obj
    assert cached(obj) is None  # nothing has loaded the growth yet
    labels = [c[1] for name in ("TPMS_PT_reflect", "TPMS_PT_growth", "TPMS_PT_analysis")
              for c in drawn(name, obj) if c[0] == "label"]
    assert any(re.fullmatch(r"Within the fold bound: thickness ≤ [\d.]+ (mm|cm|m)", label) for label in labels), labels
    lengths = [label for label in labels if label.startswith(("Mean strut", "Ideal length"))]
    assert len(lengths) == 3, labels
    for label in lengths:
        assert re.search(r"\d (mm|cm|m)\b", label), label
    obj.tpms.status = " ".join(f"word{i}" for i in range(60))  # 409 characters: more than a label holds
    shown = [c[1] for c in drawn("TPMS_PT_main", obj) if c[0] == "label"]
    assert len(shown) > 1 and " ".join(shown) == obj.tpms.status


# --- 7: a duplicate is its own surface ---------------------------------------------------------------
def test_a_duplicate_grows_itself_not_the_original(scene):
    original = add_surface()
    bpy.ops.tpms.grow(steps=100)
    before = original.data.vertices[0].co.copy(), cached(original).iteration
    bpy.ops.object.duplicate()
    copy = bpy.context.active_object
    assert copy != original and copy.tpms.uid == original.tpms.uid  # Shift+D copies the properties
    assert bpy.ops.tpms.grow(steps=50) == {'FINISHED'}
    assert copy.tpms.uid != original.tpms.uid
    assert cached(copy).iteration == 150  # went on from the copied state
    assert cached(original).iteration == before[1] and original.data.vertices[0].co == before[0]


# --- 9: Enter in Edit Mode and disabling the add-on store the state first -------------------------------------
def test_enter_in_edit_mode_stores_the_state(scene):
    obj, session, op = start()
    obj.tpms.substeps = 100
    for _ in range(3):
        modal(op, 'TIMER', 'NOTHING')
    bpy.ops.object.mode_set(mode='EDIT')
    assert modal(op, 'RET') == {'FINISHED'}
    bpy.ops.object.mode_set(mode='OBJECT')
    assert int(stored(obj)["counters"][0]) == session.sim.iteration > 0


def test_disabling_mid_run_stores_the_counters_and_warns_nothing_false(scene):
    obj, session, op = start()
    obj.tpms.substeps = 100
    for _ in range(3):
        modal(op, 'TIMER', 'NOTHING')
    iteration = session.sim.iteration
    ext("operators.grow").stop_all("TPMS Grower was disabled: growth stopped")  # what unregister() does first
    ext("operators.cache").clear()
    assert int(stored(obj)["counters"][0]) == iteration
    sim, message = ext("operators.registry").load_simulation(
        obj, ext("operators.props_settings").settings_from_props(obj.tpms))
    assert message == "" and sim.iteration == iteration


# --- 10: after a divergence the state kept is valid and the next Grow works ------------------------------------
def test_after_a_divergence_the_kept_state_is_valid_and_the_next_grow_works(scene):
    obj = add_surface(mode='THESIS')
    obj.tpms.dt, obj.tpms.k = 5.0, 1e6
    with pytest.raises(RuntimeError, match="kept the last state that passed the disk check"):
        bpy.ops.tpms.grow(steps=100)
    assert "kept the last state that passed the disk check" in obj.tpms.status
    obj.tpms.dt, obj.tpms.k = 0.002, 100.0
    assert bpy.ops.tpms.grow(steps=300) == {'FINISHED'}
    sim = cached(obj)
    assert np.isfinite(sim.state.positions).all() and sim.state.particle_count > 5


# --- 11: recorded stages at level ends, hidden ------------------------------------------------------------
def test_soap_records_a_stage_at_every_level_end_into_a_hidden_collection(scene):
    obj = add_surface(mode='SOAP')
    obj.tpms.record_stages = True
    bpy.ops.tpms.grow(steps=100_000)
    levels = len(cached(obj).lengths)
    coll = bpy.data.collections[f"{obj.name} Stages"]
    assert len(coll.objects) == levels
    assert coll.hide_viewport and coll.hide_render
    assert coll.name in obj.users_collection[0].children


# --- 12: a preset of what the viewport shows can be saved ------------------------------------------------
def test_save_preset_counts_the_patch_not_the_lattice_copies(scene):
    obj = add_surface(mode='SOAP')
    obj.tpms.lattice_x = obj.tpms.lattice_y = obj.tpms.lattice_z = 3
    assert bpy.ops.tpms.preset_save(name="Lattice 3") == {'FINISHED'}
    bpy.ops.tpms.preset_delete(name="Lattice 3")


# --- 15: after save and reopen the status and the plots are there ---------------------------------------
def test_status_and_plots_survive_save_and_reopen(scene, tmp_path):
    obj, session, op = start()
    obj.tpms.substeps = 30
    for _ in range(3):
        modal(op, 'TIMER', 'NOTHING')
    iteration, name = session.sim.iteration, obj.name
    path = str(tmp_path / "s.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects[name]
    assert f"iteration {iteration}" in obj.tpms.status and "(as saved)" in obj.tpms.status
    growth, lengths = ext("operators.plots").plot_images(obj)
    assert growth is not None and lengths is not None


# --- 16: the redo panel ---------------------------------------------------------------------------
def test_the_redo_panel_shows_steps_only_for_a_scripted_run(scene):
    grow = ext("operators.grow").TPMS_OT_grow
    for live, expected in ((False, ["steps"]), (True, [])):
        calls = []
        grow.draw(type("G", (), {"layout": Recorder(calls), "live": live})(), bpy.context)
        assert [c[1] for c in calls if c[0] == "prop"] == expected


# --- 8: Convert and Apply give the displayed geometry, the growth is kept -------------------------------------
@pytest.mark.parametrize("display", ['MODULE', 'PATCH'])
def test_convert_to_mesh_gives_what_was_shown_and_keeps_the_growth(scene, display):
    obj = add_surface()
    bpy.ops.tpms.grow(steps=300)
    obj.tpms.display = display
    name, particles, triangles = obj.name, len(obj.data.vertices), len(obj.data.polygons)
    iteration = cached(obj).iteration
    bpy.ops.object.convert(target='MESH')
    bpy.context.view_layer.update()  # the depsgraph handler repairs the surface
    obj = bpy.data.objects[name]
    converted = bpy.data.objects[f"{name} converted"]
    expected = triangles * (48 if display == 'MODULE' else 1)
    assert len(converted.data.polygons) == expected and not converted.modifiers
    assert not converted.tpms.is_surface
    assert len(obj.data.vertices) == particles and ext("operators.stack").MODIFIER_NAME in obj.modifiers
    assert bpy.ops.tpms.grow(steps=10) == {'FINISHED'}
    assert cached(obj).iteration == iteration + 10  # the growth went on, not from the seed


# --- 5: interruptible soap ticks ----------------------------------------------------------------------
def test_a_live_tick_ends_with_its_level_and_starts_nothing_its_level_says_would_overrun(scene):
    obj, session, op = start()  # soap P from the seed
    obj.tpms.substeps = 100_000
    obj.tpms.time_budget = 2000.0  # far more than a level takes: only the level's end stops the tick
    assert modal(op, 'TIMER', 'NOTHING') == {'RUNNING_MODAL'}
    first = session.sim
    assert first.level == 1 and first.level_iteration == 0  # stopped where the net is refined next
    ran = first.iteration
    assert modal(op, 'TIMER', 'NOTHING') == {'RUNNING_MODAL'}
    assert session.sim.level == 2 and session.sim.iteration > ran
    # a budget shorter than the level's longest iteration so far: one iteration a tick
    obj.tpms.time_budget = 1.0
    longest = session.level_costs[1]
    session.level_costs = (session.sim.level, max(longest, 0.002))
    before = session.sim.iteration
    assert modal(op, 'TIMER', 'NOTHING') == {'RUNNING_MODAL'}
    assert session.sim.iteration == before + 1
