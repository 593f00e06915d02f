import os
import tempfile

# Before anything imports bpy: Blender must never write to the user's own settings folder.
os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="tpms-blender-user-")

import numpy as np
import pytest

from tpms_grower.core.settings import load_preset
from tpms_grower.core.simulation import Simulation

THESIS_TABLE = [(150, 5, 8), (90, 10, 19), (60, 14, 29), (40, 30, 71), (25, 55, 138), (20, 79, 205)]


def cell_inequality_violation(positions: np.ndarray, a: float) -> float:
    """How far particles are outside 0 <= y <= x <= z <= a/2 (0 inside), in units of a."""
    x, y, z = positions.T
    return float(max(0.0, (-y).max(), (y - x).max(), (x - z).max(), (z - a / 2).max()) / a)


@pytest.fixture(scope="session")
def thesis_settings():
    return load_preset("P-thesis")[1]


@pytest.fixture(scope="session")
def grown_thesis(thesis_settings):
    sim = Simulation(thesis_settings)
    sim.run()
    return sim
