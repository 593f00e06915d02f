"""The surface fabrication holds its parts on (``fabrication.make_kit``'s ``reference``), chosen
here so that fabrication grows nothing itself: the cell's finest soap preset ``"{cell}-fine"``
grown at the net's size (the true minimal surface, to about 2e-6 a) when it is finer than the net,
else the net itself.  A thesis net is put on it too: its parts are made for the minimal surface,
not for the springs' error.  The fine net is grown once per cell and process."""

from __future__ import annotations

from ..model.deadline import UNLIMITED, Deadline
from ..model.errors import LimitExceeded
from ..model.settings import builtin_presets, load_preset
from ..model.state import NetState
from .fabrication.standard_lengths import Reference
from .simulation import Simulation


def net_reference(state: NetState, name: str = "the grown net") -> Reference:
    """The net ``state`` as a reference surface."""
    return Reference(state.positions, state.triangles, state.on_faces, name, state.kind, state.constraint)


def fine_reference(sim, deadline: Deadline = UNLIMITED) -> Reference:
    """The reference for the grown ``sim``: its cell's fine preset when that is finer, else its own net
    (LimitExceeded when the fine net's growth would pass ``deadline``)."""
    fine = _fine_net(sim.cell.name, deadline)
    if fine is None or fine[0].particle_count <= sim.state.particle_count:
        return net_reference(sim.state)
    state, name, size = fine
    return Reference(state.positions * (sim.size / size), state.triangles, state.on_faces,
                     f"preset {name} grown ({state.particle_count} particles)", state.kind, state.constraint)


_FINE_NETS: dict[str, tuple[NetState, str, float] | None] = {}  # by cell: the grown ones only


def _fine_net(cell_name: str, deadline: Deadline) -> tuple[NetState, str, float] | None:
    if cell_name not in _FINE_NETS:
        name = f"{cell_name}-fine"
        if name not in builtin_presets():
            _FINE_NETS[cell_name] = None
        else:
            doing = f"growing the reference surface {name}"
            deadline.phase(doing)
            sim = Simulation(load_preset(name)[1])
            try:
                sim.run(deadline=deadline)
            except LimitExceeded:
                deadline.check(doing)  # said as this phase's
                raise
            _FINE_NETS[cell_name] = (sim.state, name, sim.size)
    return _FINE_NETS[cell_name]
