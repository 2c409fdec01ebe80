"""The package layering: no import cycle between the toolbox's packages,
counting the imports inside functions too (parsed from the sources)."""
import ast
from collections import defaultdict
from pathlib import Path

import pytest

import toolbox

ROOT = Path(toolbox.__file__).parent


def _package(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "toolbox"


def _edges():
    edges = defaultdict(set)
    for f in ROOT.rglob("*.py"):
        if "_data" in f.parts:
            continue
        src = _package(".".join(f.relative_to(ROOT.parent).with_suffix("").parts))
        for n in ast.walk(ast.parse(f.read_text())):
            mods = []
            if isinstance(n, ast.ImportFrom) and n.module and n.module.startswith("toolbox."):
                mods = [n.module]
            elif isinstance(n, ast.Import):
                mods = [a.name for a in n.names if a.name.startswith("toolbox.")]
            for m in mods:
                if _package(m) != src:
                    edges[src].add(_package(m))
    return edges


@pytest.mark.slow
def test_no_package_imports_another_that_imports_it_back():
    edges = _edges()
    assert edges["core"] and edges["fmi"]              # the parse found the imports

    def reaches(a, b, seen):
        for n in edges[a]:
            if n == b or (n not in seen and (seen.add(n) or reaches(n, b, seen))):
                return True
        return False

    cycles = [(a, b) for a in list(edges) for b in edges[a] if reaches(b, a, set())]
    assert cycles == [], cycles
    # the core depends on no domain package
    assert not edges["core"] & {"fmi", "plants", "control", "analysis", "navigation", "report"}


#: what belongs to one model: its module, its parameter files' loader and the
#: names only the quad-rotor has
_MODEL_MODULES = ("toolbox.plants.quadrotor", "toolbox.plants.dc_motor", "toolbox.plants.vehicle")
_MODEL_NAMES = {"build_model", "hover", "MIX", "mixer", "load_vehicle", "quadrotor_block"}


def _model_imports(path: Path) -> list:
    found = []
    for n in ast.walk(ast.parse(path.read_text())):
        if isinstance(n, ast.ImportFrom) and n.module:
            if n.module in _MODEL_MODULES:
                found.append(n.module)
            elif n.module == "toolbox.plants":
                found += [a.name for a in n.names if a.name in _MODEL_NAMES]
        elif isinstance(n, ast.Import):
            found += [a.name for a in n.names if a.name in _MODEL_MODULES]
    return found


def test_generic_code_reaches_models_only_through_the_registry():
    """Studies, sweeps, Monte Carlo, tuning, margins, loop files, testing,
    the command line, the demo and the missions take a model from
    ``toolbox.plants.MODELS``; only the models' own controllers
    (``toolbox.control``) and the plants package import a model module."""
    generic = [*sorted((ROOT / "analysis").glob("*.py")), *sorted((ROOT / "core").glob("*.py")),
               *sorted((ROOT / "navigation").glob("*.py")), *sorted((ROOT / "cli").glob("*.py")),
               *sorted((ROOT / "testing").glob("*.py")),
               *(ROOT / f for f in ("loops.py", "demo.py", "report.py"))]
    assert len(generic) > 20
    offenders = {str(f.relative_to(ROOT)): m for f in generic if (m := _model_imports(f))}
    assert offenders == {}
    # the check sees such an import where there is one
    assert _model_imports(ROOT / "control" / "common.py")
