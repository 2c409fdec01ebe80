"""IEC 61131-7 Fuzzy Control Language, with fuzzylite's and jFuzzyLogic's dialects.

::

    FUNCTION_BLOCK tipper
    VAR_INPUT  service : REAL; END_VAR
    VAR_OUTPUT tip : REAL; END_VAR
    FUZZIFY service
        RANGE := (0 .. 10);
        TERM poor := (0, 1) (4, 0);              (* points, IEC *)
        TERM good := Gaussian 5 1.5;            (* fuzzylite's terms; jFuzzyLogic's gauss *)
    END_FUZZIFY
    DEFUZZIFY tip
        TERM cheap := Triangle 0 5 10;
        METHOD : COG;                           (* COG COA LM RM MM COGS COGSS *)
        ACCU : MAX;
        DEFAULT := 15 | NC;                     (* NC: keep the previous value *)
        LOCK : RANGE;
    END_DEFUZZIFY
    RULEBLOCK rules
        AND : MIN;  OR : MAX;  ACT : MIN;       (* ACCU may stand here too *)
        RULE 1 : IF service IS poor OR food IS rancid THEN tip IS cheap;
        RULE 2 : if service is good then tip is average with 0.5
    END_RULEBLOCK
    END_FUNCTION_BLOCK

Keywords in any case; names as written. Statements end at ``;`` or at the
end of the line (fuzzylite writes its rules without ``;``); a statement
that does not start with a keyword continues the previous one. Comments
``(* *)``, ``//``, ``#``. Several ``RULEBLOCK``\\s, ``WITH`` weights, ``NOT``
before a condition, hedges, ``ENABLED``, and ``LOCK : RANGE`` on inputs too
(an extension of fuzzylite's output form). Where only AND or only OR is
given, the other is its De Morgan dual (IEC). Reading is strict: a
statement the language does not have, a term or rule that does not parse,
a file with no rule, is an error naming the line. The integral
defuzzifiers' resolution (a setting of fuzzylite's sampling, not of the
system) is not in the file: it reads as fuzzylite's default, 100.
"""
from __future__ import annotations

import math
import re
from pathlib import Path

from toolbox.control.fuzzy.rules import RuleBlock, parse_rule
from toolbox.control.fuzzy.system import Defuzzifier, FuzzySystem, InputVariable, OutputVariable
from toolbox.control.fuzzy.terms import TERMS, Discrete, make_term

__all__ = ["read_fcl", "write_fcl", "fcl_text", "parse_fcl"]

_TNORM = {"MIN": "Minimum", "PROD": "AlgebraicProduct", "BDIF": "BoundedDifference",
          "DPROD": "DrasticProduct", "EPROD": "EinsteinProduct", "HPROD": "HamacherProduct",
          "NMIN": "NilpotentMinimum"}
_SNORM = {"MAX": "Maximum", "ASUM": "AlgebraicSum", "BSUM": "BoundedSum",
          "NSUM": "NormalizedSum", "DSUM": "DrasticSum", "ESUM": "EinsteinSum",
          "HSUM": "HamacherSum", "NMAX": "NilpotentMaximum", "SUM": "UnboundedSum"}
_DUAL = {"Minimum": "Maximum", "AlgebraicProduct": "AlgebraicSum",
         "BoundedDifference": "BoundedSum", "DrasticProduct": "DrasticSum",
         "EinsteinProduct": "EinsteinSum", "HamacherProduct": "HamacherSum",
         "NilpotentMinimum": "NilpotentMaximum"}
_METHOD = {"COG": "Centroid", "COA": "Bisector", "LM": "SmallestOfMaximum",
           "RM": "LargestOfMaximum", "MM": "MeanOfMaximum", "COGS": "WeightedAverage",
           "COGSS": "WeightedSum"}
#: jFuzzyLogic's term names: (fuzzylite kind, its parameter index of each fuzzylite one)
_JFL = {"trian": ("Triangle", (0, 1, 2)), "trape": ("Trapezoid", (0, 1, 2, 3)),
        "gauss": ("Gaussian", (0, 1)), "gbell": ("Bell", (2, 0, 1)),
        "sigm": ("Sigmoid", (1, 0)), "cosine": ("Cosine", (1, 0))}
_KEYWORDS = ("FUNCTION_BLOCK", "END_FUNCTION_BLOCK", "VAR_INPUT", "VAR_OUTPUT", "END_VAR",
             "FUZZIFY", "END_FUZZIFY", "DEFUZZIFY", "END_DEFUZZIFY", "RULEBLOCK",
             "END_RULEBLOCK", "TERM", "RANGE", "METHOD", "ACCU", "DEFAULT", "LOCK", "ENABLED",
             "AND", "OR", "ACT", "RULE")


def _err(where, n, msg):
    from toolbox.control.fuzzy.module import FuzzyError

    return FuzzyError(f"{where}, line {n}: {msg}" if n else f"{where}: {msg}")


def _statements(text: str):
    """(line, statement) pairs: comments removed, split at ';', continued
    where a line does not start with a keyword; VAR sections also keep the
    RANGE a comment gives (``x : REAL; (* RANGE(0 .. 10) *)``)."""
    ranges = {}
    for m in re.finditer(r"(\w+)\s*:\s*REAL\s*;\s*\(\*\s*RANGE\s*\(([^)]*)\)\s*\*\)", text,
                         re.I):
        ranges[m.group(1)] = m.group(2)

    def blank(m):                      # keep the line count of a block comment
        return "\n" * m.group(0).count("\n")
    text = re.sub(r"\(\*.*?\*\)", blank, text, flags=re.S)
    out = []                           # (line, statement, closed by ';')
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("//")[0]
        if line.strip().startswith("#"):
            continue
        parts = line.split(";")
        for i, part in enumerate(parts):
            st = part.strip()
            if not st:
                continue
            closed = i < len(parts) - 1
            first = re.match(r"[A-Za-z_]+", st)
            head = first.group(0).upper() if first else ""
            starts = head in _KEYWORDS and (head not in ("AND", "OR") or
                                            re.match(r"(AND|OR)\s*:", st, re.I))
            if out and not out[-1][2] and not starts and \
                    not re.match(r"\w[\w.]*\s*:\s*\w+$", st):
                out[-1] = (out[-1][0], out[-1][1] + " " + st, closed)
            else:
                out.append((n, st, closed))
    return [(n, s) for n, s, _ in out], ranges


def parse_fcl(text: str, where: str = "FCL") -> FuzzySystem:
    """The system an FCL text describes (errors name ``where`` and the line)."""
    from toolbox.control.fuzzy.module import FuzzyError

    stmts, comment_ranges = _statements(text)
    name = "fcl"
    inputs, outputs = [], []
    declared_in, declared_out = [], []
    fuzz, defuzz = {}, {}
    blocks = []
    block = None                       # (kind, name, line, [(line, stmt)])
    for n, st in stmts:
        head = st.split()[0].upper()
        rest = st[len(st.split()[0]):].strip()
        if block is None:
            if head == "FUNCTION_BLOCK":
                name = rest or name
            elif head == "END_FUNCTION_BLOCK":
                continue
            elif head in ("VAR_INPUT", "VAR_OUTPUT", "FUZZIFY", "DEFUZZIFY", "RULEBLOCK"):
                block = (head, rest, n, [])
            else:
                raise _err(where, n, f"'{st}' is outside every block (FUNCTION_BLOCK, VAR_INPUT, "
                           "VAR_OUTPUT, FUZZIFY, DEFUZZIFY, RULEBLOCK)")
            continue
        kind = block[0]
        end = "END_VAR" if kind.startswith("VAR") else f"END_{kind}"
        if head == end:
            _, bname, n0, items = block
            if kind == "VAR_INPUT":
                declared_in += _declarations(items, where)
            elif kind == "VAR_OUTPUT":
                declared_out += _declarations(items, where)
            elif kind == "FUZZIFY":
                fuzz[bname] = (n0, items)
            elif kind == "DEFUZZIFY":
                defuzz[bname] = (n0, items)
            else:
                blocks.append((bname, n0, items))
            block = None
            continue
        if head in ("VAR_INPUT", "VAR_OUTPUT", "FUZZIFY", "DEFUZZIFY", "RULEBLOCK",
                    "FUNCTION_BLOCK"):
            raise _err(where, n, f"{head} inside {kind}: {end} is missing")
        block[3].append((n, st))
    if block is not None:
        raise _err(where, block[2], f"{block[0]} {block[1]} has no END")
    for v in declared_in:
        if v not in fuzz:
            raise _err(where, 0, f"input '{v}' has no FUZZIFY block")
    for v in declared_out:
        if v not in defuzz:
            raise _err(where, 0, f"output '{v}' has no DEFUZZIFY block")
    for v, (n0, _) in fuzz.items():
        if v not in declared_in:
            raise _err(where, n0, f"FUZZIFY {v}: '{v}' is not in VAR_INPUT")
    for v, (n0, _) in defuzz.items():
        if v not in declared_out:
            raise _err(where, n0, f"DEFUZZIFY {v}: '{v}' is not in VAR_OUTPUT")
    accu_from_blocks = {}
    for v in declared_in:
        inputs.append(_variable(v, *fuzz[v], False, where, comment_ranges.get(v)))
    outs = []
    for v in declared_out:
        outs.append(_variable(v, *defuzz[v], True, where, comment_ranges.get(v)))
    variables = {x.name: list(x.terms) for x in (*inputs, *[o for o, _ in outs])}
    out_names = {o.name for o, _ in outs}
    rbs = []
    for bname, _line, items in blocks:
        b = RuleBlock(bname)
        accu = None
        for n, st in items:
            head = st.split()[0].upper()
            try:
                if head in ("AND", "OR", "ACT", "ACCU"):
                    val = _value(st, ":")
                    if head in ("AND", "ACT"):
                        setattr(b, "conjunction" if head == "AND" else "implication",
                                _norm(val, _TNORM, "T-norm"))
                    elif head == "OR":
                        b.disjunction = _norm(val, _SNORM, "S-norm")
                    else:
                        accu = _norm(val, _SNORM, "S-norm")
                elif head == "ENABLED":
                    b.enabled = _bool(_value(st, ":"))
                elif head == "RULE":
                    m = re.match(r"RULE\s*([^:]*):(.*)$", st, re.I | re.S)
                    if not m:
                        raise ValueError("expected 'RULE n : IF ... THEN ...'")
                    b.rules.append(parse_rule(m.group(2), variables, out_names,
                                              keywords_any_case=True,
                                              where=f"RULE {m.group(1).strip()}"))
                else:
                    raise ValueError(f"'{st.split()[0]}' is not a statement of a RULEBLOCK "
                                     "(AND, OR, ACT, ACCU, ENABLED, RULE)")
            except (ValueError, FuzzyError) as exc:
                raise _err(where, n, f"RULEBLOCK {bname}: {exc}") from None
        if b.conjunction and not b.disjunction:
            b.disjunction = _DUAL.get(b.conjunction)
        if b.disjunction and not b.conjunction:
            b.conjunction = {v: k for k, v in _DUAL.items()}.get(b.disjunction)
        if accu:
            for r in b.rules:
                for c in r.conclusions:
                    accu_from_blocks.setdefault(c.variable, accu)
        rbs.append(b)
    outputs = []
    for o, explicit in outs:
        if not explicit and o.name in accu_from_blocks:
            o.aggregation = accu_from_blocks[o.name]
        outputs.append(o)
    if not any(b.rules for b in rbs):
        raise _err(where, blocks[-1][1] if blocks else 0, "no rule: a fuzzy system without "
                   "rules gives only its defaults (RULEBLOCK ... RULE 1 : IF ... THEN ...)")
    try:
        return FuzzySystem(name, inputs, outputs, rbs)
    except FuzzyError as exc:
        raise FuzzyError(f"{where}: {exc}") from None


def _declarations(items, where) -> list:
    names = []
    for n, st in items:
        m = re.fullmatch(r"(\w[\w.]*)\s*:\s*REAL", st, re.I)
        if not m:
            raise _err(where, n, f"'{st}' is not 'NAME : REAL'")
        names.append(m.group(1))
    return names


def _value(st: str, sep: str) -> str:
    key, s, v = st.partition(sep)
    if not s:
        raise ValueError(f"expected '{st.split()[0]} {sep} value'")
    return v.strip().lstrip("=").strip() if sep == ":=" else v.strip()


def _norm(v: str, table: dict, what: str) -> str | None:
    u = v.strip()
    if u.upper() in ("NONE", ""):
        return None
    if u.upper() in table:
        return table[u.upper()]
    if u in table.values():
        return u
    raise ValueError(f"{what} '{v}' is not one of " + ", ".join(table))


def _bool(v: str) -> bool:
    if v.strip().upper() not in ("TRUE", "FALSE"):
        raise ValueError(f"'{v}' is not TRUE or FALSE")
    return v.strip().upper() == "TRUE"


def _range(v: str):
    m = re.fullmatch(r"\(?\s*([-+\w.]+)\s*\.\.\s*([-+\w.]+)\s*\)?", v.strip())
    if not m:
        raise ValueError(f"RANGE '{v}' is not (lo .. hi)")
    return float(m.group(1)), float(m.group(2))


def _term(tname: str, body: str):
    body = body.strip()
    if body.startswith("("):           # IEC points
        pairs = re.findall(r"\(\s*([^,()]+?)\s*,\s*([^,()]+?)\s*\)", body)
        if not pairs or re.sub(r"\(\s*[^,()]+?\s*,\s*[^,()]+?\s*\)", "", body).strip():
            raise ValueError(f"'{body}' is not a list of points (x, y)")
        return Discrete(tname, tuple((float(a), float(b)) for a, b in pairs))
    try:
        return make_term("Constant", tname, [float(body)])   # a singleton
    except ValueError:
        pass
    parts = body.split(None, 1)
    kind, args = parts[0], parts[1] if len(parts) > 1 else ""
    canon = {k.lower(): k for k in TERMS}
    if kind.lower() in _JFL and kind not in TERMS:
        fk, order = _JFL[kind.lower()]
        vals = [float(v) for v in args.split()]
        if len(vals) != len(order):
            raise ValueError(f"{kind} takes {len(order)} parameters, not {len(vals)}")
        return make_term(fk, tname, [vals[i] for i in order])
    if kind.lower() not in canon:
        raise ValueError(f"'{kind}' is no term the toolbox knows (points (x, y), a number, or "
                         f"{', '.join(TERMS)})")
    fk = canon[kind.lower()]
    return make_term(fk, tname, args if fk == "Function" else args.split())


def _variable(vname, n0, items, output, where, comment_range):
    from toolbox.control.fuzzy.module import FuzzyError

    terms, rng = {}, None
    enabled, lock_range, lock_prev = True, False, False
    method, accu, default = None, None, math.nan
    explicit_accu = False
    for n, st in items:
        head = st.split()[0].upper()
        try:
            if head == "TERM":
                m = re.match(r"TERM\s+(\w[\w.]*)\s*:=\s*(.*)$", st, re.I | re.S)
                if not m:
                    raise ValueError("expected 'TERM name := definition'")
                if m.group(1) in terms:
                    raise ValueError(f"a second term named '{m.group(1)}'")
                terms[m.group(1)] = _term(m.group(1), m.group(2))
            elif head == "RANGE":
                rng = _range(_value(st, ":="))
            elif head == "ENABLED":
                enabled = _bool(_value(st, ":"))
            elif head == "LOCK":
                for what in _value(st, ":").replace(",", " ").split():
                    if what.upper() == "RANGE":
                        lock_range = True
                    elif what.upper() == "PREVIOUS" and output:
                        lock_prev = True
                    else:
                        raise ValueError(f"LOCK {what}: expected RANGE"
                                         + (" or PREVIOUS" if output else ""))
            elif output and head == "METHOD":
                v = _value(st, ":").upper()
                if v not in _METHOD:
                    raise ValueError(f"METHOD '{v}' is not one of " + ", ".join(_METHOD))
                method = _METHOD[v]
            elif output and head == "ACCU":
                accu = _norm(_value(st, ":"), _SNORM, "S-norm")
                explicit_accu = True
            elif output and head == "DEFAULT":
                v = _value(st, ":=")
                parts = [p.strip() for p in v.split("|")]
                for p in parts:
                    if p.upper() == "NC":
                        lock_prev = True
                    else:
                        default = float(p)
            else:
                raise ValueError(f"'{st.split()[0]}' is not a statement of a "
                                 f"{'DEFUZZIFY' if output else 'FUZZIFY'} block")
        except (ValueError, FuzzyError) as exc:
            raise _err(where, n, f"{'DEFUZZIFY' if output else 'FUZZIFY'} {vname}: {exc}") \
                from None
    if rng is None and comment_range:
        rng = _range(comment_range)
    if rng is None:
        xs = [x for t in terms.values() if isinstance(t, Discrete) for x, _ in t.xy]
        if len(xs) < 2 or min(xs) == max(xs) or any(
                not isinstance(t, Discrete) for t in terms.values() if t.kind != "Constant"):
            raise _err(where, n0, f"'{vname}' has no RANGE := (lo .. hi), and its terms do "
                       "not give one")
        rng = (min(xs), max(xs))
    try:
        if not output:
            return InputVariable(vname, rng[0], rng[1], terms, lock_range, enabled)
        if method is None:
            method = "Centroid"
        integral = method not in ("WeightedAverage", "WeightedSum")
        dz = Defuzzifier(method)
        agg = (accu or "Maximum") if integral else accu
        return OutputVariable(vname, rng[0], rng[1], terms, agg, dz, default, lock_prev,
                              lock_range, enabled), explicit_accu or not integral
    except FuzzyError as exc:
        raise _err(where, n0, str(exc)) from None


def read_fcl(path) -> FuzzySystem:
    from toolbox.control.fuzzy.formats import read_text

    p = Path(path)
    return parse_fcl(read_text(p), f"'{p}'")


# ------------------------------------------------------------------ writing
def _n(x) -> str:
    return repr(float(x))


def _no(where, what):
    from toolbox.control.fuzzy.module import FuzzyError

    return FuzzyError(f"FCL export of '{where}': {what}, which an FCL file cannot hold; write "
                      "it as FLL")


def _term_text(t, lo, hi) -> str:
    if t.kind == "Constant":
        return _n(t.value)
    if t.kind == "Discrete" and t.height == 1.0:
        return " ".join(f"({_n(x)}, {_n(y)})" for x, y in t.xy)
    if t.kind == "Function":
        return f"Function {t.formula}"
    return f"{t.kind} " + " ".join(_n(p) for p in t.params())


def fcl_text(system: FuzzySystem, name: str | None = None) -> str:
    """The FCL text of ``system`` (fuzzylite's dialect of IEC 61131-7)."""
    sn = name or system.name
    rev_t = {v: k for k, v in _TNORM.items()}
    rev_s = {v: k for k, v in _SNORM.items()}
    rev_m = {v: k for k, v in _METHOD.items()}
    lines = [f"FUNCTION_BLOCK {sn}", "", "VAR_INPUT"]
    lines += [f"    {v.name} : REAL;" for v in system.inputs]
    lines += ["END_VAR", "", "VAR_OUTPUT"]
    lines += [f"    {v.name} : REAL;" for v in system.outputs]
    lines += ["END_VAR", ""]
    for v in system.inputs:
        lines += [f"FUZZIFY {v.name}", f"    RANGE := ({_n(v.lo)} .. {_n(v.hi)});"]
        lines += [f"    TERM {t.name} := {_term_text(t, v.lo, v.hi)};" for t in v.terms.values()]
        if v.lock_range:
            lines.append("    LOCK : RANGE;")
        if not v.enabled:
            lines.append("    ENABLED : FALSE;")
        lines += ["END_FUZZIFY", ""]
    for o in system.outputs:
        d = o.defuzzifier
        if not d.integral and d.type != "Automatic":
            try:
                auto = system._weighted_type(OutputVariable(o.name, o.lo, o.hi, o.terms, None,
                                                            Defuzzifier(d.kind)))
            except Exception:
                auto = None
            if auto != d.type:
                raise _no(sn, f"output '{o.name}' is weighted as {d.type} against its terms")
        lines += [f"DEFUZZIFY {o.name}", f"    RANGE := ({_n(o.lo)} .. {_n(o.hi)});"]
        lines += [f"    TERM {t.name} := {_term_text(t, o.lo, o.hi)};" for t in o.terms.values()]
        lines.append(f"    METHOD : {rev_m[d.kind]};")
        if o.aggregation:
            lines.append(f"    ACCU : {rev_s[o.aggregation]};")
        lines.append(f"    DEFAULT := {_n(o.default)}{' | NC' if o.lock_previous else ''};")
        if o.lock_range:
            lines.append("    LOCK : RANGE;")
        if not o.enabled:
            lines.append("    ENABLED : FALSE;")
        lines += ["END_DEFUZZIFY", ""]
    for b in system.blocks:
        if b.activation.kind != "General":
            raise _no(sn, f"rule block '{b.name}' activates by {b.activation.text()}")
        lines.append(f"RULEBLOCK {b.name}".rstrip())
        if not b.enabled:
            lines.append("    ENABLED : FALSE;")
        lines += [f"    AND : {rev_t[b.conjunction] if b.conjunction else 'NONE'};",
                  f"    OR : {rev_s[b.disjunction] if b.disjunction else 'NONE'};",
                  f"    ACT : {rev_t[b.implication] if b.implication else 'NONE'};"]
        for k, r in enumerate(b.rules, start=1):
            lines.append(f"    RULE {k} : {r.text()};")
        lines += ["END_RULEBLOCK", ""]
    lines.append("END_FUNCTION_BLOCK")
    return "\n".join(lines) + "\n"


def write_fcl(system: FuzzySystem, path, name: str | None = None) -> Path:
    from toolbox.files import atomic_write

    return atomic_write(path, fcl_text(system, name))
