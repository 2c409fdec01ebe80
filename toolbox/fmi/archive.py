"""Opening an FMU from outside: checks and a safe extraction.

Each extraction folder is named after the process that made it
(``toolbox-fmu-<pid>-*``), so that folders left by a process that was killed
(SIGKILL, a crash) are removed by the next extraction (:func:`sweep_stale`).

An FMU is a zip archive that may come from anywhere, so extraction refuses
members whose path would land outside the target folder (zip-slip), links,
and archives that expand beyond a size limit (a zip bomb); it counts the
bytes actually written, not the sizes the archive claims.
"""
from __future__ import annotations

import errno
import os
import shutil
import stat
import tempfile
import zipfile
import zlib
from pathlib import Path, PurePosixPath

from toolbox.errors import FmuError

__all__ = ["extract_fmu", "check_archive", "sweep_stale", "MAX_EXTRACTED_BYTES", "MAX_MEMBERS"]

MAX_EXTRACTED_BYTES = 2 * 1024 ** 3   # 2 GiB
MAX_MEMBERS = 100_000


def _check_member(path: str, info: zipfile.ZipInfo) -> None:
    name = info.filename
    p = PurePosixPath(name.replace("\\", "/"))
    if p.is_absolute() or ".." in p.parts or (p.parts and ":" in p.parts[0]):
        raise FmuError(f"'{path}' is unsafe: member '{name}' would be written outside the "
                       "extraction folder (zip-slip); the FMU was not extracted", path=path)
    mode = info.external_attr >> 16
    if stat.S_ISLNK(mode):
        raise FmuError(f"'{path}' is unsafe: member '{name}' is a symbolic link; the FMU was not "
                       "extracted", path=path)


def sweep_stale(tmp: str | None = None) -> list[Path]:
    """Remove the ``toolbox-KIND-<pid>-*`` folders (extractions among them)
    in the temporary directory whose process no longer runs: what a killed
    or crashed process could not remove itself
    (:func:`toolbox.runtime.sweep_stale`). Returns the folders removed."""
    from toolbox.runtime import sweep_stale as sweep

    return sweep(tmp)


def check_archive(path: str | os.PathLike) -> Path:
    """Check that ``path`` is a readable zip file whose members all stay
    inside the folder it would be extracted into (no extraction); return it
    as a Path. ``example:NAME[:VERSION]`` names one of the toolbox's example
    FMUs (:func:`toolbox.fmi.examples.resolve_example`)."""
    if str(path).startswith("example:"):
        from toolbox.fmi.examples import resolve_example

        path = resolve_example(path)
    p = Path(path)
    if not p.exists():
        raise FmuError(f"no FMU at '{p}': the file does not exist", path=str(p))
    if not p.is_file():
        raise FmuError(f"'{p}' is not a file: give the path of an .fmu archive", path=str(p))
    if not zipfile.is_zipfile(p):
        raise FmuError(f"'{p}' is not a zip archive, so it is not an FMU", path=str(p))
    try:
        with zipfile.ZipFile(p) as zf:
            seen: dict = {}
            for info in zf.infolist():
                _check_member(str(p), info)
                key = info.filename.replace("\\", "/")
                if key in seen and not _same_member(zf, seen[key], info):
                    raise FmuError(f"'{p}' holds the member '{info.filename}' twice, with "
                                   "different contents: an archive must name each file once "
                                   "(which one would be read is up to the tool); rebuild the "
                                   "FMU", path=str(p))
                seen.setdefault(key, info)
    except zipfile.BadZipFile as exc:
        raise FmuError(f"'{p}' is a damaged zip archive: {exc}", path=str(p)) from None
    return p


def _same_member(zf, a, b) -> bool:
    """Whether two members of one name hold the same bytes (as a build
    that zips a file twice leaves them: the Reference FMUs' ``Roberts.fmu``):
    such a duplicate is harmless."""
    if a.is_dir() and b.is_dir():
        return True
    if a.is_dir() != b.is_dir() or a.file_size != b.file_size or a.CRC != b.CRC:
        return False
    with zf.open(a) as fa, zf.open(b) as fb:
        while True:
            x, y = fa.read(1 << 20), fb.read(1 << 20)
            if x != y:
                return False
            if not x:
                return True


def extract_fmu(path: str | os.PathLike, dest: str | os.PathLike | None = None, *,
                max_bytes: int = MAX_EXTRACTED_BYTES) -> Path:
    """Extract an FMU safely into ``dest`` (a new temporary folder by
    default) and return that folder. On any refusal nothing is left behind."""
    p = check_archive(path)
    own = dest is None
    if own:
        sweep_stale()
    target = Path(tempfile.mkdtemp(prefix=f"toolbox-fmu-{os.getpid()}-")) if own else Path(dest)
    target.mkdir(parents=True, exist_ok=True)
    root = target.resolve()
    try:
        with zipfile.ZipFile(p) as zf:
            infos = zf.infolist()
            if len(infos) > MAX_MEMBERS:
                raise FmuError(f"'{p}' has {len(infos)} members, more than {MAX_MEMBERS}: "
                               "refusing to extract it", path=str(p))
            claimed = sum(i.file_size for i in infos)
            if claimed > max_bytes:
                raise FmuError(f"'{p}' would expand to {claimed} bytes, more than the limit of "
                               f"{max_bytes}: refusing to extract it", path=str(p))
            written, done = 0, set()
            for info in infos:
                _check_member(str(p), info)
                key = info.filename.replace("\\", "/")
                if key in done:          # an identical duplicate (check_archive): once is enough
                    continue
                done.add(key)
                out = (root / info.filename).resolve()
                if root not in out.parents and out != root:
                    raise FmuError(f"'{p}' is unsafe: member '{info.filename}' would be written "
                                   "outside the extraction folder (zip-slip)", path=str(p))
                if info.is_dir():
                    out.mkdir(parents=True, exist_ok=True)
                    continue
                out.parent.mkdir(parents=True, exist_ok=True)
                with zf.open(info) as src, open(out, "wb") as dst:
                    while True:
                        chunk = src.read(1 << 20)
                        if not chunk:
                            break
                        written += len(chunk)
                        if written > max_bytes:
                            raise FmuError(f"'{p}' expands to more than {max_bytes} bytes: "
                                           "refusing to extract it", path=str(p))
                        dst.write(chunk)
    except FmuError:
        shutil.rmtree(target, ignore_errors=True) if own else None
        raise
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EROFS):
            shutil.rmtree(target, ignore_errors=True) if own else None
            raise FmuError(f"'{p}' could not be extracted ({type(exc).__name__}: {exc}); the "
                           "FMU file is damaged", path=str(p)) from None
        shutil.rmtree(target, ignore_errors=True) if own else None
        raise FmuError(f"'{p}' could not be extracted into '{target}': {exc.strerror}; free "
                       "space there or point TMPDIR to another folder", path=str(p)) from None
    except (zipfile.BadZipFile, zlib.error, EOFError, RuntimeError,
            NotImplementedError) as exc:
        shutil.rmtree(target, ignore_errors=True) if own else None
        raise FmuError(f"'{p}' could not be extracted ({type(exc).__name__}: {exc}); the FMU "
                       "file is damaged", path=str(p)) from None
    return target
