"""One report per output folder: ``index.html``.

Every command that writes an output folder (:func:`toolbox.report.output_folder`)
ends with :func:`write_index`: one self-contained page, readable offline and
printable, with

- the run's status (what ``summary.json`` says passed, failed, settled or
  collided) and its settings (the summary's plain values);
- every table of the folder (its ``*.md`` files) as HTML;
- every figure (``*.png``) embedded, those of sub-folders with their own
  report excepted (they are linked as sub-reports, as the demo's studies);
- a link to every data file (CSV, JSON, TOML, FMU, SSP...).

The page checks itself when a browser loads it: ``body`` gets
``data-broken-images`` (images that did not load) and ``data-script-errors``,
which the tests read from headless Chromium.
"""
from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import re
from pathlib import Path

__all__ = ["write_index", "markdown_to_html"]

_STYLE = """
body { font-family: sans-serif; max-width: 1100px; margin: 1.5em auto; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.15em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; font-size: 0.82em; margin: 0.6em 0; }
td, th { border: 1px solid #ccc; padding: 2px 6px; text-align: left; }
th { background: #f0f0f0; }
.status { padding: 0.5em 0.8em; border-radius: 4px; background: #eef5ee; }
.status.bad { background: #fbecec; }
figure { margin: 0.8em 0; page-break-inside: avoid; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.8em; color: #555; }
code { font-size: 0.9em; }
@media print { a { color: #000; } }
"""

_CHECK = """
window.__errors = 0;
window.addEventListener('error', function () { window.__errors += 1;
  document.body.dataset.scriptErrors = window.__errors; });
window.addEventListener('load', function () {
  var broken = 0;
  for (var i = 0; i < document.images.length; i++) {
    var im = document.images[i];
    if (!(im.complete && im.naturalWidth > 0)) { broken += 1; }
  }
  document.body.dataset.brokenImages = broken;
  document.body.dataset.scriptErrors = window.__errors;
});
"""

_DATA = {".csv", ".json", ".toml", ".fmu", ".ssp", ".xml", ".npz", ".mat", ".fis", ".fcl",
         ".fll", ".txt", ".md"}


def _cell(text: str) -> str:
    return html.escape(text.strip()).replace("`", "")


def markdown_to_html(text: str) -> str:
    """The toolbox's Markdown (headings, paragraphs, pipe tables) as HTML."""
    out, rows, para = [], [], []

    def flush_table():
        if rows:
            head, body = rows[0], [r for r in rows[1:] if not set("".join(r)) <= set("-: ")]
            out.append("<table><thead><tr>" + "".join(f"<th>{_cell(c)}</th>" for c in head)
                       + "</tr></thead><tbody>" + "".join(
                           "<tr>" + "".join(f"<td>{_cell(c)}</td>" for c in r) + "</tr>"
                           for r in body) + "</tbody></table>")
            rows.clear()

    def flush_para():
        if para:
            out.append(f"<p>{html.escape(' '.join(para))}</p>")
            para.clear()

    for line in text.splitlines():
        s = line.strip()
        if s.startswith("|"):
            flush_para()
            rows.append([c for c in s.strip("|").split("|")])
            continue
        flush_table()
        if not s:
            flush_para()
        elif s.startswith("#"):
            flush_para()
            level = min(4, len(s) - len(s.lstrip("#")) + 1)
            out.append(f"<h{level}>{html.escape(s.lstrip('#').strip())}</h{level}>")
        else:
            para.append(s)
    flush_table()
    flush_para()
    return "\n".join(out)


def _status(summary: dict) -> tuple[str, bool]:
    """A line on how the run went, and whether it went badly."""
    parts, bad = [], False
    if "passed" in summary and "failed" in summary and isinstance(summary["passed"], int):
        parts.append(f"{summary['passed']} passed, {summary['failed']} failed")
        bad |= summary["failed"] > 0
    if isinstance(summary.get("outcomes"), dict):
        parts.append(", ".join(f"{len(v)} {k}" for k, v in summary["outcomes"].items()))
        for k in ("not settled", "tumbled", "diverged"):
            if summary["outcomes"].get(k):
                parts.append(f"{k}: {', '.join(summary['outcomes'][k])}")
                bad = True
    if "reached" in summary:
        parts.append("reached the goal" if summary["reached"] else "did NOT reach the goal")
        bad |= not summary["reached"]
    if summary.get("collisions"):
        parts.append(f"{len(summary['collisions'])} collision(s)")
        bad = True
    if isinstance(summary.get("status"), str):
        parts.append(f"status: {summary['status']}")
        bad |= summary["status"] not in ("finished", "ok")
    if summary.get("figures_failed"):
        parts.append("figures that failed: " + "; ".join(summary["figures_failed"]))
        bad = True
    return ("; ".join(p for p in parts if p) or "finished"), bad


def _settings(summary: dict) -> list[tuple[str, str]]:
    out = []
    for k, v in summary.items():
        if isinstance(v, (str, int, float, bool)) and k not in ("passed", "failed"):
            out.append((k, str(v)))
        elif isinstance(v, list) and 0 < len(v) <= 6 and all(isinstance(x, (int, float, str))
                                                              for x in v):
            out.append((k, ", ".join(map(str, v))))
    return out[:40]


def _natural(p: Path):
    """Names in their numbers' order: ``fig2_2`` before ``fig2_10``, so
    the demo's figures and tables come in the dissertation's order."""
    return [(0, int(t), "") if t.isdigit() else (1, 0, t)
            for t in re.split(r"(\d+)", str(p).lower())]


def write_index(folder, title: str | None = None, name: str | None = None) -> Path:
    """Write ``folder/index.html`` from what the folder holds (module docs):
    titled ``title``, else the summary's title or study, else ``name`` (the
    output's name, where ``folder`` is its staging folder), else the
    folder's name."""
    folder = Path(folder)
    summary = {}
    if (folder / "summary.json").is_file():
        try:
            summary = json.loads((folder / "summary.json").read_text())
        except (OSError, ValueError):
            summary = {}
    if not isinstance(summary, dict):
        summary = {}
    title = title or summary.get("title") or summary.get("study") or name or folder.name
    reports = sorted((p.parent for p in folder.glob("*/**/index.html") if p.parent != folder),
                     key=_natural)
    reports = [r for r in reports if not any(o in r.parents for o in reports if o != r)]

    def own(p: Path) -> bool:
        return not any(r in p.parents for r in reports)

    files = sorted((p for p in folder.rglob("*") if p.is_file() and own(p)
                    and p.name != "index.html" and not p.name.startswith(".")),
                   key=_natural)
    status, bad = _status(summary)
    from toolbox import __version__

    parts = [f"<h1>{html.escape(str(title))}</h1>",
             f"<p class='status{' bad' if bad else ''}'><b>Status:</b> "
             f"{html.escape(status)}</p>",
             f"<p><small>toolbox {html.escape(__version__)}, written "
             f"{_dt.datetime.now().strftime('%Y-%m-%d %H:%M')}</small></p>"]
    settings = _settings(summary)
    if settings:
        parts.append("<h2>Settings</h2><table>" + "".join(
            f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in settings)
            + "</table>")
    if reports:
        parts.append("<h2>Reports</h2><ul>" + "".join(
            f"<li><a href='{html.escape(str(r.relative_to(folder)))}/index.html'>"
            f"{html.escape(str(r.relative_to(folder)))}</a></li>" for r in reports) + "</ul>")
    for md in [p for p in files if p.suffix == ".md" and p.parent == folder]:
        parts.append(f"<h2>{html.escape(md.name)}</h2>" + markdown_to_html(md.read_text()))
    figures = [p for p in files if p.suffix == ".png"]
    if figures:
        parts.append("<h2>Figures</h2>")
        for png in figures:
            data = base64.b64encode(png.read_bytes()).decode("ascii")
            rel = html.escape(str(png.relative_to(folder)))
            parts.append(f"<figure><img src='data:image/png;base64,{data}' alt='{rel}'>"
                         f"<figcaption>{rel}</figcaption></figure>")
    data_files = [p for p in files if p.suffix in _DATA]
    if data_files:
        parts.append("<h2>Data</h2><ul>" + "".join(
            f"<li><a href='{html.escape(str(p.relative_to(folder)))}'>"
            f"{html.escape(str(p.relative_to(folder)))}</a> "
            f"<small>({p.stat().st_size:,} bytes)</small></li>" for p in data_files) + "</ul>")
    page = ("<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            f"<title>{html.escape(str(title))}</title><style>{_STYLE}</style>"
            f"<script>{_CHECK}</script></head><body>\n" + "\n".join(parts)
            + "\n</body></html>\n")
    path = folder / "index.html"
    path.write_text(page, encoding="utf-8")
    return path
