"""Mesh <-> solver state: the object's mesh is the float32 view, its ID properties the exact state.

- Vertices are particles, edges springs, faces triangles.  Point attributes ``tpms_kind``,
  ``tpms_constraint`` and ``tpms_seam`` (on a mirror or half-turn line: a seam of the module), edge
  attribute ``tpms_rest_length``.  Positions go through the attribute API as float32 buffers;
  topology is rebuilt only when it changed.
- ``obj["tpms_state"]`` holds the snapshot of :meth:`Simulation.snapshot`: float64 arrays as
  ID-property double arrays (exact), integer arrays as their bytes viewed as int32, plus a JSON
  description of dtypes and shapes.  On load it is checked against the mesh (counts, topology,
  float32 positions); a mismatch -- a hand edit -- falls back to the mesh with the constraints
  re-projected.
- Running simulations are cached per surface id; the cache is dropped on file load.
"""

from __future__ import annotations

import json
import uuid
from dataclasses import fields

import bpy
import numpy as np

from ..core.cells import FACE, SEGMENT
from ..core.errors import SettingsError
from ..core.settings import MODES, Settings
from ..core.simulation import Simulation
from ..core.state import NetState, edges_of, element_masks

STATE_KEY = "tpms_state"
META_KEY = "tpms_state_meta"
MESH_TOLERANCE = 1e-6  # float32 view vs exact state, in units of the cell size

# uid -> Simulation; uid -> float32 positions last written (to notice hand edits mid-run)
_SIMS: dict[str, Simulation] = {}
_WRITTEN: dict[str, np.ndarray] = {}


def clear_cache() -> None:
    from . import weld

    _SIMS.clear()
    _WRITTEN.clear()
    weld.clear_cache()


def ensure_uid(obj) -> str:
    if not obj.tpms.uid:
        obj.tpms.uid = uuid.uuid4().hex
    return obj.tpms.uid


def find_object(uid: str, name_hint: str = ""):
    """The surface object with this uid (None when it was deleted); follows renames."""
    obj = bpy.data.objects.get(name_hint) if name_hint else None
    try:
        if obj is not None and obj.tpms.uid == uid:
            return obj
    except ReferenceError:
        pass
    for obj in bpy.data.objects:
        if obj.tpms.is_surface and obj.tpms.uid == uid:
            return obj
    return None


# --- settings -------------------------------------------------------------------------------
def _floats(text: str, what: str) -> tuple[float, ...]:
    text = text.strip()
    if not text:
        return ()
    try:
        return tuple(float(v) for v in text.replace(";", ",").split(",") if v.strip())
    except ValueError:
        raise SettingsError(f"{what}: {text!r} is not a comma-separated list of numbers") from None


SPECIAL = {"cell", "mode", "size", "length_levels", "ring_radii", "description"}


def _plain_fields(props) -> list:
    """Settings fields that a same-named property of ``props`` holds directly (numbers)."""
    names = props.bl_rna.properties.keys()
    return [f for f in fields(Settings) if f.name not in SPECIAL and f.name in names]


def _exact(props) -> dict:
    try:
        return json.loads(props.exact_values) if props.exact_values else {}
    except json.JSONDecodeError:
        return {}


def _float(props, name: str, exact: dict) -> float:
    """A float property as float64: the exact value applied last, while the property still shows it."""
    value = getattr(props, name)
    known = exact.get(name)
    if isinstance(known, float) and np.float32(known) == np.float32(value):
        return known
    return float(value)


def remember_exact(props, values: dict) -> None:
    exact = _exact(props)
    exact.update({k: float(v) for k, v in values.items()})
    props.exact_values = json.dumps(exact)


def settings_from_props(props) -> Settings:
    """The core Settings of an object's ``tpms`` properties (validated).

    Every Settings field with a same-named property is read from it; fields without one come from
    ``extra_settings`` (JSON, written when a preset names them), else keep the engine's default.
    """
    names = {f.name for f in fields(Settings)}
    values = {}
    if props.extra_settings.strip():
        try:
            extra = json.loads(props.extra_settings)
        except json.JSONDecodeError as exc:
            raise SettingsError(f"extra settings are not JSON ({exc})") from None
        for key, value in extra.items():
            if key in names:
                values[key] = tuple(value) if isinstance(value, list) else value
    mode = props.mode.lower()
    if mode not in MODES:
        raise SettingsError(f"mode {props.mode} is not available in this version of the engine "
                            f"(available: {', '.join(m.upper() for m in MODES)})")
    exact = _exact(props)
    values.update(cell=props.cell, mode=mode, size=_float(props, "size", exact))
    for f in _plain_fields(props):
        values[f.name] = _float(props, f.name, exact) if f.type == "float" else int(getattr(props, f.name))
    values["length_levels"] = _floats(props.length_levels, "levels")
    if "ring_radii" in names:
        values["ring_radii"] = _floats(props.ring_radii, "ring radii") if props.lengths == 'MULTIPLE' else ()
        if props.lengths == 'MULTIPLE' and not values["ring_radii"]:
            raise SettingsError("multiple lengths need ring radii (fractions of L, comma-separated)")
    elif props.lengths == 'MULTIPLE':
        raise SettingsError("multiple lengths are not available in this version of the engine")
    values["description"] = props.description
    try:
        return Settings(**{k: v for k, v in values.items() if k in names}).validated()
    except TypeError as exc:
        raise SettingsError(str(exc)) from None


def apply_settings(props, settings: Settings) -> None:
    """Write core Settings into an object's ``tpms`` properties (size kept as it is in the scene)."""
    props.cell = settings.cell.upper()
    props.mode = settings.mode.upper()
    plain = _plain_fields(props)
    for f in plain:
        setattr(props, f.name, getattr(settings, f.name))
    remember_exact(props, {f.name: getattr(settings, f.name) for f in plain if f.type == "float"})
    props.length_levels = ", ".join(repr(float(v)) for v in settings.length_levels)
    rings = tuple(getattr(settings, "ring_radii", ()))
    props.lengths = 'MULTIPLE' if rings else 'SINGLE'
    props.ring_radii = ", ".join(repr(float(v)) for v in rings)
    props.description = settings.description
    shown = SPECIAL | {f.name for f in plain}
    extra = {}
    for f in fields(Settings):
        if f.name not in shown:
            value = getattr(settings, f.name)
            extra[f.name] = list(value) if isinstance(value, tuple) else value
    props.extra_settings = json.dumps(extra) if extra else ""


# --- the stored exact state -----------------------------------------------------------------
def store_state(obj, sim: Simulation) -> None:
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


def stored_snapshot(obj):
    """(arrays, settings dict) stored with the object, or None."""
    if STATE_KEY not in obj or META_KEY not in obj:
        return None
    try:
        meta = json.loads(obj[META_KEY])
        group = obj[STATE_KEY]
        arrays = {}
        for name, (dtype, shape) in meta["arrays"].items():
            dtype = np.dtype(dtype)
            count = int(np.prod(shape))
            if count == 0:
                arr = np.zeros(shape, dtype)
            elif dtype == np.float64:
                arr = np.frombuffer(group[name], np.float64).copy()
            else:
                raw = np.frombuffer(group[name], np.int32).tobytes()
                arr = np.frombuffer(raw[: count * dtype.itemsize], dtype).copy()
            arrays[name] = arr.reshape(shape)
        return arrays, meta["settings"]
    except (KeyError, TypeError, ValueError):
        return None


def clear_state(obj) -> None:
    for key in (STATE_KEY, META_KEY):
        if key in obj:
            del obj[key]


# --- the mesh ---------------------------------------------------------------------------------
def seam_mask(cell, state: NetState) -> np.ndarray:
    """Particles on an element that a generator fixes: the vertices the module's copies share."""
    from ..core.symmetry import fixed_vertex_mask

    mask = np.zeros(state.particle_count, bool)
    for s in range(len(cell.generators)):
        mask |= fixed_vertex_mask(cell, state.on_faces, state.on_segments, s)
    return mask


def seam_normals(cell, state: NetState, positions: np.ndarray | None = None) -> np.ndarray:
    """Area-weighted vertex normals made to agree with every copy across the seams.

    (Blender's own face and vertex normals cannot be the input: with custom normals set they return
    those.)  ``positions``: the state's, or their float32 view (faster).

    A copy through a mirror sees the normal mirrored: their average lies in the mirror plane.  A copy
    through a half-turn about a line of the surface sees it turned and flipped: their average is
    perpendicular to the line.  So on each seam the normal is projected accordingly (onto the
    intersection where a vertex lies on several).
    """
    from ..core.symmetry import fixed_vertex_mask

    p = state.positions if positions is None else positions
    t = state.triangles
    a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    u, v = b - a, c - a
    corners = t.ravel()
    n = np.empty((len(p), 3))
    for k, (i, j) in enumerate(((1, 2), (2, 0), (0, 1))):
        component = u[:, i] * v[:, j] - u[:, j] * v[:, i]
        n[:, k] = np.bincount(corners, weights=np.repeat(component, 3), minlength=len(p))
    directions = []
    code = np.zeros(state.particle_count, np.int64)
    for s, (kind, element) in enumerate(cell.generator_fixed):
        if kind == "face":
            u = cell.face_normals[element]
        else:
            d = cell.segment_ends[element, 1] - cell.segment_ends[element, 0]
            u = d / np.linalg.norm(d)
        directions.append(u)
        code |= fixed_vertex_mask(cell, state.on_faces, state.on_segments, s).astype(np.int64) << s
    seam = np.flatnonzero(code)
    if len(seam):
        codes, inverse = np.unique(code[seam], return_inverse=True)
        for i, c in enumerate(codes):  # one projection per combination of seams
            span = np.array([directions[s] for s in range(len(directions)) if c >> s & 1]).T
            q, r = np.linalg.qr(span)
            q = q[:, np.abs(np.diag(r)) > 1e-9]
            v = seam[inverse == i]
            n[v] -= (n[v] @ q) @ q.T
    length = np.linalg.norm(n, axis=1)
    length[length == 0] = 1.0
    return n / length[:, None]


def topology_matches(mesh, state: NetState) -> bool:
    if len(mesh.vertices) != state.particle_count or len(mesh.polygons) != len(state.triangles) \
            or len(mesh.edges) != state.spring_count or len(mesh.loops) != 3 * len(state.triangles):
        return False
    if len(state.triangles) == 0:
        return True
    corner = np.empty(len(mesh.loops), np.int32)
    mesh.attributes[".corner_vert"].data.foreach_get("value", corner)
    return bool(np.array_equal(corner, state.triangles.ravel()))


def read_positions(mesh) -> np.ndarray:
    out = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.attributes["position"].data.foreach_get("vector", out)
    return out.reshape(-1, 3)


def _attr(mesh, name, type_, domain):
    a = mesh.attributes.get(name)
    if a is None or a.data_type != type_ or a.domain != domain:
        if a is not None:
            mesh.attributes.remove(a)
        a = mesh.attributes.new(name, type_, domain)
    return a


def write_mesh(mesh, sim: Simulation, force_topology: bool = False, normals: bool = True) -> bool:
    """The state into the mesh; returns True when the topology was rebuilt."""
    state = sim.state
    pos32 = np.ascontiguousarray(state.positions, np.float32)
    rebuild = force_topology or not topology_matches(mesh, state)
    if rebuild:
        mesh.clear_geometry()
        n, t = state.particle_count, len(state.triangles)
        mesh.vertices.add(n)
        mesh.edges.add(state.spring_count)
        mesh.loops.add(3 * t)
        mesh.polygons.add(t)
        mesh.attributes["position"].data.foreach_set("vector", pos32.ravel())
        mesh.attributes[".edge_verts"].data.foreach_set("value", np.ascontiguousarray(state.springs, np.int32).ravel())
        if t:
            mesh.attributes[".corner_vert"].data.foreach_set("value",
                                                             np.ascontiguousarray(state.triangles, np.int32).ravel())
            mesh.polygons.foreach_set("loop_start", np.arange(0, 3 * t, 3, dtype=np.int32))
        mesh.update(calc_edges=True)
        _attr(mesh, "tpms_kind", 'INT', 'POINT').data.foreach_set("value", state.kind.astype(np.int32))
        _attr(mesh, "tpms_constraint", 'INT', 'POINT').data.foreach_set("value", state.constraint.astype(np.int32))
        _attr(mesh, "tpms_seam", 'BOOLEAN', 'POINT').data.foreach_set("value", seam_mask(sim.cell, state))
        sharp = mesh.attributes.get("sharp_face")
        if sharp is not None:
            mesh.attributes.remove(sharp)
        if len(mesh.edges) == state.spring_count:
            _attr(mesh, "tpms_rest_length", 'FLOAT', 'EDGE').data.foreach_set(
                "value", state.rest_lengths.astype(np.float32))
    else:
        mesh.attributes["position"].data.foreach_set("vector", pos32.ravel())
        if "tpms_rest_length" in mesh.attributes:
            mesh.attributes["tpms_rest_length"].data.foreach_set("value", state.rest_lengths.astype(np.float32))
        mesh.update()
    if normals and len(state.triangles):
        set_normals(mesh, seam_normals(sim.cell, state, pos32))
    elif not normals:
        clear_normals(mesh)
    return rebuild


FREE_NORMALS = bpy.app.version >= (4, 5, 0)  # custom normals as a float3 "custom_normal" attribute


def clear_normals(mesh) -> None:
    a = mesh.attributes.get("custom_normal")
    if a is not None:
        mesh.attributes.remove(a)


def needs_seam_normals(obj, triangles: int) -> bool:
    """Custom normals matter only where copies meet on screen: the live (unwelded) module or lattice."""
    from .stack import effective_display

    props = obj.tpms
    return not props.weld and effective_display(props, triangles) != "PATCH"


def set_normals(mesh, normals: np.ndarray) -> None:
    """Per-vertex custom normals: a point attribute where Blender has free normals, else the old API."""
    normals = np.ascontiguousarray(normals, np.float32)
    if FREE_NORMALS:
        a = mesh.attributes.get("custom_normal")
        if a is None or a.domain != 'POINT' or a.data_type != 'FLOAT_VECTOR':
            if a is not None:
                mesh.attributes.remove(a)
            a = mesh.attributes.new("custom_normal", 'FLOAT_VECTOR', 'POINT')
        a.data.foreach_set("vector", normals.ravel())
    else:
        mesh.normals_split_custom_set_from_vertices(normals)


def mesh_matches_written(obj, sim: Simulation) -> bool:
    """Whether the mesh still is what the extension wrote (no hand edit, no undo in between)."""
    mesh = obj.data
    if not topology_matches(mesh, sim.state):
        return False
    written = _WRITTEN.get(obj.tpms.uid)
    pos = read_positions(mesh)
    if written is None:
        written = sim.state.positions.astype(np.float32)
    return bool(np.array_equal(pos, written))


def write(obj, sim: Simulation, force_topology: bool = False) -> bool:
    rebuilt = write_mesh(obj.data, sim, force_topology, needs_seam_normals(obj, len(sim.state.triangles)))
    _WRITTEN[ensure_uid(obj)] = sim.state.positions.astype(np.float32)
    return rebuilt


# --- getting the simulation of an object -----------------------------------------------------
def state_from_mesh(obj, sim: Simulation) -> NetState:
    """A state read back from a hand-edited mesh: its vertices and triangles, constraints re-projected."""
    mesh = obj.data
    n = len(mesh.vertices)
    pos = read_positions(mesh).astype(np.float64)
    kind = np.zeros(n, np.int32)
    cid = np.full(n, -1, np.int32)
    if "tpms_kind" in mesh.attributes:
        mesh.attributes["tpms_kind"].data.foreach_get("value", kind)
    if "tpms_constraint" in mesh.attributes:
        mesh.attributes["tpms_constraint"].data.foreach_get("value", cid)
    tris = []
    for poly in mesh.polygons:
        v = list(poly.vertices)
        tris += [[v[0], v[i], v[i + 1]] for i in range(1, len(v) - 1)]
    tris = np.array(tris, np.int32).reshape(-1, 3)
    size = sim.size
    kind8 = kind.astype(np.int8)
    on_faces, on_segments = element_masks(sim.cell, kind8, cid, pos / size)
    springs = edges_of(tris) if len(tris) else np.empty((0, 2), np.int32)
    state = NetState(positions=pos, velocities=np.zeros_like(pos), kind=kind8, constraint=cid,
                     on_faces=on_faces, on_segments=on_segments, triangles=tris, springs=springs,
                     rest_lengths=np.full(len(springs), sim.ideal_length))
    state.positions = sim.constraints.project(state, pos)
    # fixed particles keep their place in the cell: re-derive their masks there
    fixed = kind8 == 1
    if fixed.any():
        state.on_faces, state.on_segments = element_masks(sim.cell, kind8, cid, state.positions / size)
    return state


def load_simulation(obj, settings: Settings):
    """(Simulation, message): from the cache, the stored exact state, the hand-edited mesh, or the seed."""
    uid = ensure_uid(obj)
    if any(other != obj and other.tpms.uid == uid for other in bpy.data.objects):
        obj.tpms.uid = uid = uuid.uuid4().hex  # a duplicated surface: its own id, its own run
    sim = _SIMS.get(uid)
    if sim is not None and sim.settings.cell == settings.cell and sim.size == settings.size \
            and sim.settings.mode == settings.mode and mesh_matches_written(obj, sim):
        if sim.settings != settings:
            sim = resettle(sim, settings)
            _SIMS[uid] = sim
        return sim, ""
    stored = stored_snapshot(obj)
    message = ""
    arrays = None
    if stored is not None:
        arrays, saved = stored
        same = saved.get("cell", "").upper() == settings.cell.upper() and saved.get("mode") == settings.mode \
            and float(saved.get("size", -1)) == settings.size
        if not same:
            arrays, message = None, "cell, mode or size changed: started again from the seed"
        else:
            try:
                sim = Simulation.from_snapshot(settings, arrays)
            except Exception as exc:  # written by another version, or damaged
                arrays, message = None, f"the stored state could not be read ({exc})"
            else:
                if topology_matches(obj.data, sim.state) and np.array_equal(
                        read_positions(obj.data), sim.state.positions.astype(np.float32)):
                    _SIMS[uid] = sim
                    _WRITTEN[uid] = sim.state.positions.astype(np.float32)
                    return sim, ""
                message = "the mesh was edited by hand"
    if message and not message.startswith("cell") and len(obj.data.vertices):
        base = sim if arrays is not None else Simulation(settings)
        if arrays is None:
            arrays = base.snapshot()
        try:
            state = state_from_mesh(obj, base)
            arrays = dict(arrays)
            for name in ("positions", "velocities", "kind", "constraint", "on_faces", "on_segments",
                         "triangles", "springs", "rest_lengths"):
                arrays[name] = getattr(state, name)
            sim = Simulation.from_snapshot(settings, arrays)
        except Exception as exc:  # the edited mesh is no longer a patch of the cell
            raise SettingsError(f"{message} and the mesh is no longer a valid patch ({exc}); use Reset") from None
        message += ": continuing from the mesh, constraints re-projected"
        write(obj, sim, force_topology=True)
        store_state(obj, sim)
        _SIMS[uid] = sim
        return sim, message
    sim = Simulation(settings)
    _SIMS[uid] = sim
    write(obj, sim, force_topology=True)
    store_state(obj, sim)
    return sim, message


def resettle(sim: Simulation, settings: Settings) -> Simulation:
    """The same run state under changed settings (same cell, size and mode)."""
    arrays = sim.snapshot()
    levels = len(settings.levels())
    counters = arrays["counters"].copy()
    if counters[1] >= levels:
        counters[1] = levels - 1
        counters[3] = 0
    arrays["counters"] = counters
    new = Simulation.from_snapshot(settings, arrays)
    if new.level < len(new.lengths) and not new.finished:
        new.state.rest_lengths[:] = new.ideal_length if not getattr(settings, "ring_radii", ()) \
            else new.state.rest_lengths
    return new


def reset_simulation(obj, settings: Settings) -> Simulation:
    uid = ensure_uid(obj)
    sim = Simulation(settings)
    _SIMS[uid] = sim
    write(obj, sim, force_topology=True)
    store_state(obj, sim)
    return sim


def cached(obj):
    return _SIMS.get(obj.tpms.uid) if obj.tpms.uid else None


def forget(uid: str) -> None:
    _SIMS.pop(uid, None)
    _WRITTEN.pop(uid, None)


__all__ = ["settings_from_props", "apply_settings", "load_simulation", "write", "store_state", "FACE", "SEGMENT"]
