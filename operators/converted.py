"""Object › Convert › Mesh and Apply Modifier on a surface: what it showed becomes a plain mesh object,
and the surface keeps its growth.

The stack shows the module and the lattice as instances, which Convert and Apply drop: left alone, the
surface would end as an empty mesh without its modifiers and the next Grow would start from the seed.
So a surface found without its TPMS modifier is repaired from its stored exact state: the structure it
displayed (patch, welded module or lattice, as Bake makes it, with the surface's materials) goes into
a new plain object '<name> converted', and the surface gets its mesh and its stack back.
"""

from __future__ import annotations

import bpy

from ..core.model.errors import GROWTH_ERRORS
from ..core.product.simulation import Simulation
from ..core.product.structure import patch_mesh
from . import registry, stack
from .bake import bake_objects, carry_materials, plain_mesh
from .stored_state import StoredStateError, stored_snapshot
from .surface import library_problem

_repairing: list = []  # non-empty while a repair runs: the depsgraph handler does not re-enter


def repair_converted() -> list[str]:
    """Repair every surface that lost its TPMS modifier; the names of the plain objects made."""
    if _repairing:
        return []
    _repairing.append(True)
    try:
        return [name for obj in list(bpy.data.objects) if _lost_its_stack(obj) for name in _repair(obj)]
    finally:
        _repairing.pop()


def _lost_its_stack(obj) -> bool:
    return obj.type == 'MESH' and obj.tpms.is_surface and stack.MODIFIER_NAME not in obj.modifiers \
        and not library_problem(obj)  # library data: read-only here, nothing to repair


def _repair(obj) -> list[str]:
    try:
        stored = stored_snapshot(obj)
        if stored is None:
            return []
        sim = Simulation.from_snapshot(stored[1], stored[0])  # what it showed: the run as it was saved
    except (StoredStateError, *GROWTH_ERRORS):  # nothing to repair from: the surface is what it is
        return []
    shown = obj.tpms.display_effective or obj.tpms.display
    if shown == 'PATCH':
        made = [bpy.data.objects.new(f"{obj.name} patch", plain_mesh(f"{obj.name} patch", patch_mesh(sim.state)))]
        carry_materials(obj, made[0].data)
        made[0].matrix_world = obj.matrix_world.copy()
        (obj.users_collection[0] if obj.users_collection else bpy.context.scene.collection).objects.link(made[0])
    else:
        thickness = float(obj.tpms.thickness) if obj.tpms.use_solidify else 0.0
        made = bake_objects(obj, sim, shown, False, thickness)
    made[0].name = f"{obj.name} converted"
    registry.remember(registry.ensure_uid(obj), sim)
    registry.write(obj, sim, force_topology=True)
    stack.ensure_stack(obj)
    stack.update_stack(obj, len(sim.state.triangles))
    obj.tpms.status = (f"Convert or Apply on a TPMS surface: what it showed is the mesh object '{made[0].name}'; "
                       f"the surface and its growth are kept")
    return [made[0].name]
