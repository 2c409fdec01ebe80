"""One report per output folder (index.html), rendered in a real browser:
Debian's chromium, headless. Every image loads, no script fails, every link
leads to a file, sub-reports are linked rather than copied."""
import json
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest

from toolbox.cli import main
from toolbox.report_html import markdown_to_html

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_browser = pytest.mark.skipif(
    CHROMIUM is None, reason="chromium is not installed: `bash .ci/browser` installs it (as "
    "root, with apt), and `make install` runs that")


def render(page: Path) -> dict:
    """The page as headless Chromium loaded it: the body's check attributes."""
    dom = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
                          "--dump-dom", page.resolve().as_uri()], capture_output=True,
                         text=True, timeout=120).stdout
    body = re.search(r"<body([^>]*)>", dom)
    assert body, dom[:500]
    return dict(re.findall(r'data-([a-z-]+)="([^"]*)"', body.group(1))) | {"dom": dom}


class _Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.links, self.images = [], 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "a":
            self.links.append(a["href"])
        if tag == "img":
            self.images += 1


def _parse(page: Path) -> _Links:
    p = _Links()
    p.feed(page.read_text())
    return p


@pytest.mark.slow
@needs_browser
def test_a_comparison_report_renders_with_every_figure_and_link(tmp_path):
    out = tmp_path / "cmp"
    assert main(["--quiet", "study", "compare", "--axis", "z", "--controllers", "fuzzy,pid",
                 "--out", str(out)]) == 0
    page = out / "index.html"
    seen = render(page)
    assert seen["broken-images"] == "0" and seen["script-errors"] == "0"
    parsed = _parse(page)
    assert parsed.images == len(list(out.glob("*.png"))) >= 1
    for href in parsed.links:
        assert (out / href).is_file(), href
    assert {"summary.json", "table.md", "runs/fuzzy_z_1_nominal.csv"} <= set(parsed.links)
    # the table, as a table: one row per run
    assert seen["dom"].count("<td>settled</td>") == 2
    assert "fuzzy against PID and LQR" in seen["dom"]


@pytest.mark.slow
@needs_browser
def test_a_requirement_report_says_what_failed(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text("""[[test]]
name = "quick lag"
fmu = "example:lag"
input = "u"
output = "y"
duration = 5.0
step = 0.01
start = { T = 0.5 }
target = 1.0
[test.require]
rise_max_s = 0.5
""")
    assert main(["test", str(spec), "--out", str(tmp_path / "o")]) == 1
    page = tmp_path / "o" / "index.html"
    seen = render(page)
    assert seen["broken-images"] == "0" and seen["script-errors"] == "0"
    assert "0 passed, 1 failed" in seen["dom"] and "class=\"status bad\"" in seen["dom"]
    assert _parse(page).images == 1                          # plots/ of the test, embedded


@pytest.mark.slow
@needs_browser
def test_a_broken_image_is_seen_by_the_check(tmp_path):
    """The page's own check works: an image that cannot load is counted."""
    from toolbox.report_html import _CHECK

    page = tmp_path / "index.html"
    page.write_text(f"<html><head><script>{_CHECK}</script></head><body>"
                    "<img src='missing.png'></body></html>")
    assert render(page)["broken-images"] == "1"


def test_sub_reports_are_linked_not_copied(tmp_path):
    """A folder written inside another output folder keeps its own report;
    the outer one links it and embeds only its own figures."""
    from matplotlib.figure import Figure

    from toolbox.report import output_folder, save, write_json

    def png(path):
        fig = Figure(figsize=(2, 2))
        fig.add_subplot().plot([0, 1], [0, 1])
        save(fig, path)

    with output_folder(tmp_path / "outer") as outer:
        with output_folder(outer / "inner") as inner:
            png(inner / "a.png")
            write_json(inner / "summary.json", {"title": "the inner study", "passed": 1,
                                                "failed": 0})
        png(outer / "b.png")
        write_json(outer / "summary.json", {"title": "outer"})
    parsed = _parse(tmp_path / "outer" / "index.html")
    assert parsed.images == 1 and "inner/index.html" in parsed.links
    assert _parse(tmp_path / "outer" / "inner" / "index.html").images == 1
    assert "the inner study" in (tmp_path / "outer" / "inner" / "index.html").read_text()
    assert "1 passed, 0 failed" in (tmp_path / "outer" / "inner" / "index.html").read_text()


def test_markdown_tables_become_html_tables():
    text = "# Title\n\nsome words\nmore words\n\n| a | b |\n|---|---|\n| 1 | 2 |\n| 3 | 4 |\n"
    out = markdown_to_html(text)
    assert "<h2>Title</h2>" in out and "<p>some words more words</p>" in out
    assert out.count("<tr>") == 3 and "<th>a</th>" in out and "<td>4</td>" in out
    json.dumps(out)      # plain text


@pytest.mark.slow
def test_results_display_themselves_in_a_notebook_without_pyplot():
    """Result and StepResponse give PNGs, a comparison an HTML table (what
    Jupyter shows for the last value of a cell), and none of it loads
    registers a figure with pyplot or switches its backend (python-control
    imports pyplot; a notebook's own figures and backend stay as they are)."""
    import subprocess
    import sys

    code = """
import sys
import matplotlib
backend = matplotlib.get_backend()
from toolbox.testing import step_response
from toolbox.analysis.studies import Case, run_case
r = step_response(fmu="example:lag", input="u", output="y", duration=2.0, step=0.01,
                  start={"T": 0.5}, target=1.0)
png = r._repr_png_()
assert png[:8] == b"\\x89PNG\\r\\n\\x1a\\n", png[:8]
from toolbox.core import Result
res = Result([0.0, 1.0, 2.0], {"y": [0.0, 0.5, 0.7]}, units={"y": "m"})
assert res._repr_png_()[:4] == b"\\x89PNG"
case = run_case(Case("pid", "z", 1.0, stop=3.0))
html = case._repr_html_()
assert "<table>" in html and "<td>pid</td>" in html, html[:300]
import matplotlib.pyplot as plt
assert plt.get_fignums() == [] and matplotlib.get_backend() == backend
print("ok")
"""
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert run.stdout.strip() == "ok", run.stdout + run.stderr


def test_figures_come_in_the_order_of_their_numbers(tmp_path):
    """The demo's figures in the dissertation's order: fig2_2 before
    fig2_10, chapter 2 before chapter 4."""
    from toolbox.report import figure, save
    from toolbox.report_html import write_index

    for name in ("fig4_4_terms", "fig2_10_gap", "fig2_2b_methods", "fig4_11_three_starts",
                 "fig2_1_limit_cycles"):
        fig = figure(figsize=(1, 1))
        fig.add_subplot(1, 1, 1)
        save(fig, tmp_path / f"{name}.png")
    page = write_index(tmp_path, "order").read_text()
    shown = re.findall(r"<figcaption>([^<]+)</figcaption>", page)
    assert shown == ["fig2_1_limit_cycles.png", "fig2_2b_methods.png", "fig2_10_gap.png",
                     "fig4_4_terms.png", "fig4_11_three_starts.png"]
