"""The private compile cache: C generated from CasADi functions (or given
as text), compiled with gcc once per machine, and loaded back.

A library is cached under the hash of a key (a text that fixes what it
computes, such as the serialised expression) in a folder only its user can
write (:func:`cache_dir`); it is loaded only after its SHA-256 matches the
one recorded when it was built, so a damaged or replaced entry is rebuilt,
never mapped. A *content note* names the library that holds the functions
of a content key (:func:`by_content`, :func:`remember`), so the fused loop
of a diagram built before is loaded without building its graph again.
Both the fused loop (:mod:`toolbox.core.fused_loop`) and the compiled
executor (:mod:`toolbox.core.compiled`) compile through here.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

import casadi as ca

from toolbox.errors import ConfigurationError
from toolbox.runtime import checkpoint, private_dir, run_compiler, say_once, sweep_stale, temp_dir

__all__ = ["cache_dir", "compiled", "library", "NotYet", "by_content", "remember"]


def _candidates() -> list[Path]:
    root = os.environ.get("TOOLBOX_CACHE")
    first = Path(root) if root else Path.home() / ".cache" / "toolbox" / "fusion"
    return [first, Path(tempfile.gettempdir()) / f"toolbox-fusion-{os.getuid()}"]


_FRESH: list = []           # this process's private fallback, once made


def cache_dir(write: bool = False) -> Path:
    """Where compiled loops are kept: ``$TOOLBOX_CACHE`` or
    ``~/.cache/toolbox/fusion``, else ``$TMPDIR/toolbox-fusion-<uid>``.

    A folder is used only when it is private: created with mode 0700, or
    already there as a real folder owned by this user and writable by no
    one else (:func:`toolbox.runtime.private_dir`); a cache somebody else
    could put a library in is never read. When neither is, a fresh private
    folder of this process (said once on stderr). With ``write=True`` the
    folder must also be writable (a read-only warm cache is read, and new
    builds go to the next candidate)."""
    asked = os.environ.get("TOOLBOX_CACHE")
    for k, folder in enumerate(_candidates()):
        p = private_dir(folder)
        if p is not None and (not write or os.access(p, os.W_OK)):
            if k and asked:                # the folder the user named is not used: say why
                say_once(f"TOOLBOX_CACHE={asked} is not used: it is not a private folder of "
                         "yours (missing and not creatable, a link, another user's, or "
                         f"writable by others){' or not writable' if write else ''}; the "
                         f"compile cache is {p}")
            return p
    if not _FRESH:
        _FRESH.append(temp_dir("fusion"))
        say_once(f"no private compile cache could be used ({', '.join(map(str, _candidates()))}"
                 f" are missing, not yours or writable by others): compiling into "
                 f"{_FRESH[0]} for this run")
    return _FRESH[0]


class NotYet(Exception):
    """Raised by :func:`compiled` under ``when="auto"``: the code is neither
    cached nor asked for before on this machine; the caller runs without it."""


_SEEN: set = set()          # keys asked for once in this process (when="auto")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _names(lib: Path, index: Path) -> list | None:
    """The function names of a cached library, or None when the entry is
    missing or damaged: its index (``{"sha256": ..., "functions": [...]}``,
    written after the library) must parse and the library's content hash
    match it before it is loaded at all, so a truncated, zeroed or replaced
    library is rebuilt rather than mapped (a truncated one gives SIGBUS)."""
    import json

    try:
        entry = json.loads(index.read_text())
        names, digest = entry["functions"], entry["sha256"]
        if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
            return None
        if _sha256(lib) != digest:
            return None
        return names
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _load(lib: Path, index: Path) -> list | None:
    """The CasADi functions of a cached library (:func:`_names`), or None."""
    names = _names(lib, index)
    if names is None:
        return None
    try:
        return [ca.external(n, str(lib)) for n in names]
    except RuntimeError:
        return None


def library(key: str, source: Callable[[], tuple[str, list]], name: str,
            when: str = "always") -> tuple[Path, list]:
    """``(path, names)`` of a shared library built from the C text that
    ``source()`` returns with the names of its entry points, compiled with
    gcc (-O2) once per machine and cached under the hash of ``key`` (see
    :func:`compiled`: the same checks, the same ``when``). Needs gcc
    (:class:`ConfigurationError` without it)."""
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise ConfigurationError(f"building '{name}' needs a C compiler (gcc): install it")
    digest = hashlib.sha256(f"{ca.__version__}\n{key}".encode()).hexdigest()[:24]  # type: ignore[attr-defined]
    stem = f"{name}_{digest}"
    for folder in dict.fromkeys([cache_dir(), cache_dir(write=True)]):
        if (folder / f"{stem}.so").is_file():
            names = _names(folder / f"{stem}.so", folder / f"{stem}.index")
            if names is not None:
                return folder / f"{stem}.so", names
    folder = cache_dir(write=True)
    lib, index = folder / f"{stem}.so", folder / f"{stem}.index"
    seen = folder / f"{stem}.seen"
    if when == "auto" and digest not in _SEEN and not seen.is_file():
        _SEEN.add(digest)                 # compile when it comes back (in any process)
        try:
            seen.touch()
        except OSError:                   # a read-only cache: this process remembers
            pass
        raise NotYet(name)
    src, names = source()
    checkpoint()
    build = temp_dir("build", folder)       # swept with the other folders of dead processes
    try:
        c_file = build / f"{name}.c"
        c_file.write_text(src)
        out = build / lib.name
        p = run_compiler([cc, "-O2", "-shared", "-fPIC", "-o", str(out), str(c_file), "-lm"],
                         tmp=build)
        if p.returncode != 0:
            raise ConfigurationError(f"compiling '{name}' failed ({cc}): "
                                     f"{p.stderr.strip()[-500:]}")
        import json

        entry = json.dumps({"sha256": _sha256(out), "functions": list(names)})
        (build / index.name).write_text(entry)
        os.replace(out, lib)            # atomic: a concurrent build wins or loses whole
        os.replace(build / index.name, index)     # a reader sees no index or all of it
    finally:
        shutil.rmtree(build, ignore_errors=True)
    sweep_stale(folder)
    return lib, list(names)


def compiled(key: str, make: Callable[[], Sequence[ca.Function]], name: str = "fused",
             when: str = "always", with_path: bool = False):
    """The functions ``make()`` returns, generated as one C file, compiled
    with gcc (-O2) and loaded back (``casadi.external``), in their order.
    They are cached on disk under the hash of ``key`` (a text that fixes
    them, such as the serialised expression), so a second run in any
    process skips both ``make()`` and the compiler. Without gcc, the
    functions themselves (CasADi's virtual machine).

    Each library is loaded only after its content hash matches the one
    recorded when it was built; a damaged entry is rebuilt. The compiler
    runs in a process group that dies with the toolbox
    (:func:`toolbox.runtime.run_compiler`), its temporary files in the
    cache.

    ``when="auto"`` compiles only what is cached already or was asked for
    before on this machine (a marker file in the cache; :class:`NotYet`
    otherwise): a loop run once does not pay the compiler (about 1-3 s) for
    a run that takes less; one run again (a sweep, a tuner, a rerun of the
    command) does, once per machine. ``with_path``: ``(functions, the
    library's path or None)``."""
    if shutil.which("gcc") is None and shutil.which("cc") is None:
        return (list(make()), None) if with_path else list(make())
    made: list = []

    def source():
        made.extend(make())
        checkpoint()
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for f in made:
            cg.add(f)
        return cg.dump(), [f.name() for f in made]

    lib, names = library(key, source, name, when)
    found = _load(lib, lib.with_suffix(".index"))
    if found is None:                   # replaced meanwhile by another process's build
        found = [ca.external(n, str(lib)) for n in names]
    return (found, lib) if with_path else found



def by_content(content: str) -> list | None:
    """The fused functions built before for ``content`` (a key of
    :func:`toolbox.core.fusion.content_key`), loaded from the library its
    note in the cache names; None when there is no note, or the library is
    gone or damaged (it is then built again)."""
    import json

    for folder in dict.fromkeys([cache_dir(), cache_dir(write=True)]):
        note = folder / f"content_{content}.json"
        try:
            lib = folder / json.loads(note.read_text())["library"]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if lib.parent != folder or not lib.is_file():
            continue
        found = _load(lib, lib.with_suffix(".index"))
        if found is not None:
            return found
    return None


def remember(content: str, lib: Path) -> None:
    """Note in the cache which library holds the functions of ``content``
    (written whole or not at all)."""
    import json

    folder = cache_dir(write=True)
    if lib.parent != folder:
        return
    tmp = folder / f".content_{content}.{os.getpid()}"
    try:
        tmp.write_text(json.dumps({"library": lib.name}))
        os.replace(tmp, folder / f"content_{content}.json")
    except OSError:
        tmp.unlink(missing_ok=True)
