"""The cell size: a new one scales the growth (kept, going on as it would have); a new surface's follows the
scene's unit."""

from dataclasses import replace

import numpy as np
import pytest

import bpy  # noqa: I001
from blender_helpers import add_surface, ext, extension, mesh_positions, scene  # noqa: F401


def cached(obj):
    return ext("operators.registry").cached(obj)


def shifted_a(new, new_size, old, old_size) -> float:
    """How far the positions over a of two states lie apart, at most."""
    return float(np.abs(new.state.positions / new_size - old.state.positions / old_size).max())


@pytest.mark.parametrize("mode, steps", [("SOAP", 30), ("THESIS", 300), ("SOAP", 1000)],
                         ids=["soap growing", "thesis growing", "soap finished"])
def test_a_new_cell_size_scales_the_growth_and_grow_goes_on_as_at_the_old_size(scene, mode, steps):
    obj = add_surface(mode=mode)
    assert bpy.ops.tpms.grow(steps=steps) == {'FINISHED'}
    sim = cached(obj)
    assert sim.finished == (steps == 1000) and sim.iteration > 0
    snapshot, settings = sim.snapshot(), sim.settings
    obj.tpms.use_solidify, obj.tpms.thickness, obj.tpms.weld = True, 0.02, True
    obj.tpms.display, obj.tpms.lattice_x, obj.tpms.lattice_y, obj.tpms.lattice_z = 'LATTICE', 2, 1, 1
    assert obj.tpms.display_effective == 'LATTICE'
    fold_bound = ext("operators.thickness").bound(obj)
    welded = mesh_positions(ext("operators.weld").helper_object(obj.tpms.uid))  # the welded solid shown
    obj.tpms.size = 4.0
    assert ext("operators.thickness").bound(obj) == pytest.approx(2.0 * fold_bound, rel=1e-9)  # the panel's
    assert np.allclose(mesh_positions(ext("operators.weld").helper_object(obj.tpms.uid)), 2.0 * welded,
                       rtol=0, atol=1e-6 * 4.0)
    resized = cached(obj)
    assert resized.size == 4.0 and resized.counters == sim.counters
    assert resized.settings == replace(settings, size=4.0)  # nothing else changes
    assert resized.state.particle_count == sim.state.particle_count
    assert np.array_equal(resized.state.triangles, sim.state.triangles)
    assert shifted_a(resized, 4.0, sim, 2.0) <= 1e-12
    assert np.array_equal(mesh_positions(obj), resized.state.positions.astype(np.float32))  # the mesh, scaled
    arrays, saved = ext("operators.stored_state").stored_snapshot(obj)
    assert saved.size == 4.0 and np.array_equal(arrays["counters"], sim.counters.to_array())  # and stored
    assert obj.tpms.thickness == pytest.approx(0.04, rel=1e-6)  # the wall keeps its share of a
    stack = ext("operators.stack")
    mod = stack.ensure_stack(obj)
    operations = stack.modifier_input(mod, stack._identifiers(mod.node_group)["Operations"])
    assert operations == stack.operations_object("P", 4.0)  # the module shown is the cell at its new size
    assert obj.tpms.status.startswith("cell size 4 m: the growth and the thickness scaled with it;")

    assert bpy.ops.tpms.grow(steps=50) == {'FINISHED'}
    grown = cached(obj)
    reference = ext("core.product.simulation").Simulation.from_snapshot(settings, snapshot)
    reference.step(50)  # the same run at the old size
    assert grown.counters == reference.counters and grown.state.particle_count == reference.state.particle_count
    assert np.array_equal(grown.net.positions, reference.net.positions)  # bit for bit, in units of a
    assert shifted_a(grown, 4.0, reference, 2.0) <= 1e-12


def test_a_mesh_edited_by_hand_is_scaled_as_it_is_and_grow_goes_on_from_it(scene):
    obj = add_surface()
    bpy.ops.tpms.grow(steps=300)
    iteration, particles = cached(obj).iteration, len(obj.data.vertices)
    edited = mesh_positions(obj)
    edited[-1] += 0.01 * 2.0  # a hand edit
    obj.data.attributes["position"].data.foreach_set("vector", edited.ravel())
    obj.tpms.size = 4.0
    assert np.allclose(mesh_positions(obj), edited * 2.0, rtol=1e-6, atol=0)
    assert bpy.ops.tpms.grow(steps=1) == {'FINISHED'}
    sim = cached(obj)
    assert "edited by hand: continuing from the mesh" in obj.tpms.status
    assert (sim.size, sim.iteration, sim.state.particle_count) == (4.0, iteration + 1, particles)


def test_in_edit_mode_the_cell_size_stays_and_the_status_says_why(scene):
    obj = add_surface()
    bpy.ops.tpms.grow(steps=100)
    positions = mesh_positions(obj)
    bpy.ops.object.mode_set(mode='EDIT')
    obj.tpms.size = 4.0
    bpy.ops.object.mode_set(mode='OBJECT')
    assert obj.tpms.size == 2.0 and cached(obj).size == 2.0 and np.array_equal(mesh_positions(obj), positions)
    assert obj.tpms.status == "leave Edit Mode to change the cell size; the cell size stays 2 m"


def test_revert_run_after_a_new_cell_size_gives_the_state_from_before_at_the_new_size(scene):
    obj = add_surface()
    bpy.ops.tpms.grow(steps=100)
    counters, positions = cached(obj).counters, cached(obj).state.positions.copy()
    bpy.ops.tpms.grow(steps=100)
    obj.tpms.size = 3.0
    assert bpy.ops.tpms.revert_run() == {'FINISHED'}
    sim = cached(obj)
    assert (sim.size, sim.counters) == (3.0, counters)
    assert np.abs(sim.state.positions / 3.0 - positions / 2.0).max() <= 1e-12
    assert np.array_equal(mesh_positions(obj), sim.state.positions.astype(np.float32))


@pytest.mark.parametrize("system, scale, unit, size", [
    ('METRIC', 1.0, 'METERS', 2.0), ('METRIC', 0.001, 'MILLIMETERS', 2000.0), ('METRIC', 0.01, 'CENTIMETERS', 200.0),
    ('IMPERIAL', 1.0, 'FEET', 2.0), ('NONE', 0.001, None, 2.0), ('METRIC', 1e-7, 'MICROMETERS', 1e6)])  # the
# largest cell the settings take
def test_a_new_surface_is_a_2_m_cell_with_a_2_cm_wall_in_every_unit_scale(scene, system, scale, unit, size):
    units = bpy.context.scene.unit_settings
    units.system, units.scale_length = system, scale
    if unit:
        units.length_unit = unit
    obj = add_surface()
    assert obj.tpms.size == pytest.approx(size, rel=1e-6) and cached(obj).size == pytest.approx(size, rel=1e-6)
    assert obj.tpms.thickness == pytest.approx(0.01 * size, rel=1e-6)
    extent = np.ptp(mesh_positions(obj), axis=0).max()
    assert 0.2 * size < extent <= 0.5 * size * (1 + 1e-6)  # the seed is a patch of that cell
    obj = add_surface(size=200.0)  # a size given: its wall is 1 % of it
    assert (obj.tpms.size, obj.tpms.thickness) == (200.0, pytest.approx(2.0, rel=1e-6))


@pytest.mark.parametrize("cached_run", [True, False], ids=["cached", "stored"])
def test_grow_scales_a_growth_whose_size_was_set_without_its_update(scene, cached_run):
    """As a driver sets it: the next Grow finds the run at the old size and goes on with it scaled."""
    obj = add_surface()
    bpy.ops.tpms.grow(steps=100)
    snapshot, settings = cached(obj).snapshot(), cached(obj).settings
    if not cached_run:
        ext("operators.cache").clear()  # a reopened file: only the stored state
    with ext("operators.props_settings").applying():
        obj.tpms.size = 4.0
    assert bpy.ops.tpms.grow(steps=50) == {'FINISHED'}
    reference = ext("core.product.simulation").Simulation.from_snapshot(settings, snapshot)
    reference.step(50)
    sim = cached(obj)
    assert sim.size == 4.0 and sim.counters == reference.counters
    assert np.array_equal(sim.net.positions, reference.net.positions)
    assert np.array_equal(mesh_positions(obj), sim.state.positions.astype(np.float32))
    assert ext("operators.stored_state").stored_snapshot(obj)[1].size == 4.0
