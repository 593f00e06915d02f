"""Joints from the welded module, and fabrication handed its reference surface (core/product/fabrication)."""

import ast
from pathlib import Path

import numpy as np
import pytest

from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.product.fabrication import FabricationSettings, make_kit
from tpms_grower.core.product.fabrication.joints import module_stars
from tpms_grower.core.product.reference import net_reference
from tpms_grower.core.product.simulation import Simulation
from tpms_grower.core.product.symmetry import reflect

FABRICATION = Path(__file__).resolve().parents[1] / "core" / "product" / "fabrication"


def module_valence(mesh) -> tuple[np.ndarray, np.ndarray]:
    """Per welded vertex: its number of edges and whether it is interior (on no edge of one face)."""
    f = mesh.faces.astype(np.int64)
    n = len(mesh.vertices)
    ends = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    keys, uses = np.unique(ends[:, 0] * n + ends[:, 1], return_counts=True)
    edges = np.stack([keys // n, keys % n], axis=1)
    interior = np.ones(n, bool)
    interior[edges[uses == 1].ravel()] = False
    return np.bincount(edges.ravel(), minlength=n), interior


@pytest.mark.parametrize("preset", ["P", "D", "NEOVIUS", "BATWING", "CLP", "IWP", "FRD"])
def test_every_interior_joint_has_its_welded_module_valence(preset):
    # joints.csv writes len(stars[v]) for each module.obj vertex (source (m, g, v)); the rationalized
    # patch has the grown one's springs, so the grown patch's stars and module decide it
    sim = Simulation(load_preset(preset)[1])
    sim.run()
    st = sim.state
    module = reflect(sim.cell, st, sim.size)
    valence, interior = module_valence(module)
    stars = module_stars(sim.cell, st.positions, st.springs, st.on_faces, st.on_segments)
    joint_valence = np.array([len(s) for s in stars])[module.source[:, 2]]
    assert interior.sum() > 0.9 * len(interior)
    wrong = np.flatnonzero(interior & (joint_valence != valence))
    assert len(wrong) == 0, f"{len(wrong)} of {interior.sum()} interior joints, e.g. {joint_valence[wrong[:5]]} " \
                            f"for {valence[wrong[:5]]}"
    # a joint on the module's boundary has at least the module's struts (the lattice's star)
    assert (joint_valence >= valence).all()
    # every strut of a star is a distinct unit direction
    for s in stars:
        assert np.allclose(np.linalg.norm(s, axis=1), 1.0)
        assert (s @ s.T)[np.triu_indices(len(s), 1)].max(initial=-1.0) < 1.0 - 1e-9


def imported_modules(path: Path) -> set[str]:
    """The absolute module names a fabrication module imports (relative imports resolved)."""
    package = ["tpms_grower", "core", "product", "fabrication"]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = package[:len(package) - node.level + 1] if node.level else []
            module = ".".join(base + ([node.module] if node.module else []))
            out |= {module} | {f"{module}.{a.name}" for a in node.names}
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
    return out


def test_fabrication_grows_nothing_itself():
    forbidden = {"tpms_grower.core.product.simulation", "tpms_grower.core.model.settings.load_preset",
                 "tpms_grower.core.model.settings.builtin_presets"}
    found = {p.name: imported_modules(p) for p in sorted(FABRICATION.glob("*.py"))}
    assert "tpms_grower.core.model.settings.MAX_FABRICATION_STARTS" in found["__init__.py"]  # the walk sees them
    assert {name: sorted(m & forbidden) for name, m in found.items() if m & forbidden} == {}


def test_the_kit_is_held_on_the_reference_it_is_handed():
    sim = Simulation(load_preset("P-build")[1])
    sim.run()
    kit = make_kit(sim, FabricationSettings(classes=6), net_reference(sim.state, "the net itself"))
    f = kit.figures()
    assert f["reference_surface"] == "the net itself" and kit.reference.positions is sim.state.positions
