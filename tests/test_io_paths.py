"""Output-path checks and atomic writes (app/io_paths.py)."""

import os

import pytest

from app.io_paths import atomic_write_bytes, atomic_write_text, check_output_dir, check_output_file


def test_check_output_file_accepts_new_and_existing_files_and_creates_nothing(tmp_path):
    assert check_output_file(tmp_path / "a" / "b" / "out.json", "--out") == tmp_path / "a" / "b" / "out.json"
    assert not (tmp_path / "a").exists()
    (tmp_path / "old.json").write_text("{}")
    check_output_file(tmp_path / "old.json", "--out")


@pytest.mark.parametrize("make, message", [
    (lambda d: d, "is a folder; expected a file name"),
    (lambda d: d / "file" / "out.json", "is a file, not a folder"),
    (lambda d: d / "file" / "deeper" / "out.json", "is a file, not a folder"),
])
def test_check_output_file_refusals_name_the_option(tmp_path, make, message):
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match=f"^--json {make(tmp_path)}: .*{message}"):
        check_output_file(make(tmp_path), "--json")


def test_check_output_dir(tmp_path):
    (tmp_path / "file").write_text("x")
    assert check_output_dir(tmp_path / "new" / "dir", "--out-dir") == tmp_path / "new" / "dir"
    with pytest.raises(ValueError, match="--out-dir .*: is a file; expected a folder"):
        check_output_dir(tmp_path / "file", "--out-dir")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_unwritable_folder_is_refused(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    try:
        with pytest.raises(ValueError, match="not writable"):
            check_output_file(locked / "x.json", "--out")
    finally:
        locked.chmod(0o700)


def test_atomic_write_replaces_whole_file_with_usual_permissions(tmp_path):
    path = tmp_path / "sub" / "out.txt"
    atomic_write_text(path, "old")
    atomic_write_text(path, "new text")
    assert path.read_text() == "new text"
    assert sorted(p.name for p in path.parent.iterdir()) == ["out.txt"]
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "out.bin"
    atomic_write_bytes(path, b"old")
    with pytest.raises(TypeError):  # fails inside the write, after the temporary file exists
        atomic_write_bytes(path, object())
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.bin"]
    with pytest.raises(UnicodeEncodeError):
        atomic_write_text(path, "\ud800")  # not encodable: nothing written at all
    assert path.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["out.bin"]
