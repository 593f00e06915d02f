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
from .mesh import closest_on_segment

CELL_DIR = Path(__file__).with_name("cells")
CELL_SIZE_LIMIT = 1_000_000  # bytes: the shipped cells have 2-5 kB

# Particle kinds (the ``kind`` array of a state).
FREE, FIXED, FACE, SEGMENT = 0, 1, 2, 3

# A point lies on a plane or line of the cell when it is this close (units of a).
ON_ELEMENT_TOLERANCE = 1e-9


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


def data_files(builtin: Path, kind: str) -> dict[str, Path]:
    """Name -> file of the JSON files in ``builtin`` and in the folder ``kind`` ("cells", "presets")
    of each folder named by ``TPMS_DATA``; names compare case-insensitively, and a built-in file wins
    over a data folder's of the same name in any case (files.shadowed lists the ones left out)."""
    return json_files(data_folders(builtin, kind))


def _cell_files() -> dict[str, Path]:
    return data_files(CELL_DIR, "cells")


def available_cells() -> list[str]:
    return sorted(_cell_files())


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
        return _build_cell(json.loads(text))
    except (KeyError, TypeError, ValueError) as exc:
        raise CellError(f"cell file {printable(path.name)} is malformed: {exc}") from exc


def _build_cell(data: dict) -> Cell:
    points = {k: np.asarray(v, float) for k, v in data["points"].items()}
    face_names = tuple(data["faces"])
    segment_names = tuple(data["segments"])
    interior = np.mean([points[p] for f in data["faces"].values() for p in f["points"]], axis=0)

    polygons, normals, offsets = [], [], []
    for name in face_names:
        poly = np.array([points[p] for p in data["faces"][name]["points"]])
        normal = np.cross(poly[1] - poly[0], poly[2] - poly[0])
        normal /= np.linalg.norm(normal)
        if normal @ (interior - poly[0]) > 0:  # make it outward, polygon counter-clockwise
            normal, poly = -normal, poly[::-1].copy()
        polygons.append(poly)
        normals.append(normal)
        offsets.append(normal @ poly[0])
    normals = np.array(normals)
    offsets = np.array(offsets)

    ends = np.array([[points[a], points[b]] for a, b in data["segments"].values()])
    mirrors = [bool(data["faces"][n]["mirror"]) for n in face_names]
    # a segment's particles lie on the mirrors that contain it (P's OE: two); the faces that are no
    # mirror only bound the free particles, so a line on one, two or none of them is the same line
    seg_mirror_mask = np.zeros(len(segment_names), np.int64)
    for s, (p0, p1) in enumerate(ends):
        for f in range(len(face_names)):
            if mirrors[f] and all(abs(normals[f] @ p - offsets[f]) <= ON_ELEMENT_TOLERANCE for p in (p0, p1)):
                seg_mirror_mask[s] |= 1 << f

    seed = []
    for entry in data["seed"]:
        c = entry["constraint"]
        if c == "free":
            kind, cid = FREE, -1
        elif c == "fixed":
            kind, cid = FIXED, -1
        elif "segment" in c:
            kind, cid = SEGMENT, segment_names.index(c["segment"])
        elif "face" in c:
            kind, cid = FACE, face_names.index(c["face"])
        else:
            raise ValueError(f"seed constraint {c!r}")
        seed.append(SeedParticle(entry["name"], np.asarray(entry["at"], float), kind, cid,
                                 bool(entry.get("on_feature_line", False))))
    seed_names = [p.name for p in seed]
    seed_tris = np.array([[seed_names.index(n) for n in tri] for tri in data["seed_triangles"]], np.int32)

    generators, fixed = [], []
    # The cells' operations are dyadic (entries 0, +-1, +-1/2, +-1/4 in units of a): snapping them to
    # a 2^-20 grid makes every product in the group closure exact.
    snap = lambda m: np.round(m * 2.0**20) / 2.0**20
    for g in data["generators"]:
        if "mirror" in g:
            f = face_names.index(g["mirror"])
            if not mirrors[f]:  # the welding finds a mirror's particles by their mirror bits
                raise ValueError(f"generator {g!r}: face {g['mirror']!r} is no mirror")
            generators.append(snap(reflection_matrix(normals[f], offsets[f])))
            fixed.append(("face", f))
        else:
            s = segment_names.index(g["half_turn"])
            generators.append(snap(half_turn_matrix(ends[s, 0], ends[s, 1] - ends[s, 0])))
            fixed.append(("segment", s))

    base = data["base_plane"]
    feature = data.get("feature_line")
    lines = data.get("surface_lines", [feature] if feature else [])
    half = data.get("half_patch")
    return Cell(
        name=data["name"],
        title=data["title"],
        reference_area=float(data["reference_area_per_unit_cell"]),
        copies_per_unit_cell=int(data["copies_per_unit_cell"]),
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
        chart=tuple((face_names.index(f0), face_names.index(f1)) for f0, f1 in data.get("chart", ())),
        base_normal=np.asarray(base["normal"], float),
        base_u=np.asarray(base["u"], float),
        base_v=np.asarray(base["v"], float),
        generators=tuple(generators),
        generator_fixed=tuple(fixed),
        group_order=int(data["group_order"]),
        module_box=np.asarray(data["module_box"], float),
        lattice_period=float(data["lattice_period"]),
        neck=data.get("neck"),
        corner_check=data.get("corner_check"),
        surface_lines=int(sum(1 << segment_names.index(name) for name in lines)),
        half_turn_line=segment_names.index(half["line"]) if half else -1,
        half_seed_triangles=(np.array([[seed_names.index(n) for n in tri] for tri in half["seed_triangles"]], np.int32)
                             if half else None),
        placement_point=np.asarray(data["placement_point"], float) if "placement_point" in data else None,
        thesis_unavailable=data.get("thesis_unavailable"),
        curvature_grid=_curvature_grid(data["curvature_grid"], face_names, mirrors, segment_names)
        if "curvature_grid" in data else None,
    )


def _curvature_grid(data: dict, face_names, mirrors, segment_names) -> CurvatureGrid:
    """The cell's ``curvature_grid``: ``corners`` [[u, v], ...] and ``sides`` (the element of each side,
    corner i to corner i + 1, a mirror or a segment); ValueError unless the polygon is convex, its
    corners on a lattice and its sides axis-parallel or diagonal."""
    corners = np.asarray(data["corners"], float)
    sides = list(data["sides"])
    if corners.ndim != 2 or corners.shape[1] != 2 or len(corners) < 3 or len(sides) != len(corners):
        raise ValueError("curvature_grid needs at least 3 corners [u, v] and one side element per corner")
    bits = []
    for name in sides:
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
