"""Files of a growth: OBJ meshes, the per-level CSV log and the JSON report."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np


MESH_FORMATS = ("obj", "ply")
CHUNK = 200_000  # rows per formatting pass: bounds the memory of the bytes being written
OBJ_CHUNK = CHUNK  # the name the OBJ tests patch


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray, comment: str = "") -> None:
    """Triangles as a Wavefront OBJ in the frame of docs/cells.md (Z up), coordinates with %.17g."""
    write_mesh(path, "obj", vertices, faces, comment)


def write_mesh(path: Path, fmt: str, vertices, faces, comment: str = "", table: np.ndarray | None = None,
               counts: tuple[int, int] | None = None) -> int:
    """A triangle mesh as OBJ (text, %.17g: exact) or binary little-endian PLY (float64 vertices:
    exact too, the same numbers as the OBJ; int32 vertex indices); returns the bytes written.

    ``vertices`` and ``faces`` are arrays, or iterables of row blocks (a mesh produced copy by
    copy, streamed: never one string or one array of the whole file); then ``counts`` gives the
    total (vertices, faces) and, with ``table`` (the sorted distinct coordinate values), each
    vertex block is (k, 3) indices into it.  In the OBJ each distinct coordinate is formatted once
    (%.17g through Python) and every line is then assembled from byte tables in numpy.
    """
    if counts is None:
        vertices, faces = np.asarray(vertices, float).reshape(-1, 3), np.asarray(faces).reshape(-1, 3)
        counts = (len(vertices), len(faces))
        vertices, faces = [vertices], [faces]
    vertex_rows = (block for part in vertices for block in _chunks(part))
    face_rows = (block for part in faces for block in _chunks(part))
    with open(path, "wb") as out:
        if fmt == "obj":
            out.write("".join(f"# {line}\n" for line in comment.splitlines()).encode())
            strings = None if table is None else _strings(table)
            for rows in vertex_rows:
                if table is None:
                    values, codes = np.unique(rows, return_inverse=True)
                    out.write(_lines(b"v ", _strings(values), codes.reshape(-1, 3)))
                else:
                    out.write(_lines(b"v ", strings, rows))
            for rows in face_rows:
                out.write(_lines(b"f ", None, np.asarray(rows, np.int64) + 1))
        elif fmt == "ply":
            out.write(ply_header(*counts, comment))
            for rows in vertex_rows:
                out.write(np.ascontiguousarray(rows if table is None else table[rows], "<f8").tobytes())
            face = np.dtype([("n", "u1"), ("v", "<i4", (3,))])
            for rows in face_rows:
                record = np.empty(len(rows), face)
                record["n"], record["v"] = 3, rows
                out.write(record.tobytes())
        else:
            raise ValueError(f"unknown mesh format {fmt!r}; available: {', '.join(MESH_FORMATS)}")
        return out.tell()


def ply_header(vertex_count: int, face_count: int, comment: str = "") -> bytes:
    comments = "".join(f"comment {line}\n" for line in comment.splitlines())
    return (f"ply\nformat binary_little_endian 1.0\n{comments}element vertex {vertex_count}\n"
            "property double x\nproperty double y\nproperty double z\n"
            f"element face {face_count}\nproperty list uchar int vertex_indices\nend_header\n").encode()


def mesh_bytes(fmt: str, vertex_count: int, face_count: int, comment: str = "") -> int | None:
    """The size of a PLY file before it is written (None for an OBJ: its lines' lengths vary)."""
    if fmt != "ply":
        return None
    return len(ply_header(vertex_count, face_count, comment)) + 24 * vertex_count + 13 * face_count


def _chunks(rows):
    for start in range(0, len(rows), OBJ_CHUNK):
        yield rows[start:start + OBJ_CHUNK]


def _strings(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(u, w) uint8 the values formatted with %.17g (one % pass), left-aligned, and (u, w) which bytes count."""
    if not len(values):
        return np.zeros((0, 1), np.uint8), np.zeros((0, 1), bool)
    text = np.frombuffer(("%.17g\n" * len(values) % tuple(values.tolist())).encode(), np.uint8)
    ends = np.flatnonzero(text == 10)
    starts = np.concatenate([[0], ends[:-1] + 1])
    width = int((ends - starts).max(initial=1))
    at = starts[:, None] + np.arange(width)
    keep = at < ends[:, None]
    return text[np.minimum(at, len(text) - 1)], keep


def _digits(numbers: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(k, 4q) uint8 decimal digits of non-negative integers below 10^(4q), right-aligned (four at a
    time from a table), and which bytes count."""
    groups = max(1, -(-len(str(int(numbers.max(initial=0)))) // 4))
    out = np.empty((len(numbers), groups), np.uint32)
    rest = numbers
    for q in range(groups - 1, -1, -1):
        rest, out[:, q] = np.divmod(rest, 10_000)
        out[:, q] = _FOUR_DIGITS[out[:, q]]
    length = np.searchsorted(_POWERS, numbers, "right") + 1  # digits of each number (0 has one)
    return out.view(np.uint8), np.arange(4 * groups) >= 4 * groups - length[:, None]


_FOUR_DIGITS = np.frombuffer("".join(f"{i:04d}" for i in range(10_000)).encode(), np.uint32)
_POWERS = 10 ** np.arange(1, 19, dtype=np.int64)


def _lines(prefix: bytes, strings, rows: np.ndarray) -> np.ndarray:
    """Lines ``prefix a b c``: each row's fields looked up in ``strings`` (a table from
    :func:`_strings`), or written as integers (``strings`` None); filled into one byte array with
    a mask of the bytes that count, which then closes up."""
    rows = np.asarray(rows)
    fields = [(strings[0][rows[:, j]], strings[1][rows[:, j]]) if strings is not None else _digits(rows[:, j])
              for j in range(rows.shape[1])]
    width = len(prefix) + sum(f[0].shape[1] + 1 for f in fields)
    out = np.empty((len(rows), width), np.uint8)
    keep = np.ones((len(rows), width), bool)
    out[:, :len(prefix)] = np.frombuffer(prefix, np.uint8)
    column = len(prefix)
    for j, (text, mask) in enumerate(fields):
        w = text.shape[1]
        out[:, column:column + w], keep[:, column:column + w] = text, mask
        out[:, column + w] = 10 if j == len(fields) - 1 else 32
        column += w + 1
    return np.compress(keep.ravel(), out.ravel())


def read_ply(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """The vertices and triangles of a binary little-endian PLY as :func:`write_mesh` writes it."""
    data = Path(path).read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode().splitlines()
    counts = {line.split()[1]: int(line.split()[2]) for line in header if line.startswith("element ")}
    n, f = counts["vertex"], counts["face"]
    vertices = np.frombuffer(data, "<f8", 3 * n, end).reshape(n, 3)
    face = np.frombuffer(data, np.dtype([("n", "u1"), ("v", "<i4", (3,))]), f, end + 24 * n)
    if not (face["n"] == 3).all() or end + 24 * n + 13 * f != len(data):
        raise ValueError(f"{path}: not a triangle PLY as write_mesh writes it")
    return vertices.astype(float), face["v"].astype(np.int64)


def read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    vertices, faces = [], []
    for line in Path(path).read_text().splitlines():
        parts = line.split()
        if parts and parts[0] == "v":
            vertices.append([float(v) for v in parts[1:4]])
        elif parts and parts[0] == "f":
            faces.append([int(v.split("/")[0]) - 1 for v in parts[1:]])
    return np.array(vertices, float), np.array(faces, np.int64)


def write_csv(path: Path, columns: tuple[str, ...], rows: list[tuple]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        writer.writerows(rows)


def write_json(path: Path, data: dict) -> None:
    """Strict JSON (no NaN or Infinity literals: a figure that is not a number is written as null)."""
    Path(path).write_text(json.dumps(_finite(data), indent=2, sort_keys=False, allow_nan=False) + "\n")


def _finite(value):
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value
