"""The product's data files: read only when a regular file within its bound, written whole or not at all,
listed one per name whatever the case, and named printably."""

import errno
import os
import resource
import signal
import stat
from pathlib import Path

import pytest

from tpms_grower.core.model import files
from tpms_grower.core.model.files import DataFileError, json_files, printable, read_text, shadowed, write_text


def test_only_a_regular_file_within_its_bound_is_read(tmp_path):
    os.mkfifo(tmp_path / "fifo.json")  # opened for reading without a writer it would block forever
    (tmp_path / "zero.json").symlink_to("/dev/zero")
    (tmp_path / "folder.json").mkdir()
    (tmp_path / "big.json").write_bytes(b" " * 1001)
    (tmp_path / "latin1.json").write_bytes(b'{"a": "\xe9"}')
    (tmp_path / "fits.json").write_bytes(b" " * 1000)
    refused = {"fifo.json": "not a regular file", "zero.json": "not a regular file",
               "folder.json": "not a regular file", "big.json": "more than 1,000 bytes",
               "latin1.json": "not UTF-8 text", "missing.json": "cannot be read (No such file or directory)"}
    for name, message in refused.items():
        with pytest.raises(DataFileError) as err:
            read_text(tmp_path / name, 1000, f"preset {name}")
        assert str(err.value).startswith(f"preset {name}: {message}"), str(err.value)
    assert read_text(tmp_path / "fits.json", 1000, "fits") == " " * 1000


def test_a_file_swapped_for_a_fifo_after_the_check_is_refused_without_blocking(tmp_path, monkeypatch):
    fifo = tmp_path / "swapped.json"
    os.mkfifo(fifo)
    regular = os.stat(__file__)
    real_stat = os.stat
    monkeypatch.setattr(files.os, "stat", lambda path, *a, **kw: regular if Path(path) == fifo else real_stat(path))
    with pytest.raises(DataFileError, match="swapped.json: not a regular file"):
        read_text(fifo, 1000, "cell file swapped.json")


def test_a_file_whose_size_says_zero_is_read_only_to_its_bound():
    """/proc files report st_size 0 whatever they hold: the bound counts the bytes read, not st_size."""
    maps = Path("/proc/self/maps")
    if not maps.exists() or maps.stat().st_size != 0:
        pytest.skip("no /proc file of size 0 here")
    with pytest.raises(DataFileError, match="more than 10 bytes"):
        read_text(maps, 10, "maps")


def test_a_failing_write_leaves_the_old_file_whole_and_no_other_file(tmp_path):
    path = tmp_path / "mine.json"
    write_text(path, "old\n")
    handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails with EFBIG instead of killing us
    limits = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (200, limits[1]))
    try:
        with pytest.raises(OSError) as err:
            write_text(path, "x" * 10_000)
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, limits)
        signal.signal(signal.SIGXFSZ, handler)
    assert err.value.errno == errno.EFBIG
    assert path.read_text() == "old\n" and sorted(p.name for p in tmp_path.iterdir()) == ["mine.json"]
    write_text(path, "new\n")
    assert path.read_text() == "new\n" and sorted(p.name for p in tmp_path.iterdir()) == ["mine.json"]
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask  # as an ordinary write would make it


def test_names_are_one_per_name_whatever_the_case_and_the_first_folder_wins(tmp_path):
    shipped, data = tmp_path / "shipped", tmp_path / "data"
    shipped.mkdir(), data.mkdir()
    for path in (shipped / "P.json", data / "p.json", data / "Q.json", data / "q.json", data / "R.json"):
        path.write_text("{}")
    assert json_files([shipped, data]) == {"P": shipped / "P.json", "Q": data / "Q.json", "R": data / "R.json"}
    assert shadowed([shipped, data]) == [(data / "p.json", shipped / "P.json"), (data / "q.json", data / "Q.json")]


def test_names_are_shown_printable():
    assert printable("\x1b[31mred\x1b[0m.json") == "\\x1b[31mred\\x1b[0m.json"
    assert printable("a\nb\tc\x7f\udce9") == "a\\nb\\tc\\x7f\\udce9"
    assert printable("Gyr-thesis é ü.json") == "Gyr-thesis é ü.json"  # printable text as it is
