"""The exact state stored with the object: the simulation's snapshot in its ID properties.

``obj["tpms_state"]`` holds the snapshot of :meth:`Simulation.snapshot`: float64 arrays as
ID-property double arrays (exact), integer arrays as their bytes viewed as int32, and
``obj["tpms_state_meta"]`` a JSON description of dtypes and shapes with the settings.
"""

from __future__ import annotations

import json

import numpy as np

STATE_KEY = "tpms_state"
META_KEY = "tpms_state_meta"


def store_state(obj, sim) -> None:
    """The simulation's snapshot into the object's ID properties (exact float64 and rng state)."""
    snap = sim.snapshot()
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
    settings = sim.settings.to_json_dict()
    obj[STATE_KEY] = {k: (v.tolist() if v.size == 0 else v) for k, v in store.items()}
    obj[META_KEY] = json.dumps({"arrays": meta, "settings": settings})


class StoredStateError(ValueError):
    """The stored state is there but cannot be read (damaged, or written by something else)."""


ALLOWED_DTYPES = {"<f8", "<i8", "<i4", "|i1", "<u8"}


def stored_snapshot(obj):
    """(arrays, settings dict) stored with the object, or None when there is none; StoredStateError
    (one line) when it is there but cannot be read -- every array's bytes must fill its stated shape."""
    if STATE_KEY not in obj and META_KEY not in obj:
        return None
    try:
        meta = json.loads(obj[META_KEY])
        group = obj[STATE_KEY]
        arrays = {}
        for name, (dtype, shape) in meta["arrays"].items():
            if dtype not in ALLOWED_DTYPES or not isinstance(shape, list) or len(shape) > 2 \
                    or not all(type(n) is int and 0 <= n < 2**31 for n in shape):
                raise StoredStateError(f"array {name!r} has an unknown type or shape")
            dtype = np.dtype(dtype)
            count = int(np.prod(shape))
            if count == 0:
                arr = np.zeros(shape, dtype)
            elif dtype == np.float64:
                arr = np.frombuffer(group[name], np.float64).copy()
            else:
                raw = np.frombuffer(group[name], np.int32).tobytes()
                if len(raw) < count * dtype.itemsize:
                    raise StoredStateError(f"array {name!r} is shorter than its shape")
                arr = np.frombuffer(raw[: count * dtype.itemsize], dtype).copy()
            if arr.size != count:
                raise StoredStateError(f"array {name!r} has {arr.size} values for its shape {shape}")
            arrays[name] = arr.reshape(shape)
        settings = meta["settings"]
        if not isinstance(settings, dict):
            raise StoredStateError("its settings are not an object")
        return arrays, settings
    except StoredStateError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, RecursionError) as exc:
        raise StoredStateError(f"{type(exc).__name__}: {str(exc)[:120]}") from None


