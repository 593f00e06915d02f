"""Kaleidoscopic cells as data: loaded from ``core/model/cells/<name>.json``, read-only.

A cell is added by data alone: its JSON in ``core/model/cells/`` (or in the ``cells/`` folder of a folder
named by the environment variable ``TPMS_DATA``, several separated by the path separator) and its
presets; every list of cells (the CLI's ``--cell``, the Blender cell menu) comes from
:func:`available_cells`.  docs/cells.md describes the keys.

A cell is described in units of the cube edge ``a`` (``a = 1``); :func:`load_cell` scales nothing,
callers multiply by their size.  Faces are convex polygons with outward normals (pointing away
from the cell's interior); segments are straight cell edges or lines of the surface.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from .errors import CellError
from .files import DataFileError, data_folders, json_files, printable, read_text
from .group import group_closure
from .mesh import closest_on_segment

CELL_DIR = Path(__file__).with_name("cells")
CELL_SIZE_LIMIT = 1_000_000  # bytes: the shipped cells have 2-5 kB

# Particle kinds (the ``kind`` array of a state).
FREE, FIXED, FACE, SEGMENT = 0, 1, 2, 3

# A point lies on a plane or line of the cell when it is this close (units of a).
ON_ELEMENT_TOLERANCE = 1e-9
# Bounds a cell file must keep: the closure of its group costs up to GROUP_ORDER_LIMIT products per
# generator, and a particle's element mask holds one bit per face and segment in an int64.
GROUP_ORDER_LIMIT = 1536
ELEMENT_LIMIT = 62
# The operations are dyadic in units of a (entries 0, +-1, +-1/2, ..., multiples of 2^-DYADIC_BITS):
# snapped to that grid, every product in the group closure is exact.
DYADIC_BITS = 20


@dataclass(frozen=True)
class SeedParticle:
    name: str
    position: np.ndarray
    kind: int
    constraint: int
    on_feature_line: bool


@dataclass(frozen=True)
class CurvatureGrid:
    """The solved part in its curvature-line coordinates (curvature_grid.py): a convex polygon whose
    sides are axis-parallel (on a mirror) or diagonal (on a straight line of the surface)."""
    corners: np.ndarray  # (m, 2): the corners, each on the lattice of spacing 1/divisor
    side_bits: np.ndarray  # (m,) int64: the element mask bit of side i (corner i to corner i + 1)
    divisor: int  # the smallest grid divisions that put every corner on the lattice


# a curvature grid's corners lie on a lattice of spacing 1/k for some k up to this
GRID_DIVISOR_LIMIT = 64


@dataclass(frozen=True)
class Cell:
    name: str
    title: str
    reference_area: float  # area per cubic cell of edge 1
    copies_per_unit_cell: int
    face_names: tuple[str, ...]
    face_polygons: tuple[np.ndarray, ...]  # each (k, 3), counter-clockwise seen from outside
    face_normals: np.ndarray  # (nf, 3) unit, outward
    face_offsets: np.ndarray  # (nf,) with normal . x = offset on the face
    face_is_mirror: np.ndarray  # (nf,) bool
    segment_names: tuple[str, ...]
    segment_ends: np.ndarray  # (ns, 2, 3)
    segment_mirror_mask: np.ndarray  # (ns,) bit f set when the segment lies on the mirror f
    feature_line: int  # segment index, -1 when the cell has none
    seed: tuple[SeedParticle, ...]
    seed_triangles: np.ndarray  # (t, 3) indices into seed, counter-clockwise on the base plane
    chart: tuple[tuple[int, int], ...]  # face pairs of the straightened chart; empty: the base plane
    base_normal: np.ndarray
    base_u: np.ndarray
    base_v: np.ndarray
    generators: tuple[np.ndarray, ...]  # 4x4 affine maps
    generator_fixed: tuple[tuple[str, int], ...]  # ("face", f) or ("segment", s) each generator fixes
    group_order: int
    module_box: np.ndarray  # (2, 3)
    lattice_period: float
    neck: dict | None
    corner_check: dict | None
    surface_lines: int = 0  # bit s set when segment s is a straight line of the surface
    half_turn_line: int = -1  # segment about which the half-turn maps the patch onto itself, -1: none
    half_seed_triangles: np.ndarray | None = None  # seed triangles of one half (indices into seed)
    placement_point: np.ndarray | None = None  # a point of the patch that places each copy in the module box
    thesis_unavailable: str | None = None  # why the thesis's projected Delaunay cannot grow this patch
    curvature_grid: CurvatureGrid | None = None  # the solved part in curvature-line coordinates; None: unknown

    @property
    def face_count(self) -> int:
        return len(self.face_names)

    @property
    def mirror_bits(self) -> int:
        """Bit f set when face f is a mirror of the surface."""
        return int(sum(1 << f for f in range(self.face_count) if self.face_is_mirror[f]))

    def face_index(self, name: str) -> int:
        return self.face_names.index(name)

    def segment_index(self, name: str) -> int:
        return self.segment_names.index(name)

    def faces_containing(self, point: np.ndarray, tol: float = ON_ELEMENT_TOLERANCE) -> int:
        """Bit mask of the faces whose polygon contains ``point`` (units of a)."""
        mask = 0
        for f, polygon in enumerate(self.face_polygons):
            if abs(self.face_normals[f] @ point - self.face_offsets[f]) <= tol and _in_polygon(
                point, polygon, self.face_normals[f], tol
            ):
                mask |= 1 << f
        return mask

    def segments_containing(self, point: np.ndarray, tol: float = ON_ELEMENT_TOLERANCE) -> int:
        """Bit mask of the segments that contain ``point`` (units of a)."""
        mask = 0
        for s, (p0, p1) in enumerate(self.segment_ends):
            if np.linalg.norm(closest_on_segment(point[None], p0, p1)[0] - point) <= tol:
                mask |= 1 << s
        return mask


def _in_polygon(point, polygon, normal, tol) -> bool:
    for i in range(len(polygon)):
        edge = polygon[(i + 1) % len(polygon)] - polygon[i]
        if np.cross(edge, point - polygon[i]) @ normal < -tol:
            return False
    return True


def reflection_matrix(normal: np.ndarray, offset: float) -> np.ndarray:
    """4x4 reflection in the plane ``normal . x = offset`` (unit normal)."""
    n = np.asarray(normal, float)
    m = np.eye(4)
    m[:3, :3] -= 2.0 * np.outer(n, n)
    m[:3, 3] = 2.0 * offset * n
    return m


def half_turn_matrix(point: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """4x4 half-turn about the line through ``point`` with direction ``direction``."""
    u = np.asarray(direction, float) / np.linalg.norm(direction)
    r = 2.0 * np.outer(u, u) - np.eye(3)
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = np.asarray(point, float) - r @ point
    return m


def element_permutations(cell: "Cell", matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where an affine map of the cell onto itself sends each face and segment (index arrays);
    ValueError when it sends one onto none."""
    rot, shift = matrix[:3, :3], matrix[:3, 3]
    faces = np.empty(cell.face_count, np.int64)
    for f, poly in enumerate(cell.face_polygons):
        image = poly @ rot.T + shift
        match = [g for g in range(cell.face_count)
                 if np.allclose(image @ cell.face_normals[g], cell.face_offsets[g], atol=1e-9)]
        if len(match) != 1:
            raise ValueError(f"the half-turn does not map face {cell.face_names[f]!r} onto a face")
        faces[f] = match[0]
    segments = np.empty(len(cell.segment_names), np.int64)
    for s, ends in enumerate(cell.segment_ends):
        image = ends @ rot.T + shift
        match = [t for t, other in enumerate(cell.segment_ends)
                 if np.allclose(image, other, atol=1e-9) or np.allclose(image, other[::-1], atol=1e-9)]
        if len(match) != 1:
            raise ValueError(f"the half-turn does not map segment {cell.segment_names[s]!r} onto a segment")
        segments[s] = match[0]
    return faces, segments


def data_files(builtin: Path, kind: str) -> dict[str, Path]:
    """Name -> file of the JSON files in ``builtin`` and in the folder ``kind`` ("cells", "presets")
    of each folder named by ``TPMS_DATA``; names compare case-insensitively, and a built-in file wins
    over a data folder's of the same name in any case (files.shadowed lists the ones left out)."""
    return json_files(data_folders(builtin, kind))


def _cell_files() -> dict[str, Path]:
    return data_files(CELL_DIR, "cells")


DEFAULT_CELL = "P"


def available_cells() -> list[str]:
    """Every cell's name, as menus list them: the default cell first, then by name."""
    return sorted(_cell_files(), key=lambda name: (name != DEFAULT_CELL, name.lower(), name))


def cell_name(name: str) -> str:
    """The cell's own spelling of ``name`` (case-insensitive); CellError when there is no such cell."""
    by_lower = {n.lower(): n for n in available_cells()}
    if not isinstance(name, str) or name.lower() not in by_lower:
        raise CellError(f"unknown cell {name!r}; available: {', '.join(map(printable, available_cells()))}")
    return by_lower[name.lower()]


def load_cell(name: str) -> Cell:
    """The cell called ``name`` (case-insensitive), e.g. ``"P"``."""
    return _load(cell_name(name))


@lru_cache(maxsize=None)
def _load(name: str) -> Cell:
    path = _cell_files()[name]
    try:
        text = read_text(path, CELL_SIZE_LIMIT, f"cell file {printable(path.name)}")
    except DataFileError as exc:
        raise CellError(str(exc)) from None
    try:
        data = json.loads(text)
        if not isinstance(data, dict):
            raise ValueError("it must hold one JSON object")
        if data.get("name") != path.stem:  # the group and the presets find a cell by its name
            raise ValueError(f"its name {data.get('name')!r} is not its file's name {path.stem!r}")
        cell = _build_cell(data)
        group_closure(cell)  # the group closes on the cell, in group_order operations
        if cell.half_turn_line >= 0:  # the solved half's image is a half of the same cell
            p0, p1 = cell.segment_ends[cell.half_turn_line]
            element_permutations(cell, half_turn_matrix(p0, p1 - p0))
        return cell
    except (KeyError, TypeError, ValueError, IndexError, OverflowError, RecursionError, np.linalg.LinAlgError) as exc:
        reason = f"{exc.args[0]!r} is missing" if isinstance(exc, KeyError) and exc.args else str(exc)
        raise CellError(f"cell file {printable(path.name)} is malformed: {printable(_one_line(reason))}") from None


def _one_line(text: str, limit: int = 300) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit] + "..."


def _vector(value, what: str, length: int = 3) -> np.ndarray:
    """``value`` as ``length`` finite numbers; ValueError naming ``what`` else."""
    if not isinstance(value, list) or len(value) != length or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise ValueError(f"{what} must be a list of {length} numbers")
    out = np.asarray(value, float)
    if not np.isfinite(out).all() or np.abs(out).max(initial=0.0) > 1e6:
        raise ValueError(f"{what} must be finite numbers of size at most 1e6")
    return out


def _number(value, what: str, low: float = -1e6, high: float = 1e6, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) \
            or not low <= value <= high or (positive and value <= 0):
        raise ValueError(f"{what} must be a {'positive ' if positive else ''}number in [{low:g}, {high:g}]")
    return float(value)


def _names(value, what: str, known) -> list:
    """``value`` as a list of names of ``known``."""
    if not isinstance(value, list) or not all(isinstance(v, str) and v in known for v in value):
        raise ValueError(f"{what} must be a list of names among {sorted(known)}")
    return value


def _mapping(value, what: str) -> dict:
    if not isinstance(value, dict) or not value:
        raise ValueError(f"{what} must be a non-empty object")
    return value


def _build_cell(data: dict) -> Cell:
    """The cell of a file's JSON object, every key checked (ValueError, TypeError or KeyError naming
    what is wrong)."""
    for key in ("name", "title"):
        if not isinstance(data[key], str) or not data[key].strip() or len(data[key]) > 200:
            raise ValueError(f"{key} must be a non-empty text of at most 200 characters")
    points = {k: _vector(v, f"point {k!r}") for k, v in _mapping(data["points"], "points").items()}
    faces = _mapping(data["faces"], "faces")
    segments = _mapping(data["segments"], "segments")
    face_names = tuple(faces)
    segment_names = tuple(segments)
    if len(face_names) + len(segment_names) > ELEMENT_LIMIT:
        raise ValueError(f"a cell has at most {ELEMENT_LIMIT} faces and segments together")
    for name, face in faces.items():
        if not isinstance(face, dict) or not isinstance(face.get("mirror"), bool):
            raise ValueError(f"face {name!r} must be an object with \"points\" and \"mirror\" (true or false)")
        if len(_names(face["points"], f"face {name!r}'s points", points)) < 3:
            raise ValueError(f"face {name!r} needs at least 3 points")
    for name, pair in segments.items():
        if len(_names(pair, f"segment {name!r}", points)) != 2 or np.linalg.norm(points[pair[0]] - points[pair[1]]) < 1e-6:
            raise ValueError(f"segment {name!r} must name two distinct points")
    interior = np.mean([points[p] for f in faces.values() for p in f["points"]], axis=0)

    polygons, normals, offsets = [], [], []
    for name in face_names:
        poly = np.array([points[p] for p in faces[name]["points"]])
        normal = np.cross(poly[1] - poly[0], poly[2] - poly[0])
        if np.linalg.norm(normal) < 1e-9:
            raise ValueError(f"face {name!r}: its first three points are on one line")
        normal /= np.linalg.norm(normal)
        if normal @ (interior - poly[0]) > 0:  # make it outward, polygon counter-clockwise
            normal, poly = -normal, poly[::-1].copy()
        _check_convex_polygon(name, poly, normal)
        polygons.append(poly)
        normals.append(normal)
        offsets.append(normal @ poly[0])
    normals = np.array(normals)
    offsets = np.array(offsets)
    if ((interior @ normals.T - offsets) > -1e-9).any():
        raise ValueError("the faces bound no convex cell (their points' centre is not inside every face)")

    ends = np.array([[points[a], points[b]] for a, b in segments.values()])
    mirrors = [faces[n]["mirror"] for n in face_names]
    # a segment's particles lie on the mirrors that contain it (P's OE: two); the faces that are no
    # mirror only bound the free particles, so a line on one, two or none of them is the same line
    seg_mirror_mask = np.zeros(len(segment_names), np.int64)
    for s, (p0, p1) in enumerate(ends):
        for f in range(len(face_names)):
            if mirrors[f] and all(abs(normals[f] @ p - offsets[f]) <= ON_ELEMENT_TOLERANCE for p in (p0, p1)):
                seg_mirror_mask[s] |= 1 << f

    seed = []
    if not isinstance(data["seed"], list) or not 3 <= len(data["seed"]) <= 1000:
        raise ValueError("seed must be a list of 3 to 1000 particles")
    for entry in data["seed"]:
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise ValueError("each seed particle must be an object with a \"name\"")
        c = entry["constraint"]
        at = _vector(entry["at"], f"seed {entry['name']!r}'s position")
        if c == "free":
            kind, cid = FREE, -1
        elif c == "fixed":
            kind, cid = FIXED, -1
        elif isinstance(c, dict) and c.get("segment") in segment_names:
            kind, cid = SEGMENT, segment_names.index(c["segment"])
            if np.linalg.norm(closest_on_segment(at[None], *ends[cid])[0] - at) > ON_ELEMENT_TOLERANCE:
                raise ValueError(f"seed {entry['name']!r} is not on its segment {c['segment']!r}")
        elif isinstance(c, dict) and c.get("face") in face_names:
            kind, cid = FACE, face_names.index(c["face"])
            if abs(normals[cid] @ at - offsets[cid]) > ON_ELEMENT_TOLERANCE:
                raise ValueError(f"seed {entry['name']!r} is not on its face {c['face']!r}")
        else:
            raise ValueError(f"seed {entry['name']!r}: constraint must be \"free\", \"fixed\", "
                             f"{{\"face\": <a face>}} or {{\"segment\": <a segment>}}")
        if (at @ normals.T - offsets > ON_ELEMENT_TOLERANCE).any():
            raise ValueError(f"seed {entry['name']!r} is outside the cell")
        seed.append(SeedParticle(entry["name"], at, kind, cid, bool(entry.get("on_feature_line", False))))
    seed_names = [p.name for p in seed]
    if len(set(seed_names)) != len(seed_names):
        raise ValueError("seed particles need distinct names")
    seed_tris = _triangles(data["seed_triangles"], "seed_triangles", seed_names, [p.position for p in seed])

    generators, fixed = [], []
    snap = lambda m: np.round(m * 2.0**DYADIC_BITS) / 2.0**DYADIC_BITS  # checked dyadic: exact products
    if not isinstance(data["generators"], list) or not data["generators"]:
        raise ValueError("generators must be a non-empty list")
    for g in data["generators"]:
        if isinstance(g, dict) and g.get("mirror") in face_names:
            f = face_names.index(g["mirror"])
            if not mirrors[f]:  # the welding finds a mirror's particles by their mirror bits
                raise ValueError(f"generator {g!r}: face {g['mirror']!r} is no mirror")
            matrix = reflection_matrix(normals[f], offsets[f])
            fixed.append(("face", f))
        elif isinstance(g, dict) and g.get("half_turn") in segment_names:
            s = segment_names.index(g["half_turn"])
            matrix = half_turn_matrix(ends[s, 0], ends[s, 1] - ends[s, 0])
            fixed.append(("segment", s))
        else:
            raise ValueError(f"generator {_one_line(repr(g), 80)}: must be {{\"mirror\": <a mirror face>}} "
                             f"or {{\"half_turn\": <a segment>}}")
        _check_dyadic(g, matrix)
        generators.append(snap(matrix))

    base = _mapping(data["base_plane"], "base_plane")
    base_normal, base_u, base_v = (_vector(base[k], f"base_plane's {k}") for k in ("normal", "u", "v"))
    if np.linalg.norm(base_normal) < 1e-9 or np.linalg.norm(np.cross(base_u, base_v)) < 1e-9:
        raise ValueError("base_plane needs a non-zero normal and two directions u, v that span a plane")
    feature = data.get("feature_line")
    if feature is not None and feature not in segment_names:
        raise ValueError(f"feature_line must name a segment among {list(segment_names)}")
    lines = _names(data.get("surface_lines", [feature] if feature else []), "surface_lines", segment_names)
    half = data.get("half_patch")
    if half is not None and not (isinstance(half, dict) and half.get("line") in segment_names):
        raise ValueError("half_patch must be an object whose \"line\" names a segment")
    chart = data.get("chart", [])
    if not isinstance(chart, list) or not all(isinstance(pair, list) and len(_names(pair, "chart", face_names)) == 2
                                              and pair[0] != pair[1] for pair in chart):
        raise ValueError("chart must be a list of pairs of distinct faces")
    order = data["group_order"]
    if isinstance(order, bool) or not isinstance(order, int) or not 1 <= order <= GROUP_ORDER_LIMIT:
        raise ValueError(f"group_order must be a whole number from 1 to {GROUP_ORDER_LIMIT}")
    copies = data["copies_per_unit_cell"]
    if isinstance(copies, bool) or not isinstance(copies, int) or not 1 <= copies <= 100 * GROUP_ORDER_LIMIT:
        raise ValueError(f"copies_per_unit_cell must be a whole number from 1 to {100 * GROUP_ORDER_LIMIT}")
    box = data["module_box"]
    if not isinstance(box, list) or len(box) != 2:
        raise ValueError("module_box must be [[low x, y, z], [high x, y, z]]")
    box = np.array([_vector(box[0], "module_box's low corner"), _vector(box[1], "module_box's high corner")])
    if not (box[1] - box[0] > 1e-6).all():
        raise ValueError("module_box's high corner must exceed its low corner in x, y and z")
    period = _number(data["lattice_period"], "lattice_period", 1e-6, 1e6, positive=True)
    placement = data.get("placement_point")
    neck, check = data.get("neck"), data.get("corner_check")
    if neck is not None:
        if not isinstance(neck, dict) or neck.get("face") not in face_names:
            raise ValueError("neck must be an object whose \"face\" names a face")
        _vector(neck["center"], "neck's center")
        _number(neck["radius"], "neck's radius", positive=True)
    if check is not None:
        _check_corner_check(check, segment_names)
    unavailable = data.get("thesis_unavailable")
    if unavailable is not None and not isinstance(unavailable, str):
        raise ValueError("thesis_unavailable must be a text")
    return Cell(
        name=data["name"],
        title=data["title"],
        reference_area=_number(data["reference_area_per_unit_cell"], "reference_area_per_unit_cell", positive=True),
        copies_per_unit_cell=copies,
        face_names=face_names,
        face_polygons=tuple(polygons),
        face_normals=normals,
        face_offsets=offsets,
        face_is_mirror=np.array(mirrors),
        segment_names=segment_names,
        segment_ends=ends,
        segment_mirror_mask=seg_mirror_mask,
        feature_line=segment_names.index(feature) if feature else -1,
        seed=tuple(seed),
        seed_triangles=seed_tris,
        chart=tuple((face_names.index(f0), face_names.index(f1)) for f0, f1 in chart),
        base_normal=base_normal,
        base_u=base_u,
        base_v=base_v,
        generators=tuple(generators),
        generator_fixed=tuple(fixed),
        group_order=order,
        module_box=box,
        lattice_period=period,
        neck=neck,
        corner_check=check,
        surface_lines=int(sum(1 << segment_names.index(name) for name in set(lines))),
        half_turn_line=segment_names.index(half["line"]) if half else -1,
        half_seed_triangles=(_triangles(half["seed_triangles"], "half_patch's seed_triangles", seed_names,
                                        [p.position for p in seed]) if half else None),
        placement_point=_vector(placement, "placement_point") if placement is not None else None,
        thesis_unavailable=unavailable,
        curvature_grid=_curvature_grid(data["curvature_grid"], face_names, mirrors, segment_names)
        if "curvature_grid" in data else None,
    )


def _triangles(value, what: str, names: list, positions: list) -> np.ndarray:
    """(t, 3) int32 indices of the triangles ``value`` names, each with three distinct corners that
    do not lie on one line."""
    if not isinstance(value, list) or not 1 <= len(value) <= 2000 or not all(
            isinstance(tri, list) and len(_names(tri, what, names)) == 3 for tri in value):
        raise ValueError(f"{what} must be a list of triangles, each three seed names")
    tris = np.array([[names.index(n) for n in tri] for tri in value], np.int32)
    p = np.array(positions)[tris]
    if (np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1) < 1e-12).any():
        raise ValueError(f"{what}: a triangle's corners lie on one line")
    return tris


def _check_convex_polygon(name: str, poly: np.ndarray, normal: np.ndarray) -> None:
    """A face is a planar convex polygon (the projections clamp to it as one)."""
    offset = normal @ poly[0]
    if np.abs(poly @ normal - offset).max() > ON_ELEMENT_TOLERANCE:
        raise ValueError(f"face {name!r}: its points are not on one plane")
    edges = np.roll(poly, -1, axis=0) - poly
    turns = np.cross(edges, np.roll(edges, -1, axis=0)) @ normal
    if (turns <= 1e-12).any():
        raise ValueError(f"face {name!r}: its points do not make a convex polygon")


def _check_dyadic(generator, matrix: np.ndarray) -> None:
    """Welding and the placement of copies take each operation as a signed permutation of the axes
    with a dyadic shift; an axis or plane off that grid would not close into a finite group."""
    rotation = matrix[:3, :3]
    unit = np.isclose(np.abs(rotation), 1.0, atol=1e-12)
    if not ((unit.sum(axis=1) == 1).all() and (unit.sum(axis=0) == 1).all()
            and np.allclose(rotation[~unit], 0.0, atol=1e-12)):
        raise ValueError(f"generator {_one_line(repr(generator), 80)}: its plane or axis is not along the "
                         f"axes or their diagonals (the operation must permute the axes)")
    shift = matrix[:3, 3] * 2.0**DYADIC_BITS
    if not np.allclose(shift, np.round(shift), atol=1e-6):
        raise ValueError(f"generator {_one_line(repr(generator), 80)}: its shift is not a multiple of "
                         f"2^-{DYADIC_BITS} a")


def _check_corner_check(check, segment_names) -> None:
    if not isinstance(check, dict) or check.get("segment") not in segment_names:
        raise ValueError("corner_check must be an object whose \"segment\" names a segment")
    _number(check["exact_t"], "corner_check's exact_t")
    pair = check.get("half_turn_pair")
    if pair is not None:
        if not isinstance(pair, dict) or len(_names(pair.get("segments"), "half_turn_pair's segments",
                                                    segment_names)) != 2:
            raise ValueError("half_turn_pair must name two segments")
        axes = pair["axis"] if isinstance(pair["axis"], list) else [pair["axis"]] * 2
        if len(axes) != 2 or not all(isinstance(a, int) and not isinstance(a, bool) and 0 <= a <= 2 for a in axes):
            raise ValueError("half_turn_pair's axis must be 0, 1, 2 or a list of two of them")
        _number(pair["sum"], "half_turn_pair's sum")


def _curvature_grid(data: dict, face_names, mirrors, segment_names) -> CurvatureGrid:
    """The cell's ``curvature_grid``: ``corners`` [[u, v], ...] and ``sides`` (the element of each side,
    corner i to corner i + 1, a mirror or a segment); ValueError unless the polygon is convex, its
    corners on a lattice and its sides axis-parallel or diagonal."""
    if not isinstance(data, dict) or not isinstance(data.get("corners"), list) or not isinstance(data.get("sides"), list):
        raise ValueError("curvature_grid must be an object with lists \"corners\" and \"sides\"")
    corners = np.array([_vector(c, "a curvature_grid corner", 2) for c in data["corners"]]).reshape(-1, 2)
    sides = data["sides"]
    if corners.ndim != 2 or corners.shape[1] != 2 or len(corners) < 3 or len(sides) != len(corners):
        raise ValueError("curvature_grid needs at least 3 corners [u, v] and one side element per corner")
    bits = []
    for name in sides:
        if not isinstance(name, str):
            raise ValueError("curvature_grid sides must be names")
        if name in face_names:
            if not mirrors[face_names.index(name)]:  # no particle carries such a face's bit
                raise ValueError(f"curvature_grid side {name!r} is a face that is no mirror")
            bits.append(1 << face_names.index(name))
        elif name in segment_names:
            bits.append(1 << (len(face_names) + segment_names.index(name)))
        else:
            raise ValueError(f"curvature_grid side {name!r} is neither a face nor a segment")
    divisor = next((k for k in range(1, GRID_DIVISOR_LIMIT + 1)
                    if np.allclose(corners * k, np.rint(corners * k), atol=1e-12)), None)
    if divisor is None:
        raise ValueError(f"curvature_grid corners lie on no lattice of spacing 1/k for k <= {GRID_DIVISOR_LIMIT}")
    d = np.roll(corners, -1, axis=0) - corners
    turns = d[:, 0] * np.roll(d, -1, axis=0)[:, 1] - d[:, 1] * np.roll(d, -1, axis=0)[:, 0]
    if not ((turns > 0).all() or (turns < 0).all()):
        raise ValueError("curvature_grid corners must make a convex polygon")
    if not ((np.abs(d) < 1e-12).any(axis=1) | np.isclose(np.abs(d[:, 0]), np.abs(d[:, 1]))).all():
        raise ValueError("curvature_grid sides must be axis-parallel or diagonal")
    return CurvatureGrid(corners, np.array(bits, np.int64), divisor)
