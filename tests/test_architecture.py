"""The package's layering, read from its source: no import cycle, core on numpy/scipy/stdlib only, core's
layers (model, engines, product) importing only downwards, nothing below the panels imports them; and a
cell added by data alone."""

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

from run_helpers import blender_with_extension

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "tpms_grower"
LAYERS = ("core", "operators", "panels")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join([PACKAGE] + parts)


def package_modules() -> dict[str, Path]:
    files = [ROOT / "__init__.py", ROOT / "__main__.py", ROOT / "cli.py", ROOT / "properties.py"]
    for layer in LAYERS:
        files += sorted((ROOT / layer).rglob("*.py"))
    return {module_name(p): p for p in files}


def imports_of(name: str, path: Path, modules: dict) -> tuple[set, set]:
    """(the package's modules it imports, the top-level names of everything else it imports)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    inside, outside = set(), set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = ".".join(base[:len(base) - node.level + 1])
                stem = f"{base}.{node.module}" if node.module else base
            else:
                stem = node.module
            # "from . import x" names submodules; "from .m import f" names the module m
            targets = [f"{stem}.{a.name}" if f"{stem}.{a.name}" in modules else stem for a in node.names]
        else:
            continue
        for target in targets:
            if target.split(".")[0] == PACKAGE:
                while target not in modules and "." in target:
                    target = target.rsplit(".", 1)[0]
                if target != name:
                    inside.add(target)
            else:
                outside.add(target.split(".")[0])
    return inside, outside


def test_the_package_has_no_import_cycle():
    modules = package_modules()
    graph = {name: imports_of(name, path, modules)[0] for name, path in modules.items()}
    state, cycles = {}, []

    def visit(node, trail):
        state[node] = "open"
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                cycles.append(" -> ".join(trail[trail.index(nxt):] + [nxt]))
            elif nxt not in state:
                visit(nxt, trail + [nxt])
        state[node] = "done"

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])
    assert cycles == []
    assert len(graph) >= 30  # the walk found the package


def test_core_imports_only_numpy_scipy_and_the_standard_library():
    modules = package_modules()
    allowed = {"numpy", "scipy"} | set(sys.stdlib_module_names)
    offenders = []
    for name, path in modules.items():
        if name.startswith(f"{PACKAGE}.core"):
            inside, outside = imports_of(name, path, modules)
            offenders += [f"{name}: {m}" for m in sorted(outside - allowed)]
            offenders += [f"{name}: {m}" for m in sorted(inside) if not m.startswith(f"{PACKAGE}.core")]
    assert offenders == []


# core's layers (each folder's README): what each may import besides itself
CORE_LAYERS = {"model": set(), "soap": {"model"}, "thesis": {"model"}, "product": {"model", "soap", "thesis"}}


def core_layer(name: str) -> str | None:
    parts = name.split(".")
    return parts[2] if len(parts) > 2 and parts[1] == "core" else None


def test_core_layers_import_only_downwards():
    modules = package_modules()
    layered = [name for name in modules if core_layer(name)]
    assert {core_layer(name) for name in layered} == set(CORE_LAYERS)  # every module is in a layer
    assert [name for name in modules if name.startswith(f"{PACKAGE}.core.") and not core_layer(name) in CORE_LAYERS] == []
    offenders = [f"{name}: {m}" for name in layered for m in imports_of(name, modules[name], modules)[0]
                 if core_layer(m) not in CORE_LAYERS[core_layer(name)] | {core_layer(name)}]
    assert offenders == []


def test_nothing_below_the_panels_imports_them():
    modules = package_modules()
    offenders = [f"{name}: {m}" for name, path in modules.items()
                 if name.startswith((f"{PACKAGE}.core", f"{PACKAGE}.operators"))
                 for m in imports_of(name, path, modules)[0] if m.startswith(f"{PACKAGE}.panels")]
    assert offenders == []


def test_the_walk_sees_the_imports_it_checks():
    # a module of each kind of import statement, so that a broken walk cannot pass the tests above
    modules = package_modules()
    inside, outside = imports_of(f"{PACKAGE}.operators.grow", ROOT / "operators/grow.py", modules)
    assert {f"{PACKAGE}.core.product.simulation", f"{PACKAGE}.operators.registry", f"{PACKAGE}.operators.surface"} <= inside
    assert "bpy" in outside
    inside, _ = imports_of(f"{PACKAGE}.panels.sidebar", ROOT / "panels/sidebar.py", modules)
    assert f"{PACKAGE}.operators.registry" in inside


# --- a cell added by data alone ---------------------------------------------------------------------
def data_folder_with_a_new_cell(tmp_path: Path) -> Path:
    """A TPMS_DATA folder with the cell "Q" (P's geometry under another name) and its soap preset."""
    cell = json.loads((ROOT / "core/model/cells/P.json").read_text())
    cell.update(name="Q", title="Test cell Q")
    (tmp_path / "cells").mkdir(parents=True)
    (tmp_path / "cells/Q.json").write_text(json.dumps(cell))
    preset = json.loads((ROOT / "presets/P.json").read_text())
    preset.update(cell="Q", name="Q", length_levels=preset["length_levels"][:4])
    (tmp_path / "presets").mkdir()
    (tmp_path / "presets/Q.json").write_text(json.dumps(preset))
    return tmp_path


def test_a_cell_added_by_data_alone_grows_from_the_command_line(tmp_path):
    data = data_folder_with_a_new_cell(tmp_path / "data")
    env = dict(os.environ, TPMS_DATA=str(data))
    out = tmp_path / "out"
    result = subprocess.run([sys.executable, "-m", PACKAGE, "grow", "--cell", "q", "--out", str(out)],
                            capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stderr
    report = json.loads((out / "report.json").read_text())
    assert report["cell"] == "Q" and report["preset"] == "Q" and report["particles"] > 20
    assert report["module_euler_characteristic"] == -4 and report["module_boundary_loops"] == 6
    # without the data folder the cell does not exist
    result = subprocess.run([sys.executable, "-m", PACKAGE, "grow", "--cell", "q", "--out", str(tmp_path / "x")],
                            capture_output=True, text=True)
    assert result.returncode == 2 and "unknown cell 'q'; available: P, BATWING, CLP, D, FRD, IWP, NEOVIUS" in result.stderr


BLENDER_SCRIPT = """  # after blender_with_extension's opening
items = [item.identifier for item in bpy.types.Object.bl_rna.properties["tpms"].fixed_type.properties["cell"].enum_items]
assert "Q" in items and "P" in items, items
assert bpy.ops.tpms.add_surface(cell="Q") == {"FINISHED"}
obj = bpy.context.active_object
assert obj.tpms.cell == "Q"
assert bpy.ops.tpms.grow(steps=30) == {"FINISHED"}
sim = sys.modules["bl_ext.q.tpms_grower.operators.registry"].cached(obj)
assert sim.cell.name == "Q" and sim.state.particle_count > 20, sim.state.particle_count
print("cell Q grown:", sim.state.particle_count)
"""


def test_a_cell_added_by_data_alone_is_in_the_blender_cell_menu_and_grows(tmp_path):
    data = data_folder_with_a_new_cell(tmp_path / "data")
    env = dict(os.environ, TPMS_DATA=str(data))
    script = tmp_path / "q.py"
    script.write_text(blender_with_extension(ROOT, "q") + BLENDER_SCRIPT)
    result = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert "cell Q grown:" in result.stdout
