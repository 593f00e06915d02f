"""The output folder of a command-line growth: ``--out``, the product's alone.

``--out`` is written only when it is absent, empty, or holds a complete earlier output of this
product (its report.json says ``"written_by": "tpms_grower"`` and lists every file in it, those of
its sub-folders too); anything else is refused before the growth starts.  The writing, the
replacing and the clean-up after a killed run are core/product/folders.py's (a parts kit from
Blender is written the same way).
"""

from __future__ import annotations

from pathlib import Path

from .core.product import folders

REPORT = "report.json"  # the output folder's manifest
NAME_MAX = 255  # bytes in a file name on the file systems this runs on


def default_folder(preset_name: str) -> Path:
    """``tpms_out/<preset>``, when the preset's name can name a folder."""
    if preset_name.strip() in ("", ".", "..") or "/" in preset_name or "\0" in preset_name:
        raise folders.FolderError(f"the preset's name {preset_name!r} cannot name the output folder: give --out")
    return Path("tpms_out") / preset_name


def target_folder(out: Path) -> Path:
    """The folder to publish into, checked before the growth: a symbolic link is followed (it stays)."""
    text = str(out)
    if not text.strip() or out.name in ("", ".", "..") or text.strip() == "/":
        raise folders.FolderError(f"--out must name a folder of its own, got {text!r}")
    if len(out.name.encode()) > NAME_MAX:
        raise folders.FolderError(f"--out's name is {len(out.name.encode())} bytes long, more than {NAME_MAX}")
    return folders.check_target(out, REPORT)


def partial_folder(out: Path) -> folders.Staging:
    """The temporary folder the growth writes into (its ``output``), beside ``out``; the folders of
    killed runs beside it are dealt with first."""
    return folders.staging(out, REPORT)

