"""Print every target the benchmarks of this run recorded (``targets.py``):
what, target, measured, the peer measured in the same run, met or not met;
and write the same table to ``studies/out/bench/targets.md``.

Run: ``.venv/bin/python studies/benchmarks/table.py`` (``make bench`` does,
after the benchmarks)
"""
from __future__ import annotations

import json
import sys

from targets import TABLE


def _cell(v: float) -> str:
    return f"{v:.3g}" if abs(v) < 1e4 else f"{v:,.0f}"


def main() -> int:
    if not TABLE.is_file():
        print(f"no targets recorded ({TABLE} is missing): run the benchmarks first")
        return 1
    rows = [json.loads(line) for line in TABLE.read_text().splitlines() if line.strip()]
    head = ["target", "wanted", "measured", "peer in the same run", "result"]
    body = [[r["what"], f"{r['target']} {r['unit']}", f"{_cell(r['measured'])} {r['unit']}",
             r["peer"], "met" if r["met"] else "NOT MET"] for r in rows]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    met = sum(r["met"] for r in rows)
    lines += ["", f"{met} of {len(rows)} targets met"]
    text = "\n".join(lines) + "\n"
    (TABLE.parent / "targets.md").write_text(text)
    print("\n" + text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
