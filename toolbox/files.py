"""Files written whole: the leaf module every writer of the toolbox uses
(core, report, fmi, the studies)."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["atomic_write", "stage_file"]


def _file_mode(path: Path) -> int:
    """The mode a new file gets from the umask (0666 & ~umask), or the mode
    of the file it replaces."""
    try:
        return path.stat().st_mode & 0o7777
    except OSError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


def stage_file(path: str | os.PathLike, data: bytes | str) -> Path:
    """``data`` written beside ``path`` under a temporary name, with the mode
    an ordinary write would give ``path`` (the umask's, or that of the file
    it replaces), not the temporary file's 0600; the caller renames it into
    place (or removes it). Errors name ``path``, not the temporary file."""
    path = Path(path)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    if path.is_dir():
        raise IsADirectoryError(21, "Is a directory, not a file", str(path))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise type(exc)(exc.errno, exc.strerror, str(path)) from None
    try:
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(raw)
        except OSError as exc:          # a full disk: name the file asked for
            raise type(exc)(exc.errno, exc.strerror, str(path)) from None
        os.chmod(tmp, _file_mode(path))
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return Path(tmp)


def atomic_write(path: str | os.PathLike, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename
    (:func:`stage_file`): a reader sees the old file or the new one whole."""
    path = Path(path)
    tmp = stage_file(path, data)
    try:
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
