"""The engine contract (core/model/engine.py): the Protocol, named run state, engines that return new
nets, and caches that an in-place edit cannot fool."""

import inspect
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tpms_grower.core.model.cells import FACE, FREE, load_cell
from tpms_grower.core.model.constraints import CellConstraints
from tpms_grower.core.model.engine import Engine, RunState
from tpms_grower.core.model.errors import SnapshotError
from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.model.state import STATE_ARRAYS, PATCH_ARRAYS
from tpms_grower.core.product.simulation import Counters, Simulation
from tpms_grower.core.soap.engine import SoapEngine, SoapRunState
from tpms_grower.core.thesis.engine import ThesisEngine, ThesisRunState, attach_free_particles_to_faces

DATA = Path(__file__).parent / "data"
ENGINE_METHODS = {"seed_state", "iterate", "run_state", "restore", "metrics", "half_turn_unfold"}


def protocol_methods(protocol) -> dict:
    return {name: value for name, value in vars(protocol).items()
            if not name.startswith("_") and (callable(value) or isinstance(value, classmethod))}


def parameters(function) -> list:
    if isinstance(function, classmethod):
        function = function.__func__
    return [(p.name, p.kind, p.default) for p in inspect.signature(function).parameters.values()]


# --- the Protocol -------------------------------------------------------------------------------
@pytest.mark.parametrize("preset,engine_class", [("P-fast", SoapEngine), ("P-thesis", ThesisEngine)])
def test_each_engine_satisfies_the_engine_protocol(preset, engine_class):
    sim = Simulation(load_preset(preset)[1])
    engine = sim.engine
    assert type(engine) is engine_class and isinstance(engine, Engine)
    methods = protocol_methods(Engine)
    assert set(methods) == ENGINE_METHODS
    for name, method in methods.items():
        assert parameters(getattr(engine_class, name)) == parameters(method), name
    # its run state: the RunState protocol's encoding, and what run_state() gives
    run_state_type = engine_class.run_state_type
    assert isinstance(engine.run_state(), run_state_type)
    encoding = protocol_methods(RunState)
    assert set(encoding) == {"to_array", "from_array"}
    for name, method in encoding.items():
        assert parameters(inspect.getattr_static(run_state_type, name)) == parameters(method), name


def test_an_engine_of_the_old_positional_contract_is_not_an_engine():
    class Positional:  # main's contract before: scalars() / restore(values), no run_state
        run_state_type = ThesisRunState

        def seed_state(self, sim): ...
        def iterate(self, sim): ...
        def scalars(self): ...
        def restore(self, values): ...
        def metrics(self, sim): ...

    assert not isinstance(Positional(), Engine)


# --- named run state, one encoding --------------------------------------------------------------
def test_counters_are_named_and_stored_in_their_order():
    counters = Counters(iteration=437, level=3, level_iteration=197, finished=True)
    stored = counters.to_array()
    assert stored.dtype == np.int64 and stored.tolist() == [437, 3, 197, 1]
    assert Counters.from_array(stored) == counters
    with pytest.raises(ValueError, match="finished flag is not 0 or 1"):
        Counters.from_array(np.array([1, 2, 3, 2], np.int64))
    with pytest.raises(ValueError, match="not 4 integers"):
        Counters.from_array(np.array([1.0, 2, 3, 0]))


def test_the_soap_run_state_keeps_the_positional_layout_of_older_snapshots():
    fp = np.arange(6.0).reshape(2, 3) / 7
    state = SoapRunState(converged=True, since_factor=3, last_move=np.inf, mean_edge=0.25, areas=(0.5, 0.125),
                         target=np.array([1.5]), factor_positions=fp)
    # [converged, since_factor, last_move, mean_edge, #areas, #target, areas, target, has fp, fp]
    old = np.array([1, 3, np.inf, 0.25, 2, 1, 0.5, 0.125, 1.5, 1] + list(fp.ravel()), np.float64)
    assert np.array_equal(state.to_array(), old)
    back = SoapRunState.from_array(old)
    assert (back.converged, back.since_factor, back.last_move, back.mean_edge, back.areas) == \
           (True, 3, np.inf, 0.25, (0.5, 0.125))
    assert np.array_equal(back.target, [1.5]) and np.array_equal(back.factor_positions, fp)
    none = SoapRunState.from_array(np.array([0, 0, np.inf, 0, 0, 0, 0], np.float64))
    assert none.target is None and none.factor_positions is None and none.areas == ()
    assert ThesisRunState.from_array(np.array([1.0])) == ThesisRunState(settled=True)
    assert np.array_equal(ThesisRunState(settled=False).to_array(), [0.0])


@pytest.mark.parametrize("preset,first,then", [("P-fast", 11, 8), ("P-thesis", 437, 163)])
def test_a_snapshot_written_by_the_code_before_resumes_bit_identically(preset, first, then):
    """tests/data: snapshots written by commit ec72b78 (counters and the engine's vector by position)."""
    settings = load_preset(preset)[1]
    with np.load(DATA / f"snapshot_ec72b78_{preset}_{first}.npz") as stored:
        old = {k: stored[k] for k in stored.files}
    straight = Simulation(settings)
    straight.step(first)
    now = straight.snapshot()
    assert now.keys() == old.keys()
    for key in now:  # the stored layout is unchanged: the same run writes the same arrays
        assert now[key].dtype == old[key].dtype and np.array_equal(now[key], old[key], equal_nan=True), key
    resumed = Simulation.from_snapshot(settings, old)
    straight.step(then)
    resumed.step(then)
    a, b = straight.snapshot(), resumed.snapshot()
    for key in a:
        assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), key


def test_a_resumed_run_saved_before_its_first_iteration_keeps_its_target_factors():
    settings = load_preset("BATWING")[1]  # curvature sizing: the solved part has target factors
    sim = Simulation(settings)
    sim.step(1)
    assert sim.engine.run_state().target is not None
    arrays = sim.snapshot()
    again = Simulation.from_snapshot(settings, arrays).snapshot()  # saved at once (a file saved on reopening)
    for key in arrays:  # the batwing has no neck: its history logs NaN for the thesis's radius deviation
        assert np.array_equal(arrays[key], again[key], equal_nan=arrays[key].dtype.kind == "f"), key


def test_a_snapshot_whose_engine_vector_is_cut_short_is_one_line():
    settings = load_preset("P-fast")[1]
    sim = Simulation(settings)
    sim.step(3)
    arrays = sim.snapshot()
    arrays["engine"] = arrays["engine"][:5]
    with pytest.raises(SnapshotError, match="^the saved engine state does not fit the engine of the mode$"):
        Simulation.from_snapshot(settings, arrays)
    arrays = sim.snapshot()
    arrays["counters"] = np.array([3, 1, 0, 2], np.int64)
    with pytest.raises(SnapshotError, match="^the saved counters' finished flag is not 0 or 1$"):
        Simulation.from_snapshot(settings, arrays)


def test_new_settings_move_the_named_counters():
    settings = load_preset("P-thesis")[1]
    sim = Simulation(settings)
    sim.step(437)
    assert (sim.level, sim.level_iteration) == (3, 197)
    shorter = sim.with_settings(replace(settings, length_levels=settings.levels()[:2]))
    assert shorter.counters == Counters(iteration=437, level=1, level_iteration=197, finished=False)
    assert np.array_equal(shorter.net.rest_lengths, np.full(shorter.net.spring_count, settings.levels()[1]))
    fast = load_preset("P-fast")[1]
    done = Simulation(fast)
    done.run()
    longer = done.with_settings(fast.with_target(fast.levels()[-1] / 2))
    assert longer.counters == Counters(iteration=done.iteration, level=len(fast.levels()), level_iteration=0,
                                       finished=False)
    same = done.with_settings(replace(fast, length_target=0.01, split_threshold=1.6, stiffness=3.0))
    assert same.counters == done.counters and np.array_equal(same.net.positions, done.net.positions)


# --- engines never write the Simulation ---------------------------------------------------------
@pytest.mark.parametrize("preset,first", [("P-fast", 11), ("P-fast", 12), ("P-thesis", 9), ("P-thesis", 10)])
def test_an_iteration_leaves_the_simulation_as_it_was(preset, first):
    sim = Simulation(load_preset(preset)[1])
    sim.step(first)
    net, before = sim.net, sim.snapshot()
    state, _ = sim.engine.iterate(sim)
    assert sim.net is net and state is not net
    after = sim.snapshot()
    for key in STATE_ARRAYS + ("counters", "history"):  # (its random numbers come from sim.rng)
        assert np.array_equal(before[key], after[key]), key


def test_a_free_particle_reaching_a_face_is_attached_in_a_new_state():
    sim = Simulation(load_preset("P-thesis")[1])
    sim.step(20)
    net, constraints = sim.net, sim.unit_constraints
    i = int(np.flatnonzero(net.kind == FREE)[0])
    n, d = constraints.normals[0], constraints.offsets[0]
    positions = net.positions.copy()
    positions[i] -= (positions[i] @ n - d) * n  # onto face 0's plane
    state = replace(net, positions=positions)
    attached, count = attach_free_particles_to_faces(constraints, state)
    assert count == 1 and attached.kind[i] == FACE and attached.constraint[i] == 0 and attached.on_faces[i] == 1
    assert state.kind[i] == FREE and state.constraint[i] == -1  # the state it was given is unchanged
    assert i in attached.constraint_groups()[(FACE, 0)] and i not in state.constraint_groups().get((FACE, 0), [])


def test_the_simulation_gives_fabrication_the_half_turn_unfold_of_its_net():
    settings = load_preset("P-fast")[1]
    sim = Simulation(settings)
    sim.step(16)
    resumed = Simulation.from_snapshot(settings, sim.snapshot())  # its engine has not seen the net yet
    for run in (sim, resumed):
        unfold = run.half_turn_unfold()
        half = run.net.particle_count - len(unfold.topology["image"])
        assert 0 < half < run.net.particle_count
        assert np.abs(unfold.positions(run.net.positions[:half]) - run.net.positions).max() <= 1e-12
    assert Simulation(load_preset("P-thesis")[1]).half_turn_unfold() is None


# --- read-only arrays: no stale cache -----------------------------------------------------------
@pytest.mark.parametrize("preset", ["P-fast", "P-thesis"])
def test_the_net_and_the_solved_patch_cannot_be_edited_in_place(preset):
    sim = Simulation(load_preset(preset)[1])
    sim.step(9)
    for name in STATE_ARRAYS:
        with pytest.raises(ValueError, match="read-only"):
            getattr(sim.net, name)[0] = getattr(sim.net, name)[-1]
    if isinstance(sim.engine, SoapEngine):
        for name in PATCH_ARRAYS:
            array = getattr(sim.engine.patch, name)
            if array is not None:
                with pytest.raises(ValueError, match="read-only"):
                    array[0] = array[-1]


def test_a_projection_plan_is_not_reused_for_a_constraint_array_edited_in_place():
    cell = load_cell("P")
    constraints = CellConstraints(cell, 1.0)
    inside = np.array([p.position for p in cell.seed]).mean(axis=0)
    positions = np.array([inside, inside])
    kind = np.array([FACE, FACE], np.int8)
    cid = np.array([0, 0], np.int32)
    on_face = constraints.project_arrays(positions, kind, cid)
    assert np.abs(on_face @ constraints.normals[0] - constraints.offsets[0]).max() <= 1e-12
    assert np.abs(on_face - inside).max() > 1e-3  # the mean of the seed is off the face
    kind[1] = FREE  # the same array, edited: the second particle now stays where it is
    cid[1] = -1
    edited = constraints.project_arrays(positions, kind, cid)
    assert np.array_equal(edited[0], on_face[0]) and np.array_equal(edited[1], inside)


def test_the_constraint_groups_follow_a_new_kind_array():
    sim = Simulation(load_preset("P-thesis")[1])
    sim.step(20)
    net = sim.net
    free = np.flatnonzero(net.kind == FREE)
    assert len(net.constraint_groups()[(FREE, -1)]) == len(free)
    kind, cid = net.kind.copy(), net.constraint.copy()
    kind[free[0]], cid[free[0]] = FACE, 0
    edited = replace(net, kind=kind, constraint=cid)  # carries the old state's cache along
    assert len(edited.constraint_groups()[(FREE, -1)]) == len(free) - 1
    assert free[0] in edited.constraint_groups()[(FACE, 0)]
