"""Where the toolbox's data live: vehicles, gains and rule bases
(``models/``) and the dissertation's scenarios, requirement files and the
tuning objective (``studies/``).

In a source checkout (and an editable install) they are the repository's
top-level ``models/`` and ``studies/`` folders, the copies a user edits. A
wheel carries them inside the package, as ``toolbox/_data/models`` and
``toolbox/_data/studies`` (copied there at build time by ``setup.py``), so
an installed toolbox finds them wherever it runs.
"""
from __future__ import annotations

from pathlib import Path

__all__ = ["models_dir", "studies_dir", "scenario_path"]

_PACKAGE = Path(__file__).resolve().parent


def _folder(kind: str) -> Path:
    checkout = _PACKAGE.parent / kind
    if checkout.is_dir() and (_PACKAGE.parent / "pyproject.toml").is_file():
        return checkout
    return _PACKAGE / "_data" / kind


def models_dir() -> Path:
    """``models/``: vehicles (``quadrotor/``), gains (``fuzzy/``, ``control/``)."""
    return _folder("models")


def studies_dir() -> Path:
    """``studies/``: ``scenarios/``, ``specs/``, ``tune.toml``."""
    return _folder("studies")


def scenario_path(scenario) -> Path:
    """A scenario given by path, or by name (``fig4_11``) from the packaged
    ``studies/scenarios``."""
    path = Path(scenario)
    if path.suffix != ".toml" and not path.exists():
        return studies_dir() / "scenarios" / f"{path.name}.toml"
    return path
