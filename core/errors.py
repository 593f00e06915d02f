"""The engine's errors: each message is one line for the user."""


class SettingsError(ValueError):
    """Settings or a preset that cannot be used."""


class CellError(ValueError):
    """A cell name or cell file that cannot be used."""


class TopologyError(RuntimeError):
    """The net is not a triangulated disk."""


class SolverDiverged(RuntimeError):
    """The state became non-finite; the last good state is kept."""
