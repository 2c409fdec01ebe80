"""Rules as expression trees, their text, and the rule blocks.

A rule is ``if ANTECEDENT then CONCLUSION [and CONCLUSION]* [with WEIGHT]``.
The antecedent is a tree of :class:`Prop` (``variable is [hedge]* term``,
or ``variable is [hedge]* any``), :class:`And`, :class:`Or` and
:class:`Not` (a negated sub-expression, as IEC 61131-7 writes ``NOT (...)``),
with ``and`` binding tighter than ``or`` and parentheses; a proposition may
name an output variable (a chained system: the degree to which that output
is already the term). Hedges: ``not``, ``seldom``, ``somewhat``, ``very``,
``extremely``, ``any``. Keywords are lower-case in FLL; :func:`parse_rule`
takes any case when ``keywords_any_case`` (FCL).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from toolbox.control.fuzzy.norms import HEDGES

__all__ = ["Prop", "And", "Or", "Not", "Conclusion", "Rule", "RuleBlock", "Activation",
           "parse_rule", "ACTIVATIONS"]


@dataclass(frozen=True)
class Prop:
    """``variable is [hedges] term``; ``term`` None for ``any`` (the last hedge)."""

    variable: str
    hedges: tuple = ()
    term: str | None = None

    def text(self) -> str:
        return " ".join([self.variable, "is", *self.hedges, *([self.term] if self.term else [])])


@dataclass(frozen=True)
class And:
    left: object
    right: object


@dataclass(frozen=True)
class Or:
    left: object
    right: object


@dataclass(frozen=True)
class Not:
    arg: object


@dataclass(frozen=True)
class Conclusion:
    variable: str
    hedges: tuple = ()
    term: str = ""

    def text(self) -> str:
        return " ".join([self.variable, "is", *self.hedges, self.term])


def _text(node, parent=None) -> str:
    if isinstance(node, Prop):
        return node.text()
    if isinstance(node, Not):
        return f"not ({_text(node.arg)})"
    op = "and" if isinstance(node, And) else "or"
    left = _text(node.left, node)
    right = _text(node.right, node)
    # and binds tighter than or; both associate to the left
    if isinstance(node.right, (And, Or)) and (type(node.right) is type(node) or
                                               isinstance(node, And)):
        right = f"({right})"
    if isinstance(node.left, Or) and isinstance(node, And):
        left = f"({left})"
    return f"{left} {op} {right}"


@dataclass(frozen=True)
class Rule:
    antecedent: object
    conclusions: tuple
    weight: float = 1.0

    def text(self, weight_digits: int | None = None) -> str:
        s = f"if {_text(self.antecedent)} then " + " and ".join(c.text() for c in
                                                                 self.conclusions)
        if self.weight != 1.0:
            s += f" with {self.weight!r}"
        return s

    def propositions(self) -> list:
        out = []

        def walk(n):
            if isinstance(n, Prop):
                out.append(n)
            elif isinstance(n, Not):
                walk(n.arg)
            else:
                walk(n.left)
                walk(n.right)
        walk(self.antecedent)
        return out


#: activation method -> its parameters and their defaults
ACTIVATIONS = {"General": (), "Proportional": (), "First": ("rules", "threshold"),
               "Last": ("rules", "threshold"), "Highest": ("rules",), "Lowest": ("rules",),
               "Threshold": ("comparator", "threshold")}
_COMPARATORS = ("<", "<=", "==", "!=", ">=", ">")


@dataclass(frozen=True)
class Activation:
    """How a rule block's rules are activated (fuzzylite's activation methods):
    ``General`` (every rule), ``First``/``Last`` (the first or last ``rules``
    rules whose degree is at least ``threshold``), ``Highest``/``Lowest``
    (the ``rules`` rules of highest/lowest degree), ``Proportional`` (degrees
    divided by their sum), ``Threshold`` (rules whose degree compares to
    ``threshold`` by ``comparator``)."""

    kind: str = "General"
    rules: int = 1
    threshold: float = 0.0
    comparator: str = ">="

    def __post_init__(self):
        from toolbox.control.fuzzy.module import FuzzyError

        if self.kind not in ACTIVATIONS:
            raise FuzzyError(f"unknown activation method '{self.kind}'; the methods are "
                             + ", ".join(ACTIVATIONS))
        if self.comparator not in _COMPARATORS:
            raise FuzzyError(f"activation Threshold: comparator '{self.comparator}' is not "
                             "one of " + " ".join(_COMPARATORS))
        if self.rules < 0:
            raise FuzzyError(f"activation {self.kind}: the number of rules must be >= 0")

    def text(self) -> str:
        """The FLL form (``First 2 0.500``)."""
        if self.kind in ("First", "Last"):
            return f"{self.kind} {self.rules} {self.threshold!r}"
        if self.kind in ("Highest", "Lowest"):
            return f"{self.kind} {self.rules}"
        if self.kind == "Threshold":
            return f"Threshold {self.comparator} {self.threshold!r}"
        return self.kind

    @classmethod
    def parse(cls, text: str) -> Activation:
        from toolbox.control.fuzzy.module import FuzzyError

        parts = text.split()
        if not parts:
            return cls()
        kind, args = parts[0], parts[1:]
        try:
            if kind in ("First", "Last"):
                return cls(kind, int(float(args[0])) if args else 1,
                           float(args[1]) if len(args) > 1 else 0.0)
            if kind in ("Highest", "Lowest"):
                return cls(kind, int(float(args[0])) if args else 1)
            if kind == "Threshold":
                return cls(kind, threshold=float(args[1]) if len(args) > 1 else 0.0,
                           comparator=args[0] if args else ">=")
        except (ValueError, IndexError):
            raise FuzzyError(f"activation '{text}': expected {kind} "
                             + " ".join(ACTIVATIONS.get(kind, ()))) from None
        if args:
            raise FuzzyError(f"activation '{text}': {kind} takes no parameters")
        return cls(kind)


@dataclass
class RuleBlock:
    """Rules and the operators they use: ``conjunction`` (and), ``disjunction``
    (or), ``implication`` (a T-norm; None for Takagi-Sugeno and Tsukamoto
    outputs, which do not use it) and the :class:`Activation` method."""

    name: str = ""
    rules: list = field(default_factory=list)
    conjunction: str | None = None
    disjunction: str | None = None
    implication: str | None = None
    activation: Activation = field(default_factory=Activation)
    enabled: bool = True
    description: str = ""


# ------------------------------------------------------------------- parsing
_TOK = re.compile(r"\s*(\(|\)|[^\s()]+)")


def parse_rule(text: str, variables: dict, outputs: set, *, keywords_any_case: bool = False,
               where: str = "rule") -> Rule:
    """The rule ``text``: ``variables`` maps each variable name to its term
    names, ``outputs`` the output variables' names (only they may follow
    ``then``). Errors name ``where`` and say what was expected."""
    from toolbox.control.fuzzy.module import FuzzyError

    def fail(msg):
        raise FuzzyError(f"{where}: '{text.strip()}': {msg}")

    body = text.split("#")[0].strip()
    if keywords_any_case:
        body = body.rstrip(";").strip()
    body = body.replace(",", " , ")
    toks = _TOK.findall(body)
    if not toks:
        fail("is empty")

    def kw(tok):
        return tok.lower() if keywords_any_case else tok

    if kw(toks[0]) != "if":
        fail(f"expected 'if', found '{toks[0]}'")
    try:
        then = next(i for i, t in enumerate(toks) if kw(t) == "then")
    except StopIteration:
        fail("has no 'then'")
    ante, rest = toks[1:then], toks[then + 1:]
    weight = 1.0
    withs = [i for i, t in enumerate(rest) if kw(t) == "with"]
    if withs:
        w = rest[withs[0] + 1:]
        if len(w) != 1:
            fail("expected one number after 'with'")
        try:
            weight = float(w[0])
        except ValueError:
            fail(f"the weight '{w[0]}' is not a number")
        if not math.isfinite(weight):
            fail(f"the weight {weight} is not finite")
        rest = rest[:withs[0]]
    if not ante:
        fail("has no antecedent")
    if not rest:
        fail("has no conclusion")
    pos = [0]

    def peek():
        return ante[pos[0]] if pos[0] < len(ante) else None

    def take():
        t = peek()
        pos[0] += 1
        return t

    def proposition():
        var = take()
        if var is None:
            fail("expected a variable at the end")
        if var not in variables:
            fail(f"'{var}' is not a variable of the system (its variables: "
                 + ", ".join(variables) + ")")
        t = take()
        if t is None or kw(t) != "is":
            fail(f"expected 'is' after '{var}', found '{t if t is not None else 'the end'}'")
        hedges = []
        while True:
            t = take()
            if t is None:
                fail(f"expected a term of '{var}' at the end")
            if kw(t) in HEDGES and t not in variables[var]:
                hedges.append(kw(t))
                if kw(t) == "any":
                    return Prop(var, tuple(hedges), None)
                continue
            if t not in variables[var]:
                fail(f"'{t}' is not a term of '{var}' (its terms: {', '.join(variables[var])})")
            return Prop(var, tuple(hedges), t)

    def factor():
        t = peek()
        if t == "(":
            take()
            e = expression()
            if take() != ")":
                fail("a '(' is not closed")
            return e
        if t is not None and keywords_any_case and kw(t) == "not" and t not in variables:
            take()
            arg = factor()
            if isinstance(arg, Prop):          # NOT (x IS a) is x IS NOT a
                return Prop(arg.variable, ("not",) + arg.hedges, arg.term)
            return Not(arg)
        return proposition()

    def conjunction():
        left = factor()
        while peek() is not None and kw(peek()) == "and":
            take()
            left = And(left, factor())
        return left

    def expression():
        left = conjunction()
        while peek() is not None and kw(peek()) == "or":
            take()
            left = Or(left, conjunction())
        return left

    tree = expression()
    if peek() is not None:
        fail(f"unexpected '{peek()}' (expected 'and', 'or' or 'then')")
    # conclusions: VAR is [hedge]* TERM (and|,) ...
    conclusions = []
    parts, cur = [], []
    for t in rest:
        if kw(t) == "and" or t == ",":
            parts.append(cur)
            cur = []
        else:
            cur.append(t)
    parts.append(cur)
    for p in parts:
        p = [t for t in p if t]
        if len(p) < 3 or kw(p[1]) != "is":
            fail(f"the conclusion '{' '.join(p)}' is not 'VARIABLE is TERM'")
        var, hedges, term = p[0], [kw(t) for t in p[2:-1]], p[-1]
        if var not in outputs:
            fail(f"'{var}' after 'then' is not an output variable (the outputs: "
                 + ", ".join(sorted(outputs)) + ")")
        for h in hedges:
            if h not in HEDGES or h == "any":
                fail(f"'{h}' is not a hedge of a conclusion (not, seldom, somewhat, very, "
                     "extremely)")
        if term not in variables[var]:
            fail(f"'{term}' is not a term of '{var}' (its terms: {', '.join(variables[var])})")
        conclusions.append(Conclusion(var, tuple(hedges), term))
    return Rule(tree, tuple(conclusions), weight)
