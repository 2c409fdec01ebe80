"""The fuzzylite language (FLL): the whole of it, read and written.

Sections ``Engine:``, ``InputVariable:``, ``OutputVariable:``,
``RuleBlock:``, each followed by its ``key: value`` lines (``description``,
``enabled``, ``range``, ``lock-range``, ``term``; outputs also
``aggregation``, ``defuzzifier``, ``default``, ``lock-previous``; rule
blocks ``conjunction``, ``disjunction``, ``implication``, ``activation``,
``rule``); ``#`` starts a comment; ``none`` is no operator. Reading is
strict: a line that is not part of the language, a term or a rule that does
not parse, is an error naming the file and the line, so nothing is dropped.
Numbers are written with every digit (``repr``), so a system read back is
the same.
"""
from __future__ import annotations

import math
from pathlib import Path

from toolbox.control.fuzzy.rules import Activation, And, Not, Or, RuleBlock, parse_rule
from toolbox.control.fuzzy.system import WEIGHTED, Defuzzifier, FuzzySystem, InputVariable, OutputVariable
from toolbox.control.fuzzy.terms import make_term

__all__ = ["read_fll", "write_fll", "fll_text", "parse_fll"]

_SECTIONS = ("Engine", "InputVariable", "OutputVariable", "RuleBlock")
_KEYS = {"Engine": {"description"},
         "InputVariable": {"description", "enabled", "range", "lock-range", "term"},
         "OutputVariable": {"description", "enabled", "range", "lock-range", "term",
                            "aggregation", "defuzzifier", "default", "lock-previous"},
         "RuleBlock": {"description", "enabled", "conjunction", "disjunction", "implication",
                       "activation", "rule"}}


def _err(where, n, msg):
    from toolbox.control.fuzzy.module import FuzzyError

    return FuzzyError(f"{where}, line {n}: {msg}")


def _num(s: str) -> float:
    return float(s)


def parse_fll(text: str, where: str = "FLL") -> FuzzySystem:
    """The system an FLL text describes (errors name ``where`` and the line)."""
    from toolbox.control.fuzzy.module import FuzzyError

    sections = []                      # (kind, name, line, [(line, key, value)])
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#")[0].strip()
        if not line:
            continue
        key, sep, value = line.partition(":")
        key, value = key.strip(), value.strip()
        if not sep:
            raise _err(where, n, f"'{line}' is not 'key: value'")
        if key in _SECTIONS:
            sections.append((key, value, n, []))
        elif not sections:
            raise _err(where, n, f"'{key}' comes before any section (Engine:, InputVariable:, "
                       "OutputVariable:, RuleBlock:)")
        elif key not in _KEYS[sections[-1][0]]:
            raise _err(where, n, f"'{key}' is not a key of {sections[-1][0]} (its keys: "
                       + ", ".join(sorted(_KEYS[sections[-1][0]])) + ")")
        else:
            sections[-1][3].append((n, key, value))
    name, description = "", ""
    inputs, outputs, raw_blocks = [], [], []
    for kind, sname, n0, items in sections:
        if kind == "Engine":
            name = sname
            for _n, _k, v in items:
                description = v
            continue
        if kind == "RuleBlock":
            raw_blocks.append((sname, n0, items))
            continue
        opts = {"range": None, "terms": {}, "enabled": True, "lock-range": False,
                "description": ""}
        if kind == "OutputVariable":
            opts.update({"aggregation": None, "defuzzifier": None, "default": math.nan,
                         "lock-previous": False})
        for n, k, v in items:
            try:
                if k == "range":
                    parts = v.split()
                    if len(parts) != 2:
                        raise ValueError("expected two numbers 'lo hi'")
                    opts["range"] = (_num(parts[0]), _num(parts[1]))
                elif k in ("enabled", "lock-range", "lock-previous"):
                    if v not in ("true", "false"):
                        raise ValueError("expected true or false")
                    opts[k] = v == "true"
                elif k == "term":
                    parts = v.split(None, 2)
                    if len(parts) < 2:
                        raise ValueError("expected 'NAME Kind parameters'")
                    tname, tkind = parts[0], parts[1]
                    args = parts[2] if len(parts) > 2 else ""
                    term = make_term(tkind, tname, args if tkind == "Function" else args.split())
                    if tname in opts["terms"]:
                        # a name given twice (MATLAB exports name every output set
                        # alike): every term is kept, and the name means the last one,
                        # as fuzzylite resolves it; the earlier ones are renamed
                        k = 1
                        while f"{tname}_{k}" in opts["terms"]:
                            k += 1
                        opts["terms"] = {(f"{tname}_{k}" if t == tname else t):
                                         (x.with_name(f"{tname}_{k}") if t == tname else x)
                                         for t, x in opts["terms"].items()}
                    opts["terms"][tname] = term
                elif k == "default":
                    opts["default"] = _num(v)
                elif k == "aggregation":
                    opts["aggregation"] = None if v in ("", "none") else v
                elif k == "defuzzifier":
                    opts["defuzzifier"] = _defuzzifier(v)
                elif k == "description":
                    opts["description"] = v
            except (ValueError, FuzzyError) as exc:
                raise _err(where, n, f"{kind} '{sname}': {k}: {exc}") from None
        if opts["range"] is None:
            raise _err(where, n0, f"{kind} '{sname}' has no range")
        lo, hi = opts["range"]
        try:
            if kind == "InputVariable":
                inputs.append(InputVariable(sname, lo, hi, opts["terms"], opts["lock-range"],
                                            opts["enabled"], opts["description"]))
            else:
                outputs.append(OutputVariable(sname, lo, hi, opts["terms"], opts["aggregation"],
                                              opts["defuzzifier"], opts["default"],
                                              opts["lock-previous"], opts["lock-range"],
                                              opts["enabled"], opts["description"]))
        except FuzzyError as exc:
            raise _err(where, n0, str(exc)) from None
    variables = {v.name: list(v.terms) for v in (*inputs, *outputs)}
    out_names = {o.name for o in outputs}
    blocks = []
    for bname, _line, items in raw_blocks:
        b = RuleBlock(bname)
        for n, k, v in items:
            try:
                if k == "rule":
                    b.rules.append(parse_rule(v, variables, out_names, where="rule"))
                elif k in ("conjunction", "disjunction", "implication"):
                    setattr(b, k, None if v in ("", "none") else v)
                elif k == "activation":
                    b.activation = Activation.parse(v) if v not in ("", "none") else Activation()
                elif k == "enabled":
                    if v not in ("true", "false"):
                        raise ValueError("expected true or false")
                    b.enabled = v == "true"
                elif k == "description":
                    b.description = v
            except (ValueError, FuzzyError) as exc:
                raise _err(where, n, f"RuleBlock '{bname}': {exc}") from None
        blocks.append(b)
    if not any(b.rules for b in blocks):
        n = sections[-1][2] if sections else 1
        raise _err(where, n, "no rule: a fuzzy system without rules gives only its defaults "
                   "(a RuleBlock with 'rule: if ... then ...' lines is needed)")
    try:
        return FuzzySystem(name, inputs, outputs, blocks, description)
    except FuzzyError as exc:
        raise FuzzyError(f"{where}: {exc}") from None


def _defuzzifier(v: str):
    parts = v.split()
    if not parts or parts[0] == "none":
        return None
    kind = parts[0]
    if kind in WEIGHTED:
        return Defuzzifier(kind, type=parts[1] if len(parts) > 1 else "Automatic")
    if len(parts) > 2:
        raise ValueError(f"'{v}': expected '{kind} RESOLUTION'")
    res = int(float(parts[1])) if len(parts) > 1 else 100
    return Defuzzifier(kind, resolution=res)


def read_fll(path) -> FuzzySystem:
    from toolbox.control.fuzzy.formats import read_text

    p = Path(path)
    return parse_fll(read_text(p), f"'{p}'")


def _n(x) -> str:
    return repr(float(x))


def _term_line(t) -> str:
    if t.kind == "Function":
        return f"  term: {t.name} Function {t.formula}"
    return f"  term: {t.name} {t.kind} " + " ".join(_n(p) for p in t.params())


def _check_rule(r, where):
    from toolbox.control.fuzzy.module import FuzzyError

    def walk(n):
        if isinstance(n, Not):
            raise FuzzyError(f"{where}: rule '{r.text()}' negates a compound condition, which "
                             "FLL cannot hold (it negates single propositions: 'x is not a')")
        if isinstance(n, (And, Or)):
            walk(n.left)
            walk(n.right)
    walk(r.antecedent)


def fll_text(system: FuzzySystem, name: str | None = None) -> str:
    """The FLL text of ``system``."""
    def b(v):
        return "true" if v else "false"

    lines = [f"Engine: {name or system.name}"]
    if system.description:
        lines.append(f"  description: {system.description}")
    for v in system.inputs:
        lines += [f"InputVariable: {v.name}"]
        if v.description:
            lines.append(f"  description: {v.description}")
        lines += [f"  enabled: {b(v.enabled)}", f"  range: {_n(v.lo)} {_n(v.hi)}",
                  f"  lock-range: {b(v.lock_range)}", *[_term_line(t) for t in v.terms.values()]]
    for o in system.outputs:
        d = o.defuzzifier
        dz = "none" if d is None else f"{d.kind} {d.type}" if d.kind in WEIGHTED else \
            f"{d.kind} {d.resolution}"
        lines += [f"OutputVariable: {o.name}"]
        if o.description:
            lines.append(f"  description: {o.description}")
        lines += [f"  enabled: {b(o.enabled)}", f"  range: {_n(o.lo)} {_n(o.hi)}",
                  f"  lock-range: {b(o.lock_range)}", f"  aggregation: {o.aggregation or 'none'}",
                  f"  defuzzifier: {dz}", f"  default: {_n(o.default)}",
                  f"  lock-previous: {b(o.lock_previous)}",
                  *[_term_line(t) for t in o.terms.values()]]
    for blk in system.blocks:
        lines += [f"RuleBlock: {blk.name}"]
        if blk.description:
            lines.append(f"  description: {blk.description}")
        lines += [f"  enabled: {b(blk.enabled)}", f"  conjunction: {blk.conjunction or 'none'}",
                  f"  disjunction: {blk.disjunction or 'none'}",
                  f"  implication: {blk.implication or 'none'}",
                  f"  activation: {blk.activation.text()}"]
        for r in blk.rules:
            _check_rule(r, f"FLL export of '{system.name}'")
            lines.append(f"  rule: {r.text()}")
    return "\n".join(lines) + "\n"


def write_fll(system: FuzzySystem, path, name: str | None = None) -> Path:
    from toolbox.files import atomic_write

    return atomic_write(path, fll_text(system, name))
