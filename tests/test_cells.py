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
    with pytest.raises(CellError, match="unknown cell 'Q'; available: P, BATWING, CLP, D, FRD, IWP, NEOVIUS"):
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


def p_cell_changed(tmp_path, name: str, change, stem: str | None = None) -> str:
    """A TPMS_DATA folder holding P's cell named ``name`` in the file ``stem``.json, edited by ``change(cell)``."""
    cell = json.loads((Path(__file__).parents[1] / "core/model/cells/P.json").read_text())
    cell["name"] = name
    change(cell)
    (tmp_path / "cells").mkdir(exist_ok=True)
    (tmp_path / f"cells/{stem or name}.json").write_text(json.dumps(cell))
    return str(tmp_path)


WHOLE_CELL_CHECKS = {
    # P's geometry in a file named Q1 but calling itself D would be reflected with D's group
    "name_is_not_the_file_s": (lambda c: c.update(name="D"), "its name 'D' is not its file's name 'Q1'"),
    "negative_period": (lambda c: c.update(lattice_period=-1), "lattice_period must be a positive number"),
    "empty_module_box": (lambda c: c.update(module_box=[]), "module_box must be"),
    "flat_module_box": (lambda c: c.update(module_box=[[0, 0, 0], [1, 0, 1]]), "high corner must exceed"),
    "zero_base_plane": (lambda c: c["base_plane"].update(u=[0, 0, 0], v=[0, 0, 0]), "base_plane needs"),
    "huge_group_order": (lambda c: c.update(group_order=10**6), "group_order must be a whole number from 1 to 1536"),
    "irrational_half_turn": (lambda c: (c["points"].update(Z=[0.45, 0.1 * 2**0.5, 0.5]),
                                        c["segments"].update(cZ=["c", "Z"]),
                                        c["generators"].append({"half_turn": "cZ"})),
                             "not along the axes or their diagonals"),
    "group_not_closing_in_its_order": (lambda c: c.update(group_order=24), "more than group_order = 24 operations"),
    "group_smaller_than_its_order": (lambda c: c.update(group_order=96), "make 48 operations, not group_order = 96"),
    "seed_off_its_segment": (lambda c: c["seed"][2].update(at=[0.25, 0.01, 0.25]), "seed 'p_a' is not on its segment 'OE'"),
    "seed_outside_the_cell": (lambda c: c["seed"][4].update(at=[0.25, -0.2, 0.375]), "seed 'm' is outside the cell"),
    "unknown_face_of_a_seed": (lambda c: c["seed"][2].update(constraint={"face": "nowhere"}), "constraint must be"),
    "flat_seed_triangle": (lambda c: c.update(seed_triangles=[["b", "b", "m"]]), "a triangle's corners lie on one line"),
    "non_convex_face": (lambda c: c["faces"]["OFE"].update(points=["O", "E", "F", "c"]), "face 'OFE'"),
    "nan_point": (lambda c: c["points"].update(O=[float("nan"), 0, 0]), "point 'O' must be finite numbers"),
    "text_area": (lambda c: c.update(reference_area_per_unit_cell="2.3"), "reference_area_per_unit_cell must be"),
    "missing_generators": (lambda c: c.pop("generators"), "'generators' is missing"),
    "list_instead_of_cell": (None, "it must hold one JSON object"),
}


@pytest.mark.parametrize("case", sorted(WHOLE_CELL_CHECKS))
def test_a_cell_is_checked_whole_when_it_loads_and_refused_in_one_line(tmp_path, monkeypatch, case):
    change, message = WHOLE_CELL_CHECKS[case]
    if change is None:
        (tmp_path / "cells").mkdir()
        (tmp_path / "cells/Q1.json").write_text("[1, 2]")
        monkeypatch.setenv("TPMS_DATA", str(tmp_path))
    else:
        monkeypatch.setenv("TPMS_DATA", p_cell_changed(tmp_path, "Q1", change))
    with pytest.raises(CellError) as refused:
        load_cell("Q1")
    text = str(refused.value)
    assert text.startswith("cell file Q1.json is malformed: ") and message in text, text
    assert "\n" not in text and len(text) < 400


def test_the_shipped_cells_pass_the_whole_cell_checks():
    for name, order in {"P": 48, "D": 48, "NEOVIUS": 48, "BATWING": 48, "IWP": 48, "FRD": 192}.items():
        cell = load_cell(name)
        assert group_closure(cell).order == cell.group_order == order, name
