"""What a growth mode's engine is, and what one of its iterations reports.

A :class:`~..product.simulation.Simulation` owns what every mode shares (the cell, the net, the
schedule of ideal lengths, the counters, the random numbers, the history) and delegates one
iteration to its mode's engine (``SoapEngine`` in soap/engine.py, ``ThesisEngine`` in
thesis/engine.py).  Every engine satisfies :class:`Engine` (tests/test_engines.py checks each
against it, signatures included).

Engines compute in units of a (the cell's edge is :data:`UNIT`): they read ``sim.net``,
``sim.unit_constraints``, ``sim.levels`` and ``sim.level_length``, never the cell's size, so a run is
the same at every size.  An engine reads the simulation and never changes it: it returns new nets
(a :class:`~.state.NetState`'s arrays are read-only), and only the simulation assigns its net, moves
its counters, logs and goes to the next level.  Its random numbers it draws from ``sim.rng`` (so a
snapshot's random state resumes them); its own state (solver figures, caches) it keeps on itself.
"""

from __future__ import annotations

import enum
from typing import Protocol, runtime_checkable

import numpy as np

from .state import NetState

UNIT = 1.0  # the cell's edge in the engines' units


class Event(enum.Enum):
    ITERATED = "iterated"  # an iteration ran; its level goes on
    CHECKED = "checked"  # an iteration ran, changed the topology and its net passed the disk check
    LEVEL_ENDED = "level ended"  # an iteration ran and ended its level (the last one ends the growth)


class RunState(Protocol):
    """An engine's own run state (named fields), stored in a snapshot as one float64 vector."""

    def to_array(self) -> np.ndarray:
        """The fields as the snapshot's ``"engine"`` vector (the inverse of ``from_array``)."""
        ...

    @classmethod
    def from_array(cls, values: np.ndarray) -> "RunState":
        """The run state a snapshot's ``"engine"`` vector holds."""
        ...


@runtime_checkable
class Engine(Protocol):
    """One growth mode's iteration, as the simulation calls it (``sim``: the Simulation, read only)."""

    run_state_type: type  # the engine's RunState class: it reads a snapshot's "engine" vector

    def seed_state(self, sim) -> NetState:
        """The net to start from (in units of a)."""
        ...

    def iterate(self, sim) -> tuple[NetState, Event]:
        """One iteration from ``sim.net`` at ``sim.level`` and ``sim.level_iteration`` (the iterations
        the level has run so far): the new net and what happened."""
        ...

    def run_state(self) -> RunState:
        """The engine's own state, enough (with the net) to go on bit-identically."""
        ...

    def restore(self, run_state: RunState) -> None:
        """Go on from ``run_state`` (of :meth:`run_state`) with whatever net the simulation then has."""
        ...

    def metrics(self, sim) -> dict:
        """The figures of its mode, added to ``Simulation.metrics()``."""
        ...

    def half_turn_unfold(self, net: NetState):
        """The half-turn unfold that makes ``net`` from its solved half (``soap.engine.HalfTurnUnfold``,
        built for this net: its ``topology["image"]``, ``rotation`` and ``shift`` in units of a), or
        None when the engine solves the whole patch."""
        ...
