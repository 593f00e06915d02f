"""Files of a growth: OBJ meshes, the per-level CSV log and the JSON report."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray, comment: str = "") -> None:
    """Triangles as a Wavefront OBJ in the frame of docs/cells.md (Z up), coordinates with %.17g."""
    header = "".join(f"# {line}\n" for line in comment.splitlines())
    # one % over all numbers at once: three times faster than a format per line
    vertex_lines = ("v %.17g %.17g %.17g\n" * len(vertices)) % tuple(np.asarray(vertices, float).ravel().tolist())
    face_lines = ("f %d %d %d\n" * len(faces)) % tuple((np.asarray(faces) + 1).ravel().tolist())
    Path(path).write_text(header + vertex_lines + face_lines)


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
