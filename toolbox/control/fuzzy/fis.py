"""MATLAB's FIS text format (``readfis``/``writefis``), as MATLAB, Octave
and fuzzylite write it.

Sections ``[System]``, ``[Input1..n]``, ``[Output1..m]``, ``[Rules]``;
``Key=Value`` lines; comments from ``%``, ``#`` or ``//``. Membership
functions by MATLAB's names and parameter orders (``trimf``, ``gaussmf
[sigma c]``, ``gbellmf [a b c]``, ``sigmf [a c]``, ...), Sugeno outputs as
``constant`` and ``linear`` (``[p1 .. pn r]``), and fuzzylite's own names for
its other terms (``rampmf``, ``cosinemf``, ``discretemf``, ...). Rules
``i1 .. in, o1 .. om (weight) : 1|2`` (1: AND, 2: OR), each index the
term's number, 0 for none, negative for NOT, and fuzzylite's decimal codes
for hedges (``.01`` seldom, ``.05`` somewhat, ``.2`` very, ``.3``
extremely, ``.4`` very very, ``.99`` any; ``1.000`` as it writes them).

MATLAB's conventions: ``AggMethod='sum'`` is the unbounded sum of the rule
outputs (``probor`` the algebraic sum); an output where no rule fired is the
middle of its range, unless the file says ``Default=`` (fuzzylite's key,
with ``LockPrevious``, ``LockRange`` and ``Enabled``). Reading is strict: a
count (``NumInputs``, ``NumMFs``, ``NumRules``) that does not match what
follows, a key or a membership function the format does not have, a rule
that does not parse, is an error naming the line. Writing refuses what FIS
cannot hold (several rule blocks with different operators, activation
methods, mixed or negated compound conditions, chained outputs, heights),
naming it.
"""
from __future__ import annotations

import math
import re
from pathlib import Path

from toolbox.control.fuzzy.rules import And, Conclusion, Not, Or, Prop, Rule, RuleBlock
from toolbox.control.fuzzy.system import Defuzzifier, FuzzySystem, InputVariable, OutputVariable
from toolbox.control.fuzzy.terms import MATLAB, Constant, Linear, make_term

__all__ = ["read_fis", "write_fis", "fis_text", "parse_fis"]

_TNORM = {"min": "Minimum", "prod": "AlgebraicProduct", "bounded_difference": "BoundedDifference",
          "drastic_product": "DrasticProduct", "einstein_product": "EinsteinProduct",
          "hamacher_product": "HamacherProduct", "nilpotent_minimum": "NilpotentMinimum"}
_SNORM = {"max": "Maximum", "probor": "AlgebraicSum", "sum": "UnboundedSum",
          "bounded_sum": "BoundedSum", "normalized_sum": "NormalizedSum",
          "drastic_sum": "DrasticSum", "einstein_sum": "EinsteinSum",
          "hamacher_sum": "HamacherSum", "nilpotent_maximum": "NilpotentMaximum"}
_DEFUZZ = {"centroid": "Centroid", "bisector": "Bisector", "mom": "MeanOfMaximum",
           "som": "SmallestOfMaximum", "lom": "LargestOfMaximum", "wtaver": "WeightedAverage",
           "wtsum": "WeightedSum"}
#: fuzzylite's decimal hedge codes
_HEDGE_CODES = {0.01: ("seldom",), 0.05: ("somewhat",), 0.2: ("very",), 0.3: ("extremely",),
                0.4: ("very", "very")}
_SYSTEM_KEYS = {"Name", "Type", "Version", "NumInputs", "NumOutputs", "NumRules", "AndMethod",
                "OrMethod", "ImpMethod", "AggMethod", "DefuzzMethod"}
_VAR_KEYS = {"Name", "Range", "NumMFs", "Enabled"}
_OUT_KEYS = _VAR_KEYS | {"Default", "LockPrevious", "LockRange", "Lock"}


def _err(where, n, msg):
    from toolbox.control.fuzzy.module import FuzzyError

    return FuzzyError(f"{where}, line {n}: {msg}" if n else f"{where}: {msg}")


def _strip(line: str) -> str:
    """The line without its comment (``%``, ``#``, ``//`` outside quotes)."""
    out, q = [], False
    i = 0
    while i < len(line):
        ch = line[i]
        if ch == "'":
            q = not q
        elif not q and (ch in "%#" or line.startswith("//", i)):
            break
        out.append(ch)
        i += 1
    return "".join(out).strip()


def _unquote(v: str) -> str:
    v = v.strip()
    return v[1:-1] if len(v) >= 2 and v[0] == v[-1] == "'" else v


def parse_fis(text: str, where: str = "FIS") -> FuzzySystem:
    """The system a FIS text describes (errors name ``where`` and the line)."""
    from toolbox.control.fuzzy.module import FuzzyError

    sections: list = []            # (name, line, {key: (line, value)} or [(line, rule)])
    for n, raw in enumerate(text.splitlines(), start=1):
        line = _strip(raw)
        if not line:
            continue
        m = re.fullmatch(r"\[\s*(\w+)\s*\]", line)
        if m:
            sname = m.group(1)
            if not re.fullmatch(r"System|Input\d+|Output\d+|Rules", sname):
                raise _err(where, n, f"[{sname}] is not a FIS section ([System], [Input1], "
                           "[Output1], [Rules])")
            if any(s[0] == sname for s in sections):
                raise _err(where, n, f"a second [{sname}] section")
            sections.append((sname, n, [] if sname == "Rules" else {}))
            continue
        if not sections:
            raise _err(where, n, f"'{line}' comes before the [System] section")
        sname, _, body = sections[-1]
        if sname == "Rules":
            body.append((n, line))
            continue
        key, sep, value = line.partition("=")
        if not sep:
            raise _err(where, n, f"expected KEY=VALUE in [{sname}], not '{line}'")
        key = key.strip()
        allowed = _SYSTEM_KEYS if sname == "System" else _OUT_KEYS if sname.startswith(
            "Output") else _VAR_KEYS
        if key not in allowed and not re.fullmatch(r"MF\d+", key) or \
                (sname == "System" and key.startswith("MF")):
            raise _err(where, n, f"'{key}' is not a key of [{sname}]")
        if key in body:
            raise _err(where, n, f"'{key}' is given twice in [{sname}]")
        body[key] = (n, value.strip())
    byname = {s[0]: s for s in sections}
    if "System" not in byname:
        raise _err(where, 0, "no [System] section, so it is not a FIS file")
    sysn, sys_line, sysv = byname["System"]

    def sval(key, default=None):
        if key not in sysv:
            if default is None:
                raise _err(where, sys_line, f"[System] has no {key}")
            return default
        return _unquote(sysv[key][1])

    def line_of(key):
        return sysv[key][0] if key in sysv else sys_line

    kind = sval("Type", "mamdani").lower()
    if kind not in ("mamdani", "sugeno"):
        raise _err(where, line_of("Type"), f"Type '{kind}': the toolbox reads type-1 Mamdani "
                   "and Sugeno systems (type-2 systems are not supported)")
    n_in = _count(sval("NumInputs"), where, line_of("NumInputs"), "NumInputs")
    n_out = _count(sval("NumOutputs"), where, line_of("NumOutputs"), "NumOutputs")
    for k in range(1, max(n_in, n_out) + 50):
        for tag, n in (("Input", n_in), ("Output", n_out)):
            if f"{tag}{k}" in byname and k > n:
                raise _err(where, byname[f"{tag}{k}"][1], f"[{tag}{k}] but Num{tag}s={n}")

    def method(key, table, default):
        v = sval(key, default)
        if v not in table:
            raise _err(where, line_of(key), f"{key} '{v}' is not one of " + ", ".join(table))
        return table[v]

    conj = method("AndMethod", _TNORM, "min")
    disj = method("OrMethod", _SNORM, "max")
    defuzz = method("DefuzzMethod", _DEFUZZ, "centroid" if kind == "mamdani" else "wtaver")
    if kind == "sugeno" and defuzz not in ("WeightedAverage", "WeightedSum"):
        raise _err(where, line_of("DefuzzMethod"), f"a Sugeno system defuzzifies by wtaver or "
                   f"wtsum, not {sval('DefuzzMethod')}")
    weighted = defuzz in ("WeightedAverage", "WeightedSum")
    imp = method("ImpMethod", _TNORM, "min" if kind == "mamdani" else "prod")
    agg = method("AggMethod", _SNORM, "max" if kind == "mamdani" else "sum")

    def variable(tag, k, output):
        key = f"{tag}{k}"
        if key not in byname:
            raise _err(where, 0, f"no [{key}] section (Num{tag}s={n_out if output else n_in})")
        _, n0, sec = byname[key]
        name = _unquote(sec.get("Name", (n0, ""))[1])
        if not name:
            raise _err(where, n0, f"[{key}] has no Name")
        rng = sec.get("Range")
        m = re.fullmatch(r"\[\s*(\S+)\s+(\S+)\s*\]", rng[1]) if rng else None
        if not m:
            raise _err(where, rng[0] if rng else n0, f"[{key}] Range "
                       f"{rng[1] if rng else '(missing)'} is not [lo hi]")
        try:
            lo, hi = float(m.group(1)), float(m.group(2))
        except ValueError:
            raise _err(where, rng[0], f"[{key}] Range {rng[1]} is not two numbers") from None
        mfs = sorted((int(k2[2:]), v) for k2, v in sec.items() if k2.startswith("MF"))
        count = sec.get("NumMFs")
        if count is not None:
            c = _count(count[1], where, count[0], "NumMFs")
            if c != len(mfs) or [i for i, _ in mfs] != list(range(1, c + 1)):
                raise _err(where, count[0], f"[{key}] NumMFs={c} but the section has MFs "
                           + (", ".join(str(i) for i, _ in mfs) or "none"))
        terms = {}
        for i, (ln, raw) in mfs:
            t = _term(raw, where, ln, key, i, n_in)
            if t.name in terms:
                k2 = 1
                while f"{t.name}_{k2}" in terms:
                    k2 += 1
                terms = {(f"{t.name}_{k2}" if q == t.name else q):
                         (x.with_name(f"{t.name}_{k2}") if q == t.name else x)
                         for q, x in terms.items()}
            terms[t.name] = t
        enabled = _flag(sec, "Enabled", True, where)
        if not output:
            return InputVariable(name, lo, hi, terms, False, enabled), list(terms)
        default = float(sec["Default"][1]) if "Default" in sec else 0.5 * (lo + hi)
        lock_prev = _flag(sec, "LockPrevious", False, where) or _flag(sec, "Lock", False, where)
        lock_range = _flag(sec, "LockRange", False, where)
        if weighted:
            ts = all(isinstance(x, (Constant, Linear)) for x in terms.values())
            dz = Defuzzifier(defuzz, type="TakagiSugeno" if ts else "Automatic")
            return OutputVariable(name, lo, hi, terms, None, dz, default, lock_prev, lock_range,
                                  enabled), list(terms)
        return OutputVariable(name, lo, hi, terms, agg, Defuzzifier(defuzz), default, lock_prev,
                              lock_range, enabled), list(terms)

    try:
        ins = [variable("Input", k, False) for k in range(1, n_in + 1)]
        outs = [variable("Output", k, True) for k in range(1, n_out + 1)]
    except FuzzyError:
        raise
    inputs = [v for v, _ in ins]
    outputs = [v for v, _ in outs]
    rules = []
    rule_lines = byname["Rules"][2] if "Rules" in byname else []
    for n, line in rule_lines:
        rules.append(_rule(line, where, n, inputs, outputs, [t for _, t in ins],
                           [t for _, t in outs]))
    if "NumRules" in sysv:
        c = _count(sval("NumRules"), where, line_of("NumRules"), "NumRules")
        if c != len(rules):
            raise _err(where, line_of("NumRules"), f"NumRules={c} but [Rules] has {len(rules)} "
                       "rules")
    if not rules:
        raise _err(where, byname["Rules"][1] if "Rules" in byname else 0,
                   "no rule: a fuzzy system without rules gives only its defaults")
    block = RuleBlock("rules", rules, conjunction=conj, disjunction=disj,
                      implication=None if kind == "sugeno" else imp)
    try:
        return FuzzySystem(sval("Name", "fis"), inputs, outputs, [block])
    except FuzzyError as exc:
        raise FuzzyError(f"{where}: {exc}") from None


def _count(v, where, n, key) -> int:
    try:
        f = float(_unquote(v))
    except ValueError:
        raise _err(where, n, f"{key}={v} is not a count") from None
    if f != int(f) or f < 0:
        raise _err(where, n, f"{key}={v} is not a count")
    return int(f)


def _flag(sec, key, default, where) -> bool:
    if key not in sec:
        return default
    n, v = sec[key]
    try:
        return float(_unquote(v)) == 1.0
    except ValueError:
        raise _err(where, n, f"{key}={v} is not 0 or 1") from None


def _term(raw, where, n, section, i, n_in):
    from toolbox.control.fuzzy.module import FuzzyError

    m = re.fullmatch(r"'([^']*)'\s*:\s*'([^']*)'\s*,\s*\[(.*)\]", raw.strip())
    if not m:
        raise _err(where, n, f"[{section}] MF{i}={raw} is not 'name':'type',[parameters]")
    name, typ, body = m.group(1), m.group(2), m.group(3)
    if typ not in MATLAB:
        raise _err(where, n, f"[{section}] MF{i} '{name}' is a '{typ}', which is no membership "
                   "function the toolbox knows (MATLAB's: trimf, trapmf, gaussmf, gauss2mf, "
                   "gbellmf, sigmf, dsigmf, psigmf, smf, zmf, pimf, linsmf, linzmf, constant, "
                   "linear; fuzzylite's: rampmf, rectmf, cosinemf, concavemf, spikemf, "
                   "binarymf, discretemf, function)")
    kind, order = MATLAB[typ]
    try:
        if kind == "Function":
            return make_term(kind, name, body.strip())
        vals = [float(v) for v in body.replace(",", " ").split()]
        if kind == "Linear" and len(vals) not in (n_in, n_in + 1):
            raise FuzzyError(f"a linear output takes {n_in + 1} coefficients (one per input "
                             f"and a constant), not {len(vals)}")
        if order is not None:
            if len(vals) not in (len(order), len(order) + 1):
                raise FuzzyError(f"{typ} takes {len(order)} parameters, not {len(vals)}")
            extra = vals[len(order):]
            vals = [vals[j] for j in order] + extra
        return make_term(kind, name, vals)
    except (ValueError, FuzzyError) as exc:
        raise _err(where, n, f"[{section}] MF{i} '{name}': {exc}") from None


def _code(tok, where, n, var, terms, output):
    try:
        code = float(tok)
    except ValueError:
        raise _err(where, n, f"'{tok}' is not a term index") from None
    if code == 0:
        return None
    neg = code < 0
    a = abs(code)
    index = int(math.floor(a + 1e-9)) - 1
    frac = a - math.floor(a + 1e-9)
    hedges = ()
    if abs(frac) > 1e-6:
        if abs(frac - 0.99) < 1e-6:
            if index >= 0:
                raise _err(where, n, f"code {tok}: .99 (any) goes with no term")
            hedges = ("any",)
        else:
            for c, h in _HEDGE_CODES.items():
                if abs(frac - c) < 1e-6:
                    hedges = h
                    break
            else:
                raise _err(where, n, f"code {tok}: no hedge has the decimal {frac:.3g} (.01 "
                           "seldom, .05 somewhat, .2 very, .3 extremely, .4 very very, .99 any)")
    if hedges != ("any",) and not 0 <= index < len(terms):
        raise _err(where, n, f"code {tok} names term {index + 1} of '{var}', which has "
                   f"{len(terms)}")
    if hedges == ("any",):
        if output:
            raise _err(where, n, f"code {tok}: 'any' is no conclusion")
        return Prop(var, (("not",) if neg else ()) + ("any",), None)
    h = (("not",) if neg else ()) + hedges
    return (Conclusion(var, h, terms[index]) if output else Prop(var, h, terms[index]))


def _rule(line, where, n, inputs, outputs, in_terms, out_terms) -> Rule:
    m = re.fullmatch(r"([^,]*),([^(]*)\(\s*([^)]*)\)\s*:\s*(\S+)", line)
    if not m:
        raise _err(where, n, f"rule '{line}' is not 'i1 .. in, o1 .. om (weight) : 1|2'")
    ins, outs = m.group(1).split(), m.group(2).split()
    if len(ins) != len(inputs) or len(outs) != len(outputs):
        raise _err(where, n, f"rule '{line}' has {len(ins)} input and {len(outs)} output codes "
                   f"for {len(inputs)} inputs and {len(outputs)} outputs")
    try:
        weight = float(m.group(3))
        conn = float(m.group(4))
    except ValueError:
        raise _err(where, n, f"rule '{line}': weight and connection must be numbers") from None
    if conn not in (1.0, 2.0):
        raise _err(where, n, f"rule '{line}': connection {m.group(4)} is not 1 (AND) or 2 (OR)")
    props = [p for p in (_code(t, where, n, v.name, terms, False)
                         for t, v, terms in zip(ins, inputs, in_terms)) if p is not None]
    concl = [c for c in (_code(t, where, n, v.name, terms, True)
                         for t, v, terms in zip(outs, outputs, out_terms)) if c is not None]
    if not props:
        raise _err(where, n, f"rule '{line}' has no condition (every input code is 0)")
    if not concl:
        raise _err(where, n, f"rule '{line}' has no conclusion (every output code is 0)")
    node = props[0]
    for p in props[1:]:
        node = And(node, p) if conn == 1.0 else Or(node, p)
    return Rule(node, tuple(concl), weight)


def read_fis(path) -> FuzzySystem:
    from toolbox.control.fuzzy.formats import read_text

    p = Path(path)
    return parse_fis(read_text(p), f"'{p}'")


# ------------------------------------------------------------------ writing
def _n(x) -> str:
    x = float(x)
    if not math.isfinite(x):
        return repr(x)
    return str(int(x)) if x == int(x) and abs(x) < 1e15 else repr(x)


def _no(where, what):
    from toolbox.control.fuzzy.module import FuzzyError

    return FuzzyError(f"FIS export of '{where}': {what}, which a FIS file cannot hold; write "
                      "it as FLL or FCL")


_MATLAB_NAME = {"Triangle": "trimf", "Trapezoid": "trapmf", "Gaussian": "gaussmf",
                "GaussianProduct": "gauss2mf", "Bell": "gbellmf", "Sigmoid": "sigmf",
                "SigmoidDifference": "dsigmf", "SigmoidProduct": "psigmf", "SShape": "smf",
                "ZShape": "zmf", "PiShape": "pimf", "Rectangle": "rectmf", "Cosine": "cosinemf",
                "Concave": "concavemf", "Spike": "spikemf", "Binary": "binarymf",
                "Discrete": "discretemf", "Constant": "constant", "Linear": "linear",
                "Function": "function"}


#: how far a shoulder's flat side reaches when written as a trapmf, in ranges
_SHOULDER = 1000.0


def _mf(t, sysname, v) -> str:
    if getattr(t, "height", 1.0) != 1.0:
        raise _no(sysname, f"term '{t.name}' has a height of {t.height!r}")
    if t.kind == "Ramp" and isinstance(v, OutputVariable) and not v.defuzzifier.integral:
        typ, vals = "rampmf", (t.start, t.end)          # Tsukamoto's monotone set
    elif t.kind == "Ramp":
        # a shoulder as MATLAB's trapmf (every MATLAB reads it), its flat side a
        # thousand ranges long: MATLAB does not bound inputs, and beyond the
        # range the shoulder must stay 1 as the ramp does
        far = _SHOULDER * max(v.hi - v.lo, 1.0)
        if t.start < t.end:
            typ, vals = "trapmf", (t.start, t.end, max(t.end, v.hi) + far, max(t.end, v.hi) + far)
        elif t.start > t.end:
            typ, vals = "trapmf", (min(t.end, v.lo) - far, min(t.end, v.lo) - far, t.end, t.start)
        else:
            typ, vals = "rampmf", (t.start, t.end)
    elif t.kind == "Discrete" and all(y == 1.0 for _, y in t.xy):
        far = _SHOULDER * max(v.hi - v.lo, 1.0)              # 1 everywhere
        typ, vals = "trapmf", (v.lo - far, v.lo - far, v.hi + far, v.hi + far)
    elif t.kind == "Function":
        if "]" in t.formula:
            raise _no(sysname, f"the formula of '{t.name}' has a ']'")
        return f"'{t.name}':'function',[{t.formula}]"
    else:
        typ = _MATLAB_NAME[t.kind]
        p = t.params()
        order = MATLAB[typ][1]
        if order is None:
            vals = p
        else:                          # MATLAB's order: invert the mapping
            vals = [0.0] * len(order)
            for fl_i, m_i in enumerate(order):
                vals[m_i] = p[fl_i]
    return f"'{t.name}':'{typ}',[{' '.join(_n(v) for v in vals)}]"


_ENCODE = {(): 0.0, ("seldom",): 0.01, ("somewhat",): 0.05, ("very",): 0.2,
           ("extremely",): 0.3, ("very", "very"): 0.4}


def _encode(index, hedges, sysname, what) -> str:
    neg = False
    h = tuple(hedges)
    if h[:1] == ("not",):
        neg, h = True, h[1:]
    if h == ("any",):
        code = 0.99
    elif h in _ENCODE:
        code = index + _ENCODE[h]
    else:
        raise _no(sysname, f"{what} has the hedges '{' '.join(hedges)}'")
    s = _n(code) if code == int(code) else f"{code:.2f}".rstrip("0")
    return ("-" if neg else "") + s


def fis_text(system: FuzzySystem, name: str | None = None) -> str:
    """The FIS text of ``system`` (refusing what FIS cannot hold)."""
    sn = name or system.name
    blocks = [b for b in system.blocks]
    if len({(b.conjunction, b.disjunction, b.implication, b.activation.kind) for b in blocks}) > 1:
        raise _no(sn, "its rule blocks use different operators")
    b0 = blocks[0]
    if b0.activation.kind != "General":
        raise _no(sn, f"rule block '{b0.name}' activates by {b0.activation.kind}")
    if not all(b.enabled for b in blocks):
        raise _no(sn, "a rule block is disabled")
    outs = system.outputs
    kinds = {o.defuzzifier.kind for o in outs}
    if len(kinds) > 1:
        raise _no(sn, f"its outputs defuzzify differently ({', '.join(sorted(kinds))})")
    aggs = {o.aggregation for o in outs if o.defuzzifier.integral}
    if len(aggs) > 1:
        raise _no(sn, f"its outputs aggregate differently ({', '.join(sorted(aggs))})")
    dz = outs[0].defuzzifier.kind
    weighted = not outs[0].defuzzifier.integral
    sugeno = weighted and all(system.output_kind(o.name) == "takagi-sugeno" for o in outs) and \
        all(t.kind in ("Constant", "Linear") for o in outs for t in o.terms.values())
    rev_t = {v: k for k, v in _TNORM.items()}
    rev_s = {v: k for k, v in _SNORM.items()}

    def name_of(table, v, what, default):
        if v is None:
            return default
        if v not in table:
            raise _no(sn, f"its {what} is {v}")
        return table[v]

    lines = ["[System]", f"Name='{sn}'", f"Type='{'sugeno' if sugeno else 'mamdani'}'",
             "Version=2.0", f"NumInputs={len(system.inputs)}", f"NumOutputs={len(outs)}",
             f"NumRules={len(system.rules())}",
             f"AndMethod='{name_of(rev_t, b0.conjunction, 'conjunction', 'min')}'",
             f"OrMethod='{name_of(rev_s, b0.disjunction, 'disjunction', 'max')}'",
             f"ImpMethod='{name_of(rev_t, b0.implication, 'implication', 'prod')}'",
             f"AggMethod='{name_of(rev_s, aggs.pop() if aggs else None, 'aggregation', 'sum')}'",
             f"DefuzzMethod='{ {v: k for k, v in _DEFUZZ.items()}[dz] }'", ""]
    for k, v in enumerate(system.inputs, start=1):
        if v.lock_range and not _lock_is_idle(v):
            raise _no(sn, f"input '{v.name}' is bounded to its range (lock-range)")
        lines += [f"[Input{k}]", f"Name='{v.name}'", f"Range=[{_n(v.lo)} {_n(v.hi)}]",
                  *([] if v.enabled else ["Enabled=0"]), f"NumMFs={len(v.terms)}"]
        lines += [f"MF{i}={_mf(t, sn, v)}" for i, t in enumerate(v.terms.values(), start=1)]
        lines.append("")
    for k, o in enumerate(outs, start=1):
        extra = []
        if not (o.default == o.mid or (math.isnan(o.default) and False)):
            extra.append(f"Default={_n(o.default) if math.isfinite(o.default) else repr(o.default)}")
        if o.lock_previous:
            extra.append("LockPrevious=1")
        if o.lock_range:
            extra.append("LockRange=1")
        if not o.enabled:
            extra.append("Enabled=0")
        lines += [f"[Output{k}]", f"Name='{o.name}'", f"Range=[{_n(o.lo)} {_n(o.hi)}]",
                  *extra, f"NumMFs={len(o.terms)}"]
        lines += [f"MF{i}={_mf(t, sn, o)}" for i, t in enumerate(o.terms.values(), start=1)]
        lines.append("")
    lines.append("[Rules]")
    in_pos = {v.name: i for i, v in enumerate(system.inputs)}
    out_pos = {v.name: i for i, v in enumerate(outs)}
    for r in system.rules():
        props, conn = _flat(r.antecedent, sn, r)
        codes = ["0"] * len(system.inputs)
        for p in props:
            if p.variable not in in_pos:
                raise _no(sn, f"rule '{r.text()}' reads the output '{p.variable}' (a chained "
                          "system)")
            i = in_pos[p.variable]
            if codes[i] != "0":
                raise _no(sn, f"rule '{r.text()}' names '{p.variable}' twice")
            terms = list(system.inputs[i].terms)
            idx = terms.index(p.term) + 1 if p.term is not None else 0
            codes[i] = _encode(idx, p.hedges, sn, f"rule '{r.text()}'")
        ocodes = ["0"] * len(outs)
        for c in r.conclusions:
            i = out_pos[c.variable]
            if ocodes[i] != "0":
                raise _no(sn, f"rule '{r.text()}' concludes on '{c.variable}' twice")
            ocodes[i] = _encode(list(outs[i].terms).index(c.term) + 1, c.hedges, sn,
                                f"rule '{r.text()}'")
        lines.append(f"{' '.join(codes)}, {' '.join(ocodes)} ({_n(r.weight)}) : {conn}")
    return "\n".join(lines) + "\n"


def _lock_is_idle(v) -> bool:
    """Bounding the input to its range changes nothing: every term is flat
    beyond the range at its value on the range's end (shoulders, sets that
    are 0 there)."""
    for t in v.terms.values():
        segs = t.segments()
        if segs is None:
            return False
        at_lo, at_hi = float(t.mu(v.lo)), float(t.mu(v.hi))
        for x0, x1, y0, y1 in segs:
            if x0 < v.lo and not (y0 == y1 == at_lo):
                return False
            if x1 > v.hi and not (y0 == y1 == at_hi):
                return False
    return True


def _flat(node, sn, r):
    """The propositions of a condition that is one AND or one OR of them."""
    if isinstance(node, Prop):
        return [node], 1
    if isinstance(node, Not):
        raise _no(sn, f"rule '{r.text()}' negates a compound condition")
    kind = type(node)
    props = []

    def walk(n):
        if isinstance(n, Prop):
            props.append(n)
        elif type(n) is kind:
            walk(n.left)
            walk(n.right)
        else:
            raise _no(sn, f"rule '{r.text()}' mixes AND and OR")
    walk(node)
    return props, 1 if kind is And else 2


def write_fis(system: FuzzySystem, path, name: str | None = None) -> Path:
    from toolbox.files import atomic_write

    return atomic_write(path, fis_text(system, name))
