"""Fuzzy systems out and in: FIS, FCL and FLL round-trip exactly; fuzzylite
(pyfuzzylite) evaluates our FLL export and agrees to its sampling error; a
system fuzzylite writes imports into a module that gives fuzzylite's
outputs; what a module cannot represent is a clear error."""
import numpy as np
import pytest

from toolbox.cli import main
from toolbox.control import fuzzy_io as fio
from toolbox.control.fuzzy import FuzzyError, MamdaniModule, seed_module
from toolbox.control.fuzzy_controller import MODULES, load_gains

fl = pytest.importorskip("fuzzylite")

GRID = np.linspace(-1.3, 1.3, 41)
E, DE = np.meshgrid(GRID, GRID)


@pytest.mark.parametrize("fmt", ["fis", "fcl", "fll"])
@pytest.mark.parametrize("defuzz", ["centroid", "bisector", "mom"])
def test_the_seed_module_round_trips_exactly(tmp_path, fmt, defuzz):
    m = seed_module(defuzz=defuzz)
    path = getattr(m, f"to_{fmt}")(tmp_path / f"seed.{fmt}", "seed")
    back = getattr(MamdaniModule, f"from_{fmt}")(path)
    assert back.defuzz == defuzz and back.rules.as_list() == m.rules.as_list()
    np.testing.assert_allclose(back(E, DE), m(E, DE), rtol=0, atol=1e-12)


def test_the_fis_file_follows_matlabs_format(tmp_path):
    text = seed_module().to_fis(tmp_path / "s.fis", "seed").read_text()
    lines = text.splitlines()
    assert lines[:3] == ["[System]", "Name='seed'", "Type='mamdani'"]
    for key in ("NumInputs=2", "NumOutputs=1", "NumRules=49", "AndMethod='min'",
                "OrMethod='max'", "ImpMethod='min'", "AggMethod='max'",
                "DefuzzMethod='centroid'", "[Input1]", "[Input2]", "[Output1]", "NumMFs=7"):
        assert key in lines, key
    # a shoulder is a trapmf whose flat side reaches a thousand ranges out: MATLAB
    # does not bound its inputs, and beyond the range the module saturates
    assert "MF1='NB':'trapmf',[-2001 -2001 -1 -0.6666666666666666]" in lines
    assert "MF4='ZO':'trimf',[-0.3333333333333333 0 0.3333333333333333]" in lines
    rules = lines[lines.index("[Rules]") + 1:]
    assert len(rules) == 49 and rules[0] == "1 1, 1 (1) : 1" and rules[-1] == "7 7, 7 (1) : 1"
    # read without bounds (MATLAB's semantics), it saturates as the module does
    back = fio.from_fis(tmp_path / "s.fis")
    np.testing.assert_allclose(back(np.array([-3.0, 5.0]), np.array([0.2, -40.0])),
                               seed_module()(np.array([-3.0, 5.0]), np.array([0.2, -40.0])),
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", list(MODULES))
def test_the_nine_modules_in_physical_units(tmp_path, name):
    g, _ = load_gains("seed")
    k = g[name]
    m = fio.controller_modules()[name]
    seed = seed_module()
    e = np.linspace(-3, 3, 31) / max(k["S_e"], 1e-3)
    de = np.linspace(-3, 3, 31) / max(k["S_de"], 1e-3)
    Ee, Dd = np.meshgrid(e, de)
    np.testing.assert_allclose(m(Ee, Dd), k["G"] * seed(k["S_e"] * Ee, k["S_de"] * Dd),
                               rtol=0, atol=1e-12 * k["G"])
    for fmt in ("fis", "fcl", "fll"):
        back = fio.import_module(fio.export_module(m, tmp_path / f"{name}.{fmt}", name))
        np.testing.assert_allclose(back(Ee, Dd), m(Ee, Dd), rtol=0, atol=1e-12 * k["G"])


def _fuzzylite(text):
    eng = fl.FllImporter().from_string(text)
    names = [v.name for v in eng.input_variables]
    out = eng.output_variables[0]

    def f(a, b):
        eng.input_variable(names[0]).value = a
        eng.input_variable(names[1]).value = b
        eng.process()
        return out.value
    return f


@pytest.mark.slow
def test_fuzzylite_agrees_with_our_fll_export_to_its_resolution(tmp_path):
    m = seed_module()
    g = np.linspace(-1, 1, 41)
    f = _fuzzylite(m.to_fll(tmp_path / "s.fll", "seed", resolution=200).read_text())
    err = max(abs(f(a, b) - m(a, b)) for a in g for b in g)
    h = 2.0 / 200                            # fuzzylite's sample spacing on [-1, 1]
    assert err < 2 * h ** 2                  # 41 x 41: midpoint-rule error, O(h^2)
    # its error is sampling error: a quarter per doubling of the resolution
    pts = [(0.3, -0.2), (-0.55, 0.8), (0.9, 0.05)]
    errs = []
    for res in (100, 400):
        f = _fuzzylite(m.to_fll(tmp_path / "r.fll", "seed", resolution=res).read_text())
        errs.append(max(abs(f(a, b) - m(a, b)) for a, b in pts))
    assert 8 < errs[0] / errs[1] < 32


@pytest.mark.slow
def test_a_system_fuzzylite_writes_imports_into_the_same_module(tmp_path):
    eng = fl.Engine(name="wash")
    dirt = fl.InputVariable("dirt", minimum=0.0, maximum=10.0, terms=[
        fl.Ramp("low", 5.0, 0.0), fl.Triangle("mid", 2.0, 5.0, 8.0), fl.Ramp("high", 5.0, 10.0)])
    grease = fl.InputVariable("grease", minimum=0.0, maximum=10.0, terms=[
        fl.Trapezoid("none", 0.0, 0.0, 2.0, 6.0), fl.Trapezoid("lots", 3.0, 7.0, 10.0, 10.0)])
    time_ = fl.OutputVariable("time", minimum=0.0, maximum=60.0, default_value=30.0,
                              aggregation=fl.Maximum(), defuzzifier=fl.Centroid(500), terms=[
        fl.Triangle("short", 0.0, 10.0, 25.0), fl.Triangle("medium", 15.0, 30.0, 45.0),
        fl.Trapezoid("long", 35.0, 50.0, 60.0, 60.0)])
    eng.input_variables = [dirt, grease]
    eng.output_variables = [time_]
    rules = [("low", "none", "short"), ("low", "lots", "medium"), ("mid", "none", "medium"),
             ("mid", "lots", "long"), ("high", "none", "medium"), ("high", "lots", "long")]
    eng.rule_blocks = [fl.RuleBlock("r", conjunction=fl.Minimum(), disjunction=fl.Maximum(),
                                    implication=fl.Minimum(), activation=fl.General(), rules=[
        fl.Rule.create(f"if dirt is {a} and grease is {b} then time is {c}", eng)
        for a, b, c in rules])]
    text = fl.FllExporter().to_string(eng)
    path = tmp_path / "wash.fll"
    path.write_text(text)
    m = MamdaniModule.from_fll(path)
    assert m.rules.as_list() == rules and m.default == 30.0
    f = _fuzzylite(text)
    g = np.linspace(0, 10, 21)
    err = max(abs(f(a, b) - m(a, b)) for a in g for b in g)
    assert err < 2e-3          # fuzzylite's centroid on 500 samples of [0, 60]


_SUGENO = """[System]
Name='s'
Type='sugeno'
NumInputs=1
NumOutputs=1
NumRules=2
AndMethod='prod'
OrMethod='probor'
ImpMethod='prod'
AggMethod='sum'
DefuzzMethod='wtaver'

[Input1]
Name='x'
Range=[0 1]
NumMFs=2
MF1='lo':'trimf',[-1 0 1]
MF2='hi':'trimf',[0 1 2]

[Output1]
Name='y'
Range=[0 10]
NumMFs=2
MF1='a':'constant',[2]
MF2='b':'linear',[8 1]

[Rules]
1, 1 (1) : 1
2, 2 (1) : 1
"""


@pytest.mark.parametrize("fmt,text,match", [
    ("fis", _SUGENO, r"1 inputs, 1 outputs"),
    ("fis", None, "term 'ZO' of 'e' is not piecewise linear"),
    ("fis", "OR", "is not 'if e is A and de is B then u is C'"),
    ("fcl", "nothing here", "line 1: 'nothing here' is outside every block"),
])
def test_what_a_module_cannot_represent_is_a_clear_error(tmp_path, fmt, text, match):
    """The files read as fuzzy systems; only a module of them is refused."""
    from toolbox.control.fuzzy import FuzzySystem

    path = tmp_path / f"bad.{fmt}"
    if text is None or text == "OR":
        good = seed_module().to_fis(tmp_path / "good.fis").read_text()
        text = good.replace("MF4='ZO':'trimf',[-0.3333333333333333 0 0.3333333333333333]",
                            "MF4='ZO':'gaussmf',[0.1 0]", 1) if text is None else \
            good.replace("1 1, 1 (1) : 1", "1 1, 1 (1) : 2")
    path.write_text(text)
    with pytest.raises(FuzzyError, match=match) as info:
        fio.import_module(path)
    assert str(path) in str(info.value)
    if fmt == "fis":
        system = FuzzySystem.from_file(path)          # the system itself reads
        assert len(system.rules()) in (2, 49)


def test_the_command_line_exports_and_imports(tmp_path, capsys):
    assert main(["fuzzy", "export", "--module", "all", "--format", "fcl",
                 "--out", str(tmp_path / "nine")]) == 0
    assert len(list((tmp_path / "nine").glob("*.fcl"))) == 9
    assert main(["fuzzy", "export", "--out", str(tmp_path / "seed.fis")]) == 0
    assert main(["fuzzy", "import", str(tmp_path / "seed.fis"), "--at", "0.3", "-0.2"]) == 0
    out = capsys.readouterr().out
    assert "49 rules" in out
    value = float(out.split("u(0.3, -0.2) = ")[1].split()[0])
    assert value == pytest.approx(float(seed_module()(0.3, -0.2)), rel=0, abs=1e-14)
    assert main(["fuzzy", "import", str(tmp_path / "nope.fis")]) == 2
