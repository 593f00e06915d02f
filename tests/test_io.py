"""The output writers: byte for byte what a line-by-line %.17g writer gives, whatever the chunking."""

import json
import math

import numpy as np
import pytest

from tpms_grower.core.product import io


def reference_obj(vertices, faces, comment):
    """The OBJ, written the slow, obvious way."""
    lines = [f"# {line}" for line in comment.splitlines()]
    lines += ["v %.17g %.17g %.17g" % tuple(v) for v in np.asarray(vertices, float).tolist()]
    lines += ["f %d %d %d" % tuple(f) for f in (np.asarray(faces) + 1).tolist()]
    return "".join(line + "\n" for line in lines)


@pytest.mark.parametrize("chunk", [io.CHUNK, 7, 1])
def test_the_obj_writer_is_byte_identical_to_the_plain_one(tmp_path, monkeypatch, grown_thesis, chunk):
    from tpms_grower.core.product.symmetry import reflect

    monkeypatch.setattr(io, "CHUNK", chunk)
    rng = np.random.default_rng(5)
    meshes = [reflect(grown_thesis.cell, grown_thesis.state, grown_thesis.size),  # shared coordinates
              type("M", (), {"vertices": rng.normal(size=(50, 3)) * 1e-7, "faces": rng.integers(0, 50, (80, 3))}),
              type("M", (), {"vertices": np.zeros((0, 3)), "faces": np.zeros((0, 3), int)})]
    for mesh in meshes:
        path = tmp_path / "m.obj"
        io.write_obj(path, mesh.vertices, mesh.faces, "TPMS Grower\nsecond line")
        assert path.read_text() == reference_obj(mesh.vertices, mesh.faces, "TPMS Grower\nsecond line")
        v, f = io.read_obj(path)
        assert np.array_equal(v.reshape(-1, 3), mesh.vertices) and np.array_equal(f.reshape(-1, 3), mesh.faces)


def test_json_is_strict_and_keeps_the_finite_figures(tmp_path):
    path = tmp_path / "r.json"
    io.write_json(path, {"a": float("nan"), "b": [1.5, float("inf")], "c": {"d": -0.0, "e": 3}})
    data = json.loads(path.read_text(), parse_constant=lambda name: pytest.fail(name))
    assert data == {"a": None, "b": [1.5, None], "c": {"d": 0.0, "e": 3}} and math.copysign(1, data["c"]["d"]) < 0
