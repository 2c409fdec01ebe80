"""The benchmarks' targets in one table (``make bench`` ends with it).

Each benchmark states its targets with :func:`target`: what is measured,
the target, the figure measured in this run, and the peer measured in the
same run beside it (or why there is none). The rows are appended to
``studies/out/bench/targets.jsonl`` (``$TOOLBOX_BENCH_TABLE`` elsewhere);
``table.py`` prints them as one table, met or not met, and writes it to
``studies/out/bench/targets.md``.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TABLE = Path(os.environ.get("TOOLBOX_BENCH_TABLE", ROOT / "studies" / "out" / "bench"
                            / "targets.jsonl"))


def target(what: str, measured: float, unit: str, *, at_least: float | None = None,
           at_most: float | None = None, peer: str = "-") -> bool:
    """Record one target (``at_least`` or ``at_most`` the measured figure,
    in ``unit``) and say whether it is met."""
    if (at_least is None) == (at_most is None):
        raise ValueError(f"target {what!r}: give one of at_least, at_most")
    met = measured >= at_least if at_least is not None else measured <= at_most
    row = {"script": Path(sys.argv[0]).name, "what": what, "unit": unit,
           "target": f">= {at_least:g}" if at_least is not None else f"<= {at_most:g}",
           "measured": float(measured), "peer": peer, "met": bool(met)}
    TABLE.parent.mkdir(parents=True, exist_ok=True)
    with open(TABLE, "a") as f:
        f.write(json.dumps(row) + "\n")
    return met
