import subprocess
import sys
import time
from dataclasses import replace

import numpy as np
import pytest

from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.model.cells import FACE, FREE, SEGMENT
from tpms_grower.core.model.errors import SnapshotError, SolverDiverged
from tpms_grower.core.product.simulation import (HISTORY_COLUMNS, MAX_HISTORY_ROWS, Simulation, check_snapshot,
                                                 check_snapshot_sizes)


def test_snapshot_resumes_bit_identically(thesis_settings):
    straight = Simulation(thesis_settings)
    straight.step(437)
    straight.step(163)

    first = Simulation(thesis_settings)
    first.step(437)
    arrays = {k: np.array(v) for k, v in first.snapshot().items()}  # plain arrays, as stored
    assert arrays["positions"].dtype == np.float64
    resumed = Simulation.from_snapshot(thesis_settings, arrays)
    resumed.step(163)

    a, b = straight.snapshot(), resumed.snapshot()
    assert a.keys() == b.keys()
    for key in a:
        assert np.array_equal(a[key], b[key]), key


def test_same_seed_same_growth_in_two_processes(tmp_path):
    script = ("import sys, numpy as np; from tpms_grower.core.model.settings import load_preset;"
              "from tpms_grower.core.product.simulation import Simulation;"
              "s = Simulation(load_preset('P-thesis')[1]); s.run();"
              "np.save(sys.argv[1], s.state.positions)")
    for name in ("one", "two"):
        subprocess.run([sys.executable, "-c", script, str(tmp_path / name)], check=True)
    one, two = np.load(tmp_path / "one.npy"), np.load(tmp_path / "two.npy")
    assert np.array_equal(one, two)


def test_a_different_seed_grows_a_different_net(thesis_settings, grown_thesis):
    from dataclasses import replace

    other = Simulation(replace(thesis_settings, seed=1))
    other.run()
    assert other.state.particle_count != grown_thesis.state.particle_count or not np.array_equal(
        other.state.positions, grown_thesis.state.positions)


def test_divergence_stops_and_keeps_the_last_state_that_passed_the_disk_check(thesis_settings):
    from dataclasses import replace

    from tpms_grower.core.model.disk import check_disk

    sim = Simulation(replace(thesis_settings, dt=5.0, k=1e6))  # an exploding step
    with pytest.raises(SolverDiverged, match=r"diverged at iteration \d+; kept the last state that passed the "
                                             r"disk check \(iteration \d+\)"):
        sim.step(100)
    assert np.isfinite(sim.state.positions).all()
    check_disk(sim.cell, sim.state, sim.size)  # a disk, not folded in the chart: no particles piled on corners
    # the kept state grows on with sane settings
    sane = Simulation.from_snapshot(thesis_settings, sim.snapshot())
    assert sane.step(50) == 50 and np.isfinite(sane.state.positions).all()


# --- results do not depend on the cell size (the engine computes in units of a) ------------------
SIZES = (1.0, 2.0, 20.0, 650.0, 10_000.0)
RELATIVE_FIGURES = ("area_error", "area_per_unit_cell", "length_cv", "mean_length_deviation", "mirror_angle_max_deg",
                    "mean_curvature_rms_a", "boundary_distance_max_a", "constraint_residual_max_a")


@pytest.mark.parametrize("preset", ["P", "D", "P-thesis"])
def test_the_same_preset_at_every_cell_size_grows_the_same_net(preset):
    _, settings = load_preset(preset)
    runs = []
    for size in SIZES:
        sim = Simulation(replace(settings, size=size))
        sim.run()
        runs.append((size, sim, sim.metrics()))
    _, first, m0 = runs[0]
    for size, sim, m in runs[1:]:
        assert (m["particles"], m["springs"], m["triangles"]) == (m0["particles"], m0["springs"], m0["triangles"]), size
        assert np.array_equal(sim.net.triangles, first.net.triangles)
        assert np.array_equal(sim.net.positions, first.net.positions), size  # the engine's net, bit for bit
        for key in RELATIVE_FIGURES:
            assert m[key] == pytest.approx(m0[key], rel=1e-9, abs=1e-12), (size, key)  # abs: the noise of a zero
        assert m["mean_length"] / size == pytest.approx(m0["mean_length"], rel=1e-12)
        assert m["patch_area"] / size**2 == pytest.approx(m0["patch_area"], rel=1e-12)
        assert np.allclose(sim.state.positions, first.state.positions * size, rtol=0, atol=1e-15 * size)


@pytest.mark.parametrize("preset", ["P", "P-thesis"])
def test_a_resized_growth_goes_on_as_it_would_have_at_its_old_size(preset):
    """Another cell size keeps the run: the net scaled, its counters and particles, and the same growth after."""
    settings = replace(load_preset(preset)[1], size=2.0)
    sim = Simulation(settings)
    sim.step(50)
    resized = sim.with_settings(replace(settings, size=4.0))
    assert resized.counters == sim.counters and resized.state.particle_count == sim.state.particle_count
    assert np.array_equal(resized.state.triangles, sim.state.triangles)
    assert np.abs(resized.state.positions / 4.0 - sim.state.positions / 2.0).max() <= 1e-12
    col = {name: i for i, name in enumerate(HISTORY_COLUMNS)}
    old, new = np.array(sim.history), np.array(resized.history)
    for name, power in (("ideal_length", 1), ("mean_length", 1), ("patch_area", 2)):
        assert np.allclose(new[:, col[name]], old[:, col[name]] * 2.0**power, rtol=1e-12, atol=0), name
    for name in ("iteration", "particles", "area_error", "length_cv"):
        assert np.array_equal(new[:, col[name]], old[:, col[name]]), name
    sim.step(50)
    resized.step(50)
    assert resized.counters == sim.counters and np.array_equal(resized.net.positions, sim.net.positions)  # bit for bit
    assert np.abs(resized.state.positions / 4.0 - sim.state.positions / 2.0).max() <= 1e-12
    rows, reference = np.array(resized.history)[len(old):], np.array(sim.history)[len(old):]
    assert len(rows) and np.allclose(rows[:, col["patch_area"]], reference[:, col["patch_area"]] * 4.0,
                                     rtol=1e-12, atol=0)  # rows logged after, at the new size


def test_a_snapshot_saved_at_the_cells_size_resumes_in_units_of_a(thesis_settings):
    """Snapshots from before the engine computed in units of a hold lengths at the cell's size."""
    settings = replace(thesis_settings, size=650.0)
    sim = Simulation(settings)
    sim.step(300)
    old = sim.snapshot()
    del old["units_of_a"]
    for name in ("positions", "velocities", "rest_lengths"):
        old[name] = old[name] * 650.0
    resumed = Simulation.from_snapshot(settings, old)
    assert np.allclose(resumed.net.positions, sim.net.positions, rtol=1e-15, atol=1e-15)
    assert np.allclose(resumed.net.rest_lengths, sim.net.rest_lengths, rtol=1e-15)
    bad = sim.snapshot()
    bad["units_of_a"] = np.array([650.0])
    with pytest.raises(Exception, match="units_of_a"):
        Simulation.from_snapshot(settings, bad)


# --- a damaged snapshot is refused in one line before any of it is applied ---------------------------------
def level_four_of_six(thesis_settings) -> Simulation:
    sim = Simulation(thesis_settings)
    sim.step(437)
    assert (sim.level, len(sim.lengths)) == (3, 6)
    return sim


def bit_beyond_the_cell(arrays, sim):
    arrays["on_faces"][arrays["kind"] == FACE] |= 1 << 30  # the cell has no face 30


def another_face_bit(arrays, sim):
    face = int(np.flatnonzero(arrays["kind"] == FACE)[0])
    arrays["on_faces"][face] = 1 << ((int(arrays["constraint"][face]) + 1) % sim.cell.face_count)


def segment_bit_beyond_the_cell(arrays, sim):
    arrays["on_segments"][int(np.flatnonzero(arrays["kind"] == SEGMENT)[0])] |= 1 << len(sim.cell.segment_names)


def free_particle_on_a_face(arrays, sim):
    arrays["on_faces"][int(np.flatnonzero(arrays["kind"] == FREE)[0])] = 1


def free_particle_with_a_constraint(arrays, sim):
    arrays["constraint"][int(np.flatnonzero(arrays["kind"] == FREE)[0])] = 0


def last_level_counters(arrays, sim):
    arrays["counters"] = np.array([437, 5, 10, 0], np.int64)  # level 6 of 6, the net of level 4


def finished_counters(arrays, sim):
    arrays["counters"] = np.array([437, 6, 0, 1], np.int64)


def finished_before_the_end(arrays, sim):
    arrays["counters"] = np.array([437, 3, 197, 1], np.int64)


def more_rows_than_iterations(arrays, sim):
    arrays["history"] = np.repeat(arrays["history"][-1:], 439, axis=0)


def integer_column_not_a_number(arrays, sim):
    arrays["history"][-1, 0] = np.nan


@pytest.mark.parametrize("damage, message", [
    (bit_beyond_the_cell, "saved particle .* face or segment bits \\(0x4000000[0-9a-f], 0x0\\)"),
    (another_face_bit, "face or segment bits .* are not those of the cell's elements it lies on"),
    (segment_bit_beyond_the_cell, "face or segment bits"),
    (free_particle_on_a_face, "face or segment bits \\(0x1, 0x0\\)"),
    (free_particle_with_a_constraint, "a saved free or fixed particle has a constraint id"),
    (last_level_counters, "rest lengths are not the ideal length of the saved level 6 of 6"),
    (finished_counters, "rest lengths are not the ideal length of the saved level 6 of 6"),
    (finished_before_the_end, "are not a point of the 6-level schedule"),
    (more_rows_than_iterations, "history has 439 rows, not 1 to iterations \\+ 1 \\(438\\)"),
    (integer_column_not_a_number, "history's counts are not all numbers"),
])
def test_a_damaged_snapshot_is_refused_in_one_line(thesis_settings, damage, message):
    sim = level_four_of_six(thesis_settings)
    arrays = {k: np.array(v) for k, v in sim.snapshot().items()}
    damage(arrays, sim)
    with pytest.raises(SnapshotError, match=message) as refused:
        Simulation.from_snapshot(thesis_settings, arrays)
    assert len(str(refused.value).splitlines()) == 1


def test_a_huge_history_is_refused_by_its_size_before_it_is_read(thesis_settings):
    sim = level_four_of_six(thesis_settings)
    arrays = sim.snapshot()
    rows = 2_000_000  # no schedule makes them: refused from the shape, its rows never parsed
    arrays["history"] = np.broadcast_to(arrays["history"][-1], (rows, len(HISTORY_COLUMNS)))
    arrays["counters"] = np.array([3 * rows, 3, 197, 0], np.int64)  # as many iterations: only the size refuses
    started = time.perf_counter()
    refused = f"^the saved history has 2,000,000 rows, more than any growth logs \\({MAX_HISTORY_ROWS:,}\\)$"
    with pytest.raises(SnapshotError, match=refused):
        Simulation.from_snapshot(thesis_settings, arrays)
    assert time.perf_counter() - started < 5.0
    with pytest.raises(SnapshotError, match="^the saved springs has 3,000,000 rows, more than a state of 1,000 "
                                            "particles holds \\(3,000\\)$"):
        check_snapshot_sizes({"positions": (1000, 3), "springs": (3_000_000, 2)})
    check_snapshot_sizes({k: np.shape(v) for k, v in sim.snapshot().items()})  # a real state's sizes pass


def test_new_settings_keep_a_snapshot_that_passes_the_checks(thesis_settings):
    sim = level_four_of_six(thesis_settings)
    levels = thesis_settings.levels()
    finer = sim.with_settings(replace(thesis_settings, length_levels=levels[:3] + (0.07,) + levels[4:]))  # level 4
    for rest in (finer.net.rest_lengths, finer._good["rest_lengths"]):  # _good: what a divergence goes back to
        assert np.array_equal(rest, np.full(finer.net.spring_count, finer.level_length))
    check_snapshot(finer, finer._good)
