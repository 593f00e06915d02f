"""Helpers of the tests that run a growth, and of those that run Blender in a process of its own."""

from pathlib import Path

import numpy as np

from tpms_grower.core.product.simulation import Simulation

# Neovius's settings sized by the curvature (core/sizing.py), as its presets were before they took
# curvature-line grids: the sizing tests' net, and the grid tests' comparison
SIZED_NEOVIUS = dict(curvature_grid_levels=0, sizing_exponent=0.5, sizing_ratio=4.0, sizing_gradation=1.2,
                     sizing_mirror=0.6, spacing_rounds=5, final_relax_iterations=10)


def assert_resumes_bit_identically(settings, before: int, after: int) -> Simulation:
    """A run saved after ``before`` iterations and resumed for ``after`` more ends, array for array, where
    a straight run of the same iterations does; returns the saved run (for checks on where it stopped)."""
    straight = Simulation(settings)
    straight.step(before)
    straight.step(after)
    part = Simulation(settings)
    part.step(before)
    resumed = Simulation.from_snapshot(settings, {k: np.array(v) for k, v in part.snapshot().items()})
    resumed.step(after)
    a, b = straight.snapshot(), resumed.snapshot()
    for key in a:
        assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), key
    return part


def blender_with_extension(root: Path, repo: str) -> str:
    """The opening of a script for a fresh Python process: Blender (bpy) with a temporary user folder and
    the extension at ``root`` enabled from a user repository ``repo`` (enabling it reads TPMS_DATA)."""
    return f"""import os, sys, tempfile
from pathlib import Path
os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp()
import bpy
import addon_utils
folder = Path(tempfile.mkdtemp())
(folder / "tpms_grower").symlink_to({str(root)!r}, target_is_directory=True)
bpy.ops.wm.read_homefile(use_empty=True)
bpy.context.preferences.extensions.repos.new(name="{repo}", module="{repo}", custom_directory=str(folder), source="USER")
addon_utils.enable("bl_ext.{repo}.tpms_grower", default_set=True, handle_error=None)
"""
