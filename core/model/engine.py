"""What a growth mode's engine is, and what one of its iterations reports.

A :class:`~.simulation.Simulation` owns what every mode shares (the cell, the state, the schedule of
ideal lengths, the counters, the random numbers, the history) and delegates one iteration to its
mode's engine (``ThesisEngine`` in thesis.py, ``SoapEngine`` in soap.py).  An engine has:

Engines compute in units of a (the cell's edge is :data:`UNIT`): they read ``sim.net``,
``sim.unit_constraints``, ``sim.levels`` and ``sim.level_length``, never the cell's size, so a run is
the same at every size.

- ``seed_state(sim) -> NetState``: the net to start from;
- ``iterate(sim) -> (NetState, Event)``: one iteration from ``sim.net`` at ``sim.level`` and
  ``sim.level_iteration`` (the iterations the level has run so far): the new state and what
  happened.  The engine reads the simulation and never changes it: the simulation moves its
  counters, logs and goes to the next level;
- ``scalars()`` / ``restore(values)``: its own float64 run state, for snapshots;
- ``metrics(sim)``: the figures of its mode, added to ``Simulation.metrics()``.
"""

from __future__ import annotations

import enum

UNIT = 1.0  # the cell's edge in the engines' units


class Event(enum.Enum):
    ITERATED = "iterated"  # an iteration ran; its level goes on
    CHECKED = "checked"  # an iteration ran, changed the topology and its net passed the disk check
    LEVEL_ENDED = "level ended"  # an iteration ran and ended its level (the last one ends the growth)

