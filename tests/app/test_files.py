"""Output files: checked before the work, written atomically, existing ones refused."""

from __future__ import annotations

import errno
import os
import stat

import pytest

from wbc.app import files
from wbc.app.files import atomic_path, check_folder, check_output, write_text
from wbc.errors import InvalidParameterError


def leftovers(folder) -> list[str]:
    """Temporary or probe files left in a folder."""
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def disk_full(*_args, **_kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def test_write_text_replaces_atomically_with_normal_permissions(tmp_path):
    path = tmp_path / "deep" / "run.json"
    write_text(path, "one")
    write_text(path, "two")
    assert path.read_text() == "two"
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask
    assert leftovers(path.parent) == []


def test_full_disk_leaves_the_old_file_and_no_partial_one(tmp_path, monkeypatch):
    path = tmp_path / "scissors.html"
    path.write_text("previous run")
    monkeypatch.setattr(
        files, "flush_to_disk", disk_full
    )  # the data is written, then the disk fills
    with pytest.raises(OSError, match="No space left"):
        write_text(path, "x" * 100_000)
    assert path.read_text() == "previous run"
    assert leftovers(tmp_path) == []
    fresh = tmp_path / "new.json"
    with pytest.raises(OSError, match="No space left"):
        write_text(fresh, "{}")
    assert not fresh.exists() and leftovers(tmp_path) == []


def test_failing_writer_leaves_nothing(tmp_path):
    path = tmp_path / "figure.png"
    with pytest.raises(OSError, match="No space left"), atomic_path(path) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".png"  # the writer infers the format
        tmp.write_bytes(b"\x89PNG partial")
        disk_full()
    assert not path.exists() and leftovers(tmp_path) == []


def test_existing_output_is_refused_unless_overwrite(tmp_path):
    path = tmp_path / "run.json"
    path.write_text("{}")
    with pytest.raises(InvalidParameterError, match=r"'.*run\.json' exists; pass --overwrite"):
        check_output(path, overwrite=False, what="--json")
    assert check_output(path, overwrite=True) == path
    with pytest.raises(InvalidParameterError, match="is a folder"):
        check_output(tmp_path, overwrite=True, what="--json")


def test_unwritable_folders_are_caught_by_a_real_probe(tmp_path):
    a_file = tmp_path / "plain.txt"
    a_file.write_text("")
    with pytest.raises(
        InvalidParameterError, match=r"is not a writable folder \(.*plain\.txt' is a file\)"
    ):
        check_folder(a_file / "sub")
    with pytest.raises(InvalidParameterError, match=r"'/proc/forbidden'"):
        check_output("/proc/forbidden/run.json", overwrite=False, what="--json")
    assert check_folder(tmp_path / "new" / "folder").is_dir()
    assert leftovers(tmp_path / "new" / "folder") == []
