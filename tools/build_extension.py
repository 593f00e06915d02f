"""Build the extension zips with scipy bundled (Blender ships numpy, not scipy).

    .venv/bin/python tools/build_extension.py [--output-dir dist] [--wheel-dir wheels] [--no-download]

1. ``pip download`` the pinned scipy wheels (cp311, the Python of Blender 4.2-5.0) for each platform
   into ``--wheel-dir`` (default ``wheels/``, git-ignored; existing files are reused);
2. copy the extension source into a staging folder under ``build/``, add the wheels and a manifest
   that lists them (``wheels = [...]``, ``platforms = [...]``);
3. run Blender's own ``blender_ext.py build --split-platforms``: one zip per platform, each with only
   its own wheel (about 38 MB for Linux).

The repository's manifest lists no wheels, so ``blender_ext.py validate .`` and loading the source
folder as an extension work without 150 MB of wheels in git.  numpy is never bundled.
"""

from __future__ import annotations

import argparse
import importlib.util
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCIPY = "scipy==1.15.3"
PYTHON = "3.11"
# pip platform tag -> Blender platform
PLATFORMS = {
    "manylinux_2_17_x86_64": "linux-x64",
    "win_amd64": "windows-x64",
    "macosx_14_0_arm64": "macos-arm64",
    "macosx_14_0_x86_64": "macos-x64",
}
SKIP = {".git", ".venv", "build", "dist", "wheels", "__pycache__", ".pytest_cache", "tpms_out"}


def blender_ext() -> Path:
    spec = importlib.util.find_spec("bpy")
    if spec is None:
        raise SystemExit("bpy is not installed here: blender_ext.py comes with it (pip install bpy==5.0.1)")
    return Path(spec.submodule_search_locations[0]) / "5.0/scripts/addons_core/bl_pkg/cli/blender_ext.py"


def download(wheel_dir: Path) -> None:
    wheel_dir.mkdir(parents=True, exist_ok=True)
    for tag in PLATFORMS:
        subprocess.run([sys.executable, "-m", "pip", "download", SCIPY, "--only-binary=:all:", "--no-deps",
                        "--python-version", PYTHON, "--platform", tag, "--dest", str(wheel_dir)], check=True)


def blender_platform(wheel: Path) -> str | None:
    tag = wheel.name[:-4].split("-")[-1]
    if "manylinux" in tag and "x86_64" in tag:
        return "linux-x64"
    if tag == "win_amd64":
        return "windows-x64"
    if tag.startswith("macosx"):
        return "macos-arm64" if tag.endswith("arm64") else "macos-x64" if "x86_64" in tag else None
    return None


def toml_list(values) -> str:
    return "[" + ", ".join(f'"{v}"' for v in values) + "]"


def stage(wheel_dir: Path, staging: Path) -> list[Path]:
    if staging.exists():
        shutil.rmtree(staging)
    shutil.copytree(ROOT, staging, ignore=lambda d, names: [n for n in names if n in SKIP])
    wheels = sorted(wheel_dir.glob("scipy-*.whl"))
    if not wheels:
        raise SystemExit(f"no scipy wheels in {wheel_dir}: run without --no-download")
    (staging / "wheels").mkdir()
    for w in wheels:
        shutil.copy2(w, staging / "wheels" / w.name)
    manifest = (staging / "blender_manifest.toml").read_text()
    data = tomllib.loads(manifest)
    platforms = sorted({p for p in map(blender_platform, wheels) if p})
    lines = []
    if "platforms" not in data:
        lines.append(f"platforms = {toml_list(platforms)}")
    lines.append(f"wheels = {toml_list('./wheels/' + w.name for w in wheels)}")
    manifest = manifest.replace('  "/wheels/",\n', "")  # the staged zip carries them
    head, sep, tail = manifest.partition("\n[build]")
    (staging / "blender_manifest.toml").write_text(head.rstrip() + "\n" + "\n".join(lines) + "\n" + sep + tail)
    return wheels


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output-dir", type=Path, default=ROOT / "dist")
    parser.add_argument("--wheel-dir", type=Path, default=ROOT / "wheels")
    parser.add_argument("--staging-dir", type=Path, default=ROOT / "build" / "extension")
    parser.add_argument("--no-download", action="store_true", help="use the wheels already in --wheel-dir")
    args = parser.parse_args(argv)
    if not args.no_download:
        download(args.wheel_dir)
    staging = args.staging_dir / "tpms_grower"
    stage(args.wheel_dir, staging)
    args.output_dir.mkdir(parents=True, exist_ok=True)
    tool = blender_ext()
    subprocess.run([sys.executable, str(tool), "validate", str(staging)], check=True)
    subprocess.run([sys.executable, str(tool), "build", "--source-dir", str(staging), "--output-dir",
                    str(args.output_dir), "--split-platforms"], check=True)
    for z in sorted(args.output_dir.glob("tpms_grower-*.zip")):
        print(f"{z}  {z.stat().st_size / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
