"""The extension's run-time caches, in one place: entries per surface (its uid) and kind.

Kinds: ``"simulation"`` (the running Simulation), ``"written"`` (the float32 positions last written,
to notice hand edits), ``"welded"`` (the welded view's seam map).  Nothing here is saved with the
file: :func:`clear` runs on file load and on unregister, :func:`forget` when a surface is reset, :func:`drop` when its welded view is no longer shown.
"""

from __future__ import annotations

_ENTRIES: dict[tuple[str, str], object] = {}


def get(uid: str, kind: str):
    return _ENTRIES.get((uid, kind))


def put(uid: str, kind: str, value) -> None:
    _ENTRIES[(uid, kind)] = value


def drop(uid: str, kind: str) -> None:
    """One entry of one surface (none is fine)."""
    _ENTRIES.pop((uid, kind), None)


def forget(uid: str) -> None:
    """Every entry of one surface."""
    for key in [k for k in _ENTRIES if k[0] == uid]:
        del _ENTRIES[key]


def clear() -> None:
    _ENTRIES.clear()
