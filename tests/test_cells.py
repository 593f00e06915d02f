import json
from pathlib import Path

import numpy as np
import pytest

from tpms_grower.core.model.cells import FIXED, FREE, SEGMENT, load_cell
from tpms_grower.core.model.errors import CellError
from tpms_grower.core.model.state import seed_state
from tpms_grower.core.model.group import group_closure


def test_p_cell_faces_are_the_four_mirrors_of_the_orthoscheme():
    cell = load_cell("P")
    planes = {name: (tuple(np.round(n, 12)), round(d, 12)) for name, n, d in
              zip(cell.face_names, cell.face_normals, cell.face_offsets)}
    s = 1 / np.sqrt(2)
    assert planes["OFE"] == ((0.0, -1.0, 0.0), 0.0)  # y = 0, outward towards -y
    assert planes["OFV"] == ((round(-s, 12), round(s, 12), 0.0), 0.0)  # y <= x
    assert planes["OEV"] == ((round(s, 12), 0.0, round(-s, 12)), 0.0)  # x <= z
    assert planes["FEV"] == ((0.0, 0.0, 1.0), 0.5)  # z <= a/2
    assert cell.face_is_mirror.all()


def test_p_seed_is_the_thesis_start():
    cell = load_cell("p")  # names are case-insensitive
    state = seed_state(cell, 650.0, hold_feature_line=False, rest_length=150.0)
    assert state.particle_count == 5 and state.spring_count == 8 and len(state.triangles) == 4
    by_name = {p.name: i for i, p in enumerate(cell.seed)}
    np.testing.assert_allclose(state.positions[by_name["b"]], [162.5, 162.5, 162.5])
    np.testing.assert_allclose(state.positions[by_name["c"]], [162.5, 0, 325])
    np.testing.assert_allclose(state.positions[by_name["p_a"]], [162.5, 0, 162.5])  # midpoint of OE
    np.testing.assert_allclose(state.positions[by_name["d"]], [162.5, 162.5, 325])  # midpoint of FV
    np.testing.assert_allclose(state.positions[by_name["m"]], [162.5, 81.25, 243.75])  # midpoint of b-c
    assert [state.kind[by_name[n]] for n in ("b", "c", "p_a", "d", "m")] == [FIXED, FIXED, SEGMENT, SEGMENT, FREE]
    assert cell.segment_names[state.constraint[by_name["p_a"]]] == "OE"
    assert cell.segment_names[state.constraint[by_name["d"]]] == "FV"
    held = seed_state(cell, 650.0, hold_feature_line=True, rest_length=150.0)
    assert held.kind[by_name["m"]] == SEGMENT and cell.segment_names[held.constraint[by_name["m"]]] == "bc"


def test_fixed_seed_particles_know_their_faces():
    cell = load_cell("P")
    state = seed_state(cell, 1.0, hold_feature_line=False, rest_length=0.2)
    names = [p.name for p in cell.seed]
    faces = lambda n: {cell.face_names[f] for f in range(4) if state.on_faces[names.index(n)] >> f & 1}
    assert faces("b") == {"OFV", "OEV"}  # on OV
    assert faces("c") == {"OFE", "FEV"}  # on FE
    assert faces("p_a") == {"OFE", "OEV"}  # on OE
    assert faces("d") == {"OFV", "FEV"}  # on FV
    assert faces("m") == set()


def test_p_group_is_the_48_signed_permutations():
    group = group_closure(load_cell("P"))
    assert group.order == 48
    rot = group.matrices[:, :3, :3]
    assert np.array_equal(np.abs(rot).sum(axis=1), np.ones((48, 3)))
    assert np.array_equal(np.abs(rot).sum(axis=2), np.ones((48, 3)))
    assert len({tuple(r.ravel()) for r in np.round(rot).astype(int)}) == 48
    np.testing.assert_array_equal(group.matrices[:, :3, 3], 0)  # all placed in [-a/2, a/2]^3
    # winding parity is the determinant's sign for a group of mirrors
    np.testing.assert_array_equal(group.parity, (np.linalg.det(rot) < 0).astype(int))


def test_unknown_cell_is_rejected_with_its_name():
    with pytest.raises(CellError, match="unknown cell 'Q'; available: BATWING, D, NEOVIUS, P"):
        load_cell("Q")


def d_cell_changed(tmp_path, name: str, change) -> str:
    """A TPMS_DATA folder (set by the caller) holding D's cell under ``name``, edited by ``change(cell)``."""
    cell = json.loads((Path(__file__).parents[1] / "core/model/cells/D.json").read_text())
    cell["name"] = name
    change(cell)
    (tmp_path / "cells").mkdir()
    (tmp_path / f"cells/{name}.json").write_text(json.dumps(cell))
    return str(tmp_path)


def test_a_mirror_generator_on_a_face_that_is_no_mirror_is_refused(tmp_path, monkeypatch):
    """Particles carry the bits of mirrors only, so the welding could not find this generator's particles."""
    monkeypatch.setenv("TPMS_DATA", d_cell_changed(tmp_path, "D_YZ_NO_MIRROR",
                                                    lambda cell: cell["faces"]["yz"].update(mirror=False)))
    with pytest.raises(CellError, match=r"D_YZ_NO_MIRROR.json is malformed: generator \{'mirror': 'yz'\}: "
                                        r"face 'yz' is no mirror"):
        load_cell("D_YZ_NO_MIRROR")


def test_a_curvature_grid_side_on_a_face_that_is_no_mirror_is_refused(tmp_path, monkeypatch):
    """D's side A-B lies on the face y0, which is no mirror: the side must name the line A-B."""
    monkeypatch.setenv("TPMS_DATA", d_cell_changed(tmp_path, "D_SIDE_ON_Y0",
                                                    lambda cell: cell["curvature_grid"].update(sides=["y0", "BC", "yz"])))
    with pytest.raises(CellError, match="D_SIDE_ON_Y0.json is malformed: curvature_grid side 'y0' is a face that is no mirror"):
        load_cell("D_SIDE_ON_Y0")
