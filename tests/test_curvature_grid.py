"""Curvature-line grids: the square grid in the surface's curvature-line coordinates, the
conformal map onto the cell's polygon, and the error per triangle it buys."""

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tpms_grower.core.model.cells import FREE, load_cell
from tpms_grower.core.soap.curvature_grid import conformal_coordinates, grid_net, grid_patch, locate
from tpms_grower.core.model.errors import TopologyError
from tpms_grower.core.soap.edge_topology import EdgeTopology
from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.product.simulation import Simulation

from run_helpers import SIZED_NEOVIUS, assert_resumes_bit_identically

ROOT = Path(__file__).resolve().parent.parent
EVOLVER_ERROR_X_TRIANGLES = {"P": 4.2, "D": 2.3}  # Surface Evolver's uniform refinement


def grown(preset, target=None, **changes):
    settings = load_preset(preset)[1]
    if target is not None:
        settings = settings.with_target(target)
    sim = Simulation(replace(settings, **changes))
    sim.run()
    return sim


@pytest.fixture(scope="module")
def runs():
    return {"P-fast": grown("P-fast"), "D-fast": grown("D-fast"), "P": grown("P"), "D": grown("D")}


def error_x_triangles(sim):
    m = sim.metrics()
    return m["area_error"] * 48 * m["triangles"]


# --- the grid -------------------------------------------------------------------------------------
@pytest.mark.parametrize("cell,divisions,points,triangles", [("P", 8, 45, 64), ("D", 8, 25, 32), ("P", 1, 3, 1)])
def test_the_grid_fills_the_polygon_with_right_isosceles_triangles_along_its_axes(cell, divisions, points,
                                                                                  triangles):
    corners = load_cell(cell).curvature_grid.corners
    uv, T, sides = grid_net(corners, divisions)
    assert (len(uv), len(T)) == (points, triangles)
    a, b = uv[T[:, 1]] - uv[T[:, 0]], uv[T[:, 2]] - uv[T[:, 0]]
    signed = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    assert np.allclose(signed, 1 / divisions**2)  # each half a square, all counter-clockwise
    x, y = corners[:, 0], corners[:, 1]
    assert signed.sum() / 2 == pytest.approx(0.5 * abs(x @ np.roll(y, -1) - y @ np.roll(x, -1)))
    e = (uv[T[:, [1, 2, 0]]] - uv[T]).reshape(-1, 2) * divisions
    lengths = np.sort(np.hypot(e[:, 0], e[:, 1]).reshape(-1, 3), axis=1)
    assert np.allclose(lengths, [1, 1, np.sqrt(2)])  # legs along u and v, the long side diagonal
    assert np.allclose(np.abs(e[np.isclose(np.hypot(e[:, 0], e[:, 1]), 1)]).max(axis=1), 1)
    # every corner on the lattice, every point of a side on it
    for k, corner in enumerate(corners):
        at = np.flatnonzero(np.isclose(uv, corner).all(axis=1))
        assert len(at) == 1 and sides[at[0], k] and sides[at[0], k - 1]
    assert sides.sum(axis=1).max() == 2


def test_every_lattice_point_is_located_in_the_triangle_it_lies_in():
    """A jittered triangulated square: each point's triangle contains it and its barycentric coordinates
    give it back; a polygon the net does not cover is refused."""
    rng = np.random.default_rng(1)
    k = 7
    g = np.stack(np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij"), -1).reshape(-1, 2) / k
    inner = (g > 0).all(axis=1) & (g < 1).all(axis=1)
    w = g + inner[:, None] * rng.uniform(-0.3 / k, 0.3 / k, g.shape)
    v = lambda i, j: i * (k + 1) + j
    T = np.array([t for i in range(k) for j in range(k)
                  for t in ((v(i, j), v(i + 1, j), v(i + 1, j + 1)), (v(i, j), v(i + 1, j + 1), v(i, j + 1)))])
    divisions = 13
    lattice = np.stack(np.meshgrid(np.arange(divisions + 1), np.arange(divisions + 1), indexing="ij"), -1).reshape(-1, 2)
    triangle, bary = locate(w, T, lattice, divisions)
    assert bary.min() >= -1e-12 and np.allclose(bary.sum(axis=1), 1)
    assert np.allclose(np.einsum("ki,kij->kj", bary, w[T[triangle]]), lattice / divisions, rtol=0, atol=1e-12)
    with pytest.raises(TopologyError, match="does not cover its polygon"):
        locate(w * 0.9, T, lattice, divisions)


def test_the_map_of_a_grown_net_onto_the_polygon_is_conformal(runs):
    """The cotangent Dirichlet minimiser with sliding sides: its Jacobian is a similarity to within 2 %
    on most triangles (the map is singular only at the flat corner)."""
    sim = runs["P"]
    patch, geo = sim.engine.patch, sim.engine.geometry
    grid = geo.curvature_grid
    X, T = patch.positions, patch.triangles
    on = (patch.mask[:, None] & grid.side_bits[None, :]) != 0
    at = on & np.roll(on, 1, axis=1)
    corner = np.where(at.any(axis=1), at.argmax(axis=1), -1)
    side = np.where(on.sum(axis=1) == 1, on.argmax(axis=1), -1)
    assert sorted(corner[corner >= 0]) == [0, 1, 2]
    w = conformal_coordinates(X, T, side, corner, grid.corners)
    assert np.allclose(w[corner >= 0], grid.corners[corner[corner >= 0]])
    e1, e2 = X[T[:, 1]] - X[T[:, 0]], X[T[:, 2]] - X[T[:, 0]]
    normal = np.cross(e1, e2)
    a = e1 / np.linalg.norm(e1, axis=1)[:, None]
    b = np.cross(normal / np.linalg.norm(normal, axis=1)[:, None], a)
    local = np.stack([np.stack([(e1 * a).sum(1), (e1 * b).sum(1)], 1), np.stack([(e2 * a).sum(1), (e2 * b).sum(1)], 1)], 1)
    image = np.stack([w[T[:, 1]] - w[T[:, 0]], w[T[:, 2]] - w[T[:, 0]]], 1)
    s = np.linalg.svd(np.linalg.solve(local, image), compute_uv=False)
    ratio = s[:, 0] / s[:, 1]
    assert np.median(ratio) <= 1.01 and np.percentile(ratio, 95) <= 1.05, (np.median(ratio), np.percentile(ratio, 95))


def test_a_rebuilt_patch_keeps_its_corners_and_puts_every_side_particle_on_its_element(runs):
    sim = runs["D"]
    engine = sim.engine
    patch, geo = engine.patch, engine.geometry
    rebuilt = grid_patch(patch, geo, 16)
    assert len(rebuilt.positions) == 81 and len(rebuilt.triangles) == 128
    for k in np.flatnonzero(patch.kind != FREE):
        if (patch.mask[k] & geo.curvature_grid.side_bits != 0).sum() >= 2:  # a corner
            at = np.flatnonzero(np.isclose(rebuilt.positions, patch.positions[k], rtol=0, atol=1e-15).all(axis=1))
            assert len(at) == 1 and rebuilt.kind[at[0]] == patch.kind[k] and rebuilt.mask[at[0]] == patch.mask[k]
    residual = np.abs(geo.project(rebuilt.positions, rebuilt.kind, rebuilt.constraint) - rebuilt.positions).max()
    assert residual <= 1e-15
    tp = EdgeTopology(rebuilt.triangles, len(rebuilt.positions))
    assert (~tp.boundary).sum() and (tp.valence >= 2).all()
    assert ((rebuilt.mask[tp.E[tp.boundary]] != 0).all())  # the boundary is on the patch's sides


# --- what it buys -------------------------------------------------------------------------------
@pytest.mark.parametrize("cell", ["P", "D"])
def test_error_x_triangles_per_cell_is_below_evolvers_and_the_even_nets(runs, cell):
    """Measured 3.85 (P) and 1.93 (D): the right isosceles shape (1/6 against 0.192 per |T|^2) and the
    conformal factor's sizing (h ~ kappa^-1/2); the even presets pay 4.85 and 2.55."""
    fast, even = error_x_triangles(runs[f"{cell}-fast"]), error_x_triangles(runs[cell])
    assert fast <= 0.93 * EVOLVER_ERROR_X_TRIANGLES[cell], fast
    assert even > EVOLVER_ERROR_X_TRIANGLES[cell] and fast <= 0.82 * even, (fast, even)
    m = runs[f"{cell}-fast"].metrics()
    assert m["converged"] and m["hessian_index"] == 0 and m["area_error"] > 0


def test_the_grid_levels_keep_their_layout_through_newton(runs):
    """Newton moves particles only along their shape directions: the final net is still the grid of the
    last level, n^2 triangles for P's solved triangle."""
    sim = runs["P-fast"]
    n = sim.engine.last_counts["grid_divisions"]
    assert len(sim.engine.patch.triangles) == n * n
    assert len(sim.engine.patch.positions) == (n + 1) * (n + 2) // 2


def test_neovius_on_its_grid_has_less_error_per_triangle_and_a_smaller_mirror_angle_than_sized():
    """The NEOVIUS preset's grid against the curvature-sized net it had before (measured at 0.0056:
    11.97 against 15.2, 1.06 deg against 1.3)."""
    grid = grown("NEOVIUS", 0.0056)
    sized = grown("NEOVIUS", 0.0056, **SIZED_NEOVIUS)
    assert grid.settings.curvature_grid_levels == 4
    assert grid.metrics()["converged"] and grid.metrics()["hessian_index"] == 0
    assert error_x_triangles(grid) <= 0.85 * error_x_triangles(sized), (error_x_triangles(grid), error_x_triangles(sized))
    assert grid.metrics()["mirror_angle_max_deg"] < sized.metrics()["mirror_angle_max_deg"]


@pytest.mark.parametrize("preset", ["P-fast", "D-fast", "NEOVIUS"])
@pytest.mark.parametrize("target", [0.1, 0.05, 0.02])
def test_a_grid_preset_grows_at_a_coarse_target_with_grids_on_all_but_the_first_level(preset, target):
    """``--length 0.05`` on P-fast was refused (four grid levels in a schedule of four): a shorter
    schedule builds grids on every level after the seed's."""
    settings = load_preset(preset)[1].with_target(target)
    sim = Simulation(settings)
    grid_levels = 0
    while not sim.finished:
        level = sim.level
        sim.step(1)
        if sim.engine.last_counts.get("grid_divisions") and sim.level_iteration == 1 and sim.level == level:
            grid_levels += 1
    m = sim.metrics()
    assert grid_levels == min(settings.curvature_grid_levels, len(settings.length_levels) - 1) >= 1
    assert m["converged"] and m["area_error"] > 0 and m["hessian_index"] == 0


def test_a_run_resumed_after_a_grid_level_repeats_the_straight_run_bit_for_bit():
    part = assert_resumes_bit_identically(load_preset("D-fast")[1], 14, 5)
    assert part.engine.last_counts.get("grid_divisions")  # saved after a grid level was built


# --- refusals -------------------------------------------------------------------------------------
def test_a_cell_with_a_malformed_curvature_grid_is_refused_in_one_line(tmp_path):
    cell = json.loads((ROOT / "core/model/cells/P.json").read_text())
    cell.update(name="Q", title="Test cell Q")
    cell["curvature_grid"]["corners"] = [[1, 0], [1, 1], [0, 0.5]]
    (tmp_path / "data/cells").mkdir(parents=True)
    (tmp_path / "data/cells/Q.json").write_text(json.dumps(cell))
    preset = json.loads((ROOT / "presets/P-fast.json").read_text())
    preset.update(cell="Q", name="Q")
    (tmp_path / "data/presets").mkdir()
    (tmp_path / "data/presets/Q.json").write_text(json.dumps(preset))
    env = dict(os.environ, TPMS_DATA=str(tmp_path / "data"))
    result = subprocess.run([sys.executable, "-m", "tpms_grower", "grow", "--cell", "Q", "--out", str(tmp_path / "out")],
                            capture_output=True, text=True, env=env)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].endswith("cell file Q.json is malformed: curvature_grid sides must be axis-parallel or diagonal"), lines
    assert not (tmp_path / "out").exists()
