"""``toolbox fuzzy import | convert | eval | plot`` on systems the toolbox
did not write: fuzzylite's examples (shipped with pyfuzzylite) and a file
of MATLAB's tipper.

Expectations from outside the code under test: pyfuzzylite 7.1.1 evaluating
the original FLL file; MATLAB's documented evalfis values for the tipper;
the dissertation's Table 4.1 (transcribed below) and the centroid of its
triangles worked by hand.
"""
import csv
import os

import fuzzylite as fl
import numpy as np
import pytest

from toolbox.cli import main
from toolbox.control.fuzzy import FuzzySystem, seed_system
from toolbox.control.fuzzy.figures import rule_grid, surface

EXAMPLES = os.path.join(fl.__path__[0], "examples")
TIPPER = os.path.join(EXAMPLES, "mamdani", "matlab", "tipper.fll")

# Table 4.1 of the dissertation: rows e = NB..PB, columns de = NB..PB
TABLE_4_1 = """
NB NB NB NB NM NS ZO
NB NB NB NM NS ZO PS
NB NB NM NS ZO PS PM
NB NM NS ZO PS PM PB
NM NS ZO PS PM PB PB
NS ZO PS PM PB PB PB
ZO PS PM PB PB PB PB
"""


def _pyfuzzylite(path, rows, resolution=None):
    eng = fl.FllImporter().from_file(path)
    for o in eng.output_variables:
        if resolution and hasattr(o.defuzzifier, "resolution"):
            o.defuzzifier.resolution = resolution
    out = []
    for row in rows:
        eng.restart()
        for v, x in zip(eng.input_variables, row):
            v.value = float(x)
        eng.process()
        out.append([o.value for o in eng.output_variables])
    return np.array(out)


def _read_csv(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], float)


@pytest.mark.parametrize("example", ["mamdani/matlab/mam22.fll", "takagi_sugeno/matlab/fpeaks.fll",
                                     "tsukamoto/tsukamoto.fll", "hybrid/tipper.fll"])
@pytest.mark.parametrize("via", ["fll", "fis", "fcl"])
def test_eval_of_a_converted_file_gives_pyfuzzylites_outputs(tmp_path, capsys, example, via):
    src = os.path.join(EXAMPLES, example)
    system = FuzzySystem.from_file(src)
    path = tmp_path / f"system.{via}"
    code = main(["fuzzy", "convert", src, str(path)])
    if code != 0:                # a format that cannot hold the system says so, in one line
        err = capsys.readouterr().err
        assert via == "fis" and "hybrid" in example and len(err.strip().splitlines()) == 1
        assert not path.exists()
        return
    out = capsys.readouterr().out
    resolution = None                  # FIS and FCL hold none: they read back with 100
    if via != "fll" and any(o.defuzzifier.integral and o.defuzzifier.resolution != 100
                            for o in system.outputs):
        assert "holds no defuzzifier resolution" in out
        resolution = 100
    rng = np.random.default_rng(3)
    X = np.array([[rng.uniform(v.lo, v.hi) for v in system.inputs] for _ in range(25)])
    with open(tmp_path / "in.csv", "w") as f:            # columns in another order
        names = system.input_names[::-1]
        f.write(",".join(names) + "\n")
        for row in X[:, ::-1]:
            f.write(",".join(repr(float(v)) for v in row) + "\n")
    assert main(["fuzzy", "eval", str(path), "--inputs", str(tmp_path / "in.csv"),
                 "--mode", "fuzzylite", "--out", str(tmp_path / "out.csv")]) == 0
    head, got = _read_csv(tmp_path / "out.csv")
    assert head == system.input_names + system.output_names
    np.testing.assert_array_equal(got[:, :len(system.inputs)], X)
    expected = _pyfuzzylite(src, X, resolution)
    span = np.array([o.hi - o.lo for o in system.outputs])
    np.testing.assert_allclose(got[:, len(system.inputs):], expected, rtol=0,
                               atol=1e-12 * max(span.max(), 1.0))


def test_eval_in_matlab_mode_gives_the_documented_evalfis_values(tmp_path, capsys):
    # evalfis page (R2024b): [2 1] -> 7.0169, [4 5] -> 14.4585, [7 8] -> 20.3414
    assert main(["fuzzy", "convert", TIPPER, str(tmp_path / "tipper.fis")]) == 0
    capsys.readouterr()
    assert main(["fuzzy", "eval", str(tmp_path / "tipper.fis"), "--mode", "matlab",
                 "--at", "2", "1", "--at", "4", "5", "--at", "7", "8"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0] == "service,food,tip"
    tips = [float(line.split(",")[2]) for line in lines[1:]]
    np.testing.assert_allclose(tips, [7.0169, 14.4585, 20.3414], atol=5e-5)


def test_import_describes_any_system_and_evaluates_it(capsys):
    path = os.path.join(EXAMPLES, "mamdani", "SimpleDimmer.fll")
    assert main(["fuzzy", "import", path, "--at", "0.3", "--mode", "fuzzylite"]) == 0
    out = capsys.readouterr().out
    expected = _pyfuzzylite(path, [[0.3]])[0, 0]
    assert "mamdani, 1 input(s), 1 output(s), 3 rules" in out
    assert "input  Ambient" in out and "DARK MEDIUM BRIGHT" in out
    value = float(out.split("Power(0.3) = ")[1].split()[0])
    assert value == pytest.approx(expected, rel=0, abs=1e-14)   # pyfuzzylite's sums differ in order


@pytest.mark.slow
def test_plot_draws_the_seed_and_prints_table_4_1(tmp_path):
    seed = tmp_path / "seed.fis"
    assert main(["fuzzy", "export", "--out", str(seed)]) == 0
    assert main(["fuzzy", "plot", str(seed), "--out", str(tmp_path / "p"), "--points", "7"]) == 0
    files = sorted(p.name for p in (tmp_path / "p").iterdir())
    assert {"terms.png", "surface_u.png", "rules.md", "summary.json"} <= set(files)
    for png in ("terms.png", "surface_u.png"):
        assert (tmp_path / "p" / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = (tmp_path / "p" / "rules.md").read_text()
    table = [line.strip("| ").split(" | ") for line in text.splitlines()
             if line.startswith("| N") or line.startswith("| Z") or line.startswith("| P")]
    assert [row[1:] for row in table] == [r.split() for r in TABLE_4_1.strip().splitlines()]
    assert [row[0] for row in table] == "NB NM NS ZO PS PM PB".split()
    assert text.count("\n1. if e is NB and de is NB then u is NB\n") == 1


def test_the_surface_at_the_sets_peaks_is_the_centroid_of_table_4_1s_set():
    # at (e, de) on the peaks k/3 one rule fires with degree 1: the output is
    # the centroid of the concluded triangle, its peak inside the range and
    # -1 + 1/9 for NB (the half triangle from -1 to -2/3), 1 - 1/9 for PB
    system = seed_system()
    X, Y, Z = surface(system, "u", points=7)
    centroid = {"NB": -8 / 9, "NM": -2 / 3, "NS": -1 / 3, "ZO": 0.0, "PS": 1 / 3,
                "PM": 2 / 3, "PB": 8 / 9}
    table = [r.split() for r in TABLE_4_1.strip().splitlines()]
    expected = np.array([[centroid[table[i][j]] for i in range(7)] for j in range(7)])
    np.testing.assert_allclose(X[0], np.linspace(-1, 1, 7))
    np.testing.assert_allclose(Z, expected, atol=1e-12)     # rows: de, columns: e
    a, b, out, rows = rule_grid(system)
    assert (a, b, out) == ("e", "de", "u") and rows == table


@pytest.mark.slow
def test_a_system_whose_rules_are_not_a_table_is_listed_rule_by_rule(tmp_path):
    assert main(["fuzzy", "plot", TIPPER, "--out", str(tmp_path / "p")]) == 0
    text = (tmp_path / "p" / "rules.md").read_text()
    assert "|" not in text            # tipper's rules use "or": no table
    eng = fl.FllImporter().from_file(TIPPER)
    assert text.count("\n") >= len(eng.rule_blocks[0].rules) + 3
    assert "if service is poor or food is rancid then tip is cheap" in text


@pytest.mark.parametrize("args,says", [
    (["eval", "{tipper}", "--at", "1"], "takes 2 inputs (service, food)"),
    (["eval", "{tipper}", "--at", "1", "nan"], "food = nan; give a finite number"),
    (["eval", "{tipper}", "--inputs", "{csv_missing}"], "no column for input(s) food"),
    (["eval", "{tipper}", "--inputs", "{csv_bad}"], "row 3, column 'food': 'x' is not a finite"),
    (["eval", "{tipper}", "--inputs", "{csv_short}"], "row 2: 1 values for 2 columns"),
    (["eval", "{tipper}", "--inputs", "{nothing}"], "no fuzzy system file"),
    (["eval", "{tipper}", "--at", "1", "2", "--mode", "matlab", "--samples", "1"],
     "at least 2 sample points"),
    (["plot", "{tipper}", "--out", "{out}", "--hold", "service=3"], "it is an axis"),
    (["plot", "{tipper}", "--out", "{out}", "--hold", "speed=3"], "has no such input"),
    (["plot", "{tipper}", "--out", "{out}", "--surface", "service", "speed"], "no input 'speed'"),
    (["convert", "{tipper}", "{out}.xml"], "ends in .fis"),
    (["import", "{csv_bad}"], "ends in .fis"),
])
def test_a_mistake_is_one_line_and_writes_nothing(tmp_path, capsys, args, says):
    (tmp_path / "missing.csv").write_text("service\n1\n")
    (tmp_path / "bad.csv").write_text("service,food\n1,2\n3,x\n")
    (tmp_path / "short.csv").write_text("service,food\n1\n")
    names = {"tipper": TIPPER, "csv_missing": tmp_path / "missing.csv",
             "csv_bad": tmp_path / "bad.csv", "csv_short": tmp_path / "short.csv",
             "nothing": tmp_path / "nothing.csv", "out": tmp_path / "out"}
    args = [a.format(**names) for a in args]
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["fuzzy", *args, *(["--out", str(tmp_path / "o.csv")] if args[0] == "eval"
                                   else [])]) == 2
    err = capsys.readouterr().err
    assert says in err and len(err.strip().splitlines()) == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.mark.slow
def test_the_demo_writes_fig_4_4_and_table_4_1(tmp_path):
    """Fig. 4.4: three panels (e, de, u), seven sets each, named NB..PB at
    the peaks -1, -2/3, ..., 1 of the normalised universes; Table 4.1 as
    Markdown: the published table, cell for cell."""
    from toolbox.demo import fig4_4_part
    from toolbox.report import save

    figs = []
    part = fig4_4_part(tmp_path, figs)
    (fig, path), = figs
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title().split()[1] for ax in panels] == ["e", "de", "u"]
    for ax in panels:
        names = [t.get_text() for t in ax.texts]
        assert names == ["NB", "NM", "NS", "ZO", "PS", "PM", "PB"]
        np.testing.assert_allclose([t.xy[0] for t in ax.texts], np.arange(-3, 4) / 3,
                                   atol=1e-12)
        assert len(ax.lines) == 7
    save(fig, path)
    assert path.stat().st_size > 10_000
    text = (tmp_path / "table4_1.md").read_text()
    rows = [line.strip("|").split("|") for line in text.splitlines()
            if line.startswith("| N") or line.startswith("| Z") or line.startswith("| P")]
    assert [[c.strip() for c in r[1:]] for r in rows] == \
        [r.split() for r in TABLE_4_1.strip().splitlines()]
    assert part["rules"] == 49
