"""The quad-rotor's published figures, pinned before the study stacks become
one (issue 36): a comparison of the four controllers (3D step, nominal and
wind; the z step), the margins at hover, one evaluation of the tuning
objective, a small Monte Carlo and the Fig. 4.11 mission, as the studies
wrote them on 2026-12-24 (``tests/analysis/published.json``).

This is a regression pin, not a check of correctness: the figures
themselves are held to outside expectations elsewhere (python-control's
``step_info`` and margins, analytic responses, the dissertation's figures).
A change that moves them on purpose regenerates the file::

    python tests/analysis/test_published.py
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

PINNED = Path(__file__).with_name("published.json")


def _summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text())


def current(tmp: Path) -> dict:
    """Every pinned figure, computed now (``tmp``: where the studies write)."""
    from toolbox.analysis.margins import margins_study
    from toolbox.analysis.montecarlo import default_study, montecarlo_study
    from toolbox.analysis.studies import Case, run_case
    from toolbox.analysis.tuning import evaluate, load_objective, start_values
    from toolbox.navigation.mission import run_mission

    out: dict = {"compare": {}}
    for controller in ("fuzzy", "fuzzy_i", "pid", "lqr"):
        for axis, size, variant in (("xyz", 10.0, "nominal"), ("xyz", 10.0, "wind"),
                                    ("z", 1.0, "nominal")):
            r = run_case(Case(controller, axis, size, variant))
            common = {k: v for k, v in vars(r.common).items() if k != "wall_time_s"}
            out["compare"][f"{controller} {axis} {variant}"] = {
                "figures": r.figures, "common": common, "outcome": r.outcome}
    out["margins"] = margins_study(tmp / "margins")["controllers"]
    objective = load_objective()
    names = [b[0] for b in objective.bounds("pid")]
    J, runs = evaluate("pid", start_values("pid", names), objective, workers=1)
    out["tuning"] = {"J": J, "runs": runs}
    montecarlo_study(default_study(), tmp / "mc", samples=8, seed=3, workers=1, progress=False)
    out["montecarlo"] = {k: v for k, v in _summary(tmp / "mc").items() if k != "loop_file"}
    run_mission("fig4_11", out=tmp / "mission")
    out["mission"] = _summary(tmp / "mission")
    return json.loads(json.dumps(out, default=str))     # as the file holds them


def _differences(a, b, path="", rel=1e-9):
    """Where two JSON trees differ: numbers beyond ``rel``, anything else not equal."""
    if isinstance(a, dict) and isinstance(b, dict):
        keys = sorted(set(a) | set(b))
        return [d for k in keys for d in (_differences(a[k], b[k], f"{path}.{k}", rel)
                                          if k in a and k in b else [f"{path}.{k}: only one has it"])]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} items against {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _differences(x, y, f"{path}[{i}]", rel)]
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        if math.isnan(a) and math.isnan(b) or a == b or math.isclose(a, b, rel_tol=rel, abs_tol=1e-12):
            return []
        return [f"{path}: {a!r} now, {b!r} pinned"]
    return [] if a == b else [f"{path}: {a!r} now, {b!r} pinned"]


@pytest.mark.slow
def test_the_quadrotors_published_figures_are_as_pinned(tmp_path):
    pinned = json.loads(PINNED.read_text())
    now = current(tmp_path)
    assert len(now["compare"]) == 12 and now["mission"]["reached"]
    assert _differences(now, pinned) == []


if __name__ == "__main__":           # regenerate the pin
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        PINNED.write_text(json.dumps(current(Path(tmp)), indent=1, sort_keys=True) + "\n")
    print(f"wrote {PINNED}", file=sys.stderr)
