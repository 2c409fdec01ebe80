"""What the commands share: registry names as argument types, the
progress switch, one-line failures and figures for the printout."""
from __future__ import annotations

import argparse
import sys

__all__ = ["_named", "_choices", "_progress", "_fail", "_num", "_show"]


def _named(registry: str, fmu: bool = True):
    """An argparse type: a name of the registry ``registry`` (controllers or
    plants), or the path of an FMU when ``fmu``; anything else is a usage
    error (exit 2) listing the names."""
    def kind(value: str) -> str:
        if registry == "controllers":
            from toolbox.control import CONTROLLERS as names
        else:
            from toolbox.plants import PLANTS as names
        if value in names or (fmu and value.endswith(".fmu")):
            return value
        raise argparse.ArgumentTypeError(
            f"{value!r} is not one of {', '.join(names)}" + (" or a PATH.fmu" if fmu else ""))

    kind.__name__ = registry[:-1]
    return kind

def _choices(registry: str) -> str:
    if registry == "controllers":
        from toolbox.control import CONTROLLERS as names
    else:
        from toolbox.plants import PLANTS as names
    return "{" + ",".join(names) + "}"

def _progress(args) -> bool:
    """Progress bars on stderr (only drawn when it is a terminal), unless
    ``--quiet``."""
    return not getattr(args, "quiet", False)

def _fail(msg: str) -> int:
    print(f"toolbox: error: {msg}", file=sys.stderr)
    return 2

def _num(v, spec: str) -> str:
    """A figure for the printout: ``-`` where there is none (NaN, None)."""
    return "-" if v is None or (isinstance(v, float) and v != v) else format(v, spec)

def _show(value) -> str:
    return value.hex() if isinstance(value, bytes) else repr(value)
