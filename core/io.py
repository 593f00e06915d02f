"""Files of a growth: OBJ meshes, the per-level CSV log and the JSON report."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray, comment: str = "") -> None:
    """Triangles as a Wavefront OBJ in the frame of docs/cells.md (Z up), coordinates with %.17g.

    Each distinct coordinate is formatted once (a module's 48 copies are signed permutations of the
    patch's: a few per cent of its numbers are distinct) and each vertex number once; the lines are
    then filled by one %s pass per chunk of rows and streamed to the file.
    """
    vertices = np.asarray(vertices, float)
    faces = np.asarray(faces)
    values, inverse = np.unique(vertices.ravel(), return_inverse=True)
    coordinates = _formatted("%.17g", values.tolist())[inverse]
    numbers = _formatted("%d", range(1, len(vertices) + 1))[faces.ravel()]
    with open(path, "w") as out:
        out.write("".join(f"# {line}\n" for line in comment.splitlines()))
        for row in range(0, len(vertices), OBJ_CHUNK):
            part = coordinates[3 * row:3 * (row + OBJ_CHUNK)]
            out.write(("v %s %s %s\n" * (len(part) // 3)) % tuple(part.tolist()))
        for row in range(0, len(faces), OBJ_CHUNK):
            part = numbers[3 * row:3 * (row + OBJ_CHUNK)]
            out.write(("f %s %s %s\n" * (len(part) // 3)) % tuple(part.tolist()))


OBJ_CHUNK = 200_000  # rows per formatting pass: bounds the memory of the strings being written


def _formatted(pattern: str, numbers) -> np.ndarray:
    """(k,) object array of the numbers formatted with ``pattern``, from one % pass."""
    numbers = list(numbers)
    return np.array(((pattern + "\n") * len(numbers) % tuple(numbers)).split("\n")[:-1], dtype=object)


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
