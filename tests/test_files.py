import os
import stat
from pathlib import Path

import pytest

from shapegrasp._files import atomic_write
from shapegrasp.errors import InvalidInputError, MissingFileError


def _write(text):
    return lambda tmp: Path(tmp).write_text(text)


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_files_are_written_with_the_users_umask(tmp_path, umask):
    old = os.umask(umask)
    try:
        dest = atomic_write(tmp_path / "f.txt", _write("x"))
    finally:
        os.umask(old)
    assert stat.S_IMODE(dest.stat().st_mode) == 0o666 & ~umask
    assert dest.read_text() == "x"


def test_a_missing_folder_is_an_error_unless_asked_for(tmp_path):
    with pytest.raises(MissingFileError, match="does not exist"):
        atomic_write(tmp_path / "no" / "such" / "f.txt", _write("x"), parents=False)
    assert not (tmp_path / "no").exists()
    dest = atomic_write(tmp_path / "no" / "such" / "f.txt", _write("x"))
    assert dest.read_text() == "x"


def test_a_folder_is_not_a_file_name(tmp_path):
    with pytest.raises(InvalidInputError, match="is a folder"):
        atomic_write(tmp_path, _write("x"), overwrite=True)
    assert list(tmp_path.iterdir()) == []  # no temporary file left behind


def test_existing_file_needs_overwrite(tmp_path):
    dest = atomic_write(tmp_path / "f.txt", _write("one"))
    with pytest.raises(FileExistsError):
        atomic_write(dest, _write("two"))
    atomic_write(dest, _write("two"), overwrite=True)
    assert dest.read_text() == "two"


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="Linux's /proc only")
def test_reading_the_umask_does_not_change_it(monkeypatch):
    # it was read by setting it to 022 and back: a file another thread made meanwhile got
    # 0644 where the process's umask said 0600
    from shapegrasp._files import _umask

    old = os.umask(0o077)
    try:
        calls = []
        monkeypatch.setattr(os, "umask", lambda m: calls.append(m) or 0o077)
        assert _umask() == 0o077 and calls == []
    finally:
        monkeypatch.undo()
        os.umask(old)
