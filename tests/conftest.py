import os
import tempfile

# Before anything imports bpy: Blender must never write to the user's own settings folder.
os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="tpms-blender-user-")

import numpy as np
import pytest

from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.product.simulation import Simulation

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


_EXIT_STATUS = []


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS.append(int(exitstatus))


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """Where Blender was loaded, end with pytest's verdict before Blender's exit-time destructors run.

    bpy 4.2.0 as a module segfaults in them (bpy_class_free, after Python is finalized) once an
    extension with property update callbacks was removed -- a minimal extension does the same, see
    test_install.blender_own_uninstall -- and so would turn a green run red.  Whether the extension
    itself leaves Blender able to exit cleanly is tested in test_install, in processes of their own.
    """
    import sys

    if "bpy" in sys.modules and _EXIT_STATUS:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT_STATUS[-1])
