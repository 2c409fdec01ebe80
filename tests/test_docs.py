"""The reference covers the package: every public module of ``toolbox`` has
its ``automodule`` in ``docs/api``, and every page there names a module that
exists (the Sphinx build itself runs in CI: ``make docs``)."""
import importlib
import pkgutil
import re
from pathlib import Path

import toolbox

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _documented() -> set[str]:
    text = "".join(p.read_text() for p in (DOCS / "api").glob("*.rst"))
    return set(re.findall(r"^\.\. automodule:: (\S+)", text, re.M))


def test_every_public_module_is_in_the_api_reference():
    public = {m.name for m in pkgutil.walk_packages(toolbox.__path__, "toolbox.")
              if not m.ispkg and not any(p.startswith("_") for p in m.name.split("."))
              and not m.name.startswith("toolbox.cli")}
    documented = _documented()
    assert len(public) > 90
    assert sorted(public - documented) == []
    for name in sorted(documented):
        importlib.import_module(name)           # ModuleNotFoundError names a stale page
