"""The exact state stored with the object: the simulation's snapshot in its ID properties.

``obj["tpms_state"]`` holds the snapshot of :meth:`Simulation.snapshot`: float64 arrays as
ID-property double arrays (exact), integer arrays as their bytes viewed as int32, and
``obj["tpms_state_meta"]`` a JSON description of dtypes and shapes with the settings.
"""

from __future__ import annotations

import json

import numpy as np

from ..core.model.errors import SettingsError, SnapshotError
from ..core.model.settings import PRESET_SCHEMA_VERSION, settings_from_dict
from ..core.product.simulation import SNAPSHOT_KEYS, check_snapshot_sizes

STATE_KEY = "tpms_state"
META_KEY = "tpms_state_meta"
SETTINGS_SOURCE = "of the stored state"  # settings_from_dict's name for them, left out of its messages


def store_state(obj, sim) -> None:
    """The simulation's snapshot into the object's ID properties (exact float64 and rng state)."""
    store_arrays(obj, sim.snapshot(), sim.settings.to_json_dict())


def store_arrays(obj, snap: dict, settings: dict) -> None:
    """Snapshot arrays and the settings (a JSON object) into the object's ID properties."""
    meta = {}
    store = {}
    for name, arr in snap.items():
        arr = np.ascontiguousarray(arr)
        meta[name] = [arr.dtype.str, list(arr.shape)]
        if arr.dtype == np.float64:
            store[name] = arr.ravel() if arr.size else np.zeros(0)
        else:
            raw = arr.tobytes()
            raw += b"\0" * (-len(raw) % 4)
            store[name] = np.frombuffer(raw, np.int32)
    obj[STATE_KEY] = {k: (v.tolist() if v.size == 0 else v) for k, v in store.items()}
    obj[META_KEY] = json.dumps({"arrays": meta, "settings": settings})


class StoredStateError(ValueError):
    """The stored state is there but cannot be read (damaged, or written by something else)."""


ALLOWED_DTYPES = {"<f8", "<i8", "<i4", "|i1", "<u8"}


def stored_snapshot(obj):
    """(arrays, Settings) stored with the object, or None when there is none; StoredStateError (one line)
    when it is there but cannot be read -- every array's stated shape within what a growth holds
    (checked before any array is read), its bytes filling that shape, the settings valid."""
    if STATE_KEY not in obj and META_KEY not in obj:
        return None
    try:
        meta = json.loads(obj[META_KEY])
        group = obj[STATE_KEY]
        described = {name: entry for name, entry in meta["arrays"].items() if name in SNAPSHOT_KEYS}
        for name, (dtype, shape) in described.items():
            if dtype not in ALLOWED_DTYPES or not isinstance(shape, list) or len(shape) > 2 \
                    or not all(type(n) is int and 0 <= n < 2**31 for n in shape):
                raise StoredStateError(f"array {name!r} has an unknown type or shape")
        check_snapshot_sizes({name: tuple(shape) for name, (_, shape) in described.items()})  # before reading
        arrays = {}
        for name, (dtype, shape) in described.items():
            dtype = np.dtype(dtype)
            count = int(np.prod(shape))
            if count == 0:
                arrays[name] = np.zeros(shape, dtype)
                continue
            stored = group[name]
            words = count if dtype == np.float64 else -(-count * dtype.itemsize // 4)  # int32 words
            if len(stored) != words:  # counted before it is read
                raise StoredStateError(f"array {name!r} has {len(stored)} stored values for its shape {shape}")
            if dtype == np.float64:
                arr = np.frombuffer(stored, np.float64).copy()
            else:
                arr = np.frombuffer(np.frombuffer(stored, np.int32).tobytes()[: count * dtype.itemsize], dtype).copy()
            arrays[name] = arr.reshape(shape)
        settings = meta["settings"]
        if not isinstance(settings, dict):
            raise StoredStateError("its settings are not an object")
        try:
            return arrays, settings_from_dict({**settings, "schema_version": PRESET_SCHEMA_VERSION}, SETTINGS_SOURCE)
        except SettingsError as exc:
            raise StoredStateError(f"its settings: {str(exc).removeprefix(f'preset {SETTINGS_SOURCE}: ')}") from None
    except StoredStateError:
        raise
    except SnapshotError as exc:
        raise StoredStateError(str(exc)) from None
    except (KeyError, TypeError, ValueError, AttributeError, RecursionError) as exc:
        raise StoredStateError(f"{type(exc).__name__}: {str(exc)[:120]}") from None


