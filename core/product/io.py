"""Files of a growth: OBJ meshes, the per-level CSV log and the JSON report."""

from __future__ import annotations

import csv
import json
import math
import threading
from pathlib import Path

import numpy as np


MESH_FORMATS = ("obj", "ply")
CHUNK = 200_000  # rows per formatting pass: bounds the memory of the bytes being written
PLY_MAX_VERTICES = 2**31 - 1  # its faces' int32 indices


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
    vertex block is (k, 3) indices into it.  In the OBJ each distinct coordinate magnitude is
    formatted once (%.17g through Python) and every line is then assembled from NUL-padded byte
    tables in numpy; a second thread writes each piece while the next one is made.
    """
    if counts is None:
        vertices, faces = np.asarray(vertices, float).reshape(-1, 3), np.asarray(faces).reshape(-1, 3)
        counts = (len(vertices), len(faces))
        vertices, faces = [vertices], [faces]
    if fmt not in MESH_FORMATS:
        raise ValueError(f"unknown mesh format {fmt!r}; available: {', '.join(MESH_FORMATS)}")
    if fmt == "ply" and counts[0] > PLY_MAX_VERTICES:
        raise ValueError(f"{counts[0]:,} vertices: more than a PLY's int32 indices reach")
    vertex_rows = (block for part in vertices for block in _chunks(part))
    face_rows = (block for part in faces for block in _chunks(part))
    pieces = (_obj_pieces if fmt == "obj" else _ply_pieces)(vertex_rows, face_rows, comment, table, counts)
    with open(path, "wb") as out:  # a second thread writes each piece while the next one is made
        failed = []

        def write(piece):
            try:
                out.write(piece)
            except BaseException as exc:  # raised again in this thread (a full disk, a closed pipe)
                failed.append(exc)

        writing = None
        for piece in pieces:
            if writing is not None:
                writing.join()
            if failed:
                raise failed[0]
            writing = threading.Thread(target=write, args=(piece,))
            writing.start()
        if writing is not None:
            writing.join()
        if failed:
            raise failed[0]
        return out.tell()


def _obj_pieces(vertex_rows, face_rows, comment, table, counts):
    yield "".join(f"# {line}\n" for line in comment.splitlines()).encode()
    strings = None if table is None else _strings(table)
    for rows in vertex_rows:
        if table is None:
            values, codes = np.unique(rows, return_inverse=True)
            yield _lines(b"v ", _strings(values), codes.reshape(-1, 3))
        else:
            yield _lines(b"v ", strings, rows)
    for rows in face_rows:  # each block's vertex numbers (1-based) made for it: memory of one block
        numbers = _digits(np.asarray(rows, np.int64).ravel() + 1).view(np.uint8)
        yield _lines(b"f ", numbers, np.arange(len(numbers)).reshape(-1, 3))


def _ply_pieces(vertex_rows, face_rows, comment, table, counts):
    yield ply_header(*counts, comment)
    for rows in vertex_rows:
        yield np.ascontiguousarray(rows if table is None else table[rows], "<f8").tobytes()
    face = np.dtype([("n", "u1"), ("v", "<i4", (3,))])
    for rows in face_rows:
        record = np.empty(len(rows), face)
        record["n"], record["v"] = 3, rows
        yield record.tobytes()


def ply_header(vertex_count: int, face_count: int, comment: str = "") -> bytes:
    comments = "".join(f"comment {line}\n" for line in comment.splitlines())
    return (f"ply\nformat binary_little_endian 1.0\n{comments}element vertex {vertex_count}\n"
            "property double x\nproperty double y\nproperty double z\n"
            f"element face {face_count}\nproperty list uchar int vertex_indices\nend_header\n").encode()


def mesh_bytes(fmt: str, vertex_count: int, face_count: int, comment: str = "") -> int:
    """The size of a mesh file before it is written: exact for a PLY; for an OBJ, whose lines' lengths
    vary, about 3 x 20 characters a vertex line and "f " with three vertex numbers a face line."""
    if fmt == "ply":
        return len(ply_header(vertex_count, face_count, comment)) + 24 * vertex_count + 13 * face_count
    return len(comment) + 2 * comment.count("\n") + 4 + vertex_count * 62 + face_count * (5 + 3 * len(str(max(vertex_count, 1))))


def _chunks(rows):
    for start in range(0, len(rows), CHUNK):
        yield rows[start:start + CHUNK]


def _strings(values: np.ndarray) -> np.ndarray:
    """(u, w) uint8: the values formatted with %.17g, left-aligned, padded with NUL.  Only the
    distinct magnitudes go through Python's % (one pass): -x prints as '-' and x's digits."""
    if not len(values):
        return np.zeros((0, 1), np.uint8)
    magnitudes, which = np.unique(np.abs(values), return_inverse=True)
    text = np.frombuffer(("%.17g\n" * len(magnitudes) % tuple(magnitudes.tolist())).encode(), np.uint8)
    ends = np.flatnonzero(text == 10)
    starts = np.concatenate([[0], ends[:-1] + 1])
    at = starts[:, None] + np.arange(int((ends - starts).max()))
    digits = np.where(at < ends[:, None], text[np.minimum(at, len(text) - 1)], 0).astype(np.uint8)[which]
    out = np.zeros((len(values), digits.shape[1] + 1), np.uint8)
    negative = np.signbit(values)  # -0.0 prints as -0 too
    out[~negative, :-1] = digits[~negative]
    out[negative, 0] = ord("-")
    out[negative, 1:] = digits[negative]
    return out


def _digits(numbers: np.ndarray) -> np.ndarray:
    """(k, q) uint32: the decimal digits of positive integers below 10^(4q) as q groups of four
    bytes, right-aligned, NUL before them; from a table (the leading group's without its zeros)."""
    groups = max(1, -(-len(str(int(numbers.max(initial=0)))) // 4))
    out = np.empty((len(numbers), groups), np.uint32)
    rest = numbers.astype(np.uint32) if groups <= 2 else numbers  # below 10^8: 32-bit division
    for q in range(groups - 1, -1, -1):
        rest, group = np.divmod(rest, 10_000)
        out[:, q] = np.where(rest > 0, _FOUR_DIGITS[group], _LEADING_DIGITS[group])
    return out


def _four_digit_tables() -> tuple[np.ndarray, np.ndarray]:
    """(10 000,) uint32 each: the four ASCII digits of 0..9999 as one word, zero-padded, and the same
    with NUL for the leading zeros (all four for 0)."""
    number = np.arange(10_000)
    digits = (number[:, None] // np.array([1000, 100, 10, 1]) % 10 + ord("0")).astype(np.uint8)
    width = np.searchsorted([1, 10, 100, 1000], number, side="right")  # its digits' count (0 has none)
    leading = np.where(np.arange(4) >= 4 - width[:, None], digits, 0).astype(np.uint8)
    return digits.view(np.uint32).ravel(), leading.view(np.uint32).ravel()


_FOUR_DIGITS, _LEADING_DIGITS = _four_digit_tables()


def _lines(prefix: bytes, strings: np.ndarray, rows: np.ndarray) -> bytes:
    """Lines ``prefix a b c``: each row's fields looked up in ``strings`` (a NUL-padded table, from
    :func:`_strings` or :func:`_digits`), filled into one record per line whose padding is
    then deleted (bytes.translate: a pass at memory speed)."""
    rows = np.asarray(rows)
    field = np.dtype((np.void, strings.shape[1]))
    table = np.ascontiguousarray(strings).view(field)[:, 0]  # the table's rows as single opaque items
    layout = [("prefix", f"S{len(prefix)}")]
    for j in range(rows.shape[1]):
        layout += [(f"f{j}", field), (f"s{j}", "S1")]
    line = np.empty(len(rows), layout)
    line["prefix"] = prefix
    for j in range(rows.shape[1]):
        np.take(table, rows[:, j], out=line[f"f{j}"])
        line[f"s{j}"] = b"\n" if j == rows.shape[1] - 1 else b" "
    return line.tobytes().translate(None, b"\0")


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


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_problem(path: Path, width: int, height: int) -> str | None:
    """Why the file at ``path`` is not a whole ``width`` x ``height`` PNG (its signature, its header's
    size and its closing IEND chunk are read), or None when it is one: a full disk leaves a picture
    short, or empty, while the renderer reports success."""
    try:
        size = Path(path).stat().st_size
        with open(path, "rb") as f:
            head = f.read(24)
            f.seek(max(0, size - 12))
            tail = f.read(12)
    except OSError as exc:
        return f"it cannot be read ({exc.strerror or exc})"
    if len(head) < 24 or head[:8] != PNG_SIGNATURE or head[12:16] != b"IHDR":
        return f"it is no PNG ({size} bytes)"
    shown = (int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big"))
    if shown != (width, height):
        return f"it is {shown[0]}x{shown[1]} pixels, not {width}x{height}"
    if tail[4:8] != b"IEND":
        return f"it is cut short ({size} bytes): is the disk full?"
    return None
