"""The product's data files: which ones there are, how they are read and written.

Cells and presets come from a shipped folder and from the folders named by the environment
variable ``TPMS_DATA``.  Names compare case-insensitively and the first folder wins, so a data
folder never replaces a shipped file, whatever the case; :func:`shadowed` says which files lost.

Reading is bounded: only a regular file is opened (never a FIFO or a device, and opened without
blocking, so a file swapped for a FIFO after the check cannot hang the reader), and at most the
bound + 1 bytes are read (``st_size`` is not trusted: a file in ``/proc`` says 0).  Writing goes to a
temporary name beside the file, renamed into place: a failing write leaves the old file as it was.
"""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path


class DataFileError(ValueError):
    """A data file that cannot be read or written (one line naming the file)."""


def printable(name: str) -> str:
    """``name`` as it can be shown on a terminal: each character that is not printable (an escape,
    a control character, an undecodable byte of a file name) written as its Python escape."""
    return "".join(c if c.isprintable() else ascii(c)[1:-1] for c in str(name))


def data_folders(builtin: Path, kind: str) -> list[Path]:
    """``builtin``, then the folder ``kind`` ("cells", "presets") of each folder named by TPMS_DATA."""
    roots = [Path(p) for p in os.environ.get("TPMS_DATA", "").split(os.pathsep) if p]
    return [builtin] + [root / kind for root in roots]


def _listing(folders: list[Path]) -> tuple[dict[str, Path], list[tuple[Path, Path]]]:
    files: dict[str, Path] = {}
    by_lower: dict[str, Path] = {}
    lost = []
    for folder in folders:
        for path in sorted(folder.glob("*.json")):
            winner = by_lower.setdefault(path.stem.lower(), path)
            if winner is path:
                files[path.stem] = path
            else:
                lost.append((path, winner))
    return files, lost


def json_files(folders: list[Path]) -> dict[str, Path]:
    """Name -> file of the ``*.json`` files in ``folders``: one file per name whatever its case, the
    first folder's (then the first in sorted order) where several share a name."""
    return _listing(folders)[0]


def shadowed(folders: list[Path]) -> list[tuple[Path, Path]]:
    """(ignored file, the file of the same name, any case, that wins) for each file :func:`json_files`
    leaves out."""
    return _listing(folders)[1]


def read_text(path: Path, limit: int, what: str) -> str:
    """The UTF-8 text of the regular file ``path``, at most ``limit`` bytes; DataFileError otherwise
    (``what`` names the file in the message, e.g. "preset P.json")."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            raise DataFileError(f"{what}: not a regular file")
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):  # swapped since the check
                raise DataFileError(f"{what}: not a regular file")
            chunks, size = [], 0
            while size <= limit:
                chunk = os.read(fd, limit + 1 - size)
                if not chunk:
                    break
                chunks.append(chunk)
                size += len(chunk)
        finally:
            os.close(fd)
        if size > limit:
            raise DataFileError(f"{what}: more than {limit:,} bytes, the most it may have")
        return b"".join(chunks).decode("utf-8")
    except OSError as exc:
        raise DataFileError(f"{what}: cannot be read ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise DataFileError(f"{what}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None


def write_text(path: Path, text: str) -> None:
    """``text`` into ``path`` as UTF-8, through a temporary file beside it renamed into place: the
    file is the old one or the whole new one, never a part (OSError when it cannot be written)."""
    path = Path(path)
    temporary = path.with_name(f".{path.name}.{secrets.token_hex(6)}.part")  # never *.json: never listed
    fd = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o666)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as out:
            out.write(text)
            out.flush()
            os.fsync(out.fileno())
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise
