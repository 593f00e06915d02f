import ast
import importlib.util
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BLENDER_EXT = next(Path(importlib.util.find_spec("bpy").submodule_search_locations[0]).glob(
    "*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))  # under the bpy's own version folder


def test_core_never_imports_blender_modules():
    offenders = []
    for path in (ROOT / "core").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            offenders += [f"{path.name}: {n}" for n in names if n.split(".")[0] in ("bpy", "bmesh", "mathutils")]
    assert offenders == []
    assert len(list((ROOT / "core").rglob("*.py"))) >= 10


def test_command_line_and_core_run_without_blender():
    code = ("import sys, tpms_grower.core.product.simulation, tpms_grower.cli;"
            "assert not any(m.split('.')[0] in ('bpy', 'bmesh', 'mathutils') for m in sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_manifest_has_the_binding_fields():
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    assert manifest["id"] == "tpms_grower"
    assert manifest["blender_version_min"] == "4.2.0"
    assert manifest["license"] == ["SPDX:GPL-3.0-or-later"]
    assert manifest["type"] == "add-on"
    # the least permissions: files only (presets), each with its reason (Blender allows 64 characters)
    assert list(manifest["permissions"]) == ["files"] and 0 < len(manifest["permissions"]["files"]) <= 64
    assert "platforms" not in manifest and "wheels" not in manifest  # the build adds them per zip


def test_blender_extension_tool_validates_and_builds_a_clean_zip(tmp_path):
    result = subprocess.run([sys.executable, str(BLENDER_EXT), "validate", str(ROOT)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    result = subprocess.run([sys.executable, str(BLENDER_EXT), "build", "--source-dir", str(ROOT),
                             "--output-dir", str(tmp_path)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    names = zipfile.ZipFile(next(tmp_path.glob("*.zip"))).namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names and "core/model/cells/P.json" in names
    for excluded in (".venv/", "tests/", "benchmarks/", "docs/", ".ci/", "pyproject.toml", "__pycache__", ".git"):
        assert not any(n.startswith(excluded) or f"/{excluded}" in n for n in names), excluded


def test_presets_name_a_cell_and_never_define_one():
    import json

    for path in (ROOT / "presets").glob("*.json"):
        data = json.loads(path.read_text())
        assert isinstance(data["cell"], str)
        assert not {"faces", "points", "segments", "generators", "seed_triangles"} & data.keys(), path.name
    assert not list((ROOT / "presets").glob("*.py"))
