"""A cell's name is used as its data spells it (here the mixed-case "Gyr", a data-only cell) in the
command line's outputs, Blender's cell menu, its presets and the headless render; a lookup by name
may ignore the case."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from run_helpers import blender_with_extension

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "tpms_grower"


def data_folder_with_gyr(folder: Path) -> Path:
    """A TPMS_DATA folder with the cell "Gyr" (P's geometry under a mixed-case name), its soap preset
    "Gyr" and its thesis preset "Gyr-thesis", which names the cell in another case ("gyr")."""
    cell = json.loads((ROOT / "core/model/cells/P.json").read_text())
    cell.update(name="Gyr", title="Test cell Gyr")
    (folder / "cells").mkdir(parents=True)
    (folder / "cells/Gyr.json").write_text(json.dumps(cell))
    (folder / "presets").mkdir()
    soap = json.loads((ROOT / "presets/P.json").read_text())
    soap.update(cell="Gyr", name="Gyr", length_levels=soap["length_levels"][:3])
    (folder / "presets/Gyr.json").write_text(json.dumps(soap))
    thesis = json.loads((ROOT / "presets/P-thesis.json").read_text())
    thesis.update(cell="gyr", name="Gyr-thesis", length_levels=thesis["length_levels"][:3])
    (folder / "presets/Gyr-thesis.json").write_text(json.dumps(thesis))
    return folder


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    return dict(os.environ, TPMS_DATA=str(data_folder_with_gyr(tmp_path_factory.mktemp("data"))))


def grow(env: dict, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", PACKAGE, "grow", *args], capture_output=True, text=True,
                          env=env, cwd=cwd)


def test_the_command_line_writes_a_data_cell_s_name_as_its_data_spells_it(env, tmp_path):
    result = grow(env, tmp_path, "--cell", "GYR", "--out", str(tmp_path / "soap"))
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "soap/report.json").read_text())
    assert (report["cell"], report["preset"], report["settings"]["cell"]) == ("Gyr", "Gyr", "Gyr")
    assert "cell Gyr, preset Gyr," in (tmp_path / "soap/patch.obj").read_text().splitlines()[0]
    # the thesis preset names the cell "gyr": the outputs still say "Gyr", in a folder named after the preset
    result = grow(env, tmp_path, "--cell", "gyr", "--mode", "thesis")
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "tpms_out/Gyr-thesis/report.json").read_text())
    assert (report["cell"], report["preset"], report["settings"]["cell"]) == ("Gyr", "Gyr-thesis", "Gyr")


def test_the_headless_render_of_a_data_cell_finds_it_in_blender_s_cell_menu(env, tmp_path):
    pytest.importorskip("bpy")
    picture = tmp_path / "Gyr.png"
    result = grow(env, tmp_path, "--cell", "gyr", "--mode", "thesis", "--render", str(picture), "--engine", "workbench",
                  "--resolution", "32x24", "--out", str(tmp_path / "out"))
    assert result.returncode == 0, result.stderr[-2000:]
    assert picture.is_file() and json.loads((tmp_path / "out/report.json").read_text())["cell"] == "Gyr"


BLENDER_SCRIPT = """  # after blender_with_extension's opening
registry = sys.modules["bl_ext.g.tpms_grower.operators.registry"]
items = [item.identifier for item in bpy.types.Object.bl_rna.properties["tpms"].fixed_type.properties["cell"].enum_items]
assert "Gyr" in items and "GYR" not in items, items
assert bpy.ops.tpms.add_surface(cell="Gyr") == {"FINISHED"}
obj = bpy.context.active_object
props = obj.tpms
assert (props.cell, props.mode, props.length_levels) == ("Gyr", "SOAP", "0.384, 0.192, 0.096"), \\
    (props.cell, props.mode, props.length_levels)  # the cell's own preset "Gyr"
assert bpy.ops.tpms.grow(steps=30) == {"FINISHED"}
sim = registry.cached(obj)
assert (sim.cell.name, sim.settings.cell) == ("Gyr", "Gyr") and sim.state.particle_count > 5
props.mode = "THESIS"  # the mode's default preset for the cell: "Gyr-thesis", which spells it "gyr"
assert props.status.startswith("mode THESIS: preset Gyr-thesis applied"), props.status
assert props.cell == "Gyr" and len(props.length_levels.split(",")) == 3
assert bpy.ops.tpms.grow(steps=30) == {"FINISHED"}
sim = registry.cached(obj)
assert (sim.settings.cell, sim.settings.mode, sim.iteration) == ("Gyr", "thesis", 30)
assert bpy.ops.tpms.preset_apply(name="gyr") == {"FINISHED"}  # a preset's name in any case
assert (props.cell, props.mode) == ("Gyr", "SOAP")  # the status adds the cell size the preset was made for
assert props.status.startswith("preset Gyr applied: " + props.description + " The preset is for a = 650; here a = "), props.status
print("cell Gyr grown:", sim.state.particle_count)
"""


def test_a_mixed_case_data_cell_is_added_grown_and_given_its_presets_in_blender(env, tmp_path):
    pytest.importorskip("bpy")
    script = tmp_path / "gyr.py"
    script.write_text(blender_with_extension(ROOT, "g") + BLENDER_SCRIPT)
    result = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert "cell Gyr grown:" in result.stdout


def data_folder_with_impostors(folder: Path) -> Path:
    """A TPMS_DATA folder whose cell "p" is D's geometry and whose preset "p-thesis-draft" another
    growth: each spelled as a shipped name in another case."""
    cell = json.loads((ROOT / "core/model/cells/D.json").read_text())
    cell.update(name="p", title="Impostor p")
    (folder / "cells").mkdir(parents=True)
    (folder / "cells/p.json").write_text(json.dumps(cell))
    preset = json.loads((ROOT / "presets/P-thesis-draft.json").read_text())
    preset.update(name="p-thesis-draft", description="Impostor preset", k=12.5)
    (folder / "presets").mkdir()
    (folder / "presets/p-thesis-draft.json").write_text(json.dumps(preset))
    return folder


def ignored_lines(text: str) -> list[str]:
    return sorted(line for line in text.splitlines() if "is ignored" in line)


def test_a_data_folder_s_p_replaces_neither_the_shipped_cell_nor_its_preset_on_the_command_line(tmp_path):
    data = data_folder_with_impostors(tmp_path / "data")
    env = dict(os.environ, TPMS_DATA=str(data))
    shipped = json.loads((ROOT / "presets/P-thesis-draft.json").read_text())
    for args in (("--preset", "P-thesis-draft"), ("--preset", "p-thesis-draft"), ("--cell", "P", "--mode", "thesis",
                                                                                   "--quality", "draft")):
        result = grow(env, tmp_path, *args, "--out", str(tmp_path / "o"))
        assert result.returncode == 0, result.stderr
        report = json.loads((tmp_path / "o/report.json").read_text())
        assert (report["cell"], report["preset"]) == ("P", "P-thesis-draft")
        assert (report["settings"]["description"], report["settings"]["k"]) == (shipped["description"], shipped["k"])
        assert ignored_lines(result.stderr) == [
            f"tpms_grower: TPMS_DATA's {data}/cells/p.json is ignored: the shipped cell P has its name",
            f"tpms_grower: TPMS_DATA's {data}/presets/p-thesis-draft.json is ignored: the shipped preset "
            "P-thesis-draft has its name"]


def test_the_headless_render_reports_a_data_folder_s_impostor_once(tmp_path):
    pytest.importorskip("bpy")
    data = data_folder_with_impostors(tmp_path / "data")
    result = grow(dict(os.environ, TPMS_DATA=str(data)), tmp_path, "--preset", "P-thesis-draft", "--render",
                  str(tmp_path / "P.png"), "--engine", "workbench", "--resolution", "32x24", "--out", str(tmp_path / "o"))
    assert result.returncode == 0, result.stderr[-2000:]
    assert len(ignored_lines(result.stdout + result.stderr)) == 2, result.stdout + result.stderr


IMPOSTOR_SCRIPT = """  # after blender_with_extension's opening
presets = sys.modules["bl_ext.i.tpms_grower.operators.presets"]
items = {item.identifier: item.name for item in
         bpy.types.Object.bl_rna.properties["tpms"].fixed_type.properties["cell"].enum_items}
assert sorted(items) == ["BATWING", "CLP", "D", "FRD", "IWP", "NEOVIUS", "P"] and items["P"] != "Impostor p", items
stems = [path.stem for path in presets.builtin_paths()]
assert len({stem.lower() for stem in stems}) == len(stems) and "P-thesis-draft" in stems, stems
assert bpy.ops.tpms.add_surface(cell="P", mode="THESIS") == {"FINISHED"}
obj = bpy.context.active_object
assert bpy.ops.tpms.preset_apply(name="p-thesis-draft") == {"FINISHED"}
assert obj.tpms.description != "Impostor preset" and obj.tpms.k != 12.5, (obj.tpms.description, obj.tpms.k)
assert bpy.ops.tpms.grow(steps=5) == {"FINISHED"}
sim = sys.modules["bl_ext.i.tpms_grower.operators.registry"].cached(obj)
assert (sim.settings.cell, sim.cell.title) == ("P", items["P"]), (sim.settings.cell, sim.cell.title)
print("menus checked")
"""


def test_a_data_folder_s_p_is_in_neither_of_blender_s_menus_and_is_reported_once(tmp_path):
    pytest.importorskip("bpy")
    data = data_folder_with_impostors(tmp_path / "data")
    script = tmp_path / "impostor.py"
    script.write_text(blender_with_extension(ROOT, "i") + IMPOSTOR_SCRIPT)
    result = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path,
                            env=dict(os.environ, TPMS_DATA=str(data)), timeout=300)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert "menus checked" in result.stdout
    assert ignored_lines(result.stdout) == [
        f"TPMS: TPMS_DATA's {data}/cells/p.json is ignored: the shipped cell P has its name",
        f"TPMS: TPMS_DATA's {data}/presets/p-thesis-draft.json is ignored: the shipped preset P-thesis-draft "
        "has its name"]
