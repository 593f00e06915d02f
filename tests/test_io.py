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
              type("M", (), {"vertices": np.zeros((0, 3)), "faces": np.zeros((0, 3), int)}),
              # vertex numbers across the digit groups' widths (9 999 | 10 000, 10^8, 10^12)
              type("M", (), {"vertices": np.ones((2, 3)), "faces": np.array([[9998, 9999, 10000], [0, 99999999, 100000000],
                                                                               [123456789011, 1, 999999999999]])})]
    for mesh in meshes:
        path = tmp_path / "m.obj"
        io.write_obj(path, mesh.vertices, mesh.faces, "TPMS Grower\nsecond line")
        assert path.read_text() == reference_obj(mesh.vertices, mesh.faces, "TPMS Grower\nsecond line")
        v, f = io.read_obj(path)
        assert np.array_equal(v.reshape(-1, 3), mesh.vertices) and np.array_equal(f.reshape(-1, 3), mesh.faces)


def test_the_obj_writer_holds_one_block_of_vertex_numbers_not_a_table_of_all(tmp_path):
    """A lattice's faces number up to a billion vertices: their digits are made block by block."""
    import tracemalloc

    vertices = 30_000_000  # a table of every number's digits would hold 12 bytes each: 360 MB
    faces = np.random.default_rng(1).integers(0, vertices, (3 * io.CHUNK, 3))
    tracemalloc.start()
    try:
        io.write_mesh(tmp_path / "m.obj", "obj", [np.zeros((0, 3))], [faces], counts=(vertices, len(faces)))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 100_000_000, peak
    lines = (tmp_path / "m.obj").read_text().splitlines()
    assert lines[0] == "f %d %d %d" % tuple(faces[0] + 1) and len(lines) == len(faces)


def test_json_is_strict_and_keeps_the_finite_figures(tmp_path):
    path = tmp_path / "r.json"
    io.write_json(path, {"a": float("nan"), "b": [1.5, float("inf")], "c": {"d": -0.0, "e": 3}})
    data = json.loads(path.read_text(), parse_constant=lambda name: pytest.fail(name))
    assert data == {"a": None, "b": [1.5, None], "c": {"d": 0.0, "e": 3}} and math.copysign(1, data["c"]["d"]) < 0
