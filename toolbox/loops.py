"""Loop files: a closed loop around any plant, described in TOML.

A loop file names a plant (an FMU, a CasADi model, or the built-in
quad-rotor), the inputs the controllers actuate and the outputs they
control, and one table per controller to compare::

    [plant]
    model = "toolbox.plants.dc_motor:dc_motor"   # or fmu = "motor.fmu", builtin = "quadrotor"
    inputs = ["V"]                  # actuated inputs, by name
    outputs = ["w"]                 # controlled outputs; the reference applies to them
    step = 0.001                    # the plant's communication step, s
    [plant.parameters]              # values by name (CasADi or FMU parameters)
    J = 0.01
    [plant.limits]                  # saturation of an actuated input: NAME = [min, max]
    V = [-24.0, 24.0]

    [controllers.pi]
    kind = "pid"                    # pid | lqr | fuzzy
    period = 0.01                   # s: sampled, zero-order hold, no computational delay
    kp = 100.0
    ki = 200.0

    [step]
    size = 1.0                      # a number, or one per output
    duration = 5.0                  # s

    [[variants]]
    name = "heavy rotor"
    parameters = { J = 0.02 }

    [objective]                     # toolbox tune --loop (defaults: loop_studies.OBJECTIVE)
    overshoot_limit = 5.0           # %

The plant is one of ``fmu = "PATH.fmu"``, ``model = "package.module:function"``
(a function returning a ``CasadiModel``) or ``builtin = "NAME"`` (an entry of
:data:`toolbox.plants.MODELS`: ``quadrotor``, ``dc_motor``).
``parameter_file`` gives parameter values from a parameter file (the format
of ``models/<model>/*.toml``; units checked against the model's; a built-in
model takes the name of one of its files), under ``[plant.parameters]``.

A plant takes one set of controller kinds
(:func:`toolbox.control.kinds.kinds_for`): on a built-in model with
controllers of its own, ``kind`` names one of them (the quad-rotor's
``fuzzy``, ``fuzzy_i``, ``pid``, ``lqr`` of :mod:`toolbox.control`: vector
ports, sampled at their gain file's period, ``gains = "NAME"`` for another
gain file); on every other plant a generic kind (below). A ``[[variants]]`` table
without parameters names one of the model's variants (disturbances and
sensor noise included). :func:`model_loop` wires those loops; the
quad-rotor's comparison builds its runs with it too.

Generic controllers are the kinds of :data:`toolbox.control.kinds.KINDS`
(all discrete at ``period``, each a CasADi model, so loops of CasADi plants
compile like the quad-rotor's): ``pid``, ``lqr``, ``fuzzy`` (the
dissertation's module) and ``fis`` (any fuzzy system in a FIS, FLL or FCL
file); each kind's module documents its keys, and a kind registered there
is a kind of every loop file whose plant takes the generic kinds.
"""
from __future__ import annotations

import contextlib
import hashlib
import importlib
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from toolbox import config
from toolbox.errors import ConfigurationError, PortError, ToolboxError

__all__ = ["Loop", "load_loop", "embedded_loop", "loop_diagram", "model_loop", "model_case", "loop_kind",
           "known_controller", "own_controller", "own_block", "controller_model", "plant_linearization", "lqr_gains",
           "export_model", "KINDS"]

from toolbox.control.kinds import KINDS  # noqa: E402  (the registry of controller kinds)
from toolbox.control.kinds.common import numbers as _numbers  # noqa: E402
from toolbox.control.kinds.lqr import lqr_gains  # noqa: E402


def _distribution(scales: bool = False) -> config.Table:
    """A drawn value: ``uniform`` between ``low`` and ``high``, or ``normal``
    (``mean``, ``std``) clipped to them; with ``scales``, a factor on the
    named parameters' values."""
    fields = {"dist": config.Text(("uniform", "normal"), default="uniform"),
              "low": config.Number(), "high": config.Number(),
              "mean": config.Number(default=config.OMIT),
              "std": config.Number(min=0, default=config.OMIT)}
    if scales:
        fields["scales"] = config.ListOf(config.Text(nonempty=True), min_len=1,
                                         default=config.OMIT, doc="parameters multiplied by "
                                         "the drawn factor")
    return config.Table(fields)


SCHEMA = config.Table({
    "title": config.Text(default=""),
    "plant": config.Table({
        "fmu": config.Text(nonempty=True, default=None),
        "model": config.Text(nonempty=True, default=None),
        "builtin": config.Text(nonempty=True, default=None),
        "parameter_file": config.Text(nonempty=True, default=None),
        **config.fmu_solver_fields(),
        "feedthrough": config.Raw("false, or a table output = [the inputs it depends on]",
                                  default=None, doc="an FMU plant's outputs whose "
                                  "dependencies its model description leaves out"),
        "inputs": config.ListOf(config.Text(nonempty=True), min_len=1),
        "outputs": config.ListOf(config.Text(nonempty=True), min_len=1),
        "step": config.Number("s", gt=0, doc="the plant's communication step"),
        "parameters": config.Table(rest=config.Value(), default=dict),
        "limits": config.Table(rest=config.Raw("[min, max]"), default=dict),
    }),
    "controllers": config.Table(rest=config.Raw("a controller table (kind = ...)")),
    "step": config.Table({
        "size": config.Raw("a number or one per output", default=1.0),
        "duration": config.Number("s", gt=0),
        "start": config.Number("s", min=0, default=0.0, doc="when the step comes (the loop "
                               "rests at its operating point before)"),
    }),
    "operating_point": config.Table({
        "inputs": config.Table(rest=config.Number(), default=dict),
        "outputs": config.Table(rest=config.Number(), default=dict),
        "trim": config.Flag(default=False),
    }, default=None),
    "variants": config.ListOf(config.Table({
        "name": config.Text(nonempty=True),
        "parameters": config.Table(rest=config.Value(), default=dict),
    }), default=list),
    "objective": config.Table({
        "itae_weight": config.Number("1/s2", min=0, default=1.0, doc="per unit of the ITAE of "
                                     "the normalised error"),
        "overshoot_limit": config.Number("%", min=0, default=5.0, doc="overshoot allowed"),
        "overshoot_weight": config.Number("1/%", min=0, default=10.0, doc="per percent of "
                                          "overshoot beyond the limit"),
        "settling_weight": config.Number("1/s", min=0, default=0.0, doc="per second of "
                                         "settling time (the run's duration if unsettled)"),
        "saturation_weight": config.Number("1/s", min=0, default=0.0, doc="per second an "
                                           "input spends at a limit"),
        "failure_penalty": config.Number("", min=0, default=1000.0, doc="a response that "
                                         "diverged or never reached 90 %"),
        "max_evaluations": config.Number(integer=True, min=1, max=100_000, default=60),
        "initial_step": config.Number(gt=0, max=5, default=0.3, doc="the first simplex's "
                                      "step in the log of every gain (0.3: a factor 1.35)"),
    }, default=dict),
    "solver": config.Table({
        "algebraic": config.Text(("error", "newton", "fixed-point"), default="error",
                                 doc="an algebraic loop (direct feedthrough all round) refused, "
                                 "or solved at every step"),
        "tolerance": config.Number("", gt=0, default=1e-10, doc="the residual allowed, "
                                   "relative to 1 + |value|"),
        "max_iterations": config.Number(integer=True, min=1, max=10_000, default=50),
        "relaxation": config.Number("", gt=0, max=1, default=1.0, doc="fixed-point: the "
                                    "share of each update taken"),
        "jacobian": config.Text(("auto", "directional", "differences"), default="auto",
                                doc="newton: the FMUs' directional derivatives where every "
                                "block of the loop has them, or forward differences"),
    }, default=dict),
    "montecarlo": config.Table({
        "samples": config.Number(integer=True, min=1, max=1_000_000, default=100),
        "seed": config.Number(integer=True, min=0, default=1),
        "parameters": config.Table(rest=config.Raw("[low, high] or { dist, low, high, mean, "
                                                   "std, scales }"), default=dict),
        "disturbance": config.Table({"force": _distribution(), "direction": _distribution()},
                                    default=None, doc="a steady horizontal force into a "
                                    "built-in model's disturbance input"),
        "noise": config.Table(rest=config.Number(min=0), default=dict,
                              doc="a built-in model's measured outputs: standard deviations"),
        "failure": config.Table({
            "settle_band": config.Number("", gt=0, lt=1, default=0.02, doc="not inside this "
                                         "band of the step by the end: failed"),
            "overshoot_limit": config.Number("%", min=0, default=5.0, doc="counted beside "
                                             "the failures"),
            "above": config.Table(rest=config.Number(), default=dict,
                                  doc="a figure of the run above its limit: failed"),
        }, default=dict),
    }, default=dict),
})


@dataclass
class Loop:
    """A checked loop file (see the module)."""

    path: str
    title: str
    plant: dict
    inputs: list
    outputs: list
    step: float
    parameters: dict
    limits: dict                       # input -> (lo, hi)
    controllers: dict                  # name -> table
    size: list                         # one per output
    duration: float
    variants: list = field(default_factory=list)
    montecarlo: dict = field(default_factory=dict)   # [montecarlo], checked (_montecarlo)
    objective: dict = field(default_factory=dict)    # the weights of toolbox tune --loop
    operating_point: dict | None = None              # [operating_point], checked
    step_start: float = 0.0                          # s, when the step comes
    solver: dict = field(default_factory=dict)       # [solver]: algebraic loops

    @property
    def algebraic(self) -> dict | None:
        """The master's ``algebraic=`` (None: an algebraic loop is refused)."""
        s = self.solver or {}
        if s.get("algebraic", "error") == "error":
            return None
        return {"method": s["algebraic"], "tolerance": s["tolerance"],
                "max_iterations": int(s["max_iterations"]), "relaxation": s["relaxation"],
                "jacobian": s["jacobian"]}
    _ops: dict = field(default_factory=dict, repr=False, compare=False)

    def limit(self, name: str) -> tuple[float, float]:
        return self.limits.get(name, (-math.inf, math.inf))

    def linearization(self, parameters: dict | None = None):
        """The plant's linearisation (:func:`plant_linearization`), at the
        operating point when the file gives one."""
        return plant_linearization(self, parameters)

    def operating(self, parameters: dict | None = None):
        """The :class:`~toolbox.operating_point.OperatingPoint` of the plant
        with ``parameters`` (the file's and a variant's), or None when the
        file has no ``[operating_point]``; solved once per parameter set."""
        if self.operating_point is None:
            return None
        key = tuple(sorted((k, repr(v)) for k, v in (parameters or {}).items()))
        if key not in self._ops:
            self._ops[key] = operating_point(self, parameters)
        return self._ops[key]

    def bias(self, parameters: dict | None = None) -> np.ndarray:
        """Every controller's command at rest: the operating point's inputs
        (0 without one), one per actuated input."""
        op = self.operating(parameters)
        if op is None:
            return np.zeros(len(self.inputs))
        return np.array([op.all_inputs[n] for n in self.inputs], float)


def load_loop(path) -> Loop:
    """Read and check a loop file; every error names the file and the key."""
    path = Path(path)
    return _loop(config.load(path, SCHEMA, "loop file"), path)


def embedded_loop(table: dict, path, key: str) -> Loop:
    """A loop file embedded as the table ``key`` of the file ``path`` (a
    requirement file's ``[test.loop]``): its paths relative to that file,
    every error naming the file and the key below ``key``."""
    path = Path(path)
    try:
        return _loop(SCHEMA.check(table, str(path), key), path)
    except config.ConfigError as exc:
        if exc.file != str(path) or exc.key.startswith(key):
            raise
        raise config.ConfigError(exc.file, f"{key}.{exc.key}" if exc.key else key,
                                 exc.expected, exc.given, problem=exc.problem,
                                 line=exc.line) from None


def _loop(data: dict, path: Path) -> Loop:
    """The loop of a checked loop-file table ``data`` read from ``path``."""
    pl = data["plant"]
    given = [k for k in ("fmu", "model", "builtin") if pl[k] is not None]
    if len(given) != 1:
        raise config.ConfigError(path, "plant", given=", ".join(given) or "none of them",
                                 problem="give exactly one of fmu = \"PATH.fmu\", model = "
                                 "\"package.module:function\" or builtin = \"quadrotor\"")
    if pl["fmu"] is not None:
        fmu = (path.parent / pl["fmu"]).resolve()
        if not fmu.is_file():
            raise config.ConfigError(path, "plant.fmu", "an FMU that exists (paths are relative "
                                     "to the loop file)", config.show(pl["fmu"]))
        pl["fmu"] = str(fmu)
    _check_feedthrough(path, pl)
    n_out = len(pl["outputs"])
    limits = {}
    for name, v in pl["limits"].items():
        ok = isinstance(v, list) and len(v) == 2 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and not math.isnan(x)
            for x in v)
        if not ok or not v[0] < v[1]:
            raise config.ConfigError(path, f"plant.limits.{name}", "[min, max] with min < max",
                                     config.show(v))
        if name not in pl["inputs"]:
            raise config.ConfigError(path, f"plant.limits.{name}", "an actuated input: one of "
                                     + ", ".join(pl["inputs"]), config.show(name))
        limits[name] = (float(v[0]), float(v[1]))
    if not data["controllers"]:
        raise config.ConfigError(path, "controllers", "at least one [controllers.NAME] table",
                                 "none")
    kind = _builtin(path, pl)
    own = kind.controller_kinds() if kind is not None else {}   # then the kinds it takes
    file_values = _parameter_file(path, pl, kind)
    size = _numbers(data["step"]["size"], n_out, path, "step.size", "one per output")
    if any(s == 0 for s in size):
        raise config.ConfigError(path, "step.size", "non-zero step sizes", config.show(size))
    ctx = _Context(str(path), data["title"] or path.stem, list(pl["inputs"]),
                   list(pl["outputs"]), pl["step"], size, limits)
    tagged = config.Tagged("kind", {k: config.Table(KINDS[k].schema().fields)
                                    for k in KINDS})
    for name, raw in list(data["controllers"].items()):
        key = f"controllers.{name}"
        if not name.isidentifier() or not name.isascii():
            raise config.ConfigError(path, f"controllers.{config.show(name)}", "a name of "
                                     "letters, digits and _ not starting with a digit (it names "
                                     "the controller's model, its FMU and its output files)")
        if not isinstance(raw, dict):
            raise config.ConfigError(path, key, "a table ([controllers.NAME] with kind = ...)",
                                     config.show(raw))
        if raw.get("kind") in own:
            data["controllers"][name] = _check_own(path, key, raw, pl, kind, limits)
            continue
        if own:                   # one registry per plant (kinds_for): the model's own
            raise config.ConfigError(path, f"{key}.kind", f"one of the {kind.name} model's own "
                                     "controllers: " + ", ".join(f'"{k}"' for k in own) +
                                     " (they drive its vector ports; the generic kinds "
                                     "control scalar outputs)", "nothing (missing)"
                                     if "kind" not in raw else config.show(raw["kind"]))
        if raw.get("kind") not in KINDS:
            raise config.ConfigError(path, f"{key}.kind", "one of " + ", ".join(
                f'"{k}"' for k in KINDS), "nothing (missing)" if "kind" not in raw
                else config.show(raw["kind"]))
        if "gains" in raw:               # (own controllers were taken above)
            raise config.ConfigError(path, f"{key}.gains", "no gain file (a gain file is for "
                                     "a built-in model's own controllers: this plant has "
                                     "none)", config.show(raw["gains"]))
        c = tagged.check(raw, str(path), key)
        ck = KINDS[c["kind"]]
        if c["period"] is None:
            raise config.ConfigError(path, f"{key}.period", "a number > 0 [s] (the sample "
                                     "period)", "nothing (missing)")
        ratio = c["period"] / pl["step"]
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            raise config.ConfigError(path, f"{key}.period", f"a whole multiple of the plant's "
                                     f"step {pl['step']:g} s", config.show(c["period"]))
        if c["period"] > data["step"]["duration"]:
            raise config.ConfigError(path, f"{key}.period", "a period no longer than the step's "
                                     f"duration ({data['step']['duration']:g} s)",
                                     config.show(c["period"]))
        if ck.square and len(pl["inputs"]) != n_out:
            raise config.ConfigError(path, f"{key}.kind", f"lqr (a {c['kind']} controller "
                                     "pairs each controlled output with one input: give as "
                                     "many inputs as outputs)", config.show(c["kind"]))
        ck.check(ctx, key, c)
        data["controllers"][name] = c
    mc = _montecarlo(path, data["montecarlo"], kind, {**file_values, **pl["parameters"]},
                     pl["parameter_file"] or "")
    if pl["fmu"] is None:          # a CasADi model's parameters are real numbers
        where = [(f"plant.parameters.{n}", x) for n, x in pl["parameters"].items()]
        where += [(f"variants[{k}].parameters.{n}", x) for k, v in enumerate(data["variants"])
                  for n, x in v["parameters"].items()]
        for key, x in where:
            xs = x if isinstance(x, list) else [x]
            if not xs or not all(isinstance(e, (int, float)) and not isinstance(e, bool)
                                 and math.isfinite(e) for e in xs):
                raise config.ConfigError(path, key, "a finite number (or a list of them, a "
                                         "vector parameter) in the model's units",
                                         config.show(x))
    duration, step = data["step"]["duration"], pl["step"]
    from toolbox.core.master import MAX_STEPS

    if not duration / step <= MAX_STEPS:          # a run that would not end (1e300 s, 1e-12 s)
        raise config.ConfigError(path, "step.duration", f"at most {MAX_STEPS:.0e} steps of "
                                 f"plant.step = {step:g} s ({MAX_STEPS * step:g} s)",
                                 f"{duration:g} s")
    seen = {}
    for k, v in enumerate(data["variants"]):
        if v["name"] == "nominal":
            raise config.ConfigError(path, f"variants[{k}].name", "a name other than "
                                     "\"nominal\" (the unchanged plant's run is named so)",
                                     config.show(v["name"]))
        if v["name"] in seen:
            raise config.ConfigError(path, f"variants[{k}].name", "a name no other variant has "
                                     f"(variants[{seen[v['name']]}] has it)",
                                     config.show(v["name"]))
        seen[v["name"]] = k
    variants = [_variant(path, k, v, kind, own, data["controllers"])
                for k, v in enumerate(data["variants"])]
    if data["step"]["start"] >= duration:
        raise config.ConfigError(path, "step.start", f"a time before the end of the run "
                                 f"(duration {duration:g} s)", f"{data['step']['start']:g} s")
    op = _check_operating(path, data["operating_point"], pl, kind)
    return Loop(str(path), data["title"] or path.stem, pl, list(pl["inputs"]),
                list(pl["outputs"]), pl["step"], {**file_values, **pl["parameters"]}, limits,
                data["controllers"], size, data["step"]["duration"], variants, mc,
                data["objective"], op, float(data["step"]["start"]), dict(data["solver"]))


def _montecarlo(path, mc: dict, kind, values: dict, parameter_set: str) -> dict:
    """The ``[montecarlo]`` table, checked: every drawn parameter as a
    distribution table (``[low, high]`` is uniform), in the file's order."""
    drawn = {}
    known = {**kind.nominal(parameter_set), **values} if kind is not None else None
    for name, v in mc["parameters"].items():
        key = f"montecarlo.parameters.{name}"
        if isinstance(v, list):
            ok = len(v) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                     and math.isfinite(x) for x in v)
            if not ok:
                raise config.ConfigError(path, key, "[low, high] (drawn uniformly between "
                                         "them) or a table { dist, low, high, ... }",
                                         config.show(v))
            v = {"dist": "uniform", "low": float(v[0]), "high": float(v[1])}
        drawn[name] = _checked_draw(path, key, _distribution(scales=True).check(
            v, str(path), key))
        for p in drawn[name].get("scales", ()):
            if known is not None and p not in known:
                raise config.ConfigError(path, f"{key}.scales", f"parameters of the {kind.name} "
                                         "model: " + ", ".join(known), config.show(p))
    mc = {**mc, "parameters": drawn}
    if mc["disturbance"] is not None:
        if kind is None or kind.disturbance is None:
            raise config.ConfigError(path, "montecarlo.disturbance", problem="a steady force "
                                     "needs a built-in model with a disturbance input "
                                     "(builtin = \"quadrotor\": F_ext)")
        mc["disturbance"] = {k: _checked_draw(path, f"montecarlo.disturbance.{k}", d)
                             for k, d in mc["disturbance"].items()}
    for sig in mc["noise"]:
        if kind is None or sig not in kind.measured:
            raise config.ConfigError(path, f"montecarlo.noise.{sig}", "a measured output of a "
                                     "built-in model" + (": " + ", ".join(kind.measured)
                                                         if kind is not None else ""),
                                     config.show(sig))
    if (mc["noise"] or mc["disturbance"]) and not kind.controller_kinds():
        raise config.ConfigError(path, "montecarlo.noise" if mc["noise"] else
                                 "montecarlo.disturbance", problem="sensor noise and a steady "
                                 "disturbance reach a built-in model's own controllers (the "
                                 f"quadrotor's); the {kind.name} model's controllers are the "
                                 "generic kinds: draw its parameters instead")
    return mc


def _checked_draw(path, key: str, d: dict) -> dict:
    if not d["low"] <= d["high"]:
        raise config.ConfigError(path, key, "low <= high", f"low {d['low']:g}, "
                                 f"high {d['high']:g}")
    if d["dist"] == "normal" and not {"mean", "std"} <= set(d):
        raise config.ConfigError(path, key, "mean and std for a normal distribution",
                                 "no " + " and no ".join(k for k in ("mean", "std")
                                                         if k not in d))
    if "scales" in d and d["low"] <= 0:
        raise config.ConfigError(path, f"{key}.low", "a factor > 0", f"{d['low']:g}")
    return d


def _check_operating(path, op, pl, kind):
    """``[operating_point]`` checked against the plant's ports (its values
    are solved when a run needs them: :func:`operating_point`)."""
    if op is None:
        return None
    key = "operating_point"
    if kind is not None:
        raise config.ConfigError(path, key, problem=f"a built-in model's loop starts at its "
                                 f"own trim ({kind.name}); leave [operating_point] out")
    if not op["inputs"] and not op["outputs"] and not op["trim"]:
        raise config.ConfigError(path, key, "inputs = { NAME = value }, outputs = { NAME = "
                                 "value } or trim = true", "an empty table")
    for name in op["inputs"]:
        if name not in pl["inputs"]:
            raise config.ConfigError(path, f"{key}.inputs.{name}", "an actuated input: one of "
                                     + ", ".join(pl["inputs"]), config.show(name))
    held = len(op["outputs"]) or (len(pl["outputs"]) if op["trim"] else 0)
    free = [n for n in pl["inputs"] if n not in op["inputs"]]
    if len(free) != held:
        what = ", ".join(op["outputs"]) or ("the controlled outputs" if op["trim"] else "none")
        raise config.ConfigError(path, key, problem=f"as many outputs held as inputs left to "
                                 f"solve for: {held} held ({what}), {len(free)} free "
                                 f"({', '.join(free) or 'none'}); give inputs for the rest, or "
                                 "outputs to hold")
    return op


def operating_point(loop: Loop, parameters: dict | None = None):
    """Solve the file's ``[operating_point]`` on the plant with ``parameters``
    (:mod:`toolbox.operating_point`): the inputs it gives fixed, the outputs
    it names (or, with ``trim = true``, the controlled outputs at their
    start values) held, the other actuated inputs and every state solved
    for. An input left on one of its limits there is refused."""
    from toolbox.operating_point import TrimError, trim_fmu, trim_model

    op = loop.operating_point
    free = [n for n in loop.inputs if n not in op["inputs"]]
    guess = {}
    for n in free:
        lo, hi = loop.limit(n)
        guess[n] = 0.5 * (lo + hi) if math.isfinite(lo) and math.isfinite(hi) else \
            (lo if math.isfinite(lo) else hi if math.isfinite(hi) else 0.0)
    try:
        if loop.plant["fmu"] is None:
            model, values = plant_model(loop, parameters)
            defaults = {n: float(np.ravel(g.default)[k]) if g.default is not None else 0.0
                        for g in model.inputs for k, n in enumerate(g.names)}
            held = dict(op["outputs"])
            if not held and op["trim"]:       # the controlled outputs where the plant starts
                y_start = model.h_fun(model.x_start(), [defaults[n] for n in
                                                         model.input_names], model.p_values(values))
                names = model.output_names
                y_start = np.asarray(y_start.full(), float).ravel()
                held = {k: float(y_start[names.index(k)]) for k in loop.outputs}
            for k in held:
                if k not in model.output_names:
                    raise config.ConfigError(loop.path, f"operating_point.outputs.{k}",
                                             "an output of the plant: one of "
                                             + ", ".join(model.output_names), config.show(k))
            point = trim_model(model, values, inputs=dict(op["inputs"]), outputs=held,
                               free=free, defaults=defaults, guess=guess)
        else:
            from toolbox.fmi.block import open_fmu

            _, md, _, _ = open_fmu(loop.plant["fmu"])
            if md.modelExchange is None:
                raise config.ConfigError(loop.path, "operating_point", problem="an operating "
                                         "point on an FMU is solved on its derivatives: this "
                                         "FMU is co-simulation only (give a model-exchange "
                                         "FMU, or leave [operating_point] out)")
            start = {**loop.parameters, **(parameters or {})}
            held = dict(op["outputs"])
            if not held and op["trim"]:
                from toolbox.fmi.linearize import linearize_fmu

                lin = linearize_fmu(loop.plant["fmu"], start=start)
                names = list(lin.ss.output_labels)
                held = {k: float(np.asarray(lin.y0, float)[names.index(k)]) for k in loop.outputs}
            point = trim_fmu(loop.plant["fmu"], start, inputs=dict(op["inputs"]), outputs=held,
                             free=free, guess=guess)
    except TrimError as exc:
        raise config.ConfigError(loop.path, "operating_point", problem=str(exc)) from None
    for n in loop.inputs:
        lo, hi = loop.limit(n)
        v = point.all_inputs[n]
        for side, bound in (("lower", lo), ("upper", hi)):
            if math.isfinite(bound) and abs(v - bound) <= 1e-12 * max(1.0, abs(bound)):
                raise config.ConfigError(loop.path, "operating_point", problem=f"input {n} = "
                                         f"{v:g} there sits on its {side} limit: a small signal "
                                         "would saturate on one side (the margins would be "
                                         "those of half the gain); choose a point inside the "
                                         "limits")
            if (side == "lower" and v < bound) or (side == "upper" and v > bound):
                raise config.ConfigError(loop.path, "operating_point", problem=f"input {n} = "
                                         f"{v:g} there is beyond its {side} limit {bound:g}: "
                                         "the plant cannot rest there")
    return point


@dataclass
class _Context:
    """The loop as the controller kinds' checks see it while the file is read."""

    path: str
    title: str
    inputs: list
    outputs: list
    step: float
    size: list
    limits: dict

    def limit(self, name: str) -> tuple[float, float]:
        return self.limits.get(name, (-math.inf, math.inf))


def _builtin(path, pl):
    """The :class:`~toolbox.plants.models.ModelKind` of a ``builtin =`` plant."""
    if pl["builtin"] is None:
        return None
    from toolbox.plants import MODELS

    if pl["builtin"] not in MODELS:
        raise config.ConfigError(path, "plant.builtin", "a built-in model: one of "
                                 + ", ".join(MODELS), config.show(pl["builtin"]))
    return MODELS[pl["builtin"]]


def _parameter_file(path, pl, kind) -> dict:
    """The values of ``parameter_file`` for a ``model =`` or ``fmu =`` plant
    (a built-in model takes it as its parameter set, by name or path)."""
    ref = pl["parameter_file"]
    if ref is None:
        return {}
    from toolbox.plants import load_parameters

    if ref.endswith(".toml"):
        file = (path.parent / ref).resolve()
        if not file.is_file():
            raise config.ConfigError(path, "plant.parameter_file", "a parameter file that exists "
                                     "(paths are relative to the loop file)", config.show(ref))
        ref = pl["parameter_file"] = str(file)
    if kind is not None:
        try:
            kind.nominal(ref)
        except ToolboxError as exc:
            raise config.ConfigError(path, "plant.parameter_file", given=config.show(
                pl["parameter_file"]), problem=str(exc)) from None
        return {}
    if not ref.endswith(".toml"):
        raise config.ConfigError(path, "plant.parameter_file", "the path of a parameter file "
                                 "(PATH.toml, relative to the loop file)", config.show(ref))
    params = load_parameters(ref)
    pl["parameter_units"] = {k: q.unit for k, q in params.items()}
    return {k: q.value for k, q in params.items()}


def _check_own(path, key, c, pl, kind, limits) -> dict:
    """A built-in model's own controller: its gain file sets its period."""
    if c.get("period") is not None:
        raise config.ConfigError(path, f"{key}.period", f"no period (the {kind.name} "
                                 f"controller '{c['kind']}' is sampled at its gain file's "
                                 "period)", config.show(c["period"]))
    generic = {k for ck in KINDS.values() for k in ck.fields}
    extra = [k for k in c if k not in ("kind", "gains", "period")]
    if extra:
        problem = f"only gains = \"NAME\" (the {kind.name} controller '{c['kind']}' takes its " \
            "design from its gain file)"
        if extra[0] in generic:
            raise config.ConfigError(path, f"{key}.{extra[0]}", problem, config.show(c[extra[0]]))
        raise config.ConfigError(path, f"{key}.{extra[0]}", problem=f"unknown key; {problem}")
    c = config.Table({"kind": config.Text(nonempty=True),
                      "gains": config.Text(nonempty=True, default=config.OMIT),
                      "period": config.Number("s", gt=0, default=None)}).check(c, str(path), key)
    if list(pl["inputs"]) != list(kind.inputs):
        raise config.ConfigError(path, "plant.inputs", f"{list(kind.inputs)} (what the "
                                 f"{kind.name} controllers drive)", config.show(pl["inputs"]))
    for o in pl["outputs"]:
        if o not in kind.references:
            raise config.ConfigError(path, "plant.outputs", f"outputs the {kind.name} "
                                     "controllers take a reference for: "
                                     + ", ".join(kind.references), config.show(o))
    if limits:
        raise config.ConfigError(path, "plant.limits", f"no limits (the {kind.name} model "
                                 "limits its inputs itself: set its parameters, e.g. F_max, in "
                                 "[plant.parameters])", config.show(next(iter(limits))))
    return c


def _variant(path, k, v, kind, own, controllers) -> dict:
    """A ``[[variants]]`` table; on a built-in model it may name one of the
    model's variants (then ``variant`` holds it)."""
    v = {**v, "variant": None}
    if kind is not None and v["name"] not in kind.variants and not v["parameters"]:
        raise config.ConfigError(path, f"variants[{k}].name", "parameters = { NAME = value } "
                                 f"or one of the {kind.name} model's variants: "
                                 + ", ".join(kind.variants), config.show(v["name"]))
    if kind is None or v["name"] not in kind.variants:
        return v
    var = kind.variants[v["name"]]
    if (var.force is not None or var.noise) and not own:    # its controllers: generic kinds
        raise config.ConfigError(path, f"variants[{k}].name", given=config.show(v["name"]),
                                 problem=f"the {kind.name} variant '{v['name']}' has a "
                                 "disturbance or sensor noise, which only a model's own "
                                 f"controllers take (not {next(iter(controllers))}): give "
                                 "parameters instead")
    v["variant"] = var
    return v


# ---------------------------------------------------------------- the plant
def _model_function(loop: Loop):
    """The function a ``model = "MODULE:FUNCTION"`` plant names: MODULE a
    Python file (``two_tank.py``, relative to the loop file), or a module
    found beside the loop file or on the Python path."""
    ref = loop.plant["model"]
    mod, colon, fn = ref.partition(":")
    if not (mod and colon and fn.isidentifier()):
        raise config.ConfigError(loop.path, "plant.model", "MODULE:FUNCTION (package.module or "
                                 "a file.py beside the loop file, then the function that "
                                 "returns a CasadiModel)", config.show(ref))
    here = Path(loop.path).resolve().parent
    try:
        if mod.endswith(".py"):
            module = _module_from_file((here / mod).resolve(), loop)
        else:
            sys.path.insert(0, str(here))        # a module beside the loop file
            try:
                module = importlib.import_module(mod)
            finally:
                with contextlib.suppress(ValueError):
                    sys.path.remove(str(here))
    except ModuleNotFoundError as exc:
        raise config.ConfigError(loop.path, "plant.model", given=config.show(ref),
                                 problem=f"module '{exc.name}' was not found (looked beside "
                                 f"the loop file, {here}, and on the Python path)") from None
    except ToolboxError:
        raise
    except Exception as exc:                     # the module itself failed to import
        raise config.ConfigError(loop.path, "plant.model", given=config.show(ref),
                                 problem=f"importing '{mod}' raised {type(exc).__name__}: "
                                 f"{exc}") from None
    if not hasattr(module, fn):
        raise config.ConfigError(loop.path, "plant.model", given=config.show(ref),
                                 problem=f"module '{mod}' has no function '{fn}'")
    return getattr(module, fn)


def _module_from_file(path: Path, loop: Loop):
    """The module of a Python file (imported once per file version)."""
    import importlib.util

    if not path.is_file():
        raise config.ConfigError(loop.path, "plant.model", given=config.show(loop.plant["model"]),
                                 problem=f"no Python file '{path}' (paths are relative to the "
                                 "loop file)")
    st = path.stat()
    key = (str(path), st.st_mtime_ns, st.st_size)
    if key not in _FILE_MODULES:
        name = "toolbox_loop_model_" + hashlib.sha1(str(path).encode()).hexdigest()[:12]
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module              # pickled functions find their module
        spec.loader.exec_module(module)
        _FILE_MODULES[key] = module
    return _FILE_MODULES[key]


_FILE_MODULES: dict = {}


def loop_kind(loop: Loop):
    """The built-in model of a ``builtin =`` loop (None for the others)."""
    if loop.plant["builtin"] is None:
        return None
    from toolbox.plants import model_kind

    return model_kind(loop.plant["builtin"])


def plant_model(loop: Loop, parameters: dict | None = None):
    """The CasADi model of a ``model =`` or ``builtin =`` plant with the
    file's (and a variant's) parameter values checked against the model's."""
    from toolbox.core.casadi_model import CasadiModel

    kind = loop_kind(loop)
    if kind is not None:
        model = kind.build(parameter_set=loop.plant["parameter_file"] or "")
    else:
        fn = _model_function(loop)
        if not callable(fn):
            raise config.ConfigError(loop.path, "plant.model", "package.module:function naming "
                                     "a function that returns a CasadiModel (this names a "
                                     f"{type(fn).__name__})", config.show(loop.plant["model"]))
        try:
            model = fn()
        except ToolboxError:
            raise
        except Exception as exc:           # the user's function failed: say so, in one line
            raise config.ConfigError(loop.path, "plant.model", given=config.show(
                loop.plant["model"]), problem=f"calling it raised {type(exc).__name__}: "
                f"{exc}") from None
        if not isinstance(model, CasadiModel):
            raise config.ConfigError(loop.path, "plant.model", "a function that returns a "
                                     "CasadiModel", type(model).__name__)
    _check_ports(loop, [g.name for g in model.inputs], [g.name for g in model.outputs])
    sizes = {g.name: g.size for g in (*model.inputs, *model.outputs)}
    for key, names in (("inputs", loop.inputs), ("outputs", loop.outputs)):
        for n in names:
            if sizes[n] != 1:
                raise config.ConfigError(loop.path, f"plant.{key}", "scalar ports (vector "
                                         "ports are not supported by loop files yet)",
                                         f"{config.show(n)} of size {sizes[n]}")
    values = {**loop.parameters, **(parameters or {})}
    units = dict(loop.plant.get("parameter_units", {}))
    for k in values:
        if k not in model.param_names:
            key = "plant.parameter_file" if k in units else f"plant.parameters.{k}"
            raise config.ConfigError(loop.path, key, f"a parameter of model '{model.name}': "
                                     "one of " + ", ".join(model.param_names), config.show(k))
    from toolbox.core.ports import units_compatible

    for q in model.params:
        if q.name in units and not units_compatible(units[q.name], q.unit):
            raise config.ConfigError(loop.path, "plant.parameter_file", f"the unit of model "
                                     f"'{model.name}''s parameter {q.name} [{q.unit}] (or one it "
                                     "converts)", f"[{units[q.name]}]")
    return model, values


def _check_ports(loop, in_ports, out_ports):
    """The loop's inputs and outputs are ports of the plant (by name)."""
    for key, names, have in (("inputs", loop.inputs, in_ports),
                             ("outputs", loop.outputs, out_ports)):
        for n in names:
            if n not in have:
                raise config.ConfigError(loop.path, f"plant.{key}", "ports of the plant: "
                                         + ", ".join(have), config.show(n))


def _check_feedthrough(path, pl) -> None:
    for key in ("rtol", "atol", "max_step"):
        if pl[key] is not None and (pl["fmu"] is None or pl["solver"] != "cvode"):
            raise config.ConfigError(path, f"plant.{key}", problem=f"{key} sets the CVode "
                                     "solver of an FMU plant: give solver = \"cvode\" (model "
                                     "exchange), or leave it out")
    ft = pl["feedthrough"]
    if ft is None:
        return
    if pl["fmu"] is None:
        raise config.ConfigError(path, "plant.feedthrough", "no feedthrough key (a CasADi "
                                 "model's outputs say what they depend on)", config.show(ft))
    ok = isinstance(ft, bool) or (isinstance(ft, dict) and all(
        isinstance(v, list) and all(isinstance(x, str) for x in v) for v in ft.values()))
    if not ok:
        raise config.ConfigError(path, "plant.feedthrough", "false (no output depends directly "
                                 "on an input) or a table output = [\"input\", ...]",
                                 config.show(ft))


def plant_block(loop: Loop, parameters: dict | None = None, name: str = "plant"):
    """The plant as a block with the file's and a variant's parameters."""
    op = loop.operating(parameters)
    if loop.plant["fmu"] is None:
        from toolbox.core.casadi_model import CasadiBlock

        model, values = plant_model(loop, parameters)
        return CasadiBlock(model, name, params=values, x0=op.x if op is not None else None)
    from toolbox.fmi import FmuBlock

    values = {**loop.parameters, **(parameters or {})}
    states = dict(zip(op.state_names, map(float, op.x))) if op is not None else None
    try:
        blk = FmuBlock(loop.plant["fmu"], name, interface=loop.plant["interface"],
                       solver=loop.plant["solver"], substeps=loop.plant["substeps"], start=states,
                       feedthrough=loop.plant["feedthrough"], rtol=loop.plant["rtol"],
                       atol=loop.plant["atol"], max_step=loop.plant["max_step"])
    except (ConfigurationError, PortError) as exc:
        if loop.plant["feedthrough"] is None:
            raise
        raise config.ConfigError(loop.path, "plant.feedthrough", problem=str(exc)) from None
    known = {p.name for p in blk.params}
    try:
        _check_ports(loop, [p.name for p in blk.inputs], [p.name for p in blk.outputs])
        for k, v in values.items():
            if k not in known:
                raise config.ConfigError(loop.path, f"plant.parameters.{k}", "a parameter of the "
                                         "FMU: one of " + (", ".join(sorted(known)) or "(none)"),
                                         config.show(k))
            blk.set_param(k, v)
    except BaseException:
        blk.close()
        raise
    return blk


def plant_linearization(loop: Loop, parameters: dict | None = None,
                        purpose: str = "an LQR design"):
    """``(A, B, C_all, D_all, output names, x0, u0, y0)`` of the plant at its
    start (inputs at 0), continuous time: the CasADi Jacobian, or the FMU's
    (model exchange, :func:`toolbox.fmi.linearize.linearize_fmu`);
    ``purpose`` says what needs it in the error of a co-simulation FMU."""
    op = loop.operating(parameters)
    if loop.plant["fmu"] is None:
        model, values = plant_model(loop, parameters)
        p = model.p_values(values)
        kind = loop_kind(loop)
        if op is not None:
            x0, u0 = op.x, np.array([op.all_inputs[n] for n in model.input_names], float)
        else:
            x0, u0 = (kind.trim(model) if kind is not None and kind.trim is not None else
                      (model.x_start(), np.zeros(model.nu)))
        x0, u0 = np.asarray(x0, float), np.asarray(u0, float)
        J = ca.Function("J", [model.x, model.u, model.p],
                        [ca.jacobian(model.f, model.x), ca.jacobian(model.f, model.u),
                         ca.jacobian(model.h, model.x), ca.jacobian(model.h, model.u), model.h])
        with np.errstate(all="ignore"):
            A, B, C, D, y0 = (np.array(m, float) for m in J(x0, u0, p))
        bad = [n for n, m in (("A", A), ("B", B), ("C", C), ("D", D), ("y0", y0))
               if not np.all(np.isfinite(m))]
        if bad:
            raise ToolboxError(f"{loop.path}: the plant's linearisation at its start has "
                               f"entries that are not finite ({', '.join(bad)}): a parameter "
                               "there divides by zero or overflows (values: "
                               + ", ".join(f"{k} = {v:g}" for k, v in values.items()
                                           if isinstance(v, (int, float))) + ")")
        names = [n for g in model.outputs for n in g.names]
        ins = [n for g in model.inputs for n in g.names]
        cols = [ins.index(n) for n in loop.inputs]      # the actuated inputs, in the loop's order
        return A, B[:, cols], C, D[:, cols], names, x0, u0[cols], y0.ravel()
    from toolbox.fmi.block import open_fmu
    from toolbox.fmi.linearize import linearize_fmu

    _, md, _, _ = open_fmu(loop.plant["fmu"])
    if md.modelExchange is None:
        advice = "use pid or fuzzy, or export the model as model exchange" \
            if purpose == "an LQR design" else "export the model as model exchange (a " \
            "co-simulation FMU's margins cannot be computed; its step response can)"
        raise config.ConfigError(loop.path, "plant.fmu", f"a model-exchange FMU for {purpose} "
                                 "(this one is co-simulation only: its states and Jacobian "
                                 f"cannot be read); {advice}", config.show(loop.plant["fmu"]))
    lin = linearize_fmu(loop.plant["fmu"], start={**loop.parameters, **(parameters or {})},
                        inputs=dict(op.all_inputs) if op is not None else None,
                        x=op.x if op is not None else None)
    ss = lin.ss
    names = list(ss.output_labels)
    ins = list(ss.input_labels)
    cols = [ins.index(n) for n in loop.inputs]
    u0 = np.asarray(lin.u0, float)[cols] if len(cols) else np.zeros(0)
    return (np.asarray(ss.A), np.asarray(ss.B)[:, cols], np.asarray(ss.C),
            np.asarray(ss.D)[:, cols], names, np.asarray(lin.x0, float), u0,
            np.asarray(lin.y0, float))


# ---------------------------------------------------------------- controllers
def controller_model(loop: Loop, name: str, y0=None, parameters: dict | None = None,
                     small_signal: bool = False, export: bool = False):
    """The controller ``name`` of the loop file as a discrete CasADi model
    with inputs ``ref`` (one per controlled output) and ``y0``, ``y1``...
    (the outputs it measures, :func:`measured`) and outputs ``u0``, ``u1``...
    (one per actuated input), built by its kind
    (:data:`toolbox.control.kinds.KINDS`). ``y0``: the measured outputs at
    the start (the derivative's and the estimate's starting point);
    ``small_signal``: the kind's small-signal model (the margins');
    ``export``: its gains, limits and period as parameters (a kind whose
    builder takes ``export``)."""
    known_controller(loop, name)
    c = loop.controllers[name]
    build = KINDS[c["kind"]].build
    if export:
        import inspect

        if "export" in inspect.signature(build).parameters:
            return build(loop, name, c, y0, parameters, small_signal, export=True)
    return build(loop, name, c, y0, parameters, small_signal)


def measured(loop: Loop, name: str) -> list:
    """The plant outputs controller ``name`` reads, in the order of its ``y`` inputs."""
    c = loop.controllers[name]
    return KINDS[c["kind"]].reads(loop, c)


# ---------------------------------------------------------------- wiring
def known_controller(loop: Loop, name: str) -> None:
    """Refuse a controller the loop file does not have, naming those it has."""
    if name not in loop.controllers:
        raise ToolboxError(f"{loop.path}: no controller '{name}'; the file has "
                           + ", ".join(loop.controllers))


def own_controller(loop: Loop, name: str) -> bool:
    """Whether controller ``name`` is one of a built-in model's own (its
    ``kind`` a name of the model's controller registry)."""
    kind = loop_kind(loop)
    if kind is None:
        return False
    k = loop.controllers[name]["kind"]
    return k in kind.controller_kinds() or (k.endswith(".fmu") and bool(kind.controllers))


def loop_diagram(loop: Loop, name: str, variant: dict | None = None):
    """``(diagram, plant block, targets, start)``: the plant, the controller
    ``name`` and the references: the controlled outputs' start values plus
    the step sizes, applied from t = 0. ``variant``: a ``[[variants]]``
    table (or a Monte Carlo draw: ``{"name", "parameters"}``)."""
    from toolbox.core import closed_loop
    from toolbox.core.casadi_model import CasadiBlock
    from toolbox.core.library import Constant

    parameters = dict((variant or {}).get("parameters") or {})
    if own_controller(loop, name):
        return _own_loop(loop, name, variant, parameters)
    if (variant or {}).get("force") is not None or (variant or {}).get("noise"):
        raise ToolboxError(f"{loop.path}: controller '{name}' is a generic "
                           f"{loop.controllers[name]['kind']}: a steady disturbance and sensor "
                           "noise reach only a built-in model's own controllers (the "
                           "quadrotor's)")
    registered = (variant or {}).get("variant")
    if registered is not None:           # a model's variant that only changes parameters
        parameters = {**registered.plant_params(loop_kind(loop).nominal(
            loop.plant["parameter_file"] or "")), **parameters}
    plant = plant_block(loop, parameters)
    try:
        start = _start_outputs(plant)
        for k in loop.outputs:
            if k not in start:
                raise config.ConfigError(loop.path, "plant.outputs", "scalar outputs of the "
                                         "plant (a vector output is controlled by its "
                                         "elements: not supported yet)", config.show(k))
        meas = measured(loop, name)
        for k in meas:
            if k not in start:
                raise config.ConfigError(loop.path, f"controllers.{name}.measurements",
                                         "outputs of the plant: " + ", ".join(start),
                                         config.show(k))
        model = controller_model(loop, name, y0=[start[k] for k in meas], parameters=parameters)
        targets = [start[k] + s for k, s in zip(loop.outputs, loop.size)]
        if loop.step_start > 0:       # at rest, then the step (a CasADi expression of t: fused)
            from toolbox.core.library import Source

            before = np.array([start[k] for k in loop.outputs])
            after, ts = np.array(targets), loop.step_start
            ref = Source("ref", lambda t: ca.if_else(t >= ts, ca.DM(after), ca.DM(before)),
                         shape=(len(targets),) if len(targets) > 1 else (), symbolic=True)
        else:
            ref = Constant("ref", np.array(targets) if len(targets) > 1 else targets[0])
        d = closed_loop(f"{Path(loop.path).stem}_{name}", plant, CasadiBlock(model, "ctrl"),
                        measure={f"y{k}": m for k, m in enumerate(meas)},
                        actuate={i: f"u{k}" for k, i in enumerate(loop.inputs)},
                        inputs={"ctrl.ref": ref})
    except BaseException:
        close = getattr(plant, "close", None)
        if close:
            close()
        raise
    return d, plant, dict(zip(loop.outputs, targets)), start


def _own_loop(loop: Loop, name: str, variant, parameters):
    """A built-in model under one of its own controllers (:func:`model_loop`)."""
    from toolbox.plants.models import Variant

    kind = loop_kind(loop)
    ctrl = own_block(kind, loop.controllers[name])
    v = variant or {}
    var = v.get("variant") or Variant(v.get("name", "nominal"), "", force=v.get("force"),
                                      noise=tuple((v.get("noise") or {}).items()))
    model = kind.build(parameter_set=loop.plant["parameter_file"] or "")
    start = _model_start(model)
    targets = {o: start[o] + s for o, s in zip(loop.outputs, loop.size)}
    # every reference the controller takes: the step's outputs moved, the others at their start
    ports = {q.name for q in ctrl.inputs}
    held = {o: start[o] for o, (port, _) in kind.references.items()
            if port in ports and o not in targets}
    try:
        d, plant = model_loop(kind, ctrl, {**targets, **held}, var,
                              name=f"{Path(loop.path).stem}_{name}", step=loop.step,
                              parameters={**loop.parameters, **parameters},
                              parameter_set=loop.plant["parameter_file"] or "",
                              plant=loop.plant.get("run_as") or "native",
                              seed=int(v["seed"] if v.get("seed") is not None
                                       else loop.plant.get("seed") or 1))
    except BaseException:
        close = getattr(ctrl, "close", None)
        if close:
            close()
        raise
    return d, plant, targets, {o: start[o] for o in loop.outputs}


def own_block(kind, c: dict, *, jit: bool = False):
    """The block ``ctrl`` of a built-in model's own controller ``c`` (a
    loop file's table: ``kind``, ``gains`` and, in a loop built in memory,
    ``design``), or of a controller FMU with their ports (``kind`` its
    path); ``jit`` compiles its CasADi functions."""
    own = kind.controller_kinds()
    if c["kind"] in own:
        k = own[c["kind"]]
        return k.build("ctrl", c.get("gains") or k.default_gains, dict(c.get("design", ())),
                       jit)
    from toolbox.control import make_controller  # checks the FMU for the controllers' ports

    return make_controller(c["kind"], "ctrl", jit=jit)


def model_case(kind, controller: str, steps: dict, *, duration: float, step: float = 1e-3,
               gains: str = "", design=(), plant: str = "native", seed: int = 1,
               name: str = "case") -> Loop:
    """A loop of the built-in model ``kind`` (a
    :class:`~toolbox.plants.models.ModelKind`) under one of its own
    controllers, built in memory: what a loop file with ``builtin =`` says,
    plus what only a program gives. ``controller``: a name of the model's
    controller registry, or the path of a controller FMU with their ports;
    ``steps``: ``{controlled output: step size}`` (the other references held
    at their start); ``gains``: its gain file (name or path; "" the
    default); ``design``: ``(parameter, value)`` pairs put into it;
    ``plant``: how to run the model (:data:`toolbox.plants.PLANTS` or a
    plant FMU); ``seed``: the sensor noise's. Run it with
    :func:`toolbox.analysis.loop_studies.run_loop`: its one controller is
    named by the stem of ``controller``."""
    table = {"kind": controller, "gains": gains, "design": tuple(design)}
    pl = {"builtin": kind.name, "parameter_file": "", "fmu": None, "model": None,
          "run_as": plant, "seed": seed}
    return Loop(name, name, pl, list(kind.inputs), list(steps), step, {}, {},
                {Path(controller).stem: table}, [float(v) for v in steps.values()],
                float(duration))


def export_model(loop: Loop | str | Path, name: str):
    """The loop's controller ``name`` as the discrete CasADi model its FMU is
    made of (``toolbox export controller --loop``), started where the loop
    starts (its measured outputs at the plant's start values)."""
    loop = loop if isinstance(loop, Loop) else load_loop(loop)
    known_controller(loop, name)
    if own_controller(loop, name):
        kind = loop.controllers[name]["kind"]
        raise ToolboxError(f"{loop.path}: controller '{name}' is the {loop.plant['builtin']} "
                           f"model's own '{kind}': export it with `toolbox export controller "
                           f"--controller {kind}`")
    plant = plant_block(loop)
    try:
        start = _start_outputs(plant)
        units = {p.name: p.unit for p in (*plant.inputs, *plant.outputs)}
    finally:
        close = getattr(plant, "close", None)
        if close:
            close()
    meas = measured(loop, name)
    missing = [k for k in meas if k not in start]
    if missing:
        raise config.ConfigError(loop.path, f"controllers.{name}", "outputs of the plant: "
                                 + ", ".join(start), config.show(missing[0]))
    model = controller_model(loop, name, y0=[start[k] for k in meas], export=True)
    return _with_loop_ports(loop, model, meas, units)


def port_units(loop: Loop) -> dict:
    """The units of the plant's ports, by name (read once per loop); a
    built-in model's by its ports' and their elements' names (``pos``, ``x``)."""
    if "_units" not in loop._ops and own_controller_plant(loop):
        model = loop_kind(loop).build(parameter_set=loop.plant["parameter_file"] or "")
        loop._ops["_units"] = {n: g.unit for g in (*model.inputs, *model.outputs)
                               for n in (g.name, *g.names)}
    if "_units" not in loop._ops:
        blk = plant_block(loop)
        try:
            loop._ops["_units"] = {p.name: p.unit for p in (*blk.inputs, *blk.outputs)} \
                if blk is not None else {}
        finally:
            close = getattr(blk, "close", None)
            if close:
                close()
    return loop._ops["_units"]


def own_controller_plant(loop: Loop) -> bool:
    """A built-in model's plant (its ports are vectors: no units by name here)."""
    return loop.plant["builtin"] is not None


def _with_loop_ports(loop: Loop, model, meas: list, units: dict):
    """The controller model with the loop's signal names and units on its
    ports: ``OUTPUT_ref`` for each reference, each measured output by its
    name, each command by the actuated input's name (its other outputs, a
    fuzzy controller's universe edges, as they are)."""
    from toolbox.core.casadi_model import CasadiModel, Group

    refs = [f"{o}_ref" for o in loop.outputs]
    taken = set(refs) | set(meas) | set(loop.inputs) | set(model.param_names)
    if len(taken) != len(refs) + len(meas) + len(loop.inputs) + len(model.param_names):
        raise ToolboxError(f"{loop.path}: the exported controller's port names would clash "
                           f"(references {refs}, measurements {meas}, commands "
                           f"{loop.inputs}, parameters {model.param_names})")
    old = {g.name: g for g in model.inputs}
    new_in, subst_old, subst_new = [], [], []
    ref_g = old["ref"]
    for k, name in enumerate(refs):
        sym = ca.SX.sym(name)
        o = loop.outputs[k]
        new_in.append(Group(name, sym, units.get(o, ""), f"reference of {o}", (name,)))
        subst_old.append(ref_g.sym[k])
        subst_new.append(sym)
    for k, name in enumerate(meas):
        sym = ca.SX.sym(name)
        new_in.append(Group(name, sym, units.get(name, ""), f"measured {name}", (name,)))
        subst_old.append(old[f"y{k}"].sym)
        subst_new.append(sym)
    a, b = ca.vertcat(*subst_old), ca.vertcat(*subst_new)
    f = ca.substitute(model.f, a, b)
    outs = []
    for g in model.outputs:
        expr = ca.substitute(g.sym, a, b)
        if g.name.startswith("u") and g.name[1:].isdigit():
            n = loop.inputs[int(g.name[1:])]
            outs.append(Group(n, expr, units.get(n, ""), f"command of {n}", (n,)))
        else:
            outs.append(Group(g.name, expr, g.unit, g.doc, g.names))
    return CasadiModel(model.name, model.states, new_in, model.params, f, outs,
                       model.description, sample_period=model.sample_period)


def _model_start(model) -> dict:
    """Every output element of a CasADi model at its start (inputs at their defaults)."""
    u = np.concatenate([np.broadcast_to(np.asarray(g.default if g.default is not None else 0.0,
                                                   float), (g.size,)) for g in model.inputs])
    y = np.asarray(model.h_fun(model.x_start(), u, model.p_values()), float).ravel()
    return dict(zip(model.output_names, y.tolist()))


def model_loop(kind, ctrl, targets: dict, variant, *, name: str, plant: str = "native",
               step: float = 1e-3, seed: int = 1, parameters: dict | None = None,
               parameter_set: str = ""):
    """``(diagram, plant block)``: the built-in model ``kind``
    (:class:`~toolbox.plants.models.ModelKind`) under ``ctrl``, one of its own
    controllers (or an FMU with their ports), with the references
    ``targets`` (``{controlled output: value}``, the others 0) under
    ``variant`` (parameter changes, a disturbance into the model's
    disturbance input: a function of t, or a constant vector, a parameter of
    a batch of flights; seeded sensor noise). ``plant``: how to run the model
    (:data:`toolbox.plants.PLANTS`, or a plant FMU's path)."""
    from toolbox.core import closed_loop
    from toolbox.core.library import Constant, GaussianNoise, Source
    from toolbox.plants import make_plant

    changes = {**variant.plant_params(kind.nominal(parameter_set)), **(parameters or {})}
    options = {"disturbance": True} if kind.disturbance else {}
    model = kind.build(changes, parameter_set=parameter_set, **options)
    plant_blk = make_plant(plant, model, step=step,
                           params=changes if plant.endswith(".fmu") else None)
    ports = {q.name: q for q in ctrl.inputs}
    refs: dict = {}
    for out, value in targets.items():
        port, element = kind.references[out]
        if port not in ports:
            raise ToolboxError(f"controller '{ctrl.name}' has no input {port}: it cannot take "
                               f"a step of {out}")
        if element is None:
            refs[port] = float(value)
        else:
            refs.setdefault(port, np.zeros(ports[port].shape))[element] = value
    units = {g.name: g.unit for g in model.outputs}
    inputs = {f"{ctrl.name}.{port}": Constant(port, v, unit=ports[port].unit)
              for port, v in refs.items()}
    noise = dict(variant.noise)
    measure, sensors = {}, {}
    shapes = {g.name: g.size for g in model.outputs}
    for k, sig in enumerate(kind.measured):
        if sig not in ports:
            continue                                  # an FMU controller without rates
        measure[sig] = sig
        if sig in noise:
            sensors[sig] = GaussianNoise(f"noise_{sig}", noise[sig], shape=(shapes[sig],),
                                         unit=units[sig], seed=seed * 10 + k,
                                         sample_period=ctrl.sample_period)
    if variant.force is not None:
        if not any(q.name == kind.disturbance for q in plant_blk.inputs):
            raise ToolboxError(f"plant '{plant}' has no input {kind.disturbance}: it cannot "
                               f"take the '{variant.name}' variant")
        size = next(g.size for g in model.inputs if g.name == kind.disturbance)
        inputs[f"plant.{kind.disturbance}"] = Source(
            "wind", variant.force, shape=(size,), unit="N", symbolic=True) \
            if callable(variant.force) else Constant("wind", np.asarray(variant.force, float),
                                                     unit="N")
    d = closed_loop(name, plant_blk, ctrl, measure=measure,
                    actuate={i: i for i in kind.inputs}, inputs=inputs, sensors=sensors)
    return d, plant_blk


def _start_outputs(plant) -> dict:
    """The plant's outputs at the start with its inputs at 0 (the value a
    step response starts from): one output evaluation."""
    plant._start(0.0)
    try:
        u = {p.name: p.coerce(np.zeros(p.shape)) for p in plant.inputs}
        y = plant._output(0.0, u)
        return {k: float(np.ravel(v)[0]) for k, v in y.items() if np.size(v) == 1}
    finally:
        plant._stop()
