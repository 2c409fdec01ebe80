"""``kind = "fis"``: any fuzzy system in a file as the loop's controller.

::

    [controllers.fz]
    kind = "fis"
    period = 0.01
    file = "motor.fis"                # .fis, .fll or .fcl, relative to the loop file
    mode = "exact"                    # exact | matlab | fuzzylite (the engine's semantics)
    inputs = ["error", "rate"]        # the signal fed to each input of the system, in order
    input_gains = [0.5, 0.05]         # each signal times its gain, then into the system
    output_gain = 24.0                # the system's output times this (one per actuated input)
    structure = "pd"                  # pd | pi | pd+i
    ki = 5.0                          # pd+i: the integral gain (one per controlled output)
    terms = { "e.Z" = [0.0, 0.3] }    # term parameters replacing the file's (FLL order)
    tune_terms = ["e"]                # terms the tuner moves too (a variable: all its terms)

Signals, per controlled output ``o`` (the bare names for a loop of one):
``error.o`` (reference minus output), ``rate.o`` (the error's backward
difference over the period, 0 at the first sample), ``integral.o`` (its
integral, held while a command is saturated), ``ref.o``, ``y.o``, and any
other plant output by name (then measured too). Defaults: ``inputs`` error,
rate and integral for a system of one, two or three inputs; ``outputs`` the
system's outputs, in order, one per actuated input.

Structures: ``pd`` ``u = G F(s)``; ``pi`` the incremental (velocity) form
``u_k = u_(k-1) + h G F(s)``, whose output limit is its anti-windup;
``pd+i`` ``u = G F(s) + ki integral(e)``, the integral held while the
command is saturated and pushed further. Where an output of the system
holds its previous value (``lock_previous``), the controller keeps it as a
state. Its small-signal model (margins) is the system's Jacobian at the
operating point (errors 0, the outputs at their start), by central
differences of its CasADi form; where the two one-sided slopes differ (a
kink there) or every slope is 0, the margins table says so.

``terms`` replaces the parameters of terms of the file's system, each
``"VARIABLE.TERM"`` given its parameters in fuzzylite's order (the FLL
file's: a Gaussian ``mean, sigma``; MATLAB's ``gaussmf`` is ``[sigma
mean]``), the height last where it is not 1. ``tune_terms`` names the terms
(or whole variables) whose parameters ``toolbox tune`` moves with the gains:
each by steps of the variable's range, within half of it either way, the
tuned values written back as ``terms``.
"""
from __future__ import annotations

import functools
import math
import re
from pathlib import Path

import casadi as ca
import numpy as np

from toolbox import config
from toolbox.control.kinds import LoopKind, register_kind
from toolbox.control.kinds.common import bias, clip, commands, measurements, numbers, tunable, tunable_limits

__all__ = ["load_system", "signals_of", "small_signal"]

_SIGNALS = ("error", "rate", "integral", "ref", "y")
FIELDS = {
    "file": config.Text(nonempty=True, doc="the fuzzy system: .fis, .fll or .fcl"),
    "mode": config.Text(("exact", "matlab", "fuzzylite"), default="exact"),
    "inputs": config.ListOf(config.Text(nonempty=True), min_len=1, default=config.OMIT),
    "outputs": config.ListOf(config.Text(nonempty=True), min_len=1, default=config.OMIT),
    "input_gains": config.Raw("a number or a list (one per input of the system)",
                              default=config.OMIT),
    "output_gain": config.Raw("a number or a list (one per actuated input)",
                              default=config.OMIT),
    "structure": config.Text(("pd", "pi", "pd+i"), default="pd"),
    "ki": config.Raw("a number or a list (one per controlled output)", default=config.OMIT),
    "terms": config.Raw('a table of "VARIABLE.TERM" = [parameters] (fuzzylite\'s order)',
                        default=config.OMIT),
    "tune_terms": config.ListOf(config.Text(nonempty=True), min_len=1, default=config.OMIT),
}


def _path(loop, c) -> Path:
    p = Path(c["file"])
    return p if p.is_absolute() else (Path(loop.path).parent / p).resolve()


@functools.lru_cache(maxsize=32)
def _read(path: str, stamp):
    from toolbox.control.fuzzy import FuzzySystem

    return FuzzySystem.from_file(path)


@functools.lru_cache(maxsize=256)
def _with_terms(base, terms: tuple):
    """``base`` with the terms ``((variable, term, parameters), ...)`` replaced."""
    import dataclasses

    from toolbox.control.fuzzy import FuzzySystem, make_term

    new = {}
    for var, term, values in terms:
        t = base.variable(var).terms[term]
        new.setdefault(var, {})[term] = make_term(t.kind, term, list(values))

    def swap(v):
        if v.name not in new:
            return v
        return dataclasses.replace(v, terms={k: new[v.name].get(k, t)
                                             for k, t in v.terms.items()})

    return FuzzySystem(base.name, [swap(v) for v in base.inputs],
                       [swap(v) for v in base.outputs], base.blocks, base.description)


def load_system(loop, c, terms: bool = True):
    """The controller's fuzzy system (read once per file version), with the
    table's ``terms`` in place of the file's (``terms=False``: as in the file)."""
    p = _path(loop, c)
    try:
        st = p.stat()
        stamp = (st.st_mtime_ns, st.st_size)
    except OSError:
        stamp = None
    base = _read(str(p), stamp)
    given = c.get("terms") if terms else None
    if not given:
        return base
    return _with_terms(base, tuple((*k.split(".", 1), tuple(float(x) for x in v))
                                   for k, v in sorted(given.items())))


def _term_of(system, name: str):
    """``(variable, term)`` of a ``"VARIABLE.TERM"`` name; ValueError naming what is there."""
    var, dot, term = name.partition(".")
    names = [v.name for v in (*system.inputs, *system.outputs)]
    if var not in names:
        raise ValueError(f"'{name}': '{system.name}' has no variable '{var}' (its variables: "
                         + ", ".join(names) + ")")
    v = system.variable(var)
    if not dot or term not in v.terms:
        raise ValueError(f"'{name}': say VARIABLE.TERM; the terms of '{var}' are "
                         + ", ".join(v.terms))
    return v, v.terms[term]


def _numeric(t) -> bool:
    return all(isinstance(x, (int, float)) for x in t.params()) and t.kind != "Discrete"


def term_shifts(loop, c) -> list:
    """The term parameters a tuner moves (``tune_terms``): ``(name, index,
    value, scale)`` per parameter, ``name`` a key of ``terms``, ``scale``
    the variable's range."""
    if not c.get("tune_terms"):
        return []
    system = load_system(loop, c)
    out = []
    for name in c["tune_terms"]:
        if "." in name:
            pairs = [_term_of(system, name)]
        else:
            v = system.variable(name)
            pairs = [(v, t) for t in v.terms.values()]
        for v, t in pairs:
            if not _numeric(t):
                continue
            hs = list(t.params())
            if getattr(t, "height", 1.0) != 1.0:
                hs = hs[:-1]                 # the height is not moved
            for i, x in enumerate(hs):
                out.append((f"{v.name}.{t.name}", i, float(x), float(v.hi - v.lo)))
    return out


def _defaults(system) -> list:
    n = len(system.inputs)
    if n > 3:
        return []
    return ["error", "rate", "integral"][:n]


def signals_of(loop, c, system) -> list:
    """(kind, output index or plant output name) of each input of the system."""
    out = []
    names = c.get("inputs") or _defaults(system)
    for s in names:
        kind, _, which = s.partition(".")
        if kind in _SIGNALS:
            if which:
                if which not in loop.outputs:
                    raise ValueError(f"'{s}': '{which}' is not a controlled output (they are "
                                     + ", ".join(loop.outputs) + ")")
                out.append((kind, loop.outputs.index(which)))
            elif len(loop.outputs) == 1:
                out.append((kind, 0))
            else:
                raise ValueError(f"'{s}': say which output ({kind}.NAME: "
                                 + ", ".join(f"{kind}.{o}" for o in loop.outputs) + ")")
        elif re.fullmatch(r"\w[\w.\[\]]*", s):
            out.append(("plant", s))
        else:
            raise ValueError(f"'{s}' is not a signal (error, rate, integral, ref, y, with "
                             "'.OUTPUT' in a loop of several, or a plant output)")
    return out


def measured(loop, c) -> list:
    extra = [s for s in (c.get("inputs") or []) if s.partition(".")[0] not in _SIGNALS]
    return list(loop.outputs) + [s for s in dict.fromkeys(extra) if s not in loop.outputs]


def check(loop, key, c) -> None:
    from toolbox.control.fuzzy import FuzzyError

    p = _path(loop, c)
    if not p.is_file():
        raise config.ConfigError(loop.path, f"{key}.file", "a fuzzy system file that exists "
                                 "(.fis, .fll or .fcl; paths are relative to the loop file)",
                                 config.show(c["file"]))
    try:
        system = load_system(loop, c, terms=False)
    except FuzzyError as exc:
        raise config.ConfigError(loop.path, f"{key}.file", given=config.show(c["file"]),
                                 problem=str(exc)) from None
    _check_terms(loop, key, c, system)
    system = load_system(loop, c)
    n_in, n_u, n_out = len(system.inputs), len(loop.inputs), len(loop.outputs)
    names = c.get("inputs") or _defaults(system)
    if len(names) != n_in:
        raise config.ConfigError(loop.path, f"{key}.inputs", f"{n_in} signals, one per input of "
                                 f"'{system.name}' ({', '.join(system.input_names)})",
                                 config.show(c.get("inputs", "nothing (missing)")))
    try:
        signals_of(loop, c, system)
    except ValueError as exc:
        raise config.ConfigError(loop.path, f"{key}.inputs", given=config.show(names),
                                 problem=str(exc)) from None
    outs = c.get("outputs") or system.output_names
    if len(outs) != n_u:
        raise config.ConfigError(loop.path, f"{key}.outputs", f"{n_u} outputs of "
                                 f"'{system.name}', one per actuated input "
                                 f"({', '.join(loop.inputs)}); its outputs: "
                                 + ", ".join(system.output_names), config.show(outs))
    for o in outs:
        if o not in system.output_names:
            raise config.ConfigError(loop.path, f"{key}.outputs", "outputs of "
                                     f"'{system.name}': " + ", ".join(system.output_names),
                                     config.show(o))
    c["input_gains"] = numbers(c.get("input_gains", 1.0), n_in, loop.path,
                               f"{key}.input_gains", "one per input of the system")
    c["output_gain"] = numbers(c.get("output_gain", 1.0), n_u, loop.path,
                               f"{key}.output_gain", "one per actuated input")
    if c["structure"] == "pd+i":
        if "ki" not in c:
            raise config.ConfigError(loop.path, f"{key}.ki", "a number or a list (the integral "
                                     "gain of the pd+i structure)", "nothing (missing)")
        c["ki"] = numbers(c["ki"], n_out, loop.path, f"{key}.ki", "one per controlled output")
    elif "ki" in c:
        raise config.ConfigError(loop.path, f"{key}.ki", "no ki (the integral gain is for "
                                 "structure = \"pd+i\")", config.show(c["ki"]))
    if c["structure"] in ("pi", "pd+i") and n_u != n_out:
        raise config.ConfigError(loop.path, f"{key}.structure", "pd (an integral per "
                                 "controlled output drives its own actuated input: give as "
                                 "many inputs as outputs)", config.show(c["structure"]))


def _check_terms(loop, key, c, system) -> None:
    from toolbox.control.fuzzy import FuzzyError

    terms = c.get("terms")
    if terms is not None:
        if not isinstance(terms, dict) or not terms:
            raise config.ConfigError(loop.path, f"{key}.terms", 'a table of "VARIABLE.TERM" = '
                                     "[parameters]", config.show(terms))
        for name, values in terms.items():
            try:
                v, t = _term_of(system, name)
            except ValueError as exc:
                raise config.ConfigError(loop.path, f"{key}.terms", given=config.show(name),
                                         problem=str(exc)) from None
            n = len(t.params())
            if not _numeric(t):
                raise config.ConfigError(loop.path, f'{key}.terms."{name}"', "a term with "
                                         f"numeric parameters (this is a {t.kind})",
                                         config.show(values))
            if not (isinstance(values, list) and all(
                    isinstance(x, (int, float)) and not isinstance(x, bool)
                    and math.isfinite(x) for x in values) and len(values) in (n, n + 1)):
                raise config.ConfigError(loop.path, f'{key}.terms."{name}"', f"a list of the "
                                         f"{n} parameters of its {t.kind} (now "
                                         f"{list(t.params())}, fuzzylite's order)",
                                         config.show(values))
        try:
            load_system(loop, c)
        except FuzzyError as exc:
            raise config.ConfigError(loop.path, f"{key}.terms", given=config.show(terms),
                                     problem=str(exc)) from None
    for name in c.get("tune_terms") or []:
        try:
            if "." in name:
                _, t = _term_of(system, name)
                ok = _numeric(t)
            else:
                v = system.variable(name)
                ok = any(_numeric(t) for t in v.terms.values())
        except (ValueError, FuzzyError) as exc:
            raise config.ConfigError(loop.path, f"{key}.tune_terms", given=config.show(name),
                                     problem=str(exc)) from None
        if not ok:
            raise config.ConfigError(loop.path, f"{key}.tune_terms", "terms with numeric "
                                     "parameters (not Discrete, Function or Linear)",
                                     config.show(name))


def small_signal(system, mode, s0, outs):
    """``(F0, J, notes)``: the system's outputs ``outs`` at the input point
    ``s0`` and their Jacobian there by central differences of its CasADi
    form, with what a reader must know (a kink, a zero slope)."""
    f = system.function(mode)
    s0 = np.asarray(s0, float)

    def F(s):
        r = f(*s)
        r = r if isinstance(r, (list, tuple)) else [r]
        return np.array([float(r[system.output_names.index(o)]) for o in outs])

    F0 = F(s0)
    J = np.zeros((len(outs), len(s0)))
    notes = []
    for i, v in enumerate(system.inputs):
        step = 1e-6 * max(abs(v.hi - v.lo), 1e-9)
        e = np.zeros(len(s0))
        e[i] = step
        right, left = (F(s0 + e) - F0) / step, (F0 - F(s0 - e)) / step
        J[:, i] = 0.5 * (left + right)
        scale = max(np.max(np.abs(J[:, i])), 1e-300)
        if np.max(np.abs(right - left)) > 1e-3 * scale and np.max(np.abs(right - left)) > 1e-12:
            notes.append(f"the slope along '{v.name}' is not defined at the operating point "
                         f"(left {left.tolist()}, right {right.tolist()}): the margins use "
                         "their mean")
    if not np.any(J):
        notes.append("every slope of the fuzzy system is 0 at the operating point: it has no "
                     "small-signal action there (the loop is open in the margins)")
    return F0, J, notes


def build(loop, name, c, y0, parameters, small_signal_model=False, export=False):
    from toolbox.core.casadi_model import ModelBuilder

    system = load_system(loop, c)
    mode = c["mode"]
    n, nu, h = len(loop.outputs), len(loop.inputs), c["period"]
    meas = measured(loop, c)
    sig = signals_of(loop, c, system)
    outs = c.get("outputs") or system.output_names
    gains = np.asarray(c["input_gains"], float)
    structure = c["structure"]
    uses_integral = structure == "pd+i" or any(k == "integral" for k, _ in sig)
    mb = ModelBuilder(name, f"fuzzy {structure} ({system.kind} '{system.name}', {mode} "
                      f"semantics) of {loop.title}", sample_period=h)
    # an exported controller's gains, limits and period are its parameters
    gs = tunable(mb, export, "input_gain", gains, [v.name for v in system.inputs],
                 doc="scaling of the signal into the system's input")
    G = tunable(mb, export, "output_gain", c["output_gain"], loop.inputs,
                doc="scaling of the system's output into the command")
    ki = tunable(mb, export, "ki", c["ki"], loop.outputs, doc="integral gain") \
        if "ki" in c else None
    hp = tunable(mb, export, "period", h, unit="s", doc="sample period")
    lo, hi, bounds = tunable_limits(mb, export, loop)
    prev = mb.state("prev_e", n, doc="the last error")
    first = mb.state("first", 1, start=1.0, doc="1 at the first sample (no rate yet)")
    I = mb.state("I", n, doc="integral of the error") if uses_integral else None
    u_rest = bias(loop, parameters)
    v = mb.state("v", nu, start=u_rest, doc="the last command (incremental form)") \
        if structure == "pi" else None
    locked = [o for o in system.outputs if o.lock_previous]
    last = mb.state("last", len(system.outputs),
                    doc="the system's last finite outputs (lock-previous)") if locked else None
    have = mb.state("have", len(system.outputs),
                    doc="1 once the output had a finite value") if locked else None
    ref = mb.input("ref", n, doc="reference of the controlled outputs")
    y = measurements(mb, len(meas))
    e = ref - y[:n]
    de = (1 - first) * (e - prev) / hp
    y0 = np.zeros(len(meas)) if y0 is None else np.asarray(y0, float)

    def signal(kind, which, symbolic=True):
        if kind == "plant":
            k = meas.index(which)
            return y[k] if symbolic else y0[k]
        if not symbolic:               # the operating point: errors 0, outputs at their start
            return {"error": 0.0, "rate": 0.0, "integral": 0.0, "ref": y0[which],
                    "y": y0[which]}[kind]
        return {"error": e, "rate": de, "integral": I if I is not None else e * 0,
                "ref": ref, "y": y[:n]}[kind][which]

    s = [gs[i] * signal(kind, which) for i, (kind, which) in enumerate(sig)]
    if small_signal_model:
        s0 = np.array([gains[i] * signal(kind, which, False)
                       for i, (kind, which) in enumerate(sig)])
        F0, J, _ = small_signal(system, mode, s0, outs)
        F = ca.DM(F0) + ca.DM(J) @ (ca.vertcat(*s) - ca.DM(s0))
        full = None
    else:
        prev_out = {o.name: ca.if_else(have[k] > 0, last[k], math.nan)
                    for k, o in enumerate(system.outputs)} if last is not None else None
        full = system.casadi(s, mode, previous=prev_out)
        F = ca.vertcat(*[full[o] for o in outs])
    rest = tunable(mb, export, "rest", u_rest, loop.inputs,
                   doc="the command at the operating point")
    if structure == "pd":
        raw = rest + G * F
    elif structure == "pi":
        raw = v + hp * G * F
    else:
        raw = rest + G * F + ki * I
    u = clip(raw, lo, hi, not small_signal_model, bounds)
    saturated = ca.SX(0)
    for k in range(nu):
        if math.isfinite(lo[k]) or math.isfinite(hi[k]):
            saturated = ca.logic_or(saturated, ca.fabs(raw[k] - u[k]) > 0)
    if I is not None:
        if structure == "pd+i":        # clamping, as the PID: held while pushed into a limit
            push = ki * e
            blo, bhi = bounds if bounds is not None else (lo, hi)
            hold = ca.vertcat(*[ca.logic_or(ca.logic_and(raw[k] > bhi[k], push[k] > 0),
                                            ca.logic_and(raw[k] < blo[k], push[k] < 0))
                                for k in range(n)])
            mb.update(I, I + hp * e * (1 - hold))
        else:
            mb.update(I, I + hp * e * (1 - saturated))
    mb.update(prev, e)
    mb.update(first, ca.SX(0.0))
    if v is not None:
        mb.update(v, u)
    if last is not None:
        now = ca.vertcat(*[full[o.name] if full is not None else last[k]
                           for k, o in enumerate(system.outputs)])
        finite = [ca.logic_and(now[k] == now[k], ca.fabs(now[k]) < math.inf)
                  for k in range(now.shape[0])]
        mb.update(last, ca.vertcat(*[ca.if_else(f, now[k], last[k]) for k, f in enumerate(finite)]))
        mb.update(have, ca.vertcat(*[ca.if_else(f, 1.0, have[k]) for k, f in enumerate(finite)]))
    commands(mb, u)
    for k, (v, sv) in enumerate(zip(system.inputs, s)):   # 1 at the edge of its universe
        mb.output(f"edge{k}", ca.if_else(ca.logic_or(sv <= v.lo, sv >= v.hi), 1.0, 0.0),
                  doc=f"1 where input '{v.name}' is at the edge of its range")
    return mb.build()


def notes(loop, c, y0) -> list:
    """What the margins of this controller must say (a kink, no slope)."""
    system = load_system(loop, c)
    sig = signals_of(loop, c, system)
    meas = measured(loop, c)
    y0 = np.zeros(len(meas)) if y0 is None else np.asarray(y0, float)
    gains = np.asarray(c["input_gains"], float)
    s0 = []
    for i, (kind, which) in enumerate(sig):
        base = y0[meas.index(which)] if kind == "plant" else \
            (y0[which] if kind in ("ref", "y") else 0.0)
        s0.append(gains[i] * base)
    return small_signal(system, c["mode"], s0, c.get("outputs") or system.output_names)[2]


KIND = register_kind(LoopKind(
    "fis", __doc__.split("\n\n")[0], FIELDS, check,
    lambda loop, name, c, y0, parameters, small_signal=False, export=False:
        build(loop, name, c, y0, parameters, small_signal, export),
    tunable=("input_gains", "output_gain", "ki"), measured=measured, shifts=term_shifts,
    notes=notes,
    how="small-signal model (the fuzzy system's Jacobian at the operating point, by central "
        "differences)", plant_free=True,
    anti_windup="`pi`: the velocity form's output limit; `pd+i`: clamping, as the PID"))
