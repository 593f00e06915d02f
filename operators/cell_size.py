"""A surface's cell size: changing it scales the growth, and a new surface's follows the scene's unit.

The run state is in units of a (core/product/simulation.py), so another cell size is the same net,
scaled: ``size_changed`` (``Object.tpms.size``'s update) writes the mesh at the new size and stores the
run resized -- same particles and counters, and a Grow goes on from there bit for bit as it would have
at the old size.  The wall thickness is scaled with it, so the shell keeps its share of a.
"""

from __future__ import annotations

from dataclasses import replace

from ..core.model.errors import GROWTH_ERRORS
from ..core.model.settings import BOUNDS
from ..core.product.simulation import Simulation
from . import registry
from .mesh_sync import read_positions
from .props_settings import applying, is_applying, kept_size
from .stored_state import StoredStateError, store_state, stored_snapshot
from .surface import figures, length_text, linked_duplicates, refresh

DEFAULT_SIZE_M = 2.0  # a new surface's cell edge a, in metres
THICKNESS_PER_SIZE = 0.01  # a new surface's wall thickness, a fraction of a


def default_size(scene) -> float:
    """A new surface's cell size in scene units: DEFAULT_SIZE_M metres whatever the scene's unit scale
    (2000 units in a millimetre scene of unit scale 0.001); 2 units where the scene has no unit system."""
    units = scene.unit_settings if scene is not None else None
    if units is None or units.system == 'NONE':
        return DEFAULT_SIZE_M
    low, high = BOUNDS["size"]  # a micrometre scene: the largest cell the settings take
    return min(max(DEFAULT_SIZE_M / units.scale_length, low), high)


def default_thickness(size: float) -> float:
    """A new surface's wall thickness for its cell size (scene units)."""
    return THICKNESS_PER_SIZE * size


def _growth(obj) -> tuple[Simulation | None, bool]:
    """(the surface's run, whether its mesh shows it): the cached run while the mesh is what was written,
    else the stored one, else the cached one; (None, False) when it has neither (or only a damaged stored
    one: the next Grow says so)."""
    sim = registry.cached(obj)
    if sim is not None and registry.mesh_matches_written(obj, sim):
        return sim, True
    try:
        stored = stored_snapshot(obj)
        if stored is not None:
            arrays, saved = stored
            stored_sim = Simulation.from_snapshot(saved, arrays)
            return stored_sim, registry.shows_state(obj, stored_sim)
    except (StoredStateError, *GROWTH_ERRORS):  # damaged: the next Grow says what is wrong
        pass
    return sim, False


def _grown_size(obj) -> float | None:
    """The cell size the surface's growth is at (cached, else stored), read without its mesh."""
    sim = registry.cached(obj)
    if sim is not None:
        return sim.size
    try:
        stored = stored_snapshot(obj)
    except StoredStateError:
        return None
    return None if stored is None else stored[1].size


def size_changed(obj) -> None:
    """The user set another cell size: the growth, its mesh and the wall thickness scaled by the ratio.
    A mesh edited by hand is scaled as it is (the next Grow goes on from it); in Edit Mode, or on a
    linked duplicate, the size goes back and the status says why."""
    props = obj.tpms
    if is_applying() or not props.is_surface:
        return
    size = kept_size(props)
    twins = linked_duplicates(obj)
    if obj.mode == 'EDIT' or twins:  # the mesh is the edit mesh's, or another surface's too
        grown = _grown_size(obj)
        if grown is not None and grown != size:
            with applying():
                props.size = grown
            problem = ("leave Edit Mode to change the cell size" if obj.mode == 'EDIT' else
                       f"{obj.name!r} shares its mesh with {twins[0].name!r} (a linked duplicate): make it single "
                       f"user to change its cell size")
            props.status = f"{problem}; the cell size stays {length_text(grown)}"
        return
    sim, shown = _growth(obj)
    if sim is None or size == sim.size:
        return
    ratio = size / sim.size
    resized = sim.with_settings(replace(sim.settings, size=size))
    registry.remember(registry.ensure_uid(obj), resized)
    if shown:
        registry.write(obj, resized)
    else:  # edited by hand: the mesh as it is, scaled, for the next Grow to go on from
        obj.data.attributes["position"].data.foreach_set("vector", (read_positions(obj.data) * ratio).ravel())
        obj.data.update()
    store_state(obj, resized)
    props.thickness = props.thickness * ratio
    refresh(obj, resized)
    props.status = (f"cell size {length_text(size)}: the growth and the thickness scaled with it; "
                    f"{figures(resized)}")
