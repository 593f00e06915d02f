"""A folder the product writes as a whole: the command line's output folder, a parts kit.

Such a folder holds only files this product wrote: its manifest (``report.json``, ``tpms_parts.json``)
says ``"written_by": "tpms_grower"`` and lists every file in it by its path inside it
(``hubs/J001.stl``).  It is replaced only when every file and folder in it is one the manifest
names (``is_product_folder``), so nothing else is ever deleted, at any depth.

A new folder is written into a temporary folder beside it (``Staging``: ``.tpms-partial-<pid>-…``,
holding ``lock`` and ``output``) and renamed into place (``publish``); an earlier one is first
moved aside into ``.tpms-old-<pid>-…/output``.  Each temporary folder's writer holds an exclusive
lock (``flock``; ``msvcrt.locking`` on Windows) on its ``lock`` file while it lives, so a run sweeping the folders beside it (``sweep``) knows a
folder is abandoned exactly when it can take that lock itself: a pid would say nothing across
containers or machines sharing a file system.  An abandoned earlier output goes back where it came
from (the lock file names it) when that place is empty; it is removed only when another folder of
the product is in its place.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import stat
import tempfile
from pathlib import Path

try:
    import fcntl
except ImportError:  # Windows: a lock on the file's first byte instead
    fcntl = None
    import msvcrt

PRODUCT = "tpms_grower"
PARTIAL = ".tpms-partial-"  # folders being written
OLD = ".tpms-old-"  # an earlier folder moved aside while the new one takes its place
LOCK = "lock"  # in a temporary folder: flock'd by its writer; names the target and its manifest
OUTPUT = "output"  # in a temporary folder: the folder being written, or the earlier one moved aside
DISCARDED = "discarded"  # in a temporary folder: an output being removed (never put back)
MANIFEST_LIMIT = 10_000_000  # bytes: a larger manifest is not one of ours
LOCK_LIMIT = 4096  # bytes: a lock file's record of its target
NO_WAIT = getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)  # opening: no link, no FIFO waited on


class FolderError(Exception):
    """A folder that cannot be used or replaced; one line for the user."""


def listing(folder: Path) -> list[str]:
    """Every file under ``folder``, by its path inside it (``/``-separated), sorted."""
    found = []
    for root, dirs, files in os.walk(folder):
        base = Path(root).relative_to(folder)
        found += [(base / name).as_posix() for name in files]
    return sorted(found)


def manifest_record(files: list[str]) -> dict:
    """The manifest's keys that make a folder the product's: its author and its files."""
    return {"written_by": PRODUCT, "files": sorted(files)}


def is_product_folder(folder: Path, manifest: str) -> bool:
    """Whether every file and folder under ``folder`` is one its manifest lists (a file by its path, a
    folder as the start of one): a folder holding anything else, a link, or a folder where a listed
    file was, is not the product's."""
    try:
        data = json.loads(_read_regular(folder / manifest, MANIFEST_LIMIT))
        if data.get("written_by") != PRODUCT or not all(isinstance(name, str) for name in data["files"]):
            return False
        files = set(data["files"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError):
        return False
    sub_folders = {parent.as_posix() for name in files for parent in Path(name).parents} - {"."}
    pending = [(folder, "")]
    while pending:
        here, prefix = pending.pop()
        try:
            entries = list(os.scandir(here))
        except OSError:
            return False
        for entry in entries:
            name = prefix + entry.name
            if entry.is_dir(follow_symlinks=False) and name in sub_folders:
                pending.append((Path(entry.path), name + "/"))
            elif not (entry.is_file(follow_symlinks=False) and name in files):
                return False
    return True


def _read_regular(path: Path, limit: int) -> bytes:
    """A regular file's bytes (not through a link; a FIFO or a device is refused, never waited on),
    when at most ``limit`` of them; ValueError otherwise."""
    fd = os.open(path, os.O_RDONLY | NO_WAIT)
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise ValueError(f"{path} is not a regular file")
        data = os.read(fd, limit + 1)
    finally:
        os.close(fd)
    if len(data) > limit:
        raise ValueError(f"{path} is larger than {limit} bytes")
    return data


def check_target(target: Path, manifest: str) -> Path:
    """The folder to publish into, checked before anything is written: absent, empty or a folder of
    the product; a symbolic link is followed (it stays)."""
    if target.is_symlink():
        resolved = Path(os.path.realpath(target))
        if not resolved.exists():
            raise FolderError(f"{target} is a symbolic link to nothing ({os.readlink(target)})")
        target = resolved
    if target.exists():
        if not target.is_dir():
            raise FolderError(f"{target} exists and is not a folder")
        if any(target.iterdir()) and not is_product_folder(target, manifest):
            raise FolderError(f"the folder {target} holds files this program did not write: choose an empty "
                              f"or new folder")
    return target


class Staging:
    """A temporary folder beside ``target``, locked by this process until ``remove`` or ``release``:
    ``lock`` (which names the target and its manifest) and ``output`` (made here for a new folder; an
    earlier one is moved there)."""

    def __init__(self, target: Path, manifest: str, prefix: str = PARTIAL):
        self.target, self.manifest = target, manifest
        for _ in range(100):
            self.path = Path(tempfile.mkdtemp(prefix=f"{prefix}{os.getpid()}-", dir=target.parent))
            try:
                self.fd = os.open(self.path / LOCK, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
            except FileNotFoundError:  # swept while still empty
                continue
            # a sweeper that took the lock between the open and ours removes the folder (or has removed it)
            if not _locked(self.fd) or os.fstat(self.fd).st_nlink == 0:
                os.close(self.fd)
                continue
            os.write(self.fd, json.dumps({"target": target.name, "manifest": manifest}).encode())
            if prefix == PARTIAL:
                os.mkdir(self.output)
            return
        raise FolderError(f"cannot make a temporary folder in {target.parent}: it keeps being removed")

    @property
    def output(self) -> Path:
        return self.path / OUTPUT

    def remove(self) -> None:
        """Delete the folder and whatever is in it, unlocking before the lock file goes (an open file
        cannot be deleted on Windows)."""
        _remove_output(self.path)
        self.release()
        shutil.rmtree(self.path, ignore_errors=True)

    def release(self) -> None:
        """Unlock, keeping the folder (for the next run's sweep)."""
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    def settle(self) -> None:
        """An earlier folder moved aside: back into place when that is empty; removed when another folder
        of the product took its place; otherwise kept for the next run."""
        if _put_back(self.output, self.target, self.manifest):
            self.remove()
        else:
            self.release()


def _remove_output(path: Path) -> None:
    """Remove a temporary folder's output (renamed first, so that a removal cut short is never put
    back), keeping its lock file (so that a folder whose removal was cut short is still swept)."""
    try:
        os.rename(path / OUTPUT, path / DISCARDED)
    except OSError:
        pass
    shutil.rmtree(path / DISCARDED, ignore_errors=True)


def _put_back(output: Path, target: Path, manifest: str) -> bool:
    """Move an earlier ``output`` back to ``target`` when that is absent or empty; True when it went
    back, was not there, or ``target`` holds another folder of the product (``output`` may go)."""
    if not output.is_dir():
        return True
    try:
        os.rename(output, target)
        return True
    except OSError:
        return target.is_dir() and not target.is_symlink() and is_product_folder(target, manifest)


def sweep(parent: Path) -> None:
    """Deal with the temporary folders in ``parent`` whose writers are gone (whose lock this process can
    take): an earlier output goes back to its place (as ``Staging.settle``), anything else is removed.
    A folder without a lock file is removed only when empty (its writer was killed before making one)."""
    for entry in list(os.scandir(parent)):
        if not entry.name.startswith((PARTIAL, OLD)) or not entry.is_dir(follow_symlinks=False):
            continue
        path = Path(entry.path)
        fd = _abandoned_lock(path)
        if fd is None:
            continue
        gone = not entry.name.startswith(OLD) or _put_back_recorded(fd, path / OUTPUT, parent)
        if gone:
            _remove_output(path)
        os.close(fd)
        if gone:
            shutil.rmtree(path, ignore_errors=True)


def _abandoned_lock(path: Path) -> int | None:
    """The lock file of the temporary folder ``path``, locked by us, when its writer is gone; None while
    its writer lives, or when the lock cannot be judged (then the folder stays)."""
    try:
        fd = os.open(path / LOCK, os.O_RDWR | NO_WAIT)
    except FileNotFoundError:
        try:
            os.rmdir(path)  # only when empty
        except OSError:
            pass
        return None
    except OSError:  # not ours to open: not ours to judge
        return None
    if stat.S_ISREG(os.fstat(fd).st_mode) and _locked(fd):
        return fd
    os.close(fd)
    return None


def _locked(fd: int) -> bool:
    """Take the exclusive lock of the file ``fd`` without waiting; False when another holds it."""
    try:
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        else:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
        return True
    except OSError:
        return False


def _put_back_recorded(fd: int, output: Path, parent: Path) -> bool:
    """``_put_back`` of an earlier output to the place its lock file names; an output that names none
    is kept (False)."""
    try:
        record = json.loads(os.read(fd, LOCK_LIMIT) or b"{}")
        target = record["target"]
        if not isinstance(target, str) or "/" in target or target in ("", ".", ".."):
            raise ValueError(f"no folder's name: {target!r}")
        return _put_back(output, parent / target, record["manifest"])
    except (OSError, ValueError, KeyError, TypeError):
        return not output.exists()


def staging(target: Path, manifest: str) -> Staging:
    """A new temporary folder beside ``target`` (making its parent), after sweeping the abandoned ones."""
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        sweep(parent)
        return Staging(target, manifest)
    except OSError as exc:
        raise FolderError(f"cannot write to {parent}: {exc.strerror or exc}") from None


def publish(written: Staging, target: Path) -> None:
    """Rename the written folder into place, replacing an earlier folder of the product: that is moved
    aside first and removed once the new one is in place, so at every instant the earlier or the new
    folder is at ``target``, or the earlier one waits to be put back by the next sweep (concurrent
    runs into one folder: the last to finish wins, none fails)."""
    for _ in range(100):
        if _renamed(written.output, target):
            return
        if target.is_dir() and not any(target.iterdir()):  # Windows renames onto no folder, even an empty one
            try:
                os.rmdir(target)
            except OSError:
                pass
            continue
        if not is_product_folder(target, written.manifest):
            raise FolderError(f"the folder {target} was given files this program did not write meanwhile: "
                              f"nothing written")
        old = Staging(target, written.manifest, OLD)
        try:
            try:
                os.rename(target, old.output)
            except FileNotFoundError:  # another run moved it first
                pass
            if _renamed(written.output, target):
                return
        finally:
            old.settle()
    raise FolderError(f"the folder {target} kept changing while this run published: nothing written")


def _renamed(source: Path, target: Path) -> bool:
    """Rename a folder onto ``target`` when that is absent or empty; False when it holds files."""
    try:
        os.rename(source, target)
        return True
    except OSError as exc:
        if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
            raise
        return False
