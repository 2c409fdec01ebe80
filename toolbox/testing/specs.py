"""Requirement files: ``[[test]]`` tables read and checked (:func:`load_spec`), selected
and run in parallel (:func:`run_spec`)."""
from __future__ import annotations

import math
import os
import time as _time
import unicodedata
from dataclasses import dataclass, field
from pathlib import Path

from toolbox import config
from toolbox.errors import ConfigurationError, ToolboxError
from toolbox.testing.baselines import check_baseline, trace_text
from toolbox.testing.runs import _resolve_example, read_table, step_response
from toolbox.testing.verdicts import REQUIREMENTS, _applicable, check

_LOOP_KEYS = {"name", "controller", "plant", "axis", "size", "variant", "duration", "require"}
_FMU_KEYS = {"name", "fmu", "input", "output", "size", "duration", "step", "start", "target",
             "require", "fmi", "step_time", "settle", "stimulus", "table", "compare_to",
             "compare_start", "baseline", "solver"}


@dataclass
class TestSpec:
    """One ``[[test]]`` of a requirement file."""

    __test__ = False            # not a pytest test class

    name: str
    kind: str                                  # "loop" or "fmu"
    args: dict = field(default_factory=dict)   # the keyword arguments of step_response
    require: dict = field(default_factory=dict)
    baseline: dict | None = None               # file, compare_to, tolerances


def spec_schema() -> dict:
    """The schemas of a requirement file's ``[[test]]`` tables: ``"loop"``
    (a quad-rotor loop: ``controller`` given) and ``"fmu"`` (a plain FMU:
    ``fmu`` given)."""
    from toolbox.analysis.studies import AXES, VARIANTS

    require = config.Table({k: config.Number(unit, default=config.OMIT,
                                             **({} if k.startswith("final_value") else
                                                {"min": 0}))
                            for k, (_, unit, _) in REQUIREMENTS.items()}, default=dict)
    common = {"name": config.Text(nonempty=True), "require": require}
    recorded = config.Table({
        "file": config.Text(nonempty=True, doc="a recorded trace (CSV)"),
        "abs_tol": config.Number(min=0, default=0.0),
        "rel_tol": config.Number(min=0, default=0.0),
        "time_tol": config.Number("s", min=0, default=0.0)}, default=config.OMIT)
    loop = config.Table({
        **common, "controller": config.Text(nonempty=True, doc="fuzzy, fuzzy_i, pid, lqr or "
                                            "PATH.fmu"),
        "plant": config.Text(nonempty=True, default="native"),
        "axis": config.Text(AXES, default="z"),
        "size": config.Number("m, rad for yaw", nonzero=True, min=-100, max=100, default=1.0),
        "variant": config.Text(tuple(VARIANTS), default="nominal"),
        "duration": config.Number("s", gt=0, max=600, default=15.0), "baseline": recorded})
    fmu = config.Table({
        **common, "fmu": config.Text(nonempty=True, doc="a path or example:NAME"),
        "input": config.Text(nonempty=True, default=None, doc="none: the free response"),
        "output": config.Text(nonempty=True),
        "size": config.Number(nonzero=True, default=1.0, doc="the step (a ramp: per s)"),
        "stimulus": config.Text(("step", "ramp", "table"), default="step"),
        "table": config.Text(nonempty=True, default=config.OMIT, doc="a CSV: time,NAME"),
        "step_time": config.Number("s", min=0, default=0.0),
        "settle": config.Number("s", min=0, default=0.0),
        "compare_to": config.Text(nonempty=True, default=config.OMIT, doc="another FMU "
                                  "(PATH.fmu, example:NAME) or a CasADi model "
                                  "(package.module:function) under the same stimulus"),
        "compare_start": config.Table(rest=config.Value(), default=config.OMIT),
        "baseline": config.Table({
            "file": config.Text(nonempty=True, default=None, doc="a recorded trace (CSV)"),
            "abs_tol": config.Number(min=0, default=0.0),
            "rel_tol": config.Number(min=0, default=0.0),
            "time_tol": config.Number("s", min=0, default=0.0)}, default=config.OMIT),
        "duration": config.Number("s", gt=0, default=15.0),
        "step": config.Number("s", gt=0, default=config.OMIT),
        "start": config.Table(rest=config.Value(), default=dict),
        "solver": config.Table(config.fmu_solver_fields(), default=config.OMIT),
        "target": config.Number(default=config.OMIT),
        "fmi": config.Number(integer=True, min=2, max=3, default=2)})
    loopfile = config.Table({
        **common, "loop": config.Raw("a loop file, relative to this one, or a loop file's "
                                     "tables embedded as [test.loop]"),
        "controller": config.Text(nonempty=True, doc="a controller of the loop file"),
        "variant": config.Text(nonempty=True, default="nominal"), "baseline": recorded})
    return {"loop": loop, "fmu": fmu, "loopfile": loopfile}


def load_spec(path, *, baselines_anywhere: bool = False) -> list[TestSpec]:
    """Read and check a requirement file (:mod:`toolbox.config`); every
    error names the file, the test and the key. A baseline ``file`` lies
    under the requirement file's folder (``--accept`` writes it) unless
    ``baselines_anywhere`` allows absolute paths and ``..``."""
    from toolbox.analysis.studies import CONTROLLERS

    p = Path(path)
    data = config.load(p, config.Table({"title": config.Text(default=""),
                                        "test": config.ListOf(config.Table(rest=config.Raw()),
                                                              min_len=1)}),
                       "requirement")
    schemas = spec_schema()
    out, seen = [], set()
    for i, t in enumerate(data["test"]):
        name = t.get("name")
        where = f"test '{name}'" if isinstance(name, str) and name.strip() else f"test[{i}]"
        kind = "fmu" if "fmu" in t else "loopfile" if "loop" in t else "loop"
        if kind == "loop" and "controller" not in t:
            raise config.ConfigError(p, where, problem="give 'controller' (a quad-rotor loop) or "
                                     "'fmu' (a plain FMU)")
        args = schemas[kind].check(t, str(p), where)
        if name in seen:
            raise config.ConfigError(p, f"{where}.name", "a name no other test has", "a "
                                     "name used twice")
        if any(unicodedata.category(ch) in ("Cc", "Cs") for ch in name):
            raise config.ConfigError(p, f"test[{i}].name", "a name without control characters "
                                     "(a report, a terminal and JUnit XML show it)",
                                     config.show(name))
        seen.add(name)
        req = args.pop("require")
        model_figures = False
        if kind == "loopfile":
            from toolbox.loops import embedded_loop, load_loop, loop_kind, own_controller

            if isinstance(args["loop"], dict):     # the loop's tables, embedded
                key = f"{where}.loop"
                lp = embedded_loop(args["loop"], p, key)
                args["loop"], named = {"table": args["loop"], "path": str(p), "key": key}, key
            elif isinstance(args["loop"], str) and args["loop"]:
                f = (p.parent / args["loop"]).resolve()
                if not f.is_file():
                    raise config.ConfigError(p, f"{where}.loop", "a loop file that exists "
                                             "(paths are relative to the requirement file)",
                                             config.show(args["loop"]))
                lp, args["loop"], named = load_loop(f), str(f), f.name
            else:
                raise config.ConfigError(p, f"{where}.loop", "a loop file's path or its tables "
                                         "([test.loop])", config.show(args["loop"]))
            if args["controller"] not in lp.controllers:
                raise config.ConfigError(p, f"{where}.controller", "a controller of "
                                         f"{named}: one of " + ", ".join(lp.controllers),
                                         config.show(args["controller"]))
            model_figures = own_controller(lp, args["controller"]) and \
                getattr(loop_kind(lp), "figures", None) is not None
        elif kind == "loop":
            args["controller"] = _choice_or_fmu(p, where, "controller", args["controller"],
                                                CONTROLLERS)
            args["plant"] = _choice_or_fmu(p, where, "plant", args["plant"], ("native", "fmu"))
        else:
            fmi = args.pop("fmi")
            args["fmu"] = _fmu_path(p, where, args["fmu"], fmi)
            if (args["stimulus"] == "table") != ("table" in args):
                raise config.ConfigError(p, f"{where}.table", "a table (a CSV of time and the "
                                         "input's values) exactly when stimulus = \"table\"",
                                         "a table without it" if "table" in args else "none")
            if "table" in args:
                f = (p.parent / args["table"]).resolve()
                try:
                    times, values = read_table(f)
                except ConfigurationError as exc:
                    raise config.ConfigError(p, f"{where}.table", given=config.show(
                        args["table"]), problem=str(exc)) from None
                args["table"] = (times.tolist(), values.tolist())
            baseline = _baseline(p, where, args, fmi, baselines_anywhere)
            if args["input"] is None and args["stimulus"] != "step":
                raise config.ConfigError(p, f"{where}.stimulus", "an input to drive (a free "
                                         "response has no stimulus)", config.show(
                                             args["stimulus"]))
            if "step" in args:
                n = args["duration"] / args["step"]
                if abs(n - round(n)) > 1e-9 * max(1.0, n):
                    raise config.ConfigError(p, f"{where}.duration", "a whole number of steps "
                                             f"of {args['step']:g} s", f"{args['duration']:g}")
        for key in req:
            try:
                _applicable(key, kind, args.get("axis", ""), where=where,
                            model_figures=model_figures)
            except ConfigurationError as exc:
                raise config.ConfigError(p, f"{where}.require.{key}",
                                         problem=str(exc).split(": ", 1)[1]) from None
        if req.get("final_value_min", -math.inf) > req.get("final_value_max", math.inf):
            raise config.ConfigError(p, f"{where}.require", "final_value_min <= final_value_max",
                                     f"{req['final_value_min']:g} > {req['final_value_max']:g}")
        if kind != "fmu":
            baseline = _baseline(p, where, args, 2, baselines_anywhere)
        out.append(TestSpec(name, kind, args, req, baseline))
    return out


def _baseline(p, where, args, fmi: int, anywhere: bool = False) -> dict | None:
    """The baseline of a test (``[test.baseline]`` and ``compare_to``),
    checked; None when it has none."""
    b = args.pop("baseline", None)
    other = args.pop("compare_to", None)
    other_start = args.pop("compare_start", None)
    if other_start is not None and other is None:
        raise config.ConfigError(p, f"{where}.compare_start", "compare_to (the model these "
                                 "start values are for)", "none")
    if b is None and other is None:
        return None
    b = dict(b or {"file": None, "abs_tol": 0.0, "rel_tol": 0.0, "time_tol": 0.0})
    if (b["file"] is None) == (other is None):
        raise config.ConfigError(p, f"{where}.baseline", "either baseline.file (a recorded "
                                 "trace) or compare_to (another model), not both",
                                 "both" if other is not None else "neither")
    if b["file"] is not None:
        if not b["file"].endswith(".csv"):
            raise config.ConfigError(p, f"{where}.baseline.file", "a CSV file (PATH.csv, "
                                     "relative to the requirement file)", config.show(b["file"]))
        f = (p.parent / b["file"]).resolve()
        home = p.parent.resolve()
        if not anywhere and (Path(b["file"]).is_absolute() or not f.is_relative_to(home)):
            raise config.ConfigError(p, f"{where}.baseline.file", "a CSV file under the "
                                     f"requirement file's folder ({home}; `toolbox test "
                                     "--baselines-anywhere` allows absolute paths and '..')",
                                     config.show(b["file"]))
        b["file"] = str(f)
    if other is not None:
        if other.endswith(".fmu") or other.startswith("example:"):
            other = _fmu_path(p, where, other, fmi, key="compare_to")
            b["compare_to"] = {"fmu": other}
        elif ":" in other:
            b["compare_to"] = {"model": other}
        else:
            raise config.ConfigError(p, f"{where}.compare_to", "PATH.fmu, example:NAME or "
                                     "package.module:function (a CasADi model)",
                                     config.show(other))
        b["compare_to"]["start"] = dict(other_start if other_start is not None
                                        else args.get("start", {}))
    return b


def _choice_or_fmu(path, where, key, v, choices):
    if v.endswith(".fmu"):
        f = (Path(path).parent / v).resolve()
        if not f.is_file():
            raise config.ConfigError(path, f"{where}.{key}", "an FMU that exists (paths are "
                                     "relative to the requirement file)", config.show(v))
        return str(f)
    if v not in choices:
        raise config.ConfigError(path, f"{where}.{key}", "one of " + ", ".join(
            config.show(c) for c in choices) + " or PATH.fmu", config.show(v))
    return v


def _fmu_path(path, where, v, fmi, key: str = "fmu"):
    """A path relative to the file, or ``example:NAME`` (one of the
    toolbox's example FMUs, :data:`toolbox.fmi.examples.EXAMPLES` and
    ``STANDALONE``, built on first use)."""
    if v.startswith("example:"):
        from toolbox.fmi.examples import EXAMPLES, STANDALONE

        ex = v.split(":", 1)[1]
        if ex not in EXAMPLES and ex not in STANDALONE:
            raise config.ConfigError(path, f"{where}.{key}", "example:NAME with NAME one of "
                                     + ", ".join([*EXAMPLES, *STANDALONE]), config.show(v))
        if ex in STANDALONE and fmi not in STANDALONE[ex][1]:
            raise config.ConfigError(path, f"{where}.fmi", "an FMI version example "
                                     f"'{ex}' has: " + ", ".join(map(str, STANDALONE[ex][1])),
                                     str(fmi))
        return f"example:{ex}:{fmi}"
    f = (Path(path).parent / v).resolve()
    if not f.is_file():
        raise config.ConfigError(path, f"{where}.{key}", "an FMU that exists (paths are relative "
                                 "to the requirement file) or example:NAME", config.show(v))
    return str(f)


def _run_one(spec: TestSpec, accept: bool = False) -> dict:
    """Run one test (in a worker process): the response and the verdicts
    (``accept``: a baseline file is being recorded, not checked)."""
    wall = _time.perf_counter()
    try:
        args = dict(spec.args)
        if "fmu" in args:
            args["fmu"] = _resolve_example(args["fmu"])
        resp = step_response(**args)
        verdicts = check(resp, spec.require)
        if spec.baseline is not None and not accept:
            verdicts += check_baseline(resp, spec.baseline, args)
        error = None if resp.status == "finished" else f"the run ended early: {resp.status}"
    except ToolboxError as exc:
        resp, verdicts, error = None, [], f"{type(exc).__name__}: {exc}"
    return {"spec": spec, "response": resp, "verdicts": verdicts, "error": error,
            "time_s": _time.perf_counter() - wall}


def select(specs: list[TestSpec], pattern: str | None, path="") -> list[TestSpec]:
    """The tests whose name contains ``pattern`` (case-insensitive; ``not
    X`` for the others, ``A or B`` for either); all of them for None. No
    match is an error listing the names."""
    if not pattern:
        return list(specs)

    def match(name: str, expr: str) -> bool:
        expr = expr.strip()
        if " or " in expr:
            return any(match(name, e) for e in expr.split(" or "))
        if " and " in expr:
            return all(match(name, e) for e in expr.split(" and "))
        if expr.startswith("not "):
            return not match(name, expr[4:])
        return expr.lower() in name.lower()

    chosen = [s for s in specs if match(s.name, pattern)]
    if not chosen:
        raise ConfigurationError(f"{path}: no test matches -k {pattern!r}; the tests are: "
                                 + "; ".join(s.name for s in specs))
    return chosen


def run_spec(path, *, workers: int | None = None, scheduler: str | None = None,
             progress: bool = False, pattern: str | None = None,
             baselines_anywhere: bool = False) -> list[dict]:
    """Run every test of a requirement file (those :func:`select` picks with
    ``pattern``), in parallel; one dict per test (``spec``, ``response``,
    ``verdicts``, ``error``, ``time_s``), in file order."""
    from toolbox.analysis.sweep import run_parallel

    specs = select(load_spec(path, baselines_anywhere=baselines_anywhere), pattern, path)
    return run_parallel(_run_one, specs, workers=workers, scheduler=scheduler,
                        progress=progress)


def passed(r: dict) -> bool:
    return r["error"] is None and all(v.passed for v in r["verdicts"])


def accept_baselines(path, *, workers: int | None = None, pattern: str | None = None,
                     baselines_anywhere: bool = False) -> list:
    """Record (or refresh) the baseline files of a requirement file's tests:
    each test with ``[test.baseline] file`` is run and its trace written,
    all of them or none (staged, then put in place together). Returns
    ``(test name, file)`` pairs."""
    from toolbox.analysis.sweep import run_parallel
    from toolbox.files import stage_file, write_target
    from toolbox.runtime import held

    specs = [s for s in select(load_spec(path, baselines_anywhere=baselines_anywhere),
                               pattern, path)
             if s.baseline is not None and s.baseline.get("file")]
    if not specs:
        raise ConfigurationError(f"{path}: no test has a [test.baseline] file to record")
    results = run_parallel(_accept_one, specs, workers=workers, progress=False)
    for r in results:
        if r["error"]:
            raise ToolboxError(f"{path}: test '{r['spec'].name}': {r['error']}")
    targets = {}
    for r in results:
        f = r["spec"].baseline["file"]
        if f in targets:
            raise ToolboxError(f"{path}: tests '{targets[f][0]}' and '{r['spec'].name}' record "
                               f"the same baseline file '{f}': give each its own")
        targets[f] = (r["spec"].name, trace_text(r["response"].time, r["response"].y))
    staged = []
    try:
        for f, (_, text) in targets.items():
            staged.append((stage_file(f, text), write_target(f)))
        with held():                     # all of them in place, or none
            for tmp, f in staged:
                os.replace(tmp, f)
    except BaseException:
        for tmp, _ in staged:
            if tmp.exists():
                tmp.unlink()
        raise
    return [(name, Path(f)) for f, (name, _) in targets.items()]


def _accept_one(spec: TestSpec) -> dict:
    return _run_one(spec, accept=True)
