"""The zip build: scipy wheels staged next to the code and listed in the manifest, one zip per platform."""

import importlib.util
import tomllib
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def load_tool():
    spec = importlib.util.spec_from_file_location("build_extension", ROOT / "tools" / "build_extension.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_build_bundles_the_wheel_per_platform(tmp_path, monkeypatch):
    tool = load_tool()
    wheels = tmp_path / "wheels"
    wheels.mkdir()
    name = "scipy-1.15.3-cp311-cp311-manylinux_2_17_x86_64.manylinux2014_x86_64.whl"
    with zipfile.ZipFile(wheels / name, "w") as z:  # a stand-in: no download in tests
        z.writestr("scipy/__init__.py", "")
    staging_root = tmp_path / "stage"
    out = tmp_path / "dist"
    assert tool.main(["--no-download", "--wheel-dir", str(wheels), "--output-dir", str(out),
                      "--staging-dir", str(staging_root)]) == 0
    manifest = tomllib.loads((staging_root / "tpms_grower" / "blender_manifest.toml").read_text())
    assert manifest["wheels"] == [f"./wheels/{name}"] and manifest["platforms"] == ["linux-x64"]
    (zip_path,) = out.glob("tpms_grower-*.zip")
    assert "linux" in zip_path.name
    names = zipfile.ZipFile(zip_path).namelist()
    assert f"wheels/{name}" in names and "__init__.py" in names and "core/cells/P.json" in names
    assert not any(n.startswith(("tests/", "tools/", "benchmarks/", ".venv/")) for n in names)
    assert not any("numpy" in n for n in names)
    # the repository's own manifest lists no wheels: validate and source-folder loading need none
    assert "wheels" not in tomllib.loads((ROOT / "blender_manifest.toml").read_text())
