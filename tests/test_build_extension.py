"""The zip build: four platform zips, each with exactly its scipy wheels for Python 3.11 and 3.13, verified."""

import importlib.util
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def load_tool():
    spec = importlib.util.spec_from_file_location("build_extension", ROOT / "tools" / "build_extension.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


tool = load_tool()


def stand_in_wheels(folder: Path) -> Path:
    """Every pinned wheel as a tiny stand-in (no download in this test; test_install uses the real ones)."""
    folder.mkdir()
    for name in tool.WHEELS.values():
        with zipfile.ZipFile(folder / name, "w") as z:
            z.writestr("scipy/__init__.py", "")
    return folder


def run(tmp_path, wheels, *extra):
    out = tmp_path / "dist"
    code = tool.main(["--no-download", "--wheel-dir", str(wheels), "--output-dir", str(out),
                      "--staging-dir", str(tmp_path / "stage"), *extra])
    return code, out


def test_the_build_writes_four_zips_each_with_exactly_its_wheels_for_both_pythons(tmp_path, capsys):
    code, out = run(tmp_path, stand_in_wheels(tmp_path / "wheels"))
    assert code == 0
    zips = sorted(out.glob("tpms_grower-*.zip"))
    assert [z.name for z in zips] == [f"tpms_grower-0.1.0-{p}.zip" for p in
                                      ("linux_x64", "macos_arm64", "macos_x64", "windows_x64")]
    printed = capsys.readouterr().out.splitlines()
    assert len(printed) == 4 and all(line.endswith(" MB") for line in printed)  # the sizes
    for platform in tool.PLATFORMS:
        with zipfile.ZipFile(out / tool.zip_name(platform)) as z:
            names = z.namelist()
            manifest = tomllib.loads(z.read("blender_manifest.toml").decode())
        wheels = sorted(n for n in names if n.startswith("wheels/"))
        assert wheels == sorted(f"wheels/{tool.WHEELS[(py, platform)]}" for py in ("3.11", "3.13"))
        assert any("-cp311-" in w for w in wheels) and any("-cp313-" in w for w in wheels)
        assert manifest["permissions"] == {"files": "Reads and saves presets (JSON), exports parts and cut lists"}
        generated = manifest["build"]["generated"]
        assert generated["platforms"] == [platform]
        assert sorted(generated["wheels"]) == sorted("./" + w for w in wheels)
        assert "__init__.py" in names and "core/model/cells/P.json" in names and "presets/P.json" in names
        assert not any(n.startswith(("tests/", "tools/", "benchmarks/", "docs/", ".venv", ".ci/")) for n in names)
        assert not any("numpy" in n or "__pycache__" in n for n in names)
    # the repository's own manifest lists no wheels: validate and source-folder loading need none
    assert "wheels" not in tomllib.loads((ROOT / "blender_manifest.toml").read_text())


@pytest.mark.parametrize("missing", sorted(tool.WHEELS.values()))
def test_a_missing_wheel_fails_the_build_with_one_line_naming_it(tmp_path, capsys, missing):
    wheels = stand_in_wheels(tmp_path / "wheels")
    (wheels / missing).unlink()
    code, out = run(tmp_path, wheels)
    err = capsys.readouterr().err
    assert code == 2 and len(err.splitlines()) == 1 and missing in err
    assert not list(out.glob("*.zip"))


def test_building_one_platform_needs_only_its_wheels(tmp_path):
    wheels = stand_in_wheels(tmp_path / "wheels")
    (wheels / tool.WHEELS[("3.13", "windows-x64")]).unlink()
    code, out = run(tmp_path, wheels, "--platform", "linux-x64")
    assert code == 0 and [z.name for z in out.glob("*.zip")] == ["tpms_grower-0.1.0-linux_x64.zip"]


def rewritten(src: Path, dst: Path, drop=(), add=()):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if item.filename not in drop:
                zout.writestr(item, zin.read(item))
        for name in add:
            zout.writestr(name, "")
    return dst


def test_verify_refuses_a_zip_without_its_wheel_or_with_a_stray_file(tmp_path):
    code, out = run(tmp_path, stand_in_wheels(tmp_path / "wheels"), "--platform", "linux-x64")
    good = out / tool.zip_name("linux-x64")
    blender_ext = tool.blender_ext()
    tool.verify(good, "linux-x64", blender_ext)
    wheel = tool.WHEELS[("3.13", "linux-x64")]
    cases = [
        (rewritten(good, tmp_path / "tiny.zip", drop=[f"wheels/{wheel}"]), f"lacks the wheel {wheel}"),
        (rewritten(good, tmp_path / "tests.zip", add=["tests/test_cli.py"]), "holds tests/test_cli.py"),
        (rewritten(good, tmp_path / "venv.zip", add=[".venv/bin/python"]), "holds .venv/bin/python"),
        (rewritten(good, tmp_path / "other.zip", add=[f"wheels/{tool.WHEELS[('3.11', 'windows-x64')]}"]),
         "another platform"),
    ]
    for bad, message in cases:
        with pytest.raises(tool.BuildError, match=message):
            tool.verify(bad, "linux-x64", blender_ext)
    with pytest.raises(tool.BuildError, match=f"lacks the wheel {tool.WHEELS[('3.11', 'windows-x64')]}"):
        tool.verify(good, "windows-x64", blender_ext)  # the Linux zip is no Windows zip


def test_the_bundled_scipy_is_the_one_pinned_for_each_python():
    dependencies = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    assert f"scipy=={tool.SCIPY['3.11']}; python_version < '3.13'" in dependencies
    assert f"scipy=={tool.SCIPY['3.13']}; python_version >= '3.13'" in dependencies
    # Blender 4.2.0 ignores the Python tag and unpacks the higher version: it must be the cp311 wheel
    assert tuple(map(int, tool.SCIPY["3.11"].split("."))) > tuple(map(int, tool.SCIPY["3.13"].split(".")))
    for (python, _), name in tool.WHEELS.items():
        tag = "cp" + python.replace(".", "")
        assert name.startswith(f"scipy-{tool.SCIPY[python]}-{tag}-{tag}-")
