"""The modal grower driven headless: ``TPMS_OT_grow.modal()`` called with timer, key and navigation events."""

from types import SimpleNamespace

import numpy as np
import pytest

import bpy  # noqa: I001
from blender_helpers import Event, Reports, add_surface, ext, extension, mesh_positions, scene  # noqa: F401


def start(obj=None):
    """A running grow as the viewport would start it (the operator instance is a stand-in)."""
    obj = obj or add_surface()
    grow = ext("operators.grow")
    session = grow.GrowSession(bpy.context, obj, timed=True)
    grow.RUNNING.append(session)
    op = SimpleNamespace(_session=session, report=Reports())
    return obj, session, op


def modal(op, kind, value='PRESS'):
    return ext("operators.grow").TPMS_OT_grow.modal(op, bpy.context, Event(kind, value))


def test_timer_ticks_grow_the_mesh_within_the_budget(scene):
    obj, session, op = start()
    obj.tpms.time_budget = 5.0
    obj.tpms.substeps = 40
    for _ in range(5):
        assert modal(op, 'TIMER', 'NOTHING') == {'RUNNING_MODAL'}
    assert 0 < session.sim.iteration <= 200
    assert len(obj.data.vertices) == session.sim.state.particle_count
    assert np.array_equal(mesh_positions(obj), session.sim.state.positions.astype(np.float32))
    assert "particles" in obj.tpms.status and "area error" in obj.tpms.status


def test_navigation_and_selection_pass_through(scene):
    obj, session, op = start()
    for kind in ('MIDDLEMOUSE', 'WHEELUPMOUSE', 'WHEELDOWNMOUSE', 'LEFTMOUSE', 'MOUSEMOVE', 'TRACKPADPAN',
                 'NUMPAD_5', 'SPACE', 'A'):
        assert modal(op, kind) == {'PASS_THROUGH'}, kind
    assert modal(op, 'ESC', 'RELEASE') == {'PASS_THROUGH'}
    assert session.sim.iteration == 0


@pytest.mark.parametrize("key", ['ESC', 'RET'])
def test_esc_and_enter_keep_the_run_and_revert_run_goes_back(scene, key):
    obj = add_surface()
    bpy.ops.tpms.grow(steps=150)
    before = ext("operators.registry").cached(obj).snapshot()
    before_mesh = mesh_positions(obj).copy()
    obj, session, op = start(obj)
    obj.tpms.substeps = 100
    for _ in range(4):
        modal(op, 'TIMER', 'NOTHING')
    assert session.sim.iteration > 150
    assert modal(op, key) == {'FINISHED'}  # kept, one undo step
    stored, _ = ext("operators.stored_state").stored_snapshot(obj)
    assert np.array_equal(stored["positions"], session.sim.net.positions)
    assert session not in ext("operators.grow").RUNNING and obj.tpms.status.startswith("growth kept")
    tooltip = bpy.ops.tpms.grow.get_rna_type().description  # says what the key just did
    assert "Enter or Esc stops and keeps what grew" in tooltip and "cancel" not in tooltip.lower()
    assert bpy.ops.tpms.revert_run() == {'FINISHED'}  # back to before the run, without undo
    sim = ext("operators.registry").cached(obj)
    for name, arr in before.items():
        assert np.array_equal(arr, sim.snapshot()[name]), name
    assert np.array_equal(mesh_positions(obj), before_mesh)


@pytest.mark.parametrize("apply,reason", [
    (lambda: bpy.ops.tpms.preset_apply(name="P-thesis-draft"), "a preset was applied: growth stopped"),
    (lambda: bpy.ops.tpms.reset(), "the surface was reset: growth stopped"),
])
def test_a_preset_or_a_reset_mid_run_stops_it_saying_so(scene, apply, reason):
    obj, session, op = start()
    obj.tpms.substeps = 40
    modal(op, 'TIMER', 'NOTHING')
    assert session.sim.iteration > 0
    assert apply() == {'FINISHED'}
    assert modal(op, 'TIMER', 'NOTHING') == {'CANCELLED'}
    assert op.report == [({'WARNING'}, reason)]
    assert session not in ext("operators.grow").RUNNING
    assert len(obj.data.vertices) == 5 and ext("operators.registry").cached(obj).iteration == 0  # the seed stays


def test_right_click_passes_through_and_the_panel_buttons_pause_and_stop(scene):
    obj, session, op = start()
    assert modal(op, 'RIGHTMOUSE') == {'PASS_THROUGH'}
    assert bpy.ops.tpms.grow_pause() == {'FINISHED'} and session.paused
    modal(op, 'TIMER', 'NOTHING')
    assert session.sim.iteration == 0
    assert bpy.ops.tpms.grow_pause() == {'FINISHED'} and not session.paused
    modal(op, 'TIMER', 'NOTHING')
    assert session.sim.iteration > 0
    assert bpy.ops.tpms.grow_stop() == {'FINISHED'}
    assert modal(op, 'TIMER', 'NOTHING') == {'FINISHED'}
    stored, _ = ext("operators.stored_state").stored_snapshot(obj)
    assert np.array_equal(stored["positions"], session.sim.net.positions)
    assert not bpy.ops.tpms.grow_stop.poll()


def test_enter_finishes_and_keeps_the_state(scene):
    obj, session, op = start()
    for _ in range(3):
        modal(op, 'TIMER', 'NOTHING')
    assert modal(op, 'RET') == {'FINISHED'}
    stored, _ = ext("operators.stored_state").stored_snapshot(obj)
    assert np.array_equal(stored["positions"], session.sim.net.positions)
    assert ext("operators.grow").TPMS_OT_grow.bl_options >= {'REGISTER', 'UNDO'}


def test_pause_key_pauses_and_resumes(scene):
    obj, session, op = start()
    assert ext("operators.grow").PAUSE_KEY not in ('SPACE',)
    assert modal(op, 'P') == {'RUNNING_MODAL'}
    modal(op, 'TIMER', 'NOTHING')
    assert session.sim.iteration == 0
    modal(op, 'P')
    modal(op, 'TIMER', 'NOTHING')
    assert session.sim.iteration > 0


def test_edit_mode_pauses_and_never_writes_the_mesh(scene):
    obj, session, op = start()
    modal(op, 'TIMER', 'NOTHING')
    iteration = session.sim.iteration
    bpy.ops.object.mode_set(mode='EDIT')
    assert modal(op, 'TIMER', 'NOTHING') == {'RUNNING_MODAL'}
    assert session.sim.iteration == iteration
    bpy.ops.object.mode_set(mode='OBJECT')
    assert modal(op, 'TIMER', 'NOTHING') == {'RUNNING_MODAL'}
    assert session.sim.iteration > iteration


def test_a_vertex_edited_by_hand_mid_run_stops_with_a_message(scene):
    obj, session, op = start()
    modal(op, 'TIMER', 'NOTHING')
    pos = mesh_positions(obj)
    pos[0] += 0.1
    obj.data.attributes["position"].data.foreach_set("vector", pos.ravel())
    assert modal(op, 'TIMER', 'NOTHING') == {'CANCELLED'}
    assert "Reset" in op.report[-1][1] and "Reset" in obj.tpms.status


def test_deleted_and_renamed_objects(scene):
    obj, session, op = start()
    obj.name = "Renamed"
    assert modal(op, 'TIMER', 'NOTHING') == {'RUNNING_MODAL'}
    assert session.sim.iteration > 0
    bpy.data.objects.remove(obj)
    assert modal(op, 'TIMER', 'NOTHING') == {'CANCELLED'}
    assert "deleted" in op.report[-1][1]


def test_a_file_load_stops_the_run(scene):
    obj, session, op = start()
    modal(op, 'TIMER', 'NOTHING')
    bpy.ops.wm.read_homefile(use_empty=True)  # runs the persistent load_pre handler
    assert modal(op, 'TIMER', 'NOTHING') == {'CANCELLED'}
    assert "file was loaded" in op.report[-1][1]
    assert session not in ext("operators.grow").RUNNING


def test_a_setting_changed_mid_run_takes_effect_at_the_next_tick(scene):
    obj, session, op = start()
    modal(op, 'TIMER', 'NOTHING')
    obj.tpms.k = 42.0
    modal(op, 'TIMER', 'NOTHING')
    assert session.sim.settings.k == 42.0
    iteration = session.sim.iteration
    obj.tpms.size = 3.0  # the run goes on, scaled
    assert modal(op, 'TIMER', 'NOTHING') == {'RUNNING_MODAL'}
    assert session.sim.size == 3.0 and session.sim.iteration > iteration
    assert np.array_equal(mesh_positions(obj), session.sim.state.positions.astype(np.float32))


def test_growth_stops_by_itself_at_the_target(scene):
    obj, session, op = start()
    obj.tpms.substeps = 100000
    obj.tpms.time_budget = 2000.0
    results = [modal(op, 'TIMER', 'NOTHING') for _ in range(20)]
    assert {'FINISHED'} in results and session.sim.finished


def test_the_add_on_disabled_mid_run_stops_it(scene):
    obj, session, op = start()
    modal(op, 'TIMER', 'NOTHING')
    ext("operators.grow").stop_all("TPMS Grower was disabled: growth stopped")  # what unregister() does first
    assert modal(op, 'TIMER', 'NOTHING') == {'CANCELLED'}
    assert "disabled" in op.report[-1][1]


def test_invoke_in_background_runs_execute(scene):
    obj = add_surface()
    assert bpy.ops.tpms.grow('INVOKE_DEFAULT', steps=120) == {'FINISHED'}
    assert ext("operators.registry").cached(obj).iteration == 120
