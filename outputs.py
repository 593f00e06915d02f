"""The output folder of a command-line growth: the product's alone.

``--out`` is written only when it is absent, empty, or holds a complete earlier output of this
product (its report.json says ``"written_by": "tpms_grower"`` and lists every file in the folder);
anything else is refused before the growth starts.  The files are written into a temporary folder
beside it (``.tpms-partial-<pid>-…``) and published by renaming, so a folder that exists is whole;
an earlier output is replaced atomically.  Temporary folders are removed on every exit the process
sees; one left by a killed process (its pid no longer running) is removed by the next run.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import tempfile
from pathlib import Path

PRODUCT = "tpms_grower"
PARTIAL = ".tpms-partial-"  # folders being written
OLD = ".tpms-old-"  # an earlier output moved aside while the new one takes its place
NAME_MAX = 255  # bytes in a file name on the file systems this runs on
REPORT_LIMIT = 10_000_000  # bytes: a larger report.json is not one of ours


class OutputError(Exception):
    """An output folder that cannot be used; one line for the user."""


def default_folder(preset_name: str) -> Path:
    """``tpms_out/<preset>``, when the preset's name can name a folder."""
    if preset_name.strip() in ("", ".", "..") or "/" in preset_name or "\0" in preset_name:
        raise OutputError(f"the preset's name {preset_name!r} cannot name the output folder: give --out")
    return Path("tpms_out") / preset_name


def target_folder(out: Path) -> Path:
    """The folder to publish into, checked before the growth: a symbolic link is followed (it stays)."""
    text = str(out)
    if not text.strip() or out.name in ("", ".", "..") or text.strip() == "/":
        raise OutputError(f"--out must name a folder of its own, got {text!r}")
    if len(out.name.encode()) > NAME_MAX:
        raise OutputError(f"--out's name is {len(out.name.encode())} bytes long, more than {NAME_MAX}")
    if out.is_symlink():
        target = Path(os.path.realpath(out))
        if not target.exists():
            raise OutputError(f"--out {out} is a symbolic link to nothing ({os.readlink(out)})")
        out = target
    if out.exists():
        if not out.is_dir():
            raise OutputError(f"output path {out} exists and is not a folder")
        if any(out.iterdir()) and not is_product_output(out):
            raise OutputError(f"output folder {out} holds files this program did not write: "
                              f"choose an empty or new folder")
    return out


def is_product_output(folder: Path) -> bool:
    """Whether ``folder`` holds exactly a complete earlier output of this product."""
    report = folder / "report.json"
    try:
        if report.stat().st_size > REPORT_LIMIT:
            return False
        data = json.loads(report.read_text())
        listed = set(data["files"]) if data.get("written_by") == PRODUCT else None
    except (OSError, ValueError, KeyError, TypeError, RecursionError):
        return False
    return listed is not None and {p.name for p in folder.iterdir()} <= listed


def partial_folder(out: Path) -> Path:
    """A new temporary folder beside ``out`` (proving the place writable); stale ones removed first."""
    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        remove_stale(parent)
        return Path(tempfile.mkdtemp(prefix=f"{PARTIAL}{os.getpid()}-", dir=parent))
    except OSError as exc:
        raise OutputError(f"cannot write to {parent}: {exc.strerror or exc}") from None


def remove_stale(parent: Path) -> None:
    """Remove the temporary folders of processes that no longer run (a killed run)."""
    for entry in parent.iterdir():
        for prefix in (PARTIAL, OLD):
            if entry.name.startswith(prefix) and entry.is_dir() and not entry.is_symlink():
                pid = entry.name[len(prefix):].split("-", 1)[0]
                if pid.isdigit() and not _running(int(pid)):
                    shutil.rmtree(entry, ignore_errors=True)


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def publish(partial: Path, out: Path) -> None:
    """Rename the written folder into place, replacing an earlier output of this product atomically
    (concurrent runs into one folder: the last to finish wins, none fails)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(partial, 0o777 & ~umask)  # mkdtemp makes it private
    for _ in range(100):
        if _renamed(partial, out):
            return
        if not is_product_output(out):
            raise OutputError(f"output folder {out} was given files this program did not write during the "
                              f"growth: nothing written")
        old = Path(tempfile.mkdtemp(prefix=f"{OLD}{os.getpid()}-", dir=out.parent))
        try:
            try:
                os.rename(out, old / "output")
            except FileNotFoundError:  # another run moved it first
                pass
            if _renamed(partial, out):
                return
        finally:
            shutil.rmtree(old, ignore_errors=True)
    raise OutputError(f"output folder {out} kept changing while this run published: nothing written")


def _renamed(source: Path, target: Path) -> bool:
    """Rename a folder onto ``target`` when that is absent or empty; False when it holds files."""
    try:
        os.rename(source, target)
        return True
    except OSError as exc:
        if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
            raise
        return False
