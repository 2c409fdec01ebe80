"""Intersphinx inventories for numpy, python-control and FMPy, written from
the installed packages for when their own cannot be fetched.

Each entry points where the project's documentation puts the object:
numpy at ``reference/generated/numpy.NAME.html``, python-control at
``generated/control.NAME.html``, FMPy (whose site has no API pages) at the
file of its source tree on GitHub that defines it, at the installed
version. ``mapping(folder)`` tries numpy's and python-control's own
inventories first and falls back to the written ones, so the docs link the
same way online and offline (this machine and CI reach PyPI only).
"""
from __future__ import annotations

import importlib
import inspect
import zlib
from pathlib import Path

SITES = {
    "numpy": ("https://numpy.org/doc/stable/", "reference/generated/{name}.html#$"),
    "control": ("https://python-control.readthedocs.io/en/stable/", "generated/{name}.html#$"),
    "fmpy": ("https://github.com/CATIA-Systems/FMPy/blob/v{version}/src/", None),
}


def _entries(package: str):
    """(full name, role, address) of the package's public classes and functions."""
    mod = importlib.import_module(package)
    pattern = SITES[package][1]
    names = getattr(mod, "__all__", None) or [n for n in dir(mod) if not n.startswith("_")]
    for name in sorted(set(names) | ({"ndarray"} if package == "numpy" else set())):
        obj = getattr(mod, name, None)
        if inspect.isclass(obj):
            role = "py:class"
        elif callable(obj):
            role = "py:function"
        else:
            continue
        full = f"{package}.{name}"
        if pattern is None:        # the defining file in the source tree
            home = getattr(obj, "__module__", None) or package
            if not home.startswith(package):
                continue
            path = importlib.import_module(home).__file__ or ""
            uri = home.replace(".", "/") + ("/__init__.py" if path.endswith("__init__.py") else ".py")
        else:
            uri = pattern.format(name=full)
        yield full, role, uri


def write(package: str, path: Path) -> None:
    """Write ``package``'s inventory (Sphinx's format 2) to ``path``."""
    version = importlib.import_module(package).__version__
    head = (f"# Sphinx inventory version 2\n# Project: {package}\n# Version: {version}\n"
            "# The remainder of this file is compressed using zlib.\n")
    lines = sorted({f"{name} {role} 1 {uri} -\n" for name, role, uri in _entries(package)})
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(head.encode() + zlib.compress("".join(lines).encode()))


def mapping(folder: Path) -> dict:
    """``intersphinx_mapping``: each site's own inventory where it has one, else ours."""
    out = {}
    for package, (site, pattern) in SITES.items():
        local = folder / f"{package}.inv"
        write(package, local)
        base = site.format(version=importlib.import_module(package).__version__)
        out[package] = (base, (None, str(local)) if pattern else str(local))
    return out
