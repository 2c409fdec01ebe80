"""The package layering: no import cycle between the toolbox's packages,
counting the imports inside functions too (parsed from the sources)."""
import ast
from collections import defaultdict
from pathlib import Path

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
