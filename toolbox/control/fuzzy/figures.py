"""A fuzzy system as a reader checks it: its terms drawn per variable (as
the dissertation's Fig. 4.4 draws the seven sets), its control surface over
two inputs, and its rules as text and, where a block is a full table over
two inputs, as the table (as Table 4.1 prints it).

The data functions (:func:`term_curves`, :func:`surface`, :func:`rule_grid`,
:func:`rules_markdown`) return numbers and text; the two drawing functions
take a figure from :mod:`toolbox.report` (no pyplot state).
"""
from __future__ import annotations

import math

import numpy as np

from toolbox.control.fuzzy.rules import And, Prop
from toolbox.control.fuzzy.system import FuzzySystem, _err
from toolbox.control.fuzzy.terms import Constant, Function, Linear

__all__ = ["term_curves", "surface", "rule_grid", "rules_markdown", "draw_terms",
           "draw_surface"]

_FUNCTIONS = (Constant, Linear, Function)


def term_curves(variable, points: int = 801):
    """``(x, {term: mu})`` over the variable's range: ``points`` even
    samples with every breakpoint of the terms inside the range added (a
    triangle's peak is drawn at its peak). Terms that are functions of the
    inputs (Sugeno's Constant, Linear, Function) are not sets and are left
    out."""
    lo, hi = float(variable.lo), float(variable.hi)
    sets = {n: t for n, t in variable.terms.items() if not isinstance(t, _FUNCTIONS)}
    if not sets:
        return np.zeros(0), {}
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise _err(f"variable '{variable.name}': its sets cannot be drawn over the range "
                   f"[{lo:g}, {hi:g}]; give it a range with lo < hi")
    x = [np.linspace(lo, hi, points)]
    for t in sets.values():
        knots = [e for seg in (t.segments() or ()) for e in seg[:2]]   # piecewise-linear terms
        b = np.asarray([v for v in [*t.breaks(), *knots] if math.isfinite(v) and lo <= v <= hi],
                       float)
        x.append(b)
    x = np.unique(np.concatenate(x))
    with np.errstate(all="ignore"):
        return x, {n: np.asarray(t.mu(x), float) + 0.0 * x for n, t in sets.items()}


def surface(system: FuzzySystem, output: str, inputs=None, at=None, points: int = 41,
            mode: str = "exact"):
    """``(X, Y, Z)``: ``output`` over a ``points`` x ``points`` grid of two
    inputs (``inputs``: their names; the first two by default), the other
    inputs held at ``at`` (a mapping; the middle of their range by default).
    ``X`` varies along columns, ``Y`` along rows."""
    if len(system.inputs) < 2:
        raise _err(f"system '{system.name}' has {len(system.inputs)} input(s): a surface "
                   "needs two")
    names = list(inputs or system.input_names[:2])
    if len(names) != 2 or names[0] == names[1]:
        raise _err(f"a surface is over two different inputs; given {names}")
    for n in names:
        if n not in system.input_names:
            raise _err(f"system '{system.name}' has no input '{n}'; its inputs: "
                       + ", ".join(system.input_names))
    if output not in system.output_names:
        raise _err(f"system '{system.name}' has no output '{output}'; its outputs: "
                   + ", ".join(system.output_names))
    at = dict(at or {})
    for n in at:
        if n not in system.input_names:
            raise _err(f"system '{system.name}' has no input '{n}' to hold; its inputs: "
                       + ", ".join(system.input_names))
    a, b = (system.variable(n) for n in names)
    X, Y = np.meshgrid(np.linspace(a.lo, a.hi, points), np.linspace(b.lo, b.hi, points))
    vals = {}
    for v in system.inputs:
        if v.name == a.name:
            vals[v.name] = X
        elif v.name == b.name:
            vals[v.name] = Y
        else:
            vals[v.name] = np.full_like(X, _held(system, v.name, at))
    return X, Y, system.evaluate(vals, mode)[output]


def _held(system, name, at) -> float:
    """The value an input not on the surface's axes is held at."""
    v = system.variable(name)
    return float((at or {}).get(name, 0.5 * (v.lo + v.hi)))


def _cell(r, a, b):
    """``(term of a, term of b)`` of a rule ``a is A and b is B`` (no hedge), else None."""
    n = r.antecedent
    if not (isinstance(n, And) and isinstance(n.left, Prop) and isinstance(n.right, Prop)):
        return None
    p, q = n.left, n.right
    if p.variable == b and q.variable == a:
        p, q = q, p
    if p.variable != a or q.variable != b or p.hedges or q.hedges or not (p.term and q.term):
        return None
    return p.term, q.term


def rule_grid(system: FuzzySystem, block: int = 0):
    """The block's rules as a table: ``(a, b, output, rows)`` with ``rows[i][j]``
    the conclusion for ``a`` is its i-th term and ``b`` its j-th, when every
    rule of the block reads ``if a is A and b is B then output is C`` (one
    rule per pair, no hedge, weight 1) over two inputs; None otherwise."""
    blk = system.blocks[block]
    if len(system.inputs) < 2 or not blk.rules:
        return None
    first = blk.rules[0].antecedent
    if not (isinstance(first, And) and isinstance(first.left, Prop)
            and isinstance(first.right, Prop)):
        return None
    a, b = first.left.variable, first.right.variable
    if a not in system.input_names or b not in system.input_names or a == b:
        return None
    outs = {c.variable for r in blk.rules for c in r.conclusions}
    if len(outs) != 1:
        return None
    out = outs.pop()
    cells = {}
    for r in blk.rules:
        key = _cell(r, a, b)
        if key is None or r.weight != 1.0 or len(r.conclusions) != 1 or key in cells \
                or r.conclusions[0].hedges:
            return None
        cells[key] = r.conclusions[0].term
    A, B = list(system.variable(a).terms), list(system.variable(b).terms)
    if len(cells) != len(A) * len(B):
        return None
    return a, b, out, [[cells[(i, j)] for j in B] for i in A]


def rules_markdown(system: FuzzySystem) -> str:
    """The system's rules, block by block, in Markdown: each rule as text
    (:meth:`Rule.text <toolbox.control.fuzzy.rules.Rule.text>`), and the
    table of :func:`rule_grid` where a block is one."""
    lines = [f"# {system.name}: rules", ""]
    for k, blk in enumerate(system.blocks):
        ops = ", ".join(f"{w} {v}" for w, v in (("and", blk.conjunction),
                                                ("or", blk.disjunction),
                                                ("implication", blk.implication)) if v)
        lines += [f"## block {blk.name or k + 1}" + (f" ({ops})" if ops else ""), ""]
        grid = rule_grid(system, k)
        if grid is not None:
            a, b, out, rows = grid
            B = list(system.variable(b).terms)
            lines += [f"{out} by {a} (rows) and {b} (columns):", "",
                      "| " + " | ".join([f"{a} \\ {b}", *B]) + " |",
                      "|" + "---|" * (len(B) + 1)]
            for name, row in zip(system.variable(a).terms, rows):
                lines.append("| " + " | ".join([name, *row]) + " |")
            lines.append("")
        lines += [f"{i + 1}. {r.text()}" for i, r in enumerate(blk.rules)] + [""]
    return "\n".join(lines[:-1]) + "\n"


def _formula(system, term) -> str:
    """A Linear term as ``c1 x1 + c2 x2 + k`` over the inputs' names; a Function's formula."""
    if isinstance(term, Function):
        return term.formula
    c = list(term.coefficients)
    parts = [f"{a:g} {n}" for a, n in zip(c, system.input_names) if a != 0]
    if len(c) > len(system.inputs) and c[len(system.inputs)] != 0:
        parts.append(f"{c[len(system.inputs)]:g}")
    return " + ".join(parts).replace("+ -", "- ") or "0"


def draw_terms(system: FuzzySystem, points: int = 801):
    """One panel per variable, inputs then outputs: each term's membership
    over the range, named at its peak; a Sugeno output's constants as
    stems at their values, its linear and formula terms listed."""
    from toolbox.report import figure

    variables = [*system.inputs, *system.outputs]
    cols = min(2, len(variables))
    rows = math.ceil(len(variables) / cols)
    fig = figure(figsize=(5.2 * cols, 2.4 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False).ravel())
    for ax, v in zip(axes, variables):
        x, curves = term_curves(v, points)
        for name, mu in curves.items():
            line, = ax.plot(x, mu, lw=1.2)
            k = int(np.nanargmax(mu)) if np.any(np.isfinite(mu)) else 0
            ax.annotate(name, (x[k], mu[k]), textcoords="offset points", xytext=(0, 3),
                        ha="center", fontsize=7, color=line.get_color())
        consts = {n: t.value for n, t in v.terms.items() if isinstance(t, Constant)}
        for name, c in consts.items():
            ax.plot([c, c], [0, 1], lw=1.2)
            ax.annotate(name, (c, 1), textcoords="offset points", xytext=(0, 3),
                        ha="center", fontsize=7)
        other = [f"{n} = {_formula(system, t)}" for n, t in v.terms.items()
                 if isinstance(t, (Linear, Function))]
        if other:
            ax.text(0.02, 0.95, "\n".join(other), transform=ax.transAxes, va="top",
                    fontsize=7, family="monospace")
        span = [v.lo, v.hi] if v.hi > v.lo else [min(consts.values(), default=v.lo) - 1,
                                                  max(consts.values(), default=v.hi) + 1]
        ax.set_xlim(*span)
        ax.set_ylim(-0.02, 1.15)
        role = "input" if v in system.inputs else "output"
        ax.set_title(f"{role} {v.name} [{v.lo:g}, {v.hi:g}]", fontsize=9)
        ax.set_ylabel("membership")
        ax.set_xlabel(v.name)
        ax.grid(alpha=0.3)
    for ax in axes[len(variables):]:
        ax.set_visible(False)
    fig.suptitle(f"{system.name}: {system.kind} terms", fontsize=10)
    return fig


def draw_surface(system: FuzzySystem, output: str, inputs=None, at=None, points: int = 41,
                 mode: str = "exact"):
    """The control surface of :func:`surface` as a 3-D surface beside its
    contour map (a single-input system: its curve)."""
    from toolbox.report import figure

    if len(system.inputs) == 1:
        v = system.inputs[0]
        x = np.linspace(v.lo, v.hi, 20 * points)
        y = system.evaluate({v.name: x}, mode)[output]
        fig = figure(figsize=(6, 3.6), layout="constrained")
        ax = fig.add_subplot()
        ax.plot(x, y, lw=1.3)
        ax.set_xlabel(v.name)
        ax.set_ylabel(output)
        ax.grid(alpha=0.3)
        ax.set_title(f"{system.name}: {output}({v.name}), mode {mode}", fontsize=9)
        return fig
    X, Y, Z = surface(system, output, inputs, at, points, mode)
    names = list(inputs or system.input_names[:2])
    held = [n for n in system.input_names if n not in names]
    fig = figure(figsize=(10, 4.2), layout="constrained")
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.plot_surface(X, Y, Z, cmap="viridis", linewidth=0, antialiased=True)
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])
    ax.set_zlabel(output)
    ax2 = fig.add_subplot(1, 2, 2)
    cs = ax2.contourf(X, Y, Z, levels=20, cmap="viridis")
    fig.colorbar(cs, ax=ax2, label=output)
    ax2.set_xlabel(names[0])
    ax2.set_ylabel(names[1])
    title = f"{system.name}: {output} over {names[0]} and {names[1]}, mode {mode}"
    if held:
        title += " (held: " + ", ".join(f"{n} = {_held(system, n, at):g}" for n in held) + ")"
    fig.suptitle(title, fontsize=9)
    return fig
