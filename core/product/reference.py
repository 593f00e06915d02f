"""The surface fabrication holds its parts on (``fabrication.make_kit``'s ``reference``), chosen
here so that fabrication grows nothing itself: the cell's finest soap preset ``"{cell}-fine"``
grown at the net's size (the true minimal surface, to about 2e-6 a) when it is finer than the net,
else the net itself.  A thesis net is put on it too: its parts are made for the minimal surface,
not for the springs' error.  The fine net is grown once per cell and process."""

from __future__ import annotations

from functools import lru_cache

from ..model.settings import builtin_presets, load_preset
from ..model.state import NetState
from .fabrication.standard_lengths import Reference
from .simulation import Simulation


def net_reference(state: NetState, name: str = "the grown net") -> Reference:
    """The net ``state`` as a reference surface."""
    return Reference(state.positions, state.triangles, state.on_faces, name, state.kind, state.constraint)


def fine_reference(sim) -> Reference:
    """The reference for the grown ``sim``: its cell's fine preset when that is finer, else its own net."""
    fine = _fine_net(sim.cell.name)
    if fine is None or fine[0].particle_count <= sim.state.particle_count:
        return net_reference(sim.state)
    state, name, size = fine
    return Reference(state.positions * (sim.size / size), state.triangles, state.on_faces,
                     f"preset {name} grown ({state.particle_count} particles)", state.kind, state.constraint)


@lru_cache(maxsize=4)
def _fine_net(cell_name: str) -> tuple[NetState, str, float] | None:
    name = f"{cell_name}-fine"
    if name not in builtin_presets():
        return None
    _, settings = load_preset(name)
    sim = Simulation(settings)
    sim.run()
    return sim.state, name, sim.size
