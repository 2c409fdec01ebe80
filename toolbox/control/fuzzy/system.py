"""The general fuzzy engine: :class:`FuzzySystem`.

A system has input and output variables (each a range and named terms),
and rule blocks (rules, the operators they use and their activation
method), structured as fuzzylite's engine is. One evaluation:

1. each input is bounded to its range where the variable says
   ``lock_range``;
2. each enabled rule block computes its rules' degrees (``weight`` times the
   antecedent, with the block's conjunction and disjunction and the hedges),
   activates them by its method, and each activated rule adds its
   conclusions to their output variables (its degree through the
   conclusion's hedges, with the block's implication);
3. each output is defuzzified in order: an integral defuzzifier (centroid,
   bisector, smallest/mean/largest of maximum) on the aggregated set, a
   weighted one (average or sum; Takagi-Sugeno: the terms' values,
   Tsukamoto: where the monotone terms reach the degrees) on the activated
   terms. Where nothing fired, the output holds its previous value
   (``lock_previous``) or its ``default`` (NaN included); ``lock_range``
   bounds it.

Kinds follow from that: Mamdani (integral defuzzifier), Larsen (the same with
the product implication), Takagi-Sugeno (weighted, Constant/Linear/Function
terms, zero and first order), Tsukamoto (weighted, monotone terms), and
hybrid (outputs of different kinds). A proposition may name an output
variable: the degree to which that output already is the term (a chained
system, as fuzzylite's).

Three semantics, named by ``mode``:

- ``"exact"`` (default): integrals in closed form over the exact breakpoints
  (:mod:`toolbox.control.fuzzy.exact`); a rule fires where its degree is
  above 0; Tsukamoto by the exact inverse of each term;
- ``"matlab"``: MATLAB's ``evalfis``: 101 samples of the output range,
  ``defuzz``'s conventions, the middle of the range where nothing fired,
  and a negated conclusion (``-2`` in a FIS rule) as the complement of the
  output set;
- ``"fuzzylite"``: fuzzylite 7 (pyfuzzylite 7.1.1) as it computes: midpoint
  samples at the defuzzifier's resolution, its tolerance of 1e-5 in every
  comparison (a rule fires from degree 1e-5), its mean of maximum, and its
  Tsukamoto values (the membership at the degree for Sigmoid, SShape and
  ZShape, which it does not invert). Where fuzzylite divides by zero (a set
  with no area), the output is its default.

The same description gives the numpy evaluation (:meth:`FuzzySystem.evaluate`,
vectorised over any number of points) and the CasADi expression
(:meth:`FuzzySystem.casadi`), through one implementation.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from toolbox.control.fuzzy.norms import HEDGES, SNORMS, TNORMS, norm_name
from toolbox.control.fuzzy.ops import CA, NP
from toolbox.control.fuzzy.rules import Activation, And, Not, Or, Prop, Rule, parse_rule
from toolbox.control.fuzzy.terms import ABS_TOLERANCE, Constant, Function, Linear, Term

__all__ = ["InputVariable", "OutputVariable", "Defuzzifier", "FuzzySystem", "MODES",
           "INTEGRAL", "WEIGHTED"]

MODES = ("exact", "matlab", "fuzzylite")
INTEGRAL = ("Centroid", "Bisector", "SmallestOfMaximum", "MeanOfMaximum", "LargestOfMaximum")
WEIGHTED = ("WeightedAverage", "WeightedSum")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.]*$")


def _err(msg):
    from toolbox.control.fuzzy.module import FuzzyError

    return FuzzyError(msg)


@dataclass
class InputVariable:
    """An input: its range ``[lo, hi]``, its terms by name, ``lock_range``
    (bound the value to the range before fuzzifying)."""

    name: str
    lo: float
    hi: float
    terms: dict = field(default_factory=dict)
    lock_range: bool = False
    enabled: bool = True
    description: str = ""


@dataclass(frozen=True)
class Defuzzifier:
    """``kind``: Centroid, Bisector, SmallestOfMaximum, MeanOfMaximum,
    LargestOfMaximum (integral; ``resolution`` is the sample count of
    fuzzylite's mode), WeightedAverage, WeightedSum (``type``: Automatic,
    TakagiSugeno or Tsukamoto)."""

    kind: str = "Centroid"
    resolution: int = 100
    type: str = "Automatic"

    def __post_init__(self):
        if self.kind not in INTEGRAL + WEIGHTED:
            raise _err(f"unknown defuzzifier '{self.kind}'; the defuzzifiers are "
                       + ", ".join(INTEGRAL + WEIGHTED))
        if self.kind in INTEGRAL and not (isinstance(self.resolution, int) and
                                          1 <= self.resolution <= 1_000_000):
            raise _err(f"defuzzifier {self.kind}: resolution {self.resolution!r} must be an "
                       "integer from 1 to 1000000")
        if self.type not in ("Automatic", "TakagiSugeno", "Tsukamoto"):
            raise _err(f"defuzzifier {self.kind}: type '{self.type}' is not Automatic, "
                       "TakagiSugeno or Tsukamoto")

    @property
    def integral(self) -> bool:
        return self.kind in INTEGRAL


@dataclass
class OutputVariable:
    """An output: its range, terms, ``aggregation`` (an S-norm; None for a
    weighted defuzzifier), ``defuzzifier``, ``default`` (where nothing
    fired; NaN allowed), ``lock_previous`` (keep the previous value there
    instead), ``lock_range`` (bound the result to the range)."""

    name: str
    lo: float
    hi: float
    terms: dict = field(default_factory=dict)
    aggregation: str | None = "Maximum"
    defuzzifier: Defuzzifier | None = field(default_factory=Defuzzifier)
    default: float = math.nan
    lock_previous: bool = False
    lock_range: bool = False
    enabled: bool = True
    description: str = ""

    @property
    def mid(self) -> float:
        return 0.5 * (self.lo + self.hi)


class _Act:
    """One activated conclusion: term name, degree (0 where not fired),
    implication, fired mask, complemented set (MATLAB's negated conclusion)."""

    __slots__ = ("term", "d", "imp", "trig", "neg")

    def __init__(self, term, d, imp, trig, neg=False):
        self.term, self.d, self.imp, self.trig, self.neg = term, d, imp, trig, neg


class FuzzySystem:
    """A fuzzy inference system (see the module).

    Parameters
    ----------
    name : str
    inputs, outputs : sequences of :class:`InputVariable`, :class:`OutputVariable`
    blocks : sequence of :class:`~toolbox.control.fuzzy.rules.RuleBlock`
    description : str
    """

    def __init__(self, name: str, inputs, outputs, blocks, description: str = ""):
        self.name = name or "fuzzy"
        self.description = description
        self.inputs = list(inputs)
        self.outputs = list(outputs)
        self.blocks = list(blocks)
        self._check()
        self._geom: dict = {}
        self._functions: dict = {}
        self._grid: dict = {}
        self._fast = None
        from toolbox.control.fuzzy.module import seed_form

        self._fast = seed_form(self)

    # ------------------------------------------------------------ structure
    @property
    def input_names(self) -> list:
        return [v.name for v in self.inputs]

    @property
    def output_names(self) -> list:
        return [v.name for v in self.outputs]

    def variable(self, name: str):
        for v in (*self.inputs, *self.outputs):
            if v.name == name:
                return v
        raise _err(f"system '{self.name}' has no variable '{name}'; its variables: "
                   + ", ".join(v.name for v in (*self.inputs, *self.outputs)))

    def rules(self) -> list:
        return [r for b in self.blocks for r in b.rules]

    @property
    def kind(self) -> str:
        """``mamdani``, ``larsen``, ``takagi-sugeno``, ``tsukamoto``,
        ``inverse-tsukamoto`` or ``hybrid`` (outputs of different kinds)."""
        kinds = {self.output_kind(o.name) for o in self.outputs}
        return kinds.pop() if len(kinds) == 1 else "hybrid"

    def output_kind(self, name: str) -> str:
        o = self.variable(name)
        if o.defuzzifier.integral:
            imps = {b.implication for b in self.blocks
                    if any(c.variable == name for r in b.rules for c in r.conclusions)}
            return "larsen" if imps == {"AlgebraicProduct"} else "mamdani"
        t = self._weighted_type(o)
        if t == "Tsukamoto":
            return "tsukamoto"
        ts = all(isinstance(x, (Constant, Linear, Function)) for x in o.terms.values())
        return "takagi-sugeno" if ts else "inverse-tsukamoto"

    def _weighted_type(self, o) -> str:
        t = o.defuzzifier.type
        if t != "Automatic":
            return t
        ts = [isinstance(x, (Constant, Linear, Function)) for x in o.terms.values()]
        if ts and all(ts):
            return "TakagiSugeno"
        if not any(ts):
            return "Tsukamoto"
        raise _err(f"output '{o.name}': its terms mix functions (Constant, Linear, Function) "
                   f"and sets under an Automatic {o.defuzzifier.kind}: say TakagiSugeno or "
                   "Tsukamoto")

    def _check(self):
        seen = set()
        for v in (*self.inputs, *self.outputs):
            if not isinstance(v.name, str) or not _NAME.match(v.name):
                raise _err(f"variable name {v.name!r} is not an identifier (letters, digits, "
                           "'_' and '.', not starting with a digit)")
            if v.name in seen:
                raise _err(f"system '{self.name}': two variables are named '{v.name}'")
            seen.add(v.name)
            for lo_hi in (v.lo, v.hi):
                if not isinstance(lo_hi, (int, float)) or math.isnan(lo_hi):
                    raise _err(f"variable '{v.name}': range [{v.lo}, {v.hi}] must be numbers")
            if v.lo > v.hi:
                raise _err(f"variable '{v.name}': range [{v.lo}, {v.hi}] has lo > hi")
            for tn, t in v.terms.items():
                if not isinstance(t, Term):
                    raise _err(f"variable '{v.name}': term '{tn}' is not a membership function")
                if not _NAME.match(tn):
                    raise _err(f"variable '{v.name}': term name {tn!r} is not an identifier")
        if not self.inputs and not self.outputs:
            raise _err(f"system '{self.name}' has no variables")
        names = {v.name for v in (*self.inputs, *self.outputs)}
        for v in (*self.inputs, *self.outputs):
            for t in v.terms.values():
                if isinstance(t, Function):
                    bad = t.variables() - names
                    if bad:
                        raise _err(f"variable '{v.name}': term '{t.name}' reads "
                                   f"{', '.join(sorted(bad))}, which is no variable of "
                                   f"'{self.name}' (its variables: {', '.join(sorted(names))})")
        outs = {o.name: o for o in self.outputs}
        terms = {v.name: v.terms for v in (*self.inputs, *self.outputs)}
        for o in self.outputs:
            if o.defuzzifier is None:
                raise _err(f"output '{o.name}' has no defuzzifier")
            if o.defuzzifier.integral:
                if o.aggregation is None:
                    raise _err(f"output '{o.name}': its {o.defuzzifier.kind} defuzzifier "
                               "needs an aggregation (an S-norm such as Maximum)")
                norm_name(o.aggregation, "s")
            else:
                if o.aggregation is not None:
                    norm_name(o.aggregation, "s")
                t = self._weighted_type(o)
                if t == "Tsukamoto":
                    bad = [x.name for x in o.terms.values() if not x.monotone]
                    if bad:
                        raise _err(f"output '{o.name}': Tsukamoto's inference needs monotone "
                                   f"terms (Ramp, Sigmoid, SShape, ZShape, Concave); "
                                   f"{', '.join(bad)} is not")
        for bi, b in enumerate(self.blocks):
            where = f"rule block '{b.name or bi + 1}'"
            for key, kind in (("conjunction", "t"), ("disjunction", "s"), ("implication", "t")):
                setattr(b, key, norm_name(getattr(b, key), kind))
            if not isinstance(b.activation, Activation):
                raise _err(f"{where}: activation must be an Activation")
            for ri, r in enumerate(b.rules):
                rw = f"{where}, rule {ri + 1} ('{r.text()}')"
                if not isinstance(r, Rule):
                    raise _err(f"{where}: rule {ri + 1} is not a Rule")
                if not (math.isfinite(r.weight)):
                    raise _err(f"{rw}: weight {r.weight} is not finite")
                for p in r.propositions():
                    if p.variable not in terms:
                        raise _err(f"{rw}: '{p.variable}' is not a variable")
                    if p.term is not None and p.term not in terms[p.variable]:
                        raise _err(f"{rw}: '{p.term}' is not a term of '{p.variable}'")
                    for h in p.hedges:
                        if h not in HEDGES:
                            raise _err(f"{rw}: '{h}' is not a hedge")
                self._check_ops(r.antecedent, b, rw)
                for c in r.conclusions:
                    if c.variable not in outs:
                        raise _err(f"{rw}: '{c.variable}' after 'then' is not an output")
                    if c.term not in terms[c.variable]:
                        raise _err(f"{rw}: '{c.term}' is not a term of '{c.variable}'")
                    if outs[c.variable].defuzzifier.integral and b.implication is None:
                        raise _err(f"{where} has no implication, but its rules conclude on "
                                   f"'{c.variable}', whose {outs[c.variable].defuzzifier.kind} "
                                   "defuzzifier needs one (Minimum, AlgebraicProduct...)")

    def _check_ops(self, node, b, where):
        if isinstance(node, And):
            if b.conjunction is None:
                raise _err(f"{where}: 'and' needs the block's conjunction (a T-norm)")
            self._check_ops(node.left, b, where)
            self._check_ops(node.right, b, where)
        elif isinstance(node, Or):
            if b.disjunction is None:
                raise _err(f"{where}: 'or' needs the block's disjunction (an S-norm)")
            self._check_ops(node.left, b, where)
            self._check_ops(node.right, b, where)
        elif isinstance(node, Not):
            self._check_ops(node.arg, b, where)

    # ---------------------------------------------------------- evaluation
    def _input_values(self, inputs) -> tuple[dict, tuple]:
        names = self.input_names
        if isinstance(inputs, dict):
            unknown = [k for k in inputs if k not in names]
            if unknown:
                raise _err(f"system '{self.name}' has no input '{unknown[0]}'; its inputs: "
                           + ", ".join(names))
            missing = [k for k in names if k not in inputs]
            if missing:
                raise _err(f"system '{self.name}': input '{missing[0]}' is not given (its "
                           "inputs: " + ", ".join(names) + ")")
            arrays = [inputs[k] for k in names]
        elif isinstance(inputs, (list, tuple)):
            arrays = list(inputs)
            if len(arrays) != len(names):
                raise _err(f"system '{self.name}' takes {len(names)} inputs "
                           f"({', '.join(names)}), not {len(arrays)}")
        else:                          # an array: one point (a row), or rows of points
            a = np.asarray(inputs, float)
            if len(names) == 1 and a.ndim <= 1:
                arrays = [a]
            elif a.ndim == 1 and a.shape[0] == len(names):
                arrays = list(a)
            elif a.ndim == 2 and a.shape[1] == len(names):
                arrays = [a[:, k] for k in range(len(names))]
            else:
                raise _err(f"system '{self.name}' takes {len(names)} inputs "
                           f"({', '.join(names)}): give a row of {len(names)} values or an "
                           f"(N, {len(names)}) array, not shape {a.shape}")
        try:
            arrays = np.broadcast_arrays(*[np.asarray(v, float) for v in arrays])
        except ValueError:
            raise _err(f"system '{self.name}': the inputs' shapes do not broadcast together: "
                       + ", ".join(str(np.shape(v)) for v in arrays)) from None
        except TypeError:
            raise _err(f"system '{self.name}': the inputs must be numbers") from None
        shape = arrays[0].shape if arrays else ()
        out = {}
        for k, v in zip(names, arrays):
            if np.isnan(v).any():
                raise _err(f"fuzzy system '{self.name}': input '{k}' is NaN; it needs finite "
                           "inputs (check the signal feeding it)")
            out[k] = v.reshape(-1)
        return out, shape

    def evaluate(self, inputs, mode: str = "exact", *, previous: dict | None = None,
                 samples: int = 101) -> dict:
        """The outputs at ``inputs`` (a mapping of input name to value or
        array, a sequence in the inputs' order, or an ``(N, n_inputs)``
        array as ``evalfis`` takes): ``{output: array}`` of the inputs'
        broadcast shape. ``mode``: ``"exact"``, ``"matlab"`` or
        ``"fuzzylite"`` (the module). ``previous``: the outputs' previous
        values, for ``lock_previous``. ``samples``: MATLAB's
        ``NumSamplePoints``."""
        if mode not in MODES:
            raise _err(f"mode {mode!r} is not one of {', '.join(MODES)}")
        if not (isinstance(samples, int) and samples >= 2):
            raise _err(f"samples {samples!r} must be an integer >= 2")
        vals, shape = self._input_values(inputs)
        if self._fast is not None and mode == "exact":
            a, b = (vals[k] for k in self.input_names)
            res = self._fast(a, b)
            res = np.asarray(res, float).reshape(shape)
            return {self.outputs[0].name: res}
        n = len(next(iter(vals.values()))) if vals else 1
        prev = {}
        for o in self.outputs:
            p = np.asarray((previous or {}).get(o.name, math.nan), float).reshape(-1)
            if p.size not in (1, n):
                raise _err(f"previous value of '{o.name}': {p.size} values for {n} points")
            prev[o.name] = np.broadcast_to(p, (n,)).copy()
        with np.errstate(all="ignore"):
            out = self._infer(NP, vals, mode, prev, samples, n)
        return {k: np.asarray(v, float).reshape(shape) for k, v in out.items()}

    def __call__(self, *args, mode: str = "exact", **kwargs):
        """``system(x1, x2, ...)`` (or keyword inputs): the output, or a dict of
        them when the system has several."""
        res = self.evaluate(kwargs if kwargs else list(args), mode)
        if len(res) == 1:
            v = next(iter(res.values()))
            return v if v.ndim else float(v)
        return {k: (v if v.ndim else float(v)) for k, v in res.items()}

    def casadi(self, inputs, mode: str = "exact", previous: dict | None = None) -> dict:
        """The outputs as CasADi expressions of ``inputs`` (symbols in the
        inputs' order, or a mapping by name), computed by the same code as
        :meth:`evaluate`; ``previous``: the previous outputs (symbols), for
        ``lock_previous``."""
        import casadi as ca

        from toolbox.runtime import checkpoint

        if mode not in MODES:
            raise _err(f"mode {mode!r} is not one of {', '.join(MODES)}")
        names = self.input_names
        if isinstance(inputs, dict):
            vals = {k: inputs[k] for k in names}
        else:
            vals = dict(zip(names, list(inputs)))
            if len(vals) != len(names):
                raise _err(f"system '{self.name}' takes {len(names)} inputs")
        if self._fast is not None and mode == "exact":
            return {self.outputs[0].name: self._fast.casadi(*(vals[k] for k in names))}
        prev = {o.name: (previous or {}).get(o.name, ca.DM(math.nan)) for o in self.outputs}
        out = self._infer(CA, vals, mode, prev, 101, 1)
        checkpoint()
        return out

    def function(self, mode: str = "exact"):
        """A CasADi ``Function`` of the inputs (scalars, by name) to the outputs."""
        if mode not in self._functions:
            import casadi as ca

            xs = [ca.SX.sym(n) for n in self.input_names]
            out = self.casadi(xs, mode)
            self._functions[mode] = ca.Function(re.sub(r"\W", "_", self.name), xs,
                                                [out[o] for o in self.output_names],
                                                self.input_names, self.output_names)
        return self._functions[mode]

    # ------------------------------------------------------------ inference
    def _infer(self, L, vals, mode, prev, samples, n):
        xin = {}
        for v in self.inputs:
            x = vals[v.name]
            if v.lock_range:
                x = L.where(x > v.hi, v.hi + 0.0 * x, L.where(x < v.lo, v.lo + 0.0 * x, x))
            xin[v.name] = x
        like = next(iter(xin.values())) if xin else (np.zeros(n) if not L.symbolic else 0.0)
        zero = 0.0 * like
        env = dict(xin)
        env["__inputs__"] = [xin[v.name] for v in self.inputs]
        for o in self.outputs:
            env[o.name] = prev[o.name] + zero
        acts = {o.name: [] for o in self.outputs}
        for b in self.blocks:
            if b.enabled:
                self._activate(b, L, mode, xin, env, acts, zero)
        out = {}
        for o in self.outputs:
            if not o.enabled:
                out[o.name] = env[o.name]
                continue
            v = self._defuzzify(o, acts[o.name], L, mode, env, samples, prev[o.name], zero)
            env[o.name] = v
            out[o.name] = v
        return out

    def _fired(self, d, L, mode):
        if mode == "fuzzylite":        # fuzzylite's Op.gt(d, 0): above its tolerance
            return L.and_(L.not_(L.or_(d == 0.0, L.abs(d) < ABS_TOLERANCE)), d > 0.0)
        return d > 0.0

    def _degree(self, node, b, L, mode, xin, env, acts, zero):
        if isinstance(node, Prop):
            var = self.variable(node.variable)
            if not var.enabled:
                return zero
            if node.term is None:
                r = 1.0 + zero
                hedges = node.hedges[:-1]
            else:
                hedges = node.hedges
                if node.variable in xin:
                    r = var.terms[node.term].mu(xin[node.variable], L, mode, env)
                else:                  # an output: its degree of the term so far
                    agg = var.aggregation
                    r = zero
                    for a in acts[node.variable]:
                        if a.term == node.term:
                            r = SNORMS[agg](r, a.d, L) if agg else r + a.d
            for h in reversed(hedges):
                r = HEDGES[h](r, L)
            return r
        if isinstance(node, Not):
            return 1.0 - self._degree(node.arg, b, L, mode, xin, env, acts, zero)
        left = self._degree(node.left, b, L, mode, xin, env, acts, zero)
        right = self._degree(node.right, b, L, mode, xin, env, acts, zero)
        return (TNORMS[b.conjunction] if isinstance(node, And)
                else SNORMS[b.disjunction])(left, right, L)

    def _activate(self, b, L, mode, xin, env, acts, zero):
        act = b.activation
        rules = b.rules

        def degree(r):
            return r.weight * self._degree(r.antecedent, b, L, mode, xin, env, acts, zero)

        def fire(r, d, trig):
            if mode == "fuzzylite":    # fuzzylite carries each conclusion's hedges on
                cur = d
                for c in r.conclusions:
                    for h in reversed(c.hedges):
                        cur = HEDGES[h](cur, L)
                    acts[c.variable].append(_Act(c.term, L.where(trig, cur, zero), b.implication,
                                                 trig))
                return
            for c in r.conclusions:
                hedges, neg = c.hedges, False
                if mode == "matlab" and "not" in hedges:
                    neg = hedges.count("not") % 2 == 1
                    hedges = tuple(h for h in hedges if h != "not")
                cur = d
                for h in reversed(hedges):
                    cur = HEDGES[h](cur, L)
                acts[c.variable].append(_Act(c.term, L.where(trig, cur, zero), b.implication,
                                             trig, neg))

        if act.kind in ("General", "First", "Last", "Threshold"):
            count = zero
            order = list(reversed(rules)) if act.kind == "Last" else rules
            for r in order:
                d = degree(r)
                trig = self._fired(d, L, mode)
                if act.kind in ("First", "Last"):
                    ok = L.and_(count < act.rules, d >= act.threshold)
                    trig = L.and_(trig, ok)
                    count = count + L.num(trig)
                elif act.kind == "Threshold":
                    trig = L.and_(trig, self._compare(d, act.comparator, act.threshold, L, mode))
                fire(r, d, trig)
            return
        ds = [degree(r) for r in rules]
        cand = [self._fired(d, L, mode) for d in ds]
        if act.kind == "Proportional":
            total = zero
            for d, c in zip(ds, cand):
                total = total + L.where(c, d, zero)
            for r, d, c in zip(rules, ds, cand):
                dn = d / L.where(total > 0, total, 1.0)
                fire(r, dn, L.and_(c, self._fired(dn, L, mode)))
            return
        high = act.kind == "Highest"
        for i, (r, d, c) in enumerate(zip(rules, ds, cand)):
            rank = zero
            for j, (dj, cj) in enumerate(zip(ds, cand)):
                if j == i:
                    continue
                ahead = (dj > d) if high else (dj < d)
                if j < i:
                    ahead = L.or_(ahead, dj == d)
                rank = rank + L.num(L.and_(cj, ahead))
            fire(r, d, L.and_(c, rank < act.rules))

    def _compare(self, d, cmp, thr, L, mode):
        if mode == "fuzzylite":
            eq = L.or_(d == thr, L.abs(d - thr) < ABS_TOLERANCE)
            return {"<": L.and_(L.not_(eq), d < thr), "<=": L.or_(eq, d < thr), "==": eq,
                    "!=": L.not_(eq), ">=": L.or_(eq, d > thr),
                    ">": L.and_(L.not_(eq), d > thr)}[cmp]
        return {"<": d < thr, "<=": d <= thr, "==": d == thr, "!=": d != thr, ">=": d >= thr,
                ">": d > thr}[cmp]

    def _defuzzify(self, o, acts, L, mode, env, samples, prev, zero):
        dz = o.defuzzifier
        fired = None
        for a in acts:
            fired = a.trig if fired is None else L.or_(fired, a.trig)
        if fired is None:
            fired = zero != zero if L.symbolic else np.zeros(np.shape(zero), bool)
        if not dz.integral:
            typ = self._weighted_type(o)
            num, den = zero, zero
            for a in acts:
                t = o.terms[a.term]
                w = a.d
                if typ == "TakagiSugeno":
                    z = t.mu(w, L, mode, env)
                elif mode == "fuzzylite":
                    z = t.tsukamoto_fl(w, L)
                else:                  # where the term reaches the degree, in the range
                    z = t.tsukamoto(L.where(a.trig, w, 1.0 + zero), L)
                    z = L.minimum(L.maximum(z, o.lo), o.hi)
                num = num + L.where(a.trig, w * z, zero)
                den = den + w
            value = num / L.where(den != 0, den, 1.0) if dz.kind == "WeightedAverage" else num
            valid = L.and_(fired, den > 0) if mode != "fuzzylite" else fired
        elif mode == "exact":
            value, measure = self._exact(o, acts, L)
            valid = L.and_(fired, measure > 0)
        else:
            value, measure = self._sampled(o, acts, L, mode, env, samples, zero)
            valid = measure > 0 if mode == "matlab" else L.and_(fired, measure > 0) \
                if dz.kind in ("Centroid", "Bisector") else fired
        if mode == "matlab":
            fallback = o.mid + zero
        elif o.lock_previous:
            fallback = L.where(L.and_(prev == prev, L.abs(prev) < math.inf), prev, o.default + zero)
        else:
            fallback = o.default + zero
        value = L.where(valid, value, fallback)
        if o.lock_range:
            value = L.where(value > o.hi, o.hi + zero, L.where(value < o.lo, o.lo + zero, value))
        return value

    def _pieces(self, o, acts, L, group: bool):
        """The activated terms as integrator pieces; under the maximum, one per
        term (the maximum of its degrees: min and product are monotone in it)."""
        from toolbox.control.fuzzy.exact import Piece

        names = list(o.terms)
        if not group:
            return [Piece(names.index(a.term), a.d, a.imp, a.neg) for a in acts]
        best = {}
        for a in acts:
            key = (a.term, a.imp, a.neg)
            best[key] = a.d if key not in best else L.maximum(best[key], a.d)
        return [Piece(names.index(t), d, imp, neg) for (t, imp, neg), d in best.items()]

    def _exact(self, o, acts, L):
        from toolbox.control.fuzzy.exact import Geometry, integrate

        if o.name not in self._geom:
            imps = {b.implication for b in self.blocks}
            smooth = bool((imps | {o.aggregation}) & {"EinsteinProduct", "HamacherProduct",
                                                      "EinsteinSum", "HamacherSum"})
            self._geom[o.name] = Geometry(o, subdivide=4 if smooth else 1)
        pieces = self._pieces(o, acts, L, o.aggregation == "Maximum")
        return integrate(self._geom[o.name], pieces, o.aggregation, o.defuzzifier.kind, L,
                         "exact")

    def _sampled(self, o, acts, L, mode, env, samples, zero):
        from toolbox.control.fuzzy.sampled import (
            fl_defuzzify,
            fl_points,
            fl_right_points,
            matlab_defuzzify,
            matlab_points,
        )

        dz = o.defuzzifier
        if not math.isfinite(o.lo + o.hi):
            return math.nan + zero, zero
        if mode == "fuzzylite":
            x = fl_points(o.lo, o.hi, dz.resolution)
        else:
            x = matlab_points(o.lo, o.hi, samples)
        grids = [x]
        if mode == "fuzzylite" and dz.kind == "Bisector":
            grids.append(fl_right_points(o.lo, o.hi, dz.resolution))
        fs = [self._aggregate_at(o, acts, g, L, mode, env, zero) for g in grids]
        if mode == "fuzzylite":
            return fl_defuzzify(dz.kind, fs[0], x, L, o.lo, o.hi,
                                fs[1] if len(fs) > 1 else None, grids[-1])
        return matlab_defuzzify(dz.kind, fs[0], x, L)

    def _aggregate_at(self, o, acts, x, L, mode, env, zero):
        """The aggregated membership at the samples ``x``: numpy ``(N, R)``,
        CasADi ``1 x R``."""
        import casadi as ca

        def col(v):                    # a per-point value against the samples
            return v if L.symbolic else np.asarray(v)[..., None]

        def row(values):
            return ca.DM(np.asarray(values, float).reshape(1, -1)) if L.symbolic else values

        pieces = self._pieces(o, acts, L, o.aggregation == "Maximum")
        names = list(o.terms)
        agg = SNORMS[o.aggregation]
        f = None
        for p in pieces:
            t = o.terms[names[p.k]]
            key = (o.name, names[p.k], mode, len(x), float(x[0]))
            if t.dynamic:
                cenv = {k: (col(v) if not isinstance(v, list) else [col(u) for u in v])
                        for k, v in env.items()}
                mu = t.mu(row(x), L, mode, cenv)
            else:
                if key not in self._grid:
                    with np.errstate(all="ignore"):
                        self._grid[key] = np.asarray(t.mu(x, NP, mode), float)
                mu = row(self._grid[key])
            if p.neg:
                mu = 1.0 - mu
            v = TNORMS[p.imp](mu, col(p.d), L)
            f = agg(0.0 * v, v, L) if f is None else agg(f, v, L)
        if f is None:
            f = row(np.zeros(len(x))) + col(zero)
        return f

    # ---------------------------------------------------------------- files
    @classmethod
    def from_file(cls, path) -> FuzzySystem:
        """Read a ``.fis`` (MATLAB), ``.fll`` (fuzzylite) or ``.fcl`` (IEC 61131-7) file."""
        from toolbox.control.fuzzy.formats import read

        return read(path)

    def to_file(self, path, name: str | None = None):
        """Write in the format of the file's suffix (``.fis``, ``.fll``, ``.fcl``)."""
        from toolbox.control.fuzzy.formats import write

        return write(self, path, name)

    def __repr__(self):
        return (f"FuzzySystem({self.name!r}, {self.kind}, inputs {self.input_names}, "
                f"outputs {self.output_names}, {len(self.rules())} rules)")

    @staticmethod
    def parse_rule(text: str, inputs, outputs, **kw) -> Rule:
        variables = {v.name: list(v.terms) for v in (*inputs, *outputs)}
        return parse_rule(text, variables, {o.name for o in outputs}, **kw)
