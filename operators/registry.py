"""The simulation registry: each surface's running Simulation, found from its object.

A surface is known by its uid (``obj.tpms.uid``).  Its Simulation comes from the cache, else from
the exact state stored with the object, else from its hand-edited mesh (constraints re-projected),
else from the seed; every write of the mesh records the float32 positions written, so a hand edit
or an undo in between is noticed.
"""

from __future__ import annotations

import uuid

import bpy
import numpy as np

from ..core.model.errors import SettingsError
from ..core.model.settings import Settings
from ..core.product.simulation import Simulation
from ..core.model.state import STATE_ARRAYS
from . import cache
from .display import needs_seam_normals
from .mesh_sync import read_net, read_positions, topology_matches, write_mesh
from .stored_state import StoredStateError, store_state, stored_snapshot


def ensure_uid(obj) -> str:
    if not obj.tpms.uid:
        obj.tpms.uid = uuid.uuid4().hex
    return obj.tpms.uid


def find_object(uid: str, name_hint: str = ""):
    """The surface object with this uid (None when it was deleted); follows renames."""
    obj = bpy.data.objects.get(name_hint) if name_hint else None
    try:
        if obj is not None and obj.tpms.uid == uid:
            return obj
    except ReferenceError:
        pass
    for obj in bpy.data.objects:
        if obj.tpms.is_surface and obj.tpms.uid == uid:
            return obj
    return None


def cached(obj) -> Simulation | None:
    return cache.get(obj.tpms.uid, "simulation") if obj.tpms.uid else None


def remember(uid: str, sim: Simulation) -> None:
    cache.put(uid, "simulation", sim)


def mesh_matches_written(obj, sim: Simulation) -> bool:
    """Whether the mesh still is what the extension wrote (no hand edit, no undo in between)."""
    mesh = obj.data
    if not topology_matches(mesh, sim.state):
        return False
    written = cache.get(obj.tpms.uid, "written")
    if written is None:
        written = sim.state.positions.astype(np.float32)
    return bool(np.array_equal(read_positions(mesh), written))


def write(obj, sim: Simulation, force_topology: bool = False) -> bool:
    """The simulation's state into the object's mesh; True when the topology was rebuilt."""
    rebuilt = write_mesh(obj.data, sim.cell, sim.state, force_topology,
                         needs_seam_normals(obj.tpms, len(sim.state.triangles)))
    cache.put(ensure_uid(obj), "written", sim.state.positions.astype(np.float32))
    return rebuilt


def shows_state(obj, sim: Simulation) -> bool:
    """Whether the object's mesh is the simulation's net as written (topology and float32 positions)."""
    return topology_matches(obj.data, sim.state) and np.array_equal(
        read_positions(obj.data), sim.state.positions.astype(np.float32))


def shown_simulation(obj) -> Simulation | None:
    """The surface's simulation for a panel to read: the cached one, else (a reopened file) its stored
    exact state while the mesh is that state, remembered; nothing is written to the file's data, as a
    panel's draw must not.  None when neither is there."""
    sim = cached(obj)
    if sim is not None or not obj.tpms.uid:
        return sim
    try:
        stored = stored_snapshot(obj)
        if stored is None:
            return None
        sim = Simulation.from_snapshot(stored[1], stored[0])
    except Exception:  # damaged, or another version's: the next Grow says so
        return None
    if not shows_state(obj, sim):
        return None
    remember(obj.tpms.uid, sim)
    cache.put(obj.tpms.uid, "written", sim.state.positions.astype(np.float32))
    return sim


def load_simulation(obj, settings: Settings) -> tuple[Simulation, str]:
    """(Simulation, message): from the cache, the stored exact state, the hand-edited mesh, or the seed."""
    uid = ensure_uid(obj)
    if any(other != obj and other.tpms.uid == uid for other in bpy.data.objects):
        obj.tpms.uid = uid = uuid.uuid4().hex  # a duplicated surface: its own id, its own run
    sim = cached(obj)
    if sim is not None and sim.settings.cell == settings.cell and sim.settings.mode == settings.mode \
            and mesh_matches_written(obj, sim):
        if sim.settings != settings:
            shown, sim = sim, sim.with_settings(settings)
            remember(uid, sim)
            _written_if_resized(obj, shown, sim)
        return sim, ""
    message = ""
    arrays = None
    try:
        stored = stored_snapshot(obj)
    except StoredStateError as exc:
        stored, message = None, f"the stored state could not be read ({exc})"
    if stored is not None:
        arrays, saved = stored
        if (saved.cell.upper(), saved.mode) != (settings.cell.upper(), settings.mode):
            arrays, message = None, "cell or mode changed: started again from the seed"
        else:
            try:  # a state of the settings it was saved with (the mesh is at its size), then of those now
                saved_sim = Simulation.from_snapshot(saved, arrays)
                shown = shows_state(obj, saved_sim)
                sim = saved_sim.with_settings(settings) if saved_sim.settings != settings else saved_sim
            except Exception as exc:  # written by another version, or damaged
                arrays, message = None, f"the stored state could not be read ({exc})"
            else:
                if shown:
                    remember(uid, sim)
                    cache.put(uid, "written", saved_sim.state.positions.astype(np.float32))
                    _written_if_resized(obj, saved_sim, sim)
                    return sim, ""
                message = "the mesh was edited by hand"
    if message and not message.startswith("cell") and len(obj.data.vertices):
        try:
            if arrays is None:  # the saved run is lost: the mesh, at the level its spacing matches
                sim = Simulation.from_net(settings, *read_net(obj.data))
            else:  # the saved run goes on with the edited mesh (at the size it was saved with)
                state = saved_sim.state_from_net(*read_net(obj.data))
                arrays = sim.snapshot()  # its counters under the surface's settings
                for name in STATE_ARRAYS:
                    arrays[name] = getattr(state, name)
                sim = Simulation.from_snapshot(settings, arrays)
        except Exception as exc:  # the edited mesh is no longer a patch of the cell
            raise SettingsError(f"{message} and the mesh is no longer a valid patch ({exc}); use Reset") from None
        message += ": continuing from the mesh, constraints re-projected"
        obj.tpms.status = message
        write(obj, sim, force_topology=True)
        store_state(obj, sim)
        remember(uid, sim)
        return sim, message
    return reset_simulation(obj, settings), message


def _written_if_resized(obj, shown: Simulation, sim: Simulation) -> None:
    """The run ``sim`` that follows the one the mesh shows: at another cell size (set where the size's
    update did not scale it, as by a driver) its mesh written and its state stored at the new size."""
    if sim.size != shown.size:
        write(obj, sim)
        store_state(obj, sim)


def reset_simulation(obj, settings: Settings) -> Simulation:
    """The surface back at its seed: a new Simulation, its mesh and stored state."""
    uid = ensure_uid(obj)
    cache.forget(uid)
    sim = Simulation(settings)
    remember(uid, sim)
    write(obj, sim, force_topology=True)
    store_state(obj, sim)
    return sim
