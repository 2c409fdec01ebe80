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


def test_the_anti_windup_table_is_every_kinds_own_word():
    """docs/architecture.md's table has one row per registered controller
    kind, the generic ones and the quad-rotor's own, and each row's
    anti-windup is the one the kind declares (``anti_windup``)."""
    from toolbox.control import CONTROLLERS
    from toolbox.control.kinds import KINDS

    text = (DOCS / "architecture.md").read_text()
    rows = dict(re.findall(r"^\| (`kind = \"\w+\"`|quad-rotor `\w+`) \| [^|]+ \| (.+) \|$", text,
                           re.M))
    want = {f'`kind = "{k}"`': v.anti_windup for k, v in KINDS.items()}
    want.update({f"quad-rotor `{k}`": v.anti_windup for k, v in CONTROLLERS.items()})
    assert all(want.values()) and rows == want
