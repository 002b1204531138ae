"""Output paths: check them before any work, write them atomically (pure standard library).

``check_output_file(path, option)`` and ``check_output_dir(path, option)`` raise ValueError
naming the option and the path when the path cannot be written: a directory where a file is
wanted (or the reverse), a parent that is a file, a folder that is not writable, or a missing
folder that cannot be created. They create nothing, so a refused command leaves nothing behind.

``atomic_write_text`` / ``atomic_write_bytes`` write a unique temporary file in the target's own
folder (created if missing) and rename it over the target: readers see the old file or the
whole new one, never a part, and a failed write leaves no temporary file.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def _nearest_existing(path: Path) -> Path:
    """The path itself or its closest ancestor that exists (``.`` for a bare relative name)."""
    current = path
    while not current.exists() and not current.is_symlink():
        parent = current.parent
        if parent == current:
            break
        current = parent
    return current


def _check_creatable_under(path: Path, option: str, target: Path) -> None:
    """``target`` (a path that does not exist yet) can be created below its nearest existing ancestor."""
    anchor = _nearest_existing(path)
    if not anchor.is_dir():
        raise ValueError(f"{option} {target}: {anchor} is a file, not a folder")
    if not os.access(anchor, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {target}: folder {anchor} is not writable")


def check_output_file(path, option: str) -> Path:
    """Return ``path`` as a Path if a file can be written there, else raise ValueError.

    option: the command-line option (or setting) the path came from, named in the message.
    """
    path = Path(path)
    if str(path) == "" or path.name in ("", ".", ".."):
        raise ValueError(f"{option} {path}: expected a file name")
    if path.is_dir():
        raise ValueError(f"{option} {path}: is a folder; expected a file name")
    if path.exists():
        if not path.is_file():
            raise ValueError(f"{option} {path}: exists and is not a regular file")
        if not os.access(path.parent, os.W_OK | os.X_OK):
            raise ValueError(f"{option} {path}: folder {path.parent} is not writable")
        return path
    _check_creatable_under(path.parent, option, path)
    return path


def check_output_dir(path, option: str) -> Path:
    """Return ``path`` as a Path if it is, or can become, a writable folder, else raise ValueError."""
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise ValueError(f"{option} {path}: is a file; expected a folder")
        if not os.access(path, os.W_OK | os.X_OK):
            raise ValueError(f"{option} {path}: folder is not writable")
        return path
    _check_creatable_under(path, option, path)
    return path


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual permissions
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def atomic_write_text(path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically; see :func:`atomic_write_bytes`."""
    return atomic_write_bytes(path, text.encode(encoding))
