"""Fuzzy systems in the files other tools read and write.

- **FIS**, MATLAB's Fuzzy Logic Toolbox text format (``readfis`` /
  ``writefis``): ``[System]``, ``[Input1]``, ``[Input2]``, ``[Output1]``,
  ``MF1='NB':'trimf',[a b c]``, ``[Rules]`` as ``1 1, 1 (1) : 1``.
- **FCL**, IEC 61131-7 Fuzzy Control Language (jFuzzyLogic, fuzzylite):
  ``FUNCTION_BLOCK``, ``FUZZIFY`` / ``DEFUZZIFY`` with terms as points,
  ``RULEBLOCK`` with ``AND : MIN; ACT : MIN; ACCU : MAX;``.
- **FLL**, the fuzzylite language (pyfuzzylite reads and writes it).

A :class:`~toolbox.control.fuzzy.MamdaniModule` has two inputs, one output,
AND = min, implication = min, aggregation = max and a centroid, bisector or
mean-of-maximum defuzzifier, with piecewise-linear sets. Triangles,
trapezoids and shoulders map onto every format (shoulders as ``trapmf`` in
FIS, ``Ramp`` in FLL, two points in FCL); other piecewise-linear sets onto
FCL points and FLL ``Discrete``. What a module cannot represent on import (a
Sugeno system, a Gaussian set, OR or NOT in a rule, a rule weight, a third
input, another inference method) is a :class:`FuzzyError` naming the file
and the element. Inputs are clipped to their ranges, as the module does.
FIS has no value for "no rule fired": an imported module uses the middle of
the output range (MATLAB's choice).
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from toolbox.control.fuzzy import (MF, FuzzyError, MamdaniModule, RuleBase, Variable,
                                   left_shoulder, right_shoulder, trapezoid, triangle)

__all__ = ["to_fis", "from_fis", "to_fcl", "from_fcl", "to_fll", "from_fll", "scaled_module",
           "controller_modules", "FORMATS", "export_module", "import_module"]

_DEFUZZ_FIS = {"centroid": "centroid", "bisector": "bisector", "mom": "mom"}
_DEFUZZ_FCL = {"centroid": "COG", "bisector": "COA", "mom": "MM"}
_DEFUZZ_FLL = {"centroid": "Centroid", "bisector": "Bisector", "mom": "MeanOfMaximum"}


def _num(x: float) -> str:
    return repr(float(x))


def _shape(mf: MF, lo: float, hi: float):
    """The set as ("tri", a, b, c), ("trap", a, b, c, d), ("lshoulder", b, c),
    ("rshoulder", a, b) or ("points", xs, ys), judged on the universe."""
    xs, ys = list(mf.xs), list(mf.ys)
    out_l, out_r = mf.outer
    if all(y == 1.0 for y in ys) and (out_l == 1.0 or xs[0] <= lo) and \
            (out_r == 1.0 or xs[-1] >= hi):
        return ("trap", min(xs[0], lo), min(xs[0], lo), max(xs[-1], hi), max(xs[-1], hi))
    if len(xs) == 2 and ys == [1.0, 0.0]:
        return ("lshoulder", xs[0], xs[1]) if out_l == 1.0 or xs[0] <= lo else \
            ("tri", xs[0], xs[0], xs[1])
    if len(xs) == 2 and ys == [0.0, 1.0]:
        return ("rshoulder", xs[0], xs[1]) if out_r == 1.0 or xs[1] >= hi else \
            ("tri", xs[0], xs[1], xs[1])
    if len(xs) == 3 and ys == [0.0, 1.0, 0.0]:
        return ("tri", *xs)
    if len(xs) == 4 and ys == [0.0, 1.0, 1.0, 0.0]:
        return ("trap", *xs)
    if len(xs) == 3 and ys == [1.0, 1.0, 0.0] and xs[0] <= lo:
        return ("lshoulder", xs[1], xs[2])
    if len(xs) == 3 and ys == [0.0, 1.0, 1.0] and xs[2] >= hi:
        return ("rshoulder", xs[0], xs[1])
    return ("points", xs, ys)


# ---------------------------------------------------------------------- FIS
def to_fis(module: MamdaniModule, path, name: str = "module") -> Path:
    """Write ``module`` as a MATLAB FIS file."""
    lines = ["[System]", f"Name='{name}'", "Type='mamdani'", "Version=2.0", "NumInputs=2",
             "NumOutputs=1", f"NumRules={len(module.rules.as_list())}", "AndMethod='min'",
             "OrMethod='max'", "ImpMethod='min'", "AggMethod='max'",
             f"DefuzzMethod='{_DEFUZZ_FIS[module.defuzz]}'", ""]
    for tag, var in (("Input1", module.e), ("Input2", module.de), ("Output1", module.out)):
        lines += [f"[{tag}]", f"Name='{var.name}'", f"Range=[{_num(var.lo)} {_num(var.hi)}]",
                  f"NumMFs={len(var.names)}"]
        for k, (term, mf) in enumerate(var.terms.items(), start=1):
            s = _shape(mf, var.lo, var.hi)
            if s[0] == "tri":
                kind, params = "trimf", s[1:]
            elif s[0] == "trap":
                kind, params = "trapmf", s[1:]
            elif s[0] == "lshoulder":
                kind, params = "trapmf", (var.lo, var.lo, s[1], s[2])
            elif s[0] == "rshoulder":
                kind, params = "trapmf", (s[1], s[2], var.hi, var.hi)
            else:
                raise FuzzyError(f"FIS export: set '{term}' of '{var.name}' has vertices "
                                 f"{s[1]}, which no FIS membership function represents; "
                                 "export it as FCL or FLL")
            lines.append(f"MF{k}='{term}':'{kind}',[{' '.join(_num(p) for p in params)}]")
        lines.append("")
    lines.append("[Rules]")
    e, de, out = module.e, module.de, module.out
    for te, tde, tu in module.rules.as_list():
        lines.append(f"{e.index(te) + 1} {de.index(tde) + 1}, {out.index(tu) + 1} (1) : 1")
    return _write(path, "\n".join(lines) + "\n")


def from_fis(path) -> MamdaniModule:
    """Read a MATLAB FIS file into a module."""
    p = Path(path)
    text = _read(p)
    sections: dict[str, dict[str, str]] = {}
    rules: list[str] = []
    current = None
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("%")[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"\[(\w+)\]", line)
        if m:
            current = m.group(1)
            sections.setdefault(current, {})
            continue
        if current is None:
            raise FuzzyError(f"'{p}', line {n}: text before the [System] section")
        if current == "Rules":
            rules.append((n, line))
            continue
        key, sep, value = line.partition("=")
        if not sep:
            raise FuzzyError(f"'{p}', line {n}: expected KEY=VALUE, not {line!r}")
        sections[current][key.strip()] = value.strip()
    sysv = sections.get("System")
    if sysv is None:
        raise FuzzyError(f"'{p}' has no [System] section, so it is not a FIS file")

    def sval(key, default=None):
        v = sysv.get(key, default)
        if v is None:
            raise FuzzyError(f"'{p}': [System] has no {key}")
        return v.strip("'")

    kind = sval("Type").lower()
    if kind != "mamdani":
        raise FuzzyError(f"'{p}': [System] Type is '{kind}'; only Mamdani systems can be "
                         "imported (a Sugeno system has no fuzzy output sets)")
    for key, want in (("AndMethod", "min"), ("ImpMethod", "min"), ("AggMethod", "max")):
        if sval(key, want) != want:
            raise FuzzyError(f"'{p}': [System] {key} is '{sval(key)}'; the module uses {want}")
    defuzz = {v: k for k, v in _DEFUZZ_FIS.items()}.get(sval("DefuzzMethod", "centroid"))
    if defuzz is None:
        raise FuzzyError(f"'{p}': [System] DefuzzMethod '{sval('DefuzzMethod')}' is not one "
                         "of centroid, bisector, mom")
    if sval("NumInputs") != "2" or sval("NumOutputs") != "1":
        raise FuzzyError(f"'{p}': {sval('NumInputs')} inputs and {sval('NumOutputs')} outputs; "
                         "a module has two inputs and one output")
    variables = [_fis_variable(p, tag, sections.get(tag)) for tag in
                 ("Input1", "Input2", "Output1")]
    e, de, out = variables
    triples = []
    for n, line in rules:
        m = re.fullmatch(r"(-?\d+)\s+(-?\d+)\s*,\s*(-?\d+)\s*\(\s*([\d.eE+-]+)\s*\)\s*:\s*(\d+)",
                         line)
        if not m:
            raise FuzzyError(f"'{p}', line {n}: rule {line!r} is not 'i j, k (w) : c' with two "
                             "inputs and one output")
        i, j, k, w, c = int(m.group(1)), int(m.group(2)), int(m.group(3)), float(m.group(4)), \
            int(m.group(5))
        if min(i, j, k) <= 0:
            raise FuzzyError(f"'{p}', line {n}: rule {line!r} uses 0 (any) or a negation; each "
                             "rule of a module names one set of each input and of the output")
        if w != 1.0 or c != 1:
            raise FuzzyError(f"'{p}', line {n}: rule {line!r} has weight {w:g} or connection "
                             f"{'OR' if c == 2 else c}; the module's rules are AND with weight 1")
        try:
            triples.append((e.names[i - 1], de.names[j - 1], out.names[k - 1]))
        except IndexError:
            raise FuzzyError(f"'{p}', line {n}: rule {line!r} names a set that does not "
                             "exist") from None
    return MamdaniModule(RuleBase.from_list(triples, e, de, out), defuzz=defuzz,
                         default=(out.lo + out.hi) / 2)


def _fis_variable(p, tag, sec) -> Variable:
    if sec is None:
        raise FuzzyError(f"'{p}' has no [{tag}] section")
    name = sec.get("Name", "").strip("'")
    m = re.fullmatch(r"\[\s*(\S+)\s+(\S+)\s*\]", sec.get("Range", ""))
    if not m:
        raise FuzzyError(f"'{p}': [{tag}] Range {sec.get('Range')!r} is not [lo hi]")
    lo, hi = float(m.group(1)), float(m.group(2))
    terms = {}
    n = int(sec.get("NumMFs", "0"))
    for k in range(1, n + 1):
        raw = sec.get(f"MF{k}")
        mm = re.fullmatch(r"'([^']*)'\s*:\s*'(\w+)'\s*,\s*\[([^\]]*)\]", raw or "")
        if not mm:
            raise FuzzyError(f"'{p}': [{tag}] MF{k} {raw!r} is not 'name':'type',[params]")
        term, kind, params = mm.group(1), mm.group(2), [float(v) for v in mm.group(3).split()]
        if kind == "trimf" and len(params) == 3:
            terms[term] = triangle(*params)
        elif kind == "trapmf" and len(params) == 4:
            terms[term] = trapezoid(*params)
        else:
            raise FuzzyError(f"'{p}': [{tag}] MF{k} '{term}' is a '{kind}' with {len(params)} "
                             "parameters; the module's sets are trimf and trapmf (piecewise "
                             "linear)")
    return Variable(name, (lo, hi), terms)


# ---------------------------------------------------------------------- FCL
def to_fcl(module: MamdaniModule, path, name: str = "module") -> Path:
    """Write ``module`` as an IEC 61131-7 FCL function block."""
    e, de, out = module.e, module.de, module.out
    lines = [f"FUNCTION_BLOCK {name}", "", "VAR_INPUT"]
    for v in (e, de):
        lines.append(f"    {v.name} : REAL; (* RANGE({_num(v.lo)} .. {_num(v.hi)}) *)")
    lines += ["END_VAR", "", "VAR_OUTPUT", f"    {out.name} : REAL;", "END_VAR", ""]

    def terms(v):
        return [f"    TERM {t} := " + " ".join(f"({_num(x)}, {_num(y)})"
                                               for x, y in _points(mf, v)) + ";"
                for t, mf in v.terms.items()]

    for v in (e, de):
        lines += [f"FUZZIFY {v.name}", *terms(v), "END_FUZZIFY", ""]
    lines += [f"DEFUZZIFY {out.name}", *terms(out), f"    METHOD : {_DEFUZZ_FCL[module.defuzz]};",
              f"    DEFAULT := {_num(module.default)};",
              f"    RANGE := ({_num(out.lo)} .. {_num(out.hi)});", "END_DEFUZZIFY", "",
              "RULEBLOCK rules", "    AND : MIN;", "    ACT : MIN;", "    ACCU : MAX;"]
    for k, (te, tde, tu) in enumerate(module.rules.as_list(), start=1):
        lines.append(f"    RULE {k} : IF {e.name} IS {te} AND {de.name} IS {tde} "
                     f"THEN {out.name} IS {tu};")
    lines += ["END_RULEBLOCK", "", "END_FUNCTION_BLOCK"]
    return _write(path, "\n".join(lines) + "\n")


def _points(mf: MF, v: Variable):
    """The set's vertices. FCL and FLL ``Discrete`` hold the end grades
    beyond the first and last points; a set that jumps there inside the
    universe (a vertical edge) has no such form."""
    xs, ys = list(mf.xs), list(mf.ys)
    lo_val, hi_val = mf.outer
    if (xs[0] > v.lo and lo_val != ys[0]) or (xs[-1] < v.hi and hi_val != ys[-1]):
        raise FuzzyError(f"a set of '{v.name}' jumps at {xs[0] if lo_val != ys[0] else xs[-1]} "
                         "inside the universe; points cannot represent a vertical edge")
    return list(zip(xs, ys))


def from_fcl(path) -> MamdaniModule:
    """Read an FCL function block into a module."""
    p = Path(path)
    text = re.sub(r"\(\*.*?\*\)", lambda m: m.group(0) if "RANGE" in m.group(0) else " ",
                  _read(p), flags=re.S)
    text = re.sub(r"//[^\n]*", "", text)
    if "FUNCTION_BLOCK" not in text:
        raise FuzzyError(f"'{p}' has no FUNCTION_BLOCK, so it is not an FCL file")

    def block(kind):
        return re.findall(r"\b" + kind + r"\s+(\w+)\b(.*?)\bEND_" + kind + r"\b", text,
                          flags=re.S)

    ins = re.search(r"\bVAR_INPUT\b(.*?)\bEND_VAR\b", text, re.S)
    outs = re.search(r"\bVAR_OUTPUT\b(.*?)\bEND_VAR\b", text, re.S)
    if not ins or not outs:
        raise FuzzyError(f"'{p}': VAR_INPUT and VAR_OUTPUT are needed")
    in_names = re.findall(r"(\w+)\s*:\s*REAL", ins.group(1))
    out_names = re.findall(r"(\w+)\s*:\s*REAL", outs.group(1))
    if len(in_names) != 2 or len(out_names) != 1:
        raise FuzzyError(f"'{p}': {len(in_names)} inputs and {len(out_names)} outputs; a module "
                         "has two inputs and one output")
    ranges = dict(re.findall(r"(\w+)\s*:\s*REAL;\s*\(\*\s*RANGE\s*\(([^)]*)\)\s*\*\)",
                             ins.group(1)))
    fuzz = dict(block("FUZZIFY"))
    defz = dict(block("DEFUZZIFY"))

    def variable(name, body, rng):
        terms = {}
        for t, pts in re.findall(r"TERM\s+(\w+)\s*:=\s*(.*?);", body, re.S):
            pairs = re.findall(r"\(\s*([-+\d.eE]+)\s*,\s*([-+\d.eE]+)\s*\)", pts)
            if not pairs or re.sub(r"\(\s*[-+\d.eE]+\s*,\s*[-+\d.eE]+\s*\)", "", pts).strip():
                raise FuzzyError(f"'{p}': term '{t}' of '{name}' is not a list of points "
                                 f"(x, y): {pts.strip()!r} (only piecewise-linear sets)")
            xs = [float(a) for a, _ in pairs]
            ys = [float(b) for _, b in pairs]
            terms[t] = MF(tuple(xs), tuple(ys))
        if not terms:
            raise FuzzyError(f"'{p}': '{name}' has no TERM")
        if rng:
            m = re.fullmatch(r"\s*([-+\d.eE]+)\s*\.\.\s*([-+\d.eE]+)\s*", rng)
            if not m:
                raise FuzzyError(f"'{p}': RANGE {rng!r} of '{name}' is not (lo .. hi)")
            lo, hi = float(m.group(1)), float(m.group(2))
        else:
            lo = min(mf.xs[0] for mf in terms.values())
            hi = max(mf.xs[-1] for mf in terms.values())
        return Variable(name, (lo, hi), terms)

    vs = []
    for n in in_names:
        if n not in fuzz:
            raise FuzzyError(f"'{p}': input '{n}' has no FUZZIFY block")
        vs.append(variable(n, fuzz[n], ranges.get(n)))
    on = out_names[0]
    if on not in defz:
        raise FuzzyError(f"'{p}': output '{on}' has no DEFUZZIFY block")
    body = defz[on]
    rng = re.search(r"RANGE\s*:=\s*\(([^)]*)\)\s*;", body)
    out = variable(on, body, rng.group(1) if rng else None)
    method = re.search(r"METHOD\s*:\s*(\w+)\s*;", body)
    defuzz = {v: k for k, v in _DEFUZZ_FCL.items()}.get(method.group(1) if method else "COG")
    if defuzz is None:
        raise FuzzyError(f"'{p}': METHOD {method.group(1)} of '{on}' is not COG, COA or MM")
    dflt = re.search(r"DEFAULT\s*:=\s*([-+\d.eE]+|NC)\s*;", body)
    default = float(dflt.group(1)) if dflt and dflt.group(1) != "NC" else (out.lo + out.hi) / 2
    blocks = block("RULEBLOCK")
    if len(blocks) != 1:
        raise FuzzyError(f"'{p}': {len(blocks)} RULEBLOCKs; a module has one")
    rb = blocks[0][1]
    for key, want in (("AND", "MIN"), ("ACT", "MIN"), ("ACCU", "MAX")):
        m = re.search(rf"\b{key}\s*:\s*(\w+)\s*;", rb)
        if m and m.group(1).upper() != want:
            raise FuzzyError(f"'{p}': {key} : {m.group(1)} in the RULEBLOCK; the module uses "
                             f"{want}")
    e, de = vs
    triples = []
    for num, cond, concl in re.findall(r"RULE\s+(\w+)\s*:\s*IF\s+(.*?)\s+THEN\s+(.*?);", rb,
                                       re.S):
        m = re.fullmatch(rf"{e.name}\s+IS\s+(\w+)\s+AND\s+{de.name}\s+IS\s+(\w+)", cond.strip())
        if not m:
            raise FuzzyError(f"'{p}': RULE {num} 'IF {cond.strip()}' is not 'IF {e.name} IS A AND "
                             f"{de.name} IS B' (no OR, NOT or other order)")
        c = re.fullmatch(rf"{on}\s+IS\s+(\w+)", concl.strip())
        if not c:
            raise FuzzyError(f"'{p}': RULE {num} 'THEN {concl.strip()}' is not 'THEN {on} IS C' "
                             "(no WITH weights)")
        triples.append((m.group(1), m.group(2), c.group(1)))
    return MamdaniModule(RuleBase.from_list(triples, e, de, out), defuzz=defuzz, default=default)


# ---------------------------------------------------------------------- FLL
def to_fll(module: MamdaniModule, path, name: str = "module", resolution: int = 100) -> Path:
    """Write ``module`` in the fuzzylite language (``resolution`` is the
    sampling of fuzzylite's integral defuzzifiers; ours is exact)."""
    def terms(v):
        out = []
        for t, mf in v.terms.items():
            s = _shape(mf, v.lo, v.hi)
            if s[0] == "tri":
                out.append(f"  term: {t} Triangle {' '.join(_num(x) for x in s[1:])}")
            elif s[0] == "trap":
                out.append(f"  term: {t} Trapezoid {' '.join(_num(x) for x in s[1:])}")
            elif s[0] == "lshoulder":
                out.append(f"  term: {t} Ramp {_num(s[2])} {_num(s[1])}")
            elif s[0] == "rshoulder":
                out.append(f"  term: {t} Ramp {_num(s[1])} {_num(s[2])}")
            else:
                pts = _points(mf, v)
                out.append(f"  term: {t} Discrete " + " ".join(f"{_num(x)} {_num(y)}"
                                                               for x, y in pts))
        return out

    lines = [f"Engine: {name}"]
    for v in (module.e, module.de):
        lines += [f"InputVariable: {v.name}", "  enabled: true",
                  f"  range: {_num(v.lo)} {_num(v.hi)}", "  lock-range: true", *terms(v)]
    o = module.out
    lines += [f"OutputVariable: {o.name}", "  enabled: true", f"  range: {_num(o.lo)} {_num(o.hi)}",
              "  lock-range: false", "  aggregation: Maximum",
              f"  defuzzifier: {_DEFUZZ_FLL[module.defuzz]} {int(resolution)}",
              f"  default: {_num(module.default)}", "  lock-previous: false", *terms(o),
              "RuleBlock: rules", "  enabled: true", "  conjunction: Minimum",
              "  disjunction: Maximum", "  implication: Minimum", "  activation: General"]
    for te, tde, tu in module.rules.as_list():
        lines.append(f"  rule: if {module.e.name} is {te} and {module.de.name} is {tde} then "
                     f"{o.name} is {tu}")
    return _write(path, "\n".join(lines) + "\n")


def from_fll(path) -> MamdaniModule:
    """Read a fuzzylite (FLL) engine into a module."""
    p = Path(path)
    sections: list[tuple[str, str, list[tuple[int, str, str]]]] = []
    for n, raw in enumerate(_read(p).splitlines(), start=1):
        line = raw.split("#")[0].rstrip()
        if not line.strip():
            continue
        key, _, value = line.strip().partition(":")
        if not line.startswith((" ", "\t")):
            sections.append((key, value.strip(), []))
        elif not sections:
            raise FuzzyError(f"'{p}', line {n}: an indented line before any section")
        else:
            sections[-1][2].append((n, key.strip(), value.strip()))
    ins = [s for s in sections if s[0] == "InputVariable"]
    outs = [s for s in sections if s[0] == "OutputVariable"]
    blocks = [s for s in sections if s[0] == "RuleBlock"]
    unknown = [s[0] for s in sections if s[0] not in ("Engine", "InputVariable",
                                                     "OutputVariable", "RuleBlock")]
    if unknown:
        raise FuzzyError(f"'{p}': section '{unknown[0]}' is not part of a Mamdani engine")
    def variable(sec):
        name, items = sec[1], sec[2]
        lo = hi = None
        terms = {}
        opts = {}
        for n, key, value in items:
            if key == "range":
                lo, hi = (float(v) for v in value.split())
            elif key == "term":
                parts = value.split()
                t, kind, args = parts[0], parts[1], [float(v) for v in parts[2:]]
                terms[t] = _fll_term(p, n, name, t, kind, args)
            else:
                opts[key] = value
        if lo is None:
            raise FuzzyError(f"'{p}': variable '{name}' has no range")
        return Variable(name, (lo, hi), terms), opts

    parsed = [variable(sec) for sec in ins + outs]      # every set checked first
    if len(ins) != 2 or len(outs) != 1 or len(blocks) != 1:
        raise FuzzyError(f"'{p}': {len(ins)} inputs, {len(outs)} outputs and {len(blocks)} rule "
                         "blocks; a module has two inputs, one output and one rule block")
    (e, _), (de, _), (out, oopts) = parsed
    if oopts.get("aggregation", "Maximum") != "Maximum":
        raise FuzzyError(f"'{p}': aggregation {oopts['aggregation']} of '{out.name}'; the module "
                         "uses Maximum")
    dname = oopts.get("defuzzifier", "Centroid").split()[0]
    defuzz = {v: k for k, v in _DEFUZZ_FLL.items()}.get(dname)
    if defuzz is None:
        raise FuzzyError(f"'{p}': defuzzifier {dname} of '{out.name}' is not Centroid, Bisector "
                         "or MeanOfMaximum")
    d = oopts.get("default", "nan")
    default = float(d) if d.lower() != "nan" else (out.lo + out.hi) / 2
    rb = {k: v for _, k, v in blocks[0][2] if k != "rule"}
    for key, want in (("conjunction", "Minimum"), ("implication", "Minimum"),
                      ("activation", "General")):
        if rb.get(key, want) not in (want, "none"):
            raise FuzzyError(f"'{p}': rule block {key} {rb[key]}; the module uses {want}")
    triples = []
    for n, key, value in blocks[0][2]:
        if key != "rule":
            continue
        m = re.fullmatch(rf"if {e.name} is (\w+) and {de.name} is (\w+) then {out.name} is (\w+)",
                         value.strip())
        if not m:
            raise FuzzyError(f"'{p}', line {n}: rule '{value}' is not 'if {e.name} is A and "
                             f"{de.name} is B then {out.name} is C' (no or, not, hedges, with)")
        triples.append(m.groups())
    return MamdaniModule(RuleBase.from_list(triples, e, de, out), defuzz=defuzz, default=default)


def _fll_term(p, n, var, t, kind, a):
    try:
        if kind == "Triangle" and len(a) == 3:
            return triangle(*a)
        if kind == "Trapezoid" and len(a) == 4:
            return trapezoid(*a)
        if kind == "Ramp" and len(a) == 2:
            return right_shoulder(a[0], a[1]) if a[0] < a[1] else left_shoulder(a[1], a[0])
        if kind == "Discrete" and len(a) >= 4 and len(a) % 2 == 0:
            return MF(tuple(a[0::2]), tuple(a[1::2]))
    except FuzzyError as exc:
        raise FuzzyError(f"'{p}', line {n}: term '{t}' of '{var}': {exc}") from None
    raise FuzzyError(f"'{p}', line {n}: term '{t}' of '{var}' is a {kind} with {len(a)} "
                     "parameters; the module's sets are Triangle, Trapezoid, Ramp and Discrete "
                     "(piecewise linear)")


# ------------------------------------------------------------------- helpers
def _read(p: Path) -> str:
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FuzzyError(f"no fuzzy system file '{p}'") from None
    except UnicodeDecodeError as exc:
        raise FuzzyError(f"'{p}' is not UTF-8 text ({exc.reason} at byte {exc.start})") from None


def _write(path, text: str) -> Path:
    from toolbox.files import atomic_write

    return atomic_write(path, text)


def scaled_module(module: MamdaniModule, S_e: float, S_de: float, G: float,
                  names=("e", "de", "u")) -> MamdaniModule:
    """``G * module(S_e * e, S_de * de)`` as a module in physical units: the
    universes and sets scaled, the rules kept (positive scalings)."""
    if not (all(math.isfinite(v) and v >= 0 for v in (S_e, S_de)) and math.isfinite(G)
            and G > 0 and S_e + S_de > 0):
        raise FuzzyError(f"scalings {S_e}, {S_de}, {G} must be finite, >= 0 (G > 0)")
    table = module.rules.table

    def scale(var, f, name):
        terms = {t: MF(tuple(np.asarray(mf.xs) * f), mf.ys, mf.left, mf.right)
                 for t, mf in var.terms.items()}
        return Variable(name, (var.lo * f, var.hi * f), terms)

    def unused(var, name, axis):
        """A zero scaling: the input always sits at 0, so only the sets that
        hold 0 fire with their grades there; one set, 1 everywhere, per grade
        (the seed's sets: ZO alone, with grade 1)."""
        at0 = var.grades(0.0)
        if np.count_nonzero(at0) != 1 or at0.max() != 1.0:
            raise FuzzyError(f"a zero scaling of '{var.name}' needs exactly one set at 0")
        k = int(np.argmax(at0))
        return Variable(name, (-1.0, 1.0), {var.names[k]: MF((-1.0, 1.0), (1.0, 1.0))}), k

    e = scale(module.e, 1 / S_e, names[0]) if S_e > 0 else None
    de = scale(module.de, 1 / S_de, names[1]) if S_de > 0 else None
    if e is None:
        e, k = unused(module.e, names[0], 0)
        table = table[k:k + 1, :]
    if de is None:
        de, k = unused(module.de, names[1], 1)
        table = table[:, k:k + 1]
    u = scale(module.out, G, names[2])
    return MamdaniModule(RuleBase(table, e, de, u), defuzz=module.defuzz,
                         default=module.default * G)


def controller_modules(gains: str = "seed") -> dict[str, MamdaniModule]:
    """The nine modules of the fuzzy controller in their physical units
    (``G * seed(S_e e, S_de de)``; position modules in units of the span)."""
    from toolbox.control.fuzzy import seed_module
    from toolbox.control.fuzzy_controller import MODULES, load_gains

    g, _ = load_gains(gains)
    seed = seed_module()
    return {k: scaled_module(seed, g[k]["S_e"], g[k]["S_de"], g[k]["G"],
                             names=(f"e_{k}", f"de_{k}", f"u_{k}")) for k in MODULES}


FORMATS = {"fis": (to_fis, from_fis), "fcl": (to_fcl, from_fcl), "fll": (to_fll, from_fll)}


def export_module(module: MamdaniModule, path, name: str = "module") -> Path:
    """Write in the format of the file's suffix (.fis, .fcl, .fll)."""
    fmt = Path(path).suffix.lstrip(".").lower()
    if fmt not in FORMATS:
        raise FuzzyError(f"'{path}': the suffix must be .fis, .fcl or .fll")
    return FORMATS[fmt][0](module, path, name)


def import_module(path) -> MamdaniModule:
    """Read a .fis, .fcl or .fll file."""
    fmt = Path(path).suffix.lstrip(".").lower()
    if fmt not in FORMATS:
        raise FuzzyError(f"'{path}': the suffix must be .fis, .fcl or .fll")
    return FORMATS[fmt][1](path)
