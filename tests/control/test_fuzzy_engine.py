"""The general fuzzy engine against its peers.

- every FLL example pyfuzzylite 7.1.1 ships imports, and ``mode="fuzzylite"``
  equals pyfuzzylite's own evaluation on a grid and random points to 1e-9 of
  each output's range (pyfuzzylite itself divides by zero at one point of
  ``approximation.fll``: sin(x)/x at 0);
- written back as FLL, FIS and FCL and read again, every system gives the same
  values in the three modes (FIS refuses the five it cannot hold, naming why);
- ``mode="exact"`` equals an independent integral: pyfuzzylite's aggregated
  set (with its tolerance set to 0) integrated by SciPy's adaptive ``quad``,
  told every vertex and every point where a set meets a level;
- the CasADi form equals numpy in every mode;
- ``mode="matlab"`` gives the ``evalfis`` and ``defuzz`` outputs MATLAB's
  documentation prints.
"""
import glob
import itertools
import math
import os

import numpy as np
import pytest

from toolbox.control.fuzzy import (
    FuzzyError,
    FuzzySystem,
    InputVariable,
    OutputVariable,
    RuleBlock,
    seed_module,
    seed_system,
)
from toolbox.control.fuzzy.fcl import fcl_text, parse_fcl
from toolbox.control.fuzzy.fis import fis_text, parse_fis
from toolbox.control.fuzzy.fll import fll_text, parse_fll, read_fll
from toolbox.control.fuzzy.rules import parse_rule
from toolbox.control.fuzzy.system import Defuzzifier
from toolbox.control.fuzzy.terms import Trapezoid

fl = pytest.importorskip("fuzzylite")

ROOT = os.path.join(fl.__path__[0], "examples")
EXAMPLES = sorted(os.path.relpath(p, ROOT) for p in glob.glob(ROOT + "/**/*.fll", recursive=True))
#: the systems FIS cannot hold, and why
FIS_REFUSES = {"hybrid/ObstacleAvoidance.fll": "rule blocks use different operators",
               "hybrid/tipper.fll": "rule blocks use different operators",
               "mamdani/Laundry.fll": "reads the output 'Detergent'",
               "mamdani/SimpleDimmerChained.fll": "reads the output 'Power'",
               "mamdani/SimpleDimmerInverse.fll": "reads the output 'Power'"}
#: 20 overlapping sets of every kind: exact integration takes seconds per point
SLOW_EXACT = {"mamdani/AllTerms.fll"}


def _centroid_examples():
    out = []
    for n in EXAMPLES:
        s = read_fll(os.path.join(ROOT, n))
        if n not in SLOW_EXACT and any(o.defuzzifier.kind == "Centroid" and
                                       not any(t.dynamic for t in o.terms.values())
                                       for o in s.outputs):
            out.append(n)
    return out


def _points(system, n_grid=80, n_random=30, seed=0):
    n = len(system.inputs)
    per = max(2, int(round(n_grid ** (1 / n))))
    grids = [np.linspace(v.lo, v.hi, per) for v in system.inputs]
    pts = list(itertools.product(*grids))
    rng = np.random.default_rng(seed)
    pts += [tuple(rng.uniform(v.lo, v.hi) for v in system.inputs) for _ in range(n_random)]
    return np.array(pts)


def _pyfuzzylite(path, X):
    """pyfuzzylite's outputs at the rows of X (NaN where it raises)."""
    eng = fl.FllImporter().from_file(path)
    out = {o.name: np.full(len(X), np.nan) for o in eng.output_variables}
    ok = np.ones(len(X), bool)
    for k, row in enumerate(X):
        eng.restart()
        for v, x in zip(eng.input_variables, row):
            v.value = float(x)
        try:
            eng.process()
        except ZeroDivisionError:
            ok[k] = False
            continue
        for o in eng.output_variables:
            out[o.name][k] = o.value
    return out, ok


def _same(a, b, span, tol):
    both = (np.isnan(a) & np.isnan(b)) | (a == b)
    with np.errstate(invalid="ignore"):
        d = np.where(both, 0.0, np.abs(a - b))
    return np.all(d <= tol * max(span, 1.0)), float(np.nanmax(d, initial=0.0))


@pytest.mark.slow
@pytest.mark.parametrize("name", EXAMPLES)
def test_every_fuzzylite_example_equals_pyfuzzylite(name):
    path = os.path.join(ROOT, name)
    system = read_fll(path)
    X = _points(system)
    ref, ok = _pyfuzzylite(path, X)
    ours = system.evaluate(X, mode="fuzzylite")
    for o in system.outputs:
        good, worst = _same(ours[o.name][ok], ref[o.name][ok], o.hi - o.lo, 1e-9)
        assert good, (o.name, worst)
    if name == "takagi_sugeno/approximation.fll":      # sin(x)/x at x = 0
        assert (~ok).sum() == 1 and X[~ok][0, 0] == 0.0
    else:
        assert ok.all()


@pytest.mark.slow
@pytest.mark.parametrize("name", EXAMPLES)
def test_every_example_round_trips_through_fll_fis_and_fcl(name):
    system = read_fll(os.path.join(ROOT, name))
    X = _points(system, 30, 10, seed=1)
    modes = ("matlab", "fuzzylite") if name in SLOW_EXACT else ("exact", "matlab", "fuzzylite")
    refs = {}
    for mode in modes:
        try:
            refs[mode] = system.evaluate(X, mode=mode)
        except FuzzyError as exc:             # a Function set: exact needs fixed sets
            assert "depends on the inputs" in str(exc) and mode == "exact"
    for fmt, write, read in (("fll", fll_text, parse_fll), ("fis", fis_text, parse_fis),
                             ("fcl", fcl_text, parse_fcl)):
        if fmt == "fis" and name in FIS_REFUSES:
            with pytest.raises(FuzzyError, match=FIS_REFUSES[name]):
                write(system)
            continue
        back = read(write(system), fmt)
        # the resolution of fuzzylite's sampling is a setting, not in FIS or FCL
        for o, b in zip(system.outputs, back.outputs):
            if o.defuzzifier.integral:
                b.defuzzifier = Defuzzifier(b.defuzzifier.kind, o.defuzzifier.resolution)
        assert back.input_names == system.input_names
        assert len(back.rules()) == len(system.rules())
        for mode, ref in refs.items():
            got = back.evaluate(X, mode=mode)
            for o in system.outputs:
                assert _same(got[o.name], ref[o.name], 1.0, 0.0)[0], (fmt, mode, o.name)


def _quad_reference(path, system, x):
    """The centroids of pyfuzzylite's aggregated sets at input x, with its
    tolerance 0 (every rule above 0 fires), integrated by scipy's quad."""
    from scipy.integrate import quad
    from scipy.optimize import brentq

    eng = fl.FllImporter().from_file(path)
    for v, xv in zip(eng.input_variables, x):
        v.value = float(xv)
    eng.process()
    out = {}
    for o in system.outputs:
        if not (o.defuzzifier.integral and o.defuzzifier.kind == "Centroid"):
            continue
        fo = eng.output_variable(o.name).fuzzy
        if not fo.terms:
            continue
        pts = set()
        for t in o.terms.values():
            for seg in (t.segments() or []):
                pts.update(seg[:2])
            pts.update(t.breaks())
        grid = np.linspace(o.lo, o.hi, 4001)
        for a in fo.terms:
            mu = np.array([a.term.membership(u) for u in grid])
            for other in fo.terms:
                d = mu - np.array([other.term.membership(u) for u in grid])
                for k in np.flatnonzero(d[:-1] * d[1:] < 0):
                    pts.add(brentq(lambda u: a.term.membership(u) - other.term.membership(u),
                                   grid[k], grid[k + 1], xtol=1e-15))
            for level in {b.degree for b in fo.terms}:
                d = mu - level
                for k in np.flatnonzero(d[:-1] * d[1:] < 0):
                    pts.add(brentq(lambda u: a.term.membership(u) - level, grid[k],
                                   grid[k + 1], xtol=1e-15))
        edges = sorted({o.lo, o.hi} | {p for p in pts if o.lo < p < o.hi})
        area = moment = 0.0
        for a, b in zip(edges, edges[1:]):
            area += quad(fo.membership, a, b, epsabs=1e-15, epsrel=1e-14, limit=200)[0]
            moment += quad(lambda u: u * fo.membership(u), a, b, epsabs=1e-15, epsrel=1e-14,
                           limit=200)[0]
        out[o.name] = moment / area
    return out


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")
@pytest.mark.parametrize("name", _centroid_examples())
def test_exact_mode_equals_an_independent_integral(name, monkeypatch):
    path = os.path.join(ROOT, name)
    system = read_fll(path)
    monkeypatch.setattr(fl.lib, "abs_tolerance", 0.0)
    rng = np.random.default_rng(5)
    for _ in range(2):
        x = [rng.uniform(v.lo, v.hi) for v in system.inputs]
        ref = _quad_reference(path, system, x)
        got = system.evaluate([np.array(v) for v in x], mode="exact")
        for o, r in ref.items():
            span = system.variable(o).hi - system.variable(o).lo
            assert abs(float(got[o]) - r) <= 1e-12 * span, (o, float(got[o]), r)


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in EXAMPLES if n not in SLOW_EXACT])
def test_the_casadi_form_equals_numpy_in_every_mode(name):
    system = read_fll(os.path.join(ROOT, name))
    X = _points(system, 4, 3, seed=7)
    for mode in ("exact", "matlab", "fuzzylite"):
        try:
            f = system.function(mode)
        except FuzzyError as exc:
            assert "depends on the inputs" in str(exc)
            continue
        ref = system.evaluate(X, mode=mode)
        for k, row in enumerate(X):
            out = f(*row)
            out = out if isinstance(out, (list, tuple)) else [out]
            for o, v in zip(system.outputs, out):
                a, b = ref[o.name][k], float(v)
                assert (math.isnan(a) and math.isnan(b)) or \
                    abs(a - b) <= 1e-13 * max(o.hi - o.lo, 1.0), (mode, o.name, a, b)


# ----------------------------------------------------------- MATLAB's numbers
def _tipper():
    return read_fll(os.path.join(ROOT, "mamdani/matlab/tipper.fll"))


def test_matlab_mode_gives_the_evalfis_outputs_of_matlabs_documentation():
    # evalfis page (R2024b): [2 1] -> 7.0169, [4 5] -> 14.4585, [7 8] -> 20.3414;
    # the older page: [1 2] -> 5.5586; a MATLAB Answers run: [8 4] -> 22.2115
    X = np.array([[2, 1], [4, 5], [7, 8], [1, 2], [8, 4]], float)
    got = _tipper().evaluate(X, mode="matlab")["tip"]
    np.testing.assert_allclose(got, [7.0169, 14.4585, 20.3414, 5.5586, 22.2115], atol=5e-5)
    # and MATLAB is a sampling of the exact system: 101 samples of [0, 30]
    exact = _tipper().evaluate(X)["tip"]
    assert np.max(np.abs(got - exact)) < 0.01 and np.max(np.abs(got - exact)) > 1e-4


def _one_output(terms, degrees, kind, implication="AlgebraicProduct", lo=-10.0, hi=10.0):
    """A system whose aggregated set is max_k degree_k * term_k on [lo, hi]
    (its input x in [0, 1] fires rule k with the constant degree_k)."""
    from toolbox.control.fuzzy.terms import Constant

    x = InputVariable("x", 0.0, 1.0, {f"c{k}": Constant(f"c{k}", d)
                                      for k, d in enumerate(degrees)})
    y = OutputVariable("y", lo, hi, {t.name: t for t in terms}, "Maximum", Defuzzifier(kind))
    rules = [parse_rule(f"if x is c{k} then y is {t.name}", {"x": list(x.terms),
                                                          "y": list(y.terms)}, {"y"})
             for k, t in enumerate(terms)]
    return FuzzySystem("d", [x], [y], [RuleBlock("r", rules, "Minimum", "Maximum", implication)])


def test_matlab_mode_gives_the_defuzz_values_of_matlabs_documentation():
    # defuzz page: x = -10:0.1:10, mf = trapmf(x, [-10 -8 -4 7]): centroid -3.2857
    s = _one_output([Trapezoid("t", -10, -8, -4, 7)], [1.0], "Centroid")
    assert abs(float(s.evaluate([np.array(0.5)], "matlab", samples=201)["y"]) + 3.2857) < 5e-5
    # "Defuzzification Methods": max(0.5 mf2, 0.9 mf1, 0.1 mf3) with mf1 trapmf
    # [-10 -8 -2 2], mf2 [-5 -3 2 4], mf3 [2 3 8 9]: mom -5, som -2, lom -8
    terms = [Trapezoid("a", -10, -8, -2, 2), Trapezoid("b", -5, -3, 2, 4),
             Trapezoid("c", 2, 3, 8, 9)]
    for kind, want in (("MeanOfMaximum", -5.0), ("SmallestOfMaximum", -2.0),
                       ("LargestOfMaximum", -8.0)):
        s = _one_output(terms, [0.9, 0.5, 0.1], kind)
        assert float(s.evaluate([np.array(0.5)], "matlab", samples=201)["y"]) == \
            pytest.approx(want, abs=1e-12), kind


def test_a_sugeno_fis_evaluates_to_its_weighted_average():
    """MATLAB's Sugeno inference by hand: w_i = prod of the input grades,
    z_i = p . x + r, output sum(w z) / sum(w)."""
    path = os.path.join(ROOT, "takagi_sugeno/matlab/tippersg.fll")
    s = read_fll(path)
    fis = parse_fis(fis_text(s))
    assert "Type='sugeno'" in fis_text(s) and fis.kind == "takagi-sugeno"
    x = np.array([3.0, 7.5])

    def g(v, t, xv):
        return float(s.variable(v).terms[t].mu(np.array(xv)))

    out = s.variable("tip")
    num = den = 0.0
    for r in s.rules():
        props = r.propositions()
        w = 1.0
        for p in props:
            w = w * g(p.variable, p.term, x[s.input_names.index(p.variable)]) \
                if s.blocks[0].conjunction == "AlgebraicProduct" else \
                min(w, g(p.variable, p.term, x[s.input_names.index(p.variable)]))
        if len(props) > 1 and type(r.antecedent).__name__ == "Or":
            w = max(g(p.variable, p.term, x[s.input_names.index(p.variable)]) for p in props)
        c = out.terms[r.conclusions[0].term].coefficients
        z = c[0] * x[0] + c[1] * x[1] + c[2] if len(c) == 3 else c[0]
        num, den = num + r.weight * w * z, den + r.weight * w
    for mode in ("matlab", "exact"):
        assert float(fis.evaluate(x, mode)["tip"]) == pytest.approx(num / den, rel=1e-13)


# -------------------------------------------------------------- conventions
def test_mean_of_maximum_with_two_plateaus_names_its_convention():
    """Two plateaus at the maximum: fuzzylite takes the middle of the first,
    MATLAB the mean of every sample at the maximum, exact the mean of the set
    (weighted by the plateaus' lengths)."""
    terms = [Trapezoid("a", 0, 1, 2, 3), Trapezoid("b", 6, 7, 9, 10)]
    s = _one_output(terms, [1.0, 1.0], "MeanOfMaximum", "Minimum", 0.0, 10.0)
    x = [np.array(0.5)]
    assert float(s.evaluate(x, "fuzzylite")["y"]) == pytest.approx(1.5, abs=0.05)
    assert float(s.evaluate(x, "exact")["y"]) == pytest.approx((1 * 1.5 + 2 * 8) / 3, abs=1e-12)
    xs = np.round(np.linspace(0, 10, 101), 12)          # MATLAB's 101 samples
    top = xs[((xs >= 1) & (xs <= 2)) | ((xs >= 7) & (xs <= 9))]
    assert float(s.evaluate(x, "matlab")["y"]) == pytest.approx(top.mean(), abs=1e-12)


def test_a_nan_default_gives_nan_where_nothing_fires():
    text = """Engine: e
InputVariable: x
  range: 0 10
  term: low Triangle 0 1 2
OutputVariable: y
  range: 0 1
  aggregation: Maximum
  defuzzifier: Centroid 100
  default: nan
  term: t Triangle 0 0.5 1
RuleBlock: r
  conjunction: Minimum
  implication: Minimum
  activation: General
  rule: if x is low then y is t
"""
    s = parse_fll(text)
    for mode in ("exact", "fuzzylite"):
        y = s.evaluate([np.array([1.0, 5.0])], mode)["y"]
        assert y[0] == pytest.approx(0.5, abs=1e-9) and math.isnan(y[1])
    assert float(s.evaluate([np.array(5.0)], "matlab")["y"]) == 0.5     # MATLAB: mid-range


_OPS = """Engine: ops
InputVariable: a
  range: 0 1
  lock-range: true
  term: lo Ramp 1 0
  term: hi Ramp 0 1
  term: mid Triangle 0.2 0.5 0.8
InputVariable: b
  range: 0 1
  term: lo Gaussian 0 0.3
  term: hi Bell 1 0.4 2
OutputVariable: y
  range: -1 2
  lock-range: true
  aggregation: {agg}
  defuzzifier: {dz}
  default: 0.25
  lock-previous: {lock}
  term: n Triangle -1 0 1
  term: z Trapezoid -0.5 0 0.5 1.5
  term: p SigmoidDifference 0.5 10 10 1.8
RuleBlock: r
  conjunction: {conj}
  disjunction: {disj}
  implication: {imp}
  activation: {act}
  rule: if a is lo and b is very lo then y is n
  rule: if (a is hi or b is somewhat hi) and a is not extremely mid then y is p with 0.7
  rule: if a is seldom mid or b is not lo then y is z and y is very p
  rule: if a is any and b is hi then y is somewhat z with 0.4
"""


@pytest.mark.slow
@pytest.mark.parametrize("agg,imp,conj,disj", [
    ("Maximum", "Minimum", "Minimum", "Maximum"),
    ("AlgebraicSum", "AlgebraicProduct", "AlgebraicProduct", "AlgebraicSum"),
    ("BoundedSum", "BoundedDifference", "BoundedDifference", "BoundedSum"),
    ("EinsteinSum", "EinsteinProduct", "EinsteinProduct", "EinsteinSum"),
    ("HamacherSum", "HamacherProduct", "HamacherProduct", "HamacherSum"),
    ("NormalizedSum", "NilpotentMinimum", "NilpotentMinimum", "NilpotentMaximum"),
    ("DrasticSum", "DrasticProduct", "DrasticProduct", "DrasticSum"),
    ("UnboundedSum", "Minimum", "Minimum", "Maximum"),
])
@pytest.mark.parametrize("act", ["General", "First 2 0.1", "Last 1 0.0", "Highest 2",
                                 "Lowest 2", "Proportional", "Threshold >= 0.3"])
@pytest.mark.parametrize("dz", ["Centroid 150", "Bisector 120", "SmallestOfMaximum 90",
                                "MeanOfMaximum 110", "LargestOfMaximum 100"])
def test_every_norm_activation_hedge_and_defuzzifier_equals_pyfuzzylite(agg, imp, conj, disj,
                                                                        act, dz):
    text = _OPS.format(agg=agg, imp=imp, conj=conj, disj=disj, act=act, dz=dz, lock="false")
    s = parse_fll(text)
    eng = fl.FllImporter().from_string(text)
    rng = np.random.default_rng(hash((agg, act, dz)) % 2 ** 32)
    X = rng.uniform(-0.2, 1.2, (12, 2))
    ours = s.evaluate(X, "fuzzylite")["y"]
    for k, (a, b) in enumerate(X):
        eng.restart()
        eng.input_variable("a").value, eng.input_variable("b").value = a, b
        try:
            eng.process()
        except ZeroDivisionError:
            continue
        ref = eng.output_variable("y").value
        assert (math.isnan(ref) and math.isnan(ours[k])) or abs(ref - ours[k]) <= 3e-9, \
            (a, b, ref, ours[k])


def test_lock_previous_holds_the_last_value_as_fuzzylite_does():
    text = _OPS.format(agg="Maximum", imp="Minimum", conj="Minimum", disj="Maximum",
                       act="Threshold >= 0.9", dz="Centroid 100", lock="true")
    s = parse_fll(text)
    eng = fl.FllImporter().from_string(text)
    prev = math.nan
    for a, b in [(0.0, 0.0), (0.5, 0.5), (0.45, 0.4), (1.0, 1.0), (0.5, 0.6)]:
        eng.input_variable("a").value, eng.input_variable("b").value = a, b
        eng.process()
        ours = float(s.evaluate([np.array(a), np.array(b)], "fuzzylite", previous={"y": prev})["y"])
        assert ours == pytest.approx(eng.output_variable("y").value, abs=1e-12)
        if math.isfinite(ours):
            prev = ours


def test_tsukamoto_exact_inverts_each_term():
    s = read_fll(os.path.join(ROOT, "tsukamoto/tsukamoto.fll"))
    for o in s.outputs:
        for t in o.terms.values():
            for w in (0.1, 0.37, 0.8):
                z = float(t.tsukamoto(np.array(w)))
                assert float(t.mu(np.array(z))) == pytest.approx(w, abs=1e-12), (o.name, t)


# ------------------------------------------------------------------ formats
def test_an_fcl_file_in_fuzzylites_dialect_equals_fuzzylite(tmp_path):
    """Lower-case rules without ';' (it wrote them so), terms as 'Trapezoid a b c d'."""
    text = """//Code automatically generated with fuzzylite 6.0.
FUNCTION_BLOCK tipper
VAR_INPUT
  service: REAL;
  food: REAL;
END_VAR
VAR_OUTPUT
  tip: REAL;
END_VAR
FUZZIFY service
  RANGE := (0.000 .. 10.000);
  TERM poor := Gaussian 0.000 1.500;
  TERM good := Gaussian 5.000 1.500;
  TERM excellent := Gaussian 10.000 1.500;
END_FUZZIFY
FUZZIFY food
  RANGE := (0.000 .. 10.000);
  TERM rancid := Trapezoid 0.000 0.000 1.000 3.000;
  TERM delicious := Trapezoid 7.000 9.000 10.000 10.000;
END_FUZZIFY
DEFUZZIFY tip
  RANGE := (0.000 .. 30.000);
  TERM cheap := Triangle 0.000 5.000 10.000;
  TERM average := Triangle 10.000 15.000 20.000;
  TERM generous := Triangle 20.000 25.000 30.000;
  METHOD : COG;
  ACCU : MAX;
  DEFAULT := nan;
END_DEFUZZIFY
RULEBLOCK
  AND : MIN;
  OR : MAX;
  ACT : MIN;
  RULE 1 : if service is poor or food is rancid then tip is cheap
  RULE 2 : if service is good then tip is average
  RULE 3 : if service is excellent or food is delicious then tip is generous
END_RULEBLOCK
END_FUNCTION_BLOCK
"""
    path = tmp_path / "tipper.fcl"
    path.write_text(text)
    s = FuzzySystem.from_file(path)
    assert len(s.rules()) == 3
    # FCL holds no resolution (fuzzylite reads it as 100); the FLL of the example says 200
    s.outputs[0].defuzzifier = Defuzzifier("Centroid", 200)
    X = _points(s, 40, 10)
    ref, ok = _pyfuzzylite(os.path.join(ROOT, "mamdani/matlab/tipper.fll"), X)
    assert ok.all()
    assert _same(s.evaluate(X, "fuzzylite")["tip"], ref["tip"], 30.0, 1e-9)[0]


def test_a_fis_file_as_fuzzylite_writes_it_reads(tmp_path):
    """fuzzylite's FIS: a '#' comment, three decimals, decimal rule indices and
    hedge codes (-2.2: not very, 1.05: somewhat)."""
    text = """#Code automatically generated with fuzzylite 6.0.

[System]
Name='wash'
Type='mamdani'
Version=6.0
NumInputs=2
NumOutputs=1
NumRules=3
AndMethod='min'
OrMethod='max'
ImpMethod='min'
AggMethod='max'
DefuzzMethod='centroid'

[Input1]
Name='load'
Range=[0.000 6.000]
NumMFs=2
MF1='small':'trimf',[0.000 1.000 4.000]
MF2='big':'gbellmf',[2.000 3.000 6.000]

[Input2]
Name='dirt'
Range=[0.000 6.000]
NumMFs=2
MF1='low':'gaussmf',[1.500 0.000]
MF2='high':'sigmf',[2.000 3.000]

[Output1]
Name='time'
Range=[0.000 60.000]
NumMFs=2
MF1='short':'trimf',[0.000 10.000 30.000]
MF2='long':'trapmf',[20.000 40.000 60.000 60.000]

[Rules]
1.000 -2.200 , 1.000 (1.000) : 1
2.000 1.050 , 2.000 (0.500) : 2
0.000 2.000 , 2.000 (1.000) : 1
"""
    path = tmp_path / "wash.fis"
    path.write_text(text)
    s = FuzzySystem.from_file(path)
    texts = [r.text() for r in s.rules()]
    assert texts == ["if load is small and dirt is not very high then time is short",
                     "if load is big or dirt is somewhat low then time is long with 0.5",
                     "if dirt is high then time is long"]
    # the same system in FLL, evaluated by pyfuzzylite (gbellmf [a b c] is Bell c a b)
    fll = fll_text(s)
    assert "term: big Bell 6.0 2.0 3.0" in fll and "term: high Sigmoid 3.0 2.0" in fll
    eng = fl.FllImporter().from_string(fll)
    X = _points(s, 30, 10)
    ours = s.evaluate(X, "fuzzylite")["time"]
    for k, (a, b) in enumerate(X):
        eng.restart()
        eng.input_variable("load").value, eng.input_variable("dirt").value = a, b
        eng.process()
        assert ours[k] == pytest.approx(eng.output_variable("time").value, abs=1e-9)


@pytest.mark.parametrize("fmt,text,line,match", [
    ("fis", "[System]\nName='a'\nNumInputs=1\nNumOutputs=1\nNumRules=2\n[Input1]\nName='x'\n"
            "Range=[0 1]\nNumMFs=1\nMF1='a':'trimf',[0 0.5 1]\n[Output1]\nName='y'\n"
            "Range=[0 1]\nNumMFs=1\nMF1='b':'trimf',[0 0.5 1]\n[Rules]\n1, 1 (1) : 1\n",
     5, "NumRules=2 but \\[Rules\\] has 1"),
    ("fis", "[System]\nName='a'\nNumInputs=1\nNumOutputs=1\n[Input1]\nName='x'\n"
            "Range=[0 1]\nNumMFs=1\nMF1='a':'mymf',[0 0.5 1]\n", 9, "'mymf', which is no"),
    ("fis", "[System]\nName='a'\nNumInputs=1\nNumOutputs=1\nColour=blue\n", 5,
     "'Colour' is not a key of \\[System\\]"),
    ("fis", "[System]\nName='a'\nNumInputs=1\nNumOutputs=1\n[Input1]\nName='x'\n"
            "Range=[0 1]\nNumMFs=1\nMF1='a':'trimf',[0 0.5 1]\n[Output1]\nName='y'\n"
            "Range=[0 1]\nNumMFs=1\nMF1='b':'trimf',[0 0.5 1]\n[Rules]\n1 1, 1 (1) : 1\n",
     16, "2 input and 1 output codes"),
    ("fll", "Engine: e\nInputVariable: x\n  range: 0 1\n  term: a Triangle 0 0.5 1\n"
            "  colour: blue\n", 5, "'colour' is not a key of InputVariable"),
    ("fll", "Engine: e\nInputVariable: x\n  range: 0 1\n  term: a Function __import__('os')\n",
     4, "cannot read"),
    ("fll", "Engine: e\nInputVariable: x\n  range: 0 1\n  term: a Triangle 0 0.5 1\n"
            "OutputVariable: y\n  range: 0 1\n  aggregation: Maximum\n  defuzzifier: Centroid\n"
            "  term: b Triangle 0 0.5 1\nRuleBlock: r\n  implication: Minimum\n"
            "  rule: if x is c then y is b\n", 12, "'c' is not a term of 'x'"),
    ("fcl", "FUNCTION_BLOCK f\nVAR_INPUT\n x : REAL;\nEND_VAR\nVAR_OUTPUT\n y : REAL;\nEND_VAR\n"
            "FUZZIFY x\n RANGE := (0 .. 1);\n TERM a := (0, 0) (1, 1);\nEND_FUZZIFY\n"
            "DEFUZZIFY y\n RANGE := (0 .. 1);\n TERM b := (0, 0) (1, 1);\n COLOUR : BLUE;\n"
            "END_DEFUZZIFY\nEND_FUNCTION_BLOCK\n", 15, "'COLOUR' is not a statement"),
    ("fcl", "FUNCTION_BLOCK f\nVAR_INPUT\n x : REAL;\nEND_VAR\nVAR_OUTPUT\n y : REAL;\nEND_VAR\n"
            "FUZZIFY x\n RANGE := (0 .. 1);\n TERM a := (0, 0) (1, 1);\nEND_FUZZIFY\n"
            "DEFUZZIFY y\n RANGE := (0 .. 1);\n TERM b := (0, 0) (1, 1);\nEND_DEFUZZIFY\n"
            "RULEBLOCK r\n AND : MIN;\nEND_RULEBLOCK\nEND_FUNCTION_BLOCK\n", 16, "no rule"),
])
def test_a_file_that_would_lose_something_is_an_error_naming_the_line(tmp_path, fmt, text, line,
                                                                     match):
    path = tmp_path / f"bad.{fmt}"
    path.write_text(text)
    with pytest.raises(FuzzyError, match=match) as info:
        FuzzySystem.from_file(path)
    assert f"'{path}', line {line}:" in str(info.value)


def test_the_formula_parser_computes_and_refuses_what_is_no_formula():
    from toolbox.control.fuzzy.expr import evaluate, parse

    rng = np.random.default_rng(2)
    x, y = rng.uniform(0.1, 3, 50), rng.uniform(0.1, 3, 50)
    tree = parse("sin(x)^2 + -cos(y) * 2 ** 0.5 / pow(x, 1.5) - fmod(y, 0.7) + max(x, y) % 1")
    want = (np.sin(x) ** 2 + -np.cos(y) * 2 ** 0.5 / x ** 1.5 - np.fmod(y, 0.7)
            + np.maximum(x, y) % 1)
    np.testing.assert_allclose(evaluate(tree, {"x": x, "y": y}), want, rtol=1e-14)
    assert float(evaluate(parse("2 ^ 3 ^ 2"), {})) == 512.0          # right-associative
    assert float(evaluate(parse("1 or 0 and 0"), {})) == 1.0          # and binds tighter
    for bad in ("__import__('os')", "open(x)", "x; y", "lambda: 1", "x[0]", "sin x", "pow(x)",
                "x if 1 else 2", "'a'"):
        with pytest.raises(FuzzyError):
            parse(bad)
    # a dotted name is a name (fuzzylite allows dots), looked up among the variables only
    with pytest.raises(FuzzyError, match="'x.__class__', which is no variable"):
        evaluate(parse("x.__class__"), {"x": 1.0})


# ------------------------------------------------------------ the dissertation
def test_the_seed_module_is_an_instance_of_the_engine_bitwise():
    s = seed_system()
    m = seed_module()
    rng = np.random.default_rng(4)
    E, D = rng.uniform(-1.4, 1.4, (2, 500))
    assert np.array_equal(s.evaluate([E, D])["u"], m(E, D))          # its fast form, chosen
    f = s.function()
    assert all(float(f(a, b)) == float(m(a, b)) for a, b in zip(E[:20], D[:20]))
    # and the general integrator agrees with the closed form to rounding
    ex = s.evaluate([E, D], "fuzzylite")["u"]
    s._fast = None
    general = s.evaluate([E, D], "exact")["u"]
    np.testing.assert_allclose(general, m(E, D), rtol=0, atol=2e-15)
    assert np.max(np.abs(ex - m(E, D))) < 1e-3         # fuzzylite's 100 midpoint samples


def test_the_engine_evaluates_vectorised_and_names_bad_inputs():
    s = _tipper()
    grid = np.meshgrid(np.linspace(0, 10, 7), np.linspace(0, 10, 5))
    out = s.evaluate({"service": grid[0], "food": grid[1]})["tip"]
    assert out.shape == (5, 7)
    assert s(2.0, 1.0) == pytest.approx(float(s.evaluate([2.0, 1.0])["tip"]))
    with pytest.raises(FuzzyError, match="input 'food' is NaN"):
        s.evaluate({"service": 1.0, "food": math.nan})
    with pytest.raises(FuzzyError, match="has no input 'colour'"):
        s.evaluate({"service": 1.0, "food": 2.0, "colour": 3.0})
    with pytest.raises(FuzzyError, match="mode 'matlib' is not one of"):
        s.evaluate([1.0, 2.0], mode="matlib")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["mam21", "mam22", "shower", "tank", "tank2", "tipper",
                                  "tipper1"])
def test_matlab_mode_is_evalfis_written_out_on_matlabs_example_systems(name):
    """MATLAB documents evalfis numbers for the tipper only; for its other
    example systems the reference is evalfis's procedure written here:
    each rule's firing strength (pyfuzzylite's, weight included), its
    output set cut (min) or scaled (prod) at 101 points across the output's
    range, the maximum over rules, sum(x mu) / sum(mu) (mid-range where no
    rule fires)."""
    path = os.path.join(ROOT, "mamdani", "matlab", f"{name}.fll")
    eng = fl.FllImporter().from_file(path)
    system = read_fll(path)
    rng = np.random.default_rng(7)
    X = np.array([[rng.uniform(v.minimum, v.maximum) for v in eng.input_variables]
                  for _ in range(30)])
    got = system.evaluate(X, mode="matlab")
    for k, row in enumerate(X):
        eng.restart()
        for v, x in zip(eng.input_variables, row):
            v.value = float(x)
        eng.process()
        for o in eng.output_variables:
            xs = np.linspace(o.minimum, o.maximum, 101)
            mu = np.zeros(101)
            for block in eng.rule_blocks:
                product = type(block.implication).__name__ == "AlgebraicProduct"
                for r in block.rules:
                    w = r.activation_degree
                    for c in r.consequent.conclusions:
                        if c.variable is not o:
                            continue
                        m = np.array([c.term.membership(x) for x in xs])
                        mu = np.maximum(mu, w * m if product else np.minimum(w, m))
            want = 0.5 * (o.minimum + o.maximum) if mu.sum() == 0 else \
                float(np.sum(xs * mu) / np.sum(mu))
            assert got[o.name][k] == pytest.approx(want, abs=1e-12 * (o.maximum - o.minimum)), \
                (name, o.name, row)
