"""A data folder with a malformed cell beside a good one: the extension still enables, its cell menu
lists the good cell and leaves the malformed one out, said once on the console."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from run_helpers import blender_with_extension

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = """  # after blender_with_extension's opening
items = [item.identifier for item in bpy.types.Object.bl_rna.properties["tpms"].fixed_type.properties["cell"].enum_items]
assert items == ["P", "BATWING", "CLP", "D", "FRD", "Good", "IWP", "NEOVIUS"], items
assert bpy.ops.tpms.add_surface(cell="Good") == {"FINISHED"}
assert bpy.ops.tpms.grow(steps=5) == {"FINISHED"}
print("grown:", bpy.context.active_object.tpms.cell)
"""


def test_a_malformed_data_cell_leaves_the_extension_and_the_other_cells_usable(tmp_path):
    pytest.importorskip("bpy")
    cells = tmp_path / "data/cells"
    cells.mkdir(parents=True)
    good = json.loads((ROOT / "core/model/cells/P.json").read_text())
    (cells / "Good.json").write_text(json.dumps(dict(good, name="Good", title="Good cell")))
    (cells / "Broken.json").write_text(json.dumps(dict(good, name="Broken", lattice_period=-1)))
    script = tmp_path / "cells.py"
    script.write_text(blender_with_extension(ROOT, "c") + SCRIPT)
    result = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path,
                            env=dict(os.environ, TPMS_DATA=str(tmp_path / "data")))
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert "grown: Good" in result.stdout
    skipped = [line for line in result.stdout.splitlines() if "Broken" in line]
    assert skipped == ["TPMS: the cell Broken is left out: cell file Broken.json is malformed: lattice_period must be "
                       "a positive number in [1e-06, 1e+06]"], result.stdout[-2000:]
