"""The engine's errors: each message is one line for the user."""


class SettingsError(ValueError):
    """Settings or a preset that cannot be used."""


class CellError(ValueError):
    """A cell name or cell file that cannot be used."""


class TopologyError(RuntimeError):
    """The net is not a triangulated disk."""


class SolverDiverged(RuntimeError):
    """The state became non-finite; the simulation is back at the last state that passed the disk check."""


class SnapshotError(ValueError):
    """Arrays that cannot be a saved state of this cell and schedule (damaged, or from elsewhere)."""


class LimitExceeded(RuntimeError):
    """The growth passed a cap (``max_particles``, a time limit); the state before it is kept."""


# What a growth raises for its user (each message one line): the CLI and the operators report these.
GROWTH_ERRORS = (SettingsError, CellError, SnapshotError, TopologyError, SolverDiverged, LimitExceeded)
