"""Build the extension zips, one per platform, each with scipy for both of Blender's Pythons, and verify them.

    .venv/bin/python tools/build_extension.py [--output-dir dist] [--wheel-dir wheels] [--no-download]
                                              [--platform linux-x64 ...]

Blender ships numpy but not scipy.  Blender 4.2-5.0 run Python 3.11 with numpy 1.26.4; 5.1 and later
run Python 3.13 (the ``bpy`` packages require numpy >=1.26,<2 for 5.1.0 and >=2.2,<3 from 5.1.1 on).
So every zip carries two scipy wheels, both declaring numpy >=1.26.4,<2.7: 1.17.1 for cp311 and
1.17.0 for cp313.  Blender 5.0 installs the wheel that matches its own Python and skips the other;
Blender 4.2.0 matches wheels by platform only ("TODO: Match Python & ABI tags" in its bl_pkg) and
of two wheels of one name unpacks the higher version, so the cp311 wheel must be the newer release
(a zip with cp311 1.15.3 and cp313 1.17.1 installed the cp313 scipy on 4.2.0, which could not load).

1. ``pip download`` the pinned wheels (``WHEELS``) into ``--wheel-dir`` (default ``wheels/``,
   git-ignored; files already there are reused);
2. copy the extension source into a staging folder under ``build/``, add the wheels and a manifest
   that lists them (``wheels = [...]``, ``platforms = [...]``);
3. run Blender's own ``blender_ext.py validate`` and ``build --split-platforms``;
4. verify every zip: ``blender_ext.py validate`` on the zip, exactly its platform's wheels for both
   Pythons and nothing else under ``wheels/``, its manifest listing them, nothing from tests, docs,
   benchmarks, tools or a virtual environment; print its size.

Any miss (a wheel not in the wheel folder, a zip that lacks a wheel or holds something it should
not) stops the build with one line on stderr and exit code 2.  The repository's own manifest lists no
wheels, so ``blender_ext.py validate .`` and loading the source folder as an extension work without
the wheels in git.  numpy is never bundled.
"""

from __future__ import annotations

import argparse
import importlib.util
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# scipy per Python of Blender: the version and the exact wheel for each Blender platform.  The cp311
# release must stay above the cp313 one (Blender 4.2.0 unpacks the higher version of the two).
SCIPY = {"3.11": "1.17.1", "3.13": "1.17.0"}
WHEELS = {
    ("3.11", "linux-x64"): "scipy-1.17.1-cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl",
    ("3.11", "windows-x64"): "scipy-1.17.1-cp311-cp311-win_amd64.whl",
    ("3.11", "macos-arm64"): "scipy-1.17.1-cp311-cp311-macosx_12_0_arm64.whl",
    ("3.11", "macos-x64"): "scipy-1.17.1-cp311-cp311-macosx_10_14_x86_64.whl",
    ("3.13", "linux-x64"): "scipy-1.17.0-cp313-cp313-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl",
    ("3.13", "windows-x64"): "scipy-1.17.0-cp313-cp313-win_amd64.whl",
    ("3.13", "macos-arm64"): "scipy-1.17.0-cp313-cp313-macosx_12_0_arm64.whl",
    ("3.13", "macos-x64"): "scipy-1.17.0-cp313-cp313-macosx_10_14_x86_64.whl",
}
PLATFORMS = ("linux-x64", "windows-x64", "macos-arm64", "macos-x64")
# What pip may take for each Blender platform: Blender needs glibc 2.28 and macOS 11.2; scipy's
# oldest Apple-silicon wheels need macOS 12 (its Accelerate builds need 14, so they are not taken).
PIP_PLATFORMS = {
    "linux-x64": ("manylinux_2_28_x86_64", "manylinux_2_17_x86_64"),
    "windows-x64": ("win_amd64",),
    "macos-arm64": ("macosx_12_0_arm64",),
    "macos-x64": ("macosx_11_0_x86_64",),
}
SKIP = {".git", "build", "dist", "wheels", "__pycache__", ".pytest_cache", "tpms_out"}
# Zip entries that never belong in the product (besides every dot-entry and __pycache__).
FORBIDDEN_FOLDERS = ("tests/", "docs/", "benchmarks/", "tools/", "build/", "dist/", "tpms_out/")
FORBIDDEN_FILES = {"pyproject.toml", "tpms"}


class BuildError(Exception):
    """A build that must not be used; its message is one line."""


def blender_ext() -> Path:
    spec = importlib.util.find_spec("bpy")
    if spec is None:
        raise BuildError("bpy is not installed here: blender_ext.py comes with it (./tpms test sets it up)")
    found = sorted(Path(spec.submodule_search_locations[0]).glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        raise BuildError(f"no blender_ext.py in {spec.submodule_search_locations[0]}")
    return found[-1]


def wanted(platforms) -> dict[str, list[str]]:
    """Blender platform -> the wheel file names its zip must hold (both Pythons)."""
    return {p: [WHEELS[(py, p)] for py in SCIPY] for p in platforms}


def download(wheel_dir: Path, platforms) -> None:
    wheel_dir.mkdir(parents=True, exist_ok=True)
    for platform in platforms:
        for python, version in SCIPY.items():
            if (wheel_dir / WHEELS[(python, platform)]).exists():
                continue
            tags = [a for tag in PIP_PLATFORMS[platform] for a in ("--platform", tag)]
            result = subprocess.run([sys.executable, "-m", "pip", "download", f"scipy=={version}",
                                     "--only-binary=:all:", "--no-deps", "--python-version", python, *tags,
                                     "--dest", str(wheel_dir)], capture_output=True, text=True)
            if result.returncode != 0:
                last = (result.stderr.strip().splitlines() or ["no output"])[-1]
                raise BuildError(f"pip could not download scipy {version} for Python {python} on {platform}: {last}")
            if not (wheel_dir / WHEELS[(python, platform)]).exists():
                raise BuildError(f"pip downloaded scipy {version} for Python {python} on {platform}, "
                                 f"but not the pinned {WHEELS[(python, platform)]}")


def toml_list(values) -> str:
    return "[" + ", ".join(f'"{v}"' for v in values) + "]"


def stage(wheel_dir: Path, staging: Path, platforms) -> None:
    names = [n for p in platforms for n in wanted(platforms)[p]]
    for name in names:
        if not (wheel_dir / name).is_file():
            raise BuildError(f"missing wheel {name} in {wheel_dir} (run without --no-download to fetch it)")
    if staging.exists():
        shutil.rmtree(staging)
    shutil.copytree(ROOT, staging, ignore=lambda d, entries: [n for n in entries if n in SKIP or n.startswith(".venv")])
    (staging / "wheels").mkdir()
    for name in names:
        shutil.copy2(wheel_dir / name, staging / "wheels" / name)
    manifest = (staging / "blender_manifest.toml").read_text()
    if "platforms" in tomllib.loads(manifest) or "wheels" in tomllib.loads(manifest):
        raise BuildError("blender_manifest.toml must not list platforms or wheels: the build adds them")
    lines = [f"platforms = {toml_list(platforms)}", f"wheels = {toml_list('./wheels/' + n for n in names)}"]
    manifest = manifest.replace('  "/wheels/",\n', "")  # the staged zip carries them
    head, sep, tail = manifest.partition("\n[")  # top-level keys go before the first table
    (staging / "blender_manifest.toml").write_text(head.rstrip() + "\n" + "\n".join(lines) + "\n" + sep + tail)


def run_tool(tool: Path, *args: str) -> None:
    result = subprocess.run([sys.executable, str(tool), *args], capture_output=True, text=True)
    if result.returncode != 0:
        last = ((result.stdout + result.stderr).strip().splitlines() or ["no output"])[-1]
        raise BuildError(f"blender_ext.py {args[0]} failed on {Path(args[-1]).name}: {last}")


def zip_name(platform: str) -> str:
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    return f"{manifest['id']}-{manifest['version']}-{platform.replace('-', '_')}.zip"


def verify(zip_path: Path, platform: str, tool: Path) -> None:
    """The zip is what a user may install on ``platform``: BuildError otherwise."""
    run_tool(tool, "validate", str(zip_path))
    with zipfile.ZipFile(zip_path) as z:
        names = z.namelist()
        manifest = tomllib.loads(z.read("blender_manifest.toml").decode())
    expected = wanted([platform])[platform]
    held = sorted(n.removeprefix("wheels/") for n in names if n.startswith("wheels/") and not n.endswith("/"))
    for name in expected:
        if name not in held:
            raise BuildError(f"{zip_path.name} lacks the wheel {name}")
    if extra := sorted(set(held) - set(expected)):
        raise BuildError(f"{zip_path.name} holds a wheel of another platform or release: {extra[0]}")
    # A split build writes the zip's own platform and wheels into [build.generated], which Blender reads.
    listed = manifest.get("build", {}).get("generated", manifest)
    if sorted(listed.get("wheels", [])) != sorted("./wheels/" + n for n in expected):
        raise BuildError(f"{zip_path.name}: its manifest does not list exactly its wheels ({listed.get('wheels')})")
    if listed.get("platforms") != [platform]:
        raise BuildError(f"{zip_path.name}: its manifest's platforms are {listed.get('platforms')}, not [{platform!r}]")
    stray = [n for n in names if n.startswith(FORBIDDEN_FOLDERS) or n in FORBIDDEN_FILES
             or any(part.startswith(".") or part == "__pycache__" for part in n.split("/"))]
    if stray:
        raise BuildError(f"{zip_path.name} holds {stray[0]}, which is no part of the product")
    for needed in ("__init__.py", "blender_manifest.toml", "core/model/cells/P.json"):
        if needed not in names:
            raise BuildError(f"{zip_path.name} lacks {needed}")


def build(output_dir: Path, wheel_dir: Path, staging_dir: Path, platforms, fetch: bool) -> list[Path]:
    if fetch:
        download(wheel_dir, platforms)
    staging = staging_dir / "tpms_grower"
    stage(wheel_dir, staging, platforms)
    output_dir.mkdir(parents=True, exist_ok=True)
    tool = blender_ext()
    run_tool(tool, "validate", str(staging))
    zips = [output_dir / zip_name(p) for p in platforms]
    for z in zips:  # only this build's own zips: a stale one must not pass for a new one
        z.unlink(missing_ok=True)
    run_tool(tool, "build", "--source-dir", str(staging), "--output-dir", str(output_dir), "--split-platforms")
    for platform, z in zip(platforms, zips):
        if not z.is_file():
            raise BuildError(f"blender_ext.py build wrote no {z.name}")
        verify(z, platform, tool)
    return zips


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output-dir", type=Path, default=ROOT / "dist")
    parser.add_argument("--wheel-dir", type=Path, default=ROOT / "wheels")
    parser.add_argument("--staging-dir", type=Path, default=ROOT / "build" / "extension")
    parser.add_argument("--platform", action="append", choices=PLATFORMS,
                        help="build only this platform's zip (repeatable; default: all four)")
    parser.add_argument("--no-download", action="store_true", help="use only the wheels already in --wheel-dir")
    args = parser.parse_args(argv)
    platforms = [p for p in PLATFORMS if p in (args.platform or PLATFORMS)]
    try:
        zips = build(args.output_dir.resolve(), args.wheel_dir.resolve(), args.staging_dir.resolve(), platforms,
                     not args.no_download)
    except BuildError as error:
        print(f"build_extension: {error}", file=sys.stderr)
        return 2
    for z in zips:
        print(f"{z}  {z.stat().st_size / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
