"""The ``toolbox`` command.

Sub-commands:

- ``toolbox fmu info PATH``: the variables of an FMU and its default experiment.
- ``toolbox fmu simulate PATH [--stop T] [--step H] [--start NAME=VALUE ...]
  [--interface cs|me] [--solver euler|rk4] [--input FILE.csv] [--isolate
  [--timeout S]] [--out FILE.csv]``: run one FMU through the master.
- ``toolbox export MODEL [--vehicle NAME] [--fmi 2|3] --out PATH.fmu`` (``quadrotor``, ``dc_motor``).
- ``toolbox linearize MODEL [--vehicle NAME] [--at trim] [--out FILE.json]``.
- ``toolbox study step --controller fuzzy|fuzzy_i|pid|lqr --axis x|y|z|yaw|xyz [--size M] --out DIR``.
- ``toolbox study compare --out DIR [--tuned [DIR]] [--scheduler tcp://HOST:PORT] [--workers N]``.
- ``toolbox study montecarlo --samples N [--controllers fuzzy,pid,lqr] [--seed S]
  [--study FILE] [--scheduler ADDR] --out DIR``: robustness over random plants, wind, noise.
- ``toolbox tune --controller fuzzy|fuzzy_i|pid|lqr [--objective FILE.toml]
  [--max-evaluations N] --out DIR``: tune a controller on the common objective.
- ``toolbox study margins [--controllers fuzzy,pid,...] [--tuned [DIR]] --out DIR``:
  gain, phase and delay margins of every loop at hover, with Bode plots.
- ``toolbox test FILE.toml [--junit FILE.xml] [--out DIR] [--workers N]
  [--scheduler ADDR]``: step-response requirements checked (exit 1 if any fails).
- ``toolbox fuzzy export [--module seed|all|pos_x...] --format fis|fcl|fll --out PATH``
  and ``toolbox fuzzy import PATH [--at E DE]``: fuzzy systems in other tools' formats.
- ``toolbox ssp simulate FILE.ssp [--stop T] [--step H] [--out FILE.csv]`` and
  ``toolbox ssp export --out FILE.ssp``: systems of FMUs as SSP archives.
- ``toolbox plan --scenario FILE --out DIR``: path planning (chapter 2).
- ``toolbox mission --scenario FILE [--controller fuzzy|fuzzy_i|pid|lqr] [--plant native|fmu]
  --out DIR``: the navigation mission (chapter 4).
- ``toolbox demo --out DIR``: the most complete study available.
- ``toolbox build-fmus --out DIR``: the FMUs the toolbox exports.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from toolbox.errors import ToolboxError

__all__ = ["main"]


MAX_STEPS = 10 ** 8      # a run longer than this is refused: it would not end in a session


def _run_size(start: float, stop: float, step: float, substeps: int = 1) -> None:
    """Refuse a stop time or step that is not a finite positive number, or a
    run of more than MAX_STEPS steps (counting an integrator's sub-steps),
    before anything runs."""
    import math

    for name, v in (("--stop", stop), ("--step", step)):
        if not math.isfinite(v):
            raise ToolboxError(f"{name} {v!r} is not a finite number of seconds")
    if stop <= start:
        raise ToolboxError(f"--stop {stop!r} must be after the start time {start!r} s")
    if step <= 0:
        raise ToolboxError(f"--step {step!r} must be a positive number of seconds")
    n = (stop - start) / step
    if n > MAX_STEPS:
        raise ToolboxError(f"--stop {stop:g} s with --step {step:g} s is {n:.3g} steps, more than "
                           f"{MAX_STEPS:.0e}: shorten the run or take a larger step")
    if n * substeps > MAX_STEPS:
        raise ToolboxError(f"--substeps {substeps} with {n:.3g} steps is {n * substeps:.3g} "
                           f"integrator steps, more than {MAX_STEPS:.0e}: take fewer substeps or "
                           "a shorter run")
    return int(math.ceil(n - 1e-9))


def _memory_check(steps: int, values: int) -> None:
    """Refuse a run whose recorded result (``values`` numbers per step,
    8 bytes each) would not fit in half the memory available now."""
    import os

    need = (steps + 1) * (values + 1) * 8.0
    try:
        free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):      # not on this system
        return
    if need > 0.5 * free:
        raise ToolboxError(f"the run records {steps + 1:.3g} samples of {values} values, "
                           f"{need / 1e9:.3g} GB, more than half the memory available "
                           f"({free / 1e9:.3g} GB): shorten the run or take a larger step")


def _named(registry: str, fmu: bool = True):
    """An argparse type: a name of the registry ``registry`` (controllers or
    plants), or the path of an FMU when ``fmu``; anything else is a usage
    error (exit 2) listing the names."""
    def kind(value: str) -> str:
        if registry == "controllers":
            from toolbox.control import CONTROLLERS as names
        else:
            from toolbox.plants import PLANTS as names
        if value in names or (fmu and value.endswith(".fmu")):
            return value
        raise argparse.ArgumentTypeError(
            f"{value!r} is not one of {', '.join(names)}" + (" or a PATH.fmu" if fmu else ""))

    kind.__name__ = registry[:-1]
    return kind


def _choices(registry: str) -> str:
    if registry == "controllers":
        from toolbox.control import CONTROLLERS as names
    else:
        from toolbox.plants import PLANTS as names
    return "{" + ",".join(names) + "}"


def _progress(args) -> bool:
    """Progress bars on stderr (only drawn when it is a terminal), unless
    ``--quiet``."""
    return not getattr(args, "quiet", False)


def _fail(msg: str) -> int:
    print(f"toolbox: error: {msg}", file=sys.stderr)
    return 2


# ----------------------------------------------------------------- fmu info
def _fmu_info(args) -> int:
    from toolbox.fmi.block import open_fmu
    from toolbox.fmi.description import interface

    path, md, _, _ = open_fmu(args.path)        # reads modelDescription.xml only
    kinds = [f"{k} ('{v.modelIdentifier}')" for k, v in (("co-simulation", md.coSimulation),
                                                         ("model exchange", md.modelExchange))
             if v is not None]
    print(f"FMU          {args.path}")
    print(f"model        {md.modelName}, FMI {md.fmiVersion}, {' and '.join(kinds)}")
    if md.description:
        print(f"description  {md.description}")
    de = md.defaultExperiment
    if de is not None:
        parts = [f"{k} {getattr(de, a)} s" for k, a in (("start", "startTime"),
                 ("stop", "stopTime"), ("step", "stepSize")) if getattr(de, a) is not None]
        print(f"experiment   {', '.join(parts) or '(none)'}")
    else:
        print("experiment   (none declared)")
    shapes = interface(md, path=path).variables
    rows = [("name", "causality", "type", "unit", "start", "description")]
    for v in md.modelVariables:
        unit = v.unit or (getattr(v.declaredType, "unit", None) if v.declaredType else None) or ""
        shape = shapes[v.name].shape
        typ = v.type + (f"[{','.join(map(str, shape))}]" if shape else "")
        rows.append((v.name, v.causality or "", typ, unit, "" if v.start is None else
                     str(v.start), v.description or ""))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    print(f"variables    {len(rows) - 1}")
    for r in rows:
        print("  " + "  ".join(c.ljust(w) for c, w in zip(r, widths)) + "  " + r[5])
    return 0


# ------------------------------------------------------------- fmu validate
def _fmu_validate(args) -> int:
    """The FMU's problems, one line each (exit 1), or one line saying it is
    valid (exit 0): FMPy's schema and structure checks of the model
    description, then the toolbox's (archive safety, identifiers, the binary
    for this platform, ports and types), loading each interface it offers."""
    from fmpy.validation import validate_fmu

    from toolbox.errors import FmuError
    from toolbox.fmi import FmuBlock
    from toolbox.fmi.block import open_fmu

    path = str(args.path)
    problems = []
    try:
        _, md, _, _ = open_fmu(path)
    except FmuError as exc:
        print(f"{path}: {exc}")
        return 1
    try:
        problems += [f"model description: {p}" for p in validate_fmu(path)]
    except Exception as exc:            # FMPy could not run its checks
        problems.append(f"model description could not be checked by FMPy: {exc}")
    offered = [k for k, v in (("cs", md.coSimulation), ("me", md.modelExchange)) if v is not None]
    for kind in offered:
        try:
            FmuBlock(path, "fmu", interface=kind).close()
        except FmuError as exc:
            problems.append(f"{'co-simulation' if kind == 'cs' else 'model exchange'}: {exc}")
    for p in problems:
        print(f"{path}: {p}")
    if not problems:
        print(f"{path}: valid (FMI {md.fmiVersion}, {' and '.join(offered)}; "
              f"{len(md.modelVariables)} variables)")
    return 1 if problems else 0


# ------------------------------------------------------------- fmu simulate
def _parse_start(items):
    """NAME=VALUE pairs: true/false, integers and numbers as such; anything
    else stays a string (for String variables, enumeration items and hex
    Binary values)."""
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ToolboxError(f"--start {item!r}: write NAME=VALUE")
        v = value.strip()
        if v.lower() in ("true", "false"):
            out[name] = v.lower() == "true"
            continue
        try:
            out[name] = int(v) if v.lstrip("+-").isdigit() else float(v)
        except ValueError:
            out[name] = value
    return out


def _table_for(blk, path):
    """An InputTable feeding the FMU's inputs from a CSV file: columns named
    after ports, FMI variables or port elements ``u[0]``."""
    import numpy as np

    from toolbox.core.table import InputTable, read_table

    t, cols = read_table(path)
    ports = {p.name: p for p in blk.inputs}
    by_var = {e.name: s.port.name for s in blk._iface.inputs for e in s.elements
              if s.port.shape == ()}
    signals, seen = {}, {}
    for col, values in cols.items():
        name = by_var.get(col, col)
        base, _, idx = name.partition("[")
        if name in ports and ports[name].shape == ():
            signals[name] = values
            continue
        if base in ports and idx.endswith("]") and idx[:-1].isdigit():
            seen.setdefault(base, {})[int(idx[:-1])] = values
            continue
        raise ToolboxError(f"--input {path}: column '{col}' is not an input of the FMU; "
                           f"inputs: {', '.join(ports) or '(none)'}")
    for base, parts in seen.items():
        n = ports[base].size
        if sorted(parts) != list(range(n)):
            raise ToolboxError(f"--input {path}: input '{base}' has {n} elements; give the "
                               f"columns {base}[0] to {base}[{n - 1}]")
        signals[base] = np.stack([parts[i] for i in range(n)], axis=1).reshape(
            (len(t), *ports[base].shape))
    md_vars = {v.name: v for v in blk.model_description.modelVariables}
    from toolbox.fmi.description import check_range

    for name, values in signals.items():
        spec = next(s for s in blk._iface.inputs if s.port.name == name)
        if ports[name].kind != "float":
            frac = np.asarray(values, float) % 1
            if np.any(frac != 0):
                row = int(np.argmax(np.ravel(frac != 0)))
                raise ToolboxError(f"--input {path}: input '{name}' is of type "
                                   f"{md_vars[spec.elements[0].name].type} and takes whole "
                                   f"numbers; the column holds {float(np.ravel(values)[row])!r}")
        for e in spec.elements:
            check_range(md_vars[e.name], values, path, f"--input value of input '{name}':")
    discrete = [s.port.name for s in blk._iface.inputs if s.port.name in signals and any(
        md_vars[e.name].variability != "continuous" for e in s.elements)]
    return InputTable("input", t, signals, kinds={k: ports[k].kind for k in signals},
                      discrete=discrete, units={k: ports[k].unit for k in signals})


def _fmu_simulate(args) -> int:
    import math

    import numpy as np

    from toolbox.core import Diagram, Master, Result
    from toolbox.core.library import Constant
    from toolbox.fmi import FmuBlock
    from toolbox.fmi.block import open_fmu

    starts = _parse_start(args.start)
    _, md, _, _ = open_fmu(args.path, args.interface)
    ports = {v.name for v in md.modelVariables if v.causality == "input"}
    params = {v.name for v in md.modelVariables if v.causality == "parameter"}
    known = {v.name for v in md.modelVariables}
    for k in starts:
        if k not in known:
            raise ToolboxError(f"--start {k}: the FMU has no parameter or input of that name; "
                               f"parameters: {', '.join(sorted(params)) or '(none)'}; inputs: "
                               f"{', '.join(sorted(ports)) or '(none)'}")
    kw = dict(interface=args.interface, solver=args.solver, substeps=args.substeps)
    if args.isolate:
        kw.update(isolate=True, timeout=args.timeout)
    elif args.timeout is not None:
        raise ToolboxError("--timeout needs --isolate: a call inside this process cannot be "
                           "interrupted")
    # numeric inputs become constant signals; everything else is a start value
    blk = FmuBlock(args.path, "fmu", start={k: v for k, v in starts.items()
                                            if k not in params and k not in ports}, **kw)
    try:
        inputs = {k: v for k, v in starts.items() if k in ports}
        skipped = set(blk.skipped)
        extra = {k: v for k, v in inputs.items() if k in skipped}
        if extra:      # string and binary inputs are start values too
            blk.close()
            blk = FmuBlock(args.path, "fmu", start={**{k: v for k, v in starts.items()
                                                       if k not in params and k not in ports},
                                                    **extra}, **kw)
            inputs = {k: v for k, v in inputs.items() if k not in skipped}
        for k, v in starts.items():
            if k in params:
                blk.set_param(k, v)
        names = {p.name for p in blk.inputs}
        d = Diagram("simulate")
        d.add(blk)
        table = _table_for(blk, args.input) if args.input else None
        if table is not None:
            d.add(table)
            for p in table.outputs:
                d.connect(f"input.{p.name}", f"fmu.{p.name}")
        for k, v in inputs.items():
            pname = k.replace(".", "_")
            if pname not in names:
                raise ToolboxError(f"--start {k}: the FMU has no scalar input of that name; "
                                   f"inputs: {', '.join(names) or '(none)'}")
            if table is not None and pname in table.values:
                raise ToolboxError(f"--start {k}: the input is also a column of --input")
            port = blk.input(pname)
            if port.shape != ():
                raise ToolboxError(f"--start {k}: input '{pname}' has shape {port.shape}; "
                                   "give it through --input columns")
            value = blk.check_value(blk._iface.inputs[[s.port.name for s in
                                                       blk._iface.inputs].index(pname)]
                                    .elements[0].name, v)
            d.add(Constant(f"in_{pname}", port.coerce(value), unit=port.unit))
            d.connect(f"in_{pname}.y", f"fmu.{pname}")
        de = blk.model_description.defaultExperiment
        start = float(de.startTime) if de is not None and de.startTime is not None else 0.0
        stop = args.stop if args.stop is not None else (
            float(de.stopTime) if de is not None and de.stopTime is not None else 1.0)
        step = args.step if args.step is not None else (
            float(de.stepSize) if de is not None and de.stepSize is not None else
            (stop - start) / 500)
        steps = _run_size(start, stop, step, (args.substeps or 1) if blk.interface == "me" else 1)
        outs = [p.name for p in blk.outputs]
        if args.output_variables is not None:
            wanted = [v.strip() for v in args.output_variables.split(",") if v.strip()]
            unknown = [v for v in wanted if v.replace(".", "_") not in outs]
            if not wanted or unknown:
                raise ToolboxError(f"--output-variables {args.output_variables!r}: "
                                   + (f"'{unknown[0]}' is not an output of the FMU; "
                                      if unknown else "name at least one output; ")
                                   + f"outputs: {', '.join(outs) or '(none)'}")
            outs = [v.replace(".", "_") for v in wanted]
        every = 1
        if args.output_interval is not None:
            ratio = args.output_interval / step
            if not (math.isfinite(ratio) and ratio >= 1 - 1e-9
                    and abs(ratio - round(ratio)) <= 1e-9 * ratio):
                raise ToolboxError(f"--output-interval {args.output_interval!r} s: give a "
                                   f"whole multiple of the step {step:g} s")
            every = int(round(ratio))
        _memory_check(steps // every, sum(blk.output_port(o).size for o in outs))
        master = Master(d, step, t0=start)
        try:
            res = master.run(stop, progress=_progress(args), record=[f"fmu.{o}" for o in outs])
            if every > 1:           # the communication points on the output grid
                keep = np.arange(0, len(res), every)
                res = Result(res.time[keep], {k: v[keep] for k, v in res.signals.items()},
                             res.status, res.reason, res.units, res.meta, res.labels)
        except ToolboxError as exc:
            if args.out and exc.result is not None and len(exc.result):
                _plain(exc.result, Result).save(args.out, header=False)
                print(f"toolbox: kept {len(exc.result)} samples up to the error in {args.out}",
                      file=sys.stderr)
            raise
        plain = _plain(res, Result)
        if args.out:
            path = plain.save(args.out, header=False)
            print(f"wrote {len(plain)} samples of {len(plain.signals)} outputs to {path}")
        else:
            sys.stdout.write(plain.to_csv(header=False))
        if res.status == "terminated":
            print(f"toolbox: the FMU ended the simulation at t = {res.time[-1]:g} s: "
                  f"{res.reason}", file=sys.stderr)
        others = [v.name for v in blk.model_description.modelVariables
                  if v.causality == "output" and v.name in skipped]
        if others and res.status != "error":
            print("toolbox: final values of outputs that are not numbers: " + ", ".join(
                f"{k} = {_show(blk.get(k))}" for k in others), file=sys.stderr)
    finally:
        blk.close()
    return 0


def _show(value) -> str:
    return value.hex() if isinstance(value, bytes) else repr(value)


def _plain(res, Result):
    def own(d):
        return {k.split(".", 1)[1]: v for k, v in d.items() if k.startswith("fmu.")}

    return Result(res.time, own(res.signals), res.status, res.reason, own(res.units),
                  labels=own(res.labels))


# ------------------------------------------------------------------- demo
def _demo(args) -> int:
    from toolbox.demo import run_demo

    summary = run_demo(Path(args.out), progress=_progress(args))
    for name, m in summary["missions"].items():
        arr = "-" if m["arrival_time_s"] is None else f"{m['arrival_time_s']:.1f} s"
        print(f"mission {name}: reached {m['reached']}, arrival {arr}, waits "
              f"{m['wait_intervals_s'] or '-'}, real-time factor {m['real_time_factor']:.0f}")
    for label, q in summary["fuzzy_steps"].items():
        ts = {a: round(v["settling_time_s"], 2) for a, v in q["axes"].items()}
        print(f"fuzzy {label} step: settling {ts} s, overshoot "
              f"{max(v['overshoot_percent'] for v in q['axes'].values()):.2f} %")
    cmp = summary["compare"]
    print(f"compare: {cmp['runs']} runs (" + ", ".join(
        f"{len(v)} {k}" for k, v in cmp["outcomes"].items()) + f"), table {cmp['table']}")
    for k in ("not settled", "tumbled", "diverged"):
        if k in cmp["outcomes"]:
            print(f"  {k}: {', '.join(cmp['outcomes'][k])}")
    J = summary["compare"]["objective"]
    for c in ("fuzzy", "fuzzy_i", "pid", "lqr"):
        if c in J and f"{c} (tuned)" in J:
            print(f"  {c}: common objective {J[c]:.1f} with the design rule, "
                  f"{J[f'{c} (tuned)']:.1f} tuned")
    mc = summary["montecarlo"]
    print(f"montecarlo ({mc['samples']} flights per controller, random mass, inertia, wind, "
          "noise): " + ", ".join(
              f"{c} failed {100 * m['failure_rate']:.0f} % (median settling "
              f"{_num(m['settling_time_s']['p50'], '.1f')} s)"
              for c, m in mc["controllers"].items()))
    dc = summary["dc_motor"]
    print(f"DC motor (your own plant, {dc['loop_file']}): {dc['runs']} runs, table {dc['table']}")
    sys.stdout.write(dc["table_md"])
    print("  margins: " + ", ".join(f"{c} GM {m['gain_margin']:.3g} PM "
                                    f"{m['phase_margin_deg']:.3g} deg"
                                    for c, m in dc["margins"].items()))
    t = summary["tune_pid"]
    print(f"tune pid ({t['evaluations']} evaluations): objective {t['objective_before']:.1f} -> "
          f"{t['objective_after']:.1f}")
    for label, ms in summary["margins"].items():
        print(f"margins ({label}): " + ", ".join(
            f"{c} GM {m['plant_input']['u2']['gain_margin']:.1f} PM "
            f"{m['plant_input']['u2']['phase_margin_deg']:.0f} deg" for c, m in ms.items())
            + " (roll torque u2)")
    for v, e in summary["external_fmus"].items():
        print(f"bouncing ball FMU ({v}, model exchange): {e['impacts']} impacts, {e['ticks']} "
              f"ticks, {e['max_abs_difference_vs_fmpy_euler_m']:.1e} m from FMPy's Euler")
    for key, v in summary["planners"]["summary"].items():
        print(f"planners ({key} scenarios): " + ", ".join(
            f"{m} {a['planned']}/{a['of']} planned, length/straight "
            + ("-" if a["mean_length_over_straight"] is None
               else f"{a['mean_length_over_straight']:.3f}") for m, a in v.items()))
    print(f"dissertation figures, published and reproduced: {summary['fidelity']}")
    req = summary["requirements"]
    print(f"\nrequirements {req['file']}:\n{req['table']}")
    print(f"outputs in {Path(args.out).resolve()} (summary.json has every figure)")
    return 0


def _model(name: str, vehicle: str | None, rotor_dynamics=False, rigid_body=False):
    """A built-in model (:data:`toolbox.plants.MODELS`) with parameter set ``vehicle``."""
    from toolbox.plants import model_kind

    kind = model_kind(name)
    options = {k: True for k, on in (("rotor_dynamics", rotor_dynamics),
                                      ("rigid_body", rigid_body)) if on}
    if options and name != "quadrotor":
        raise ToolboxError(f"--{next(iter(options)).replace('_', '-')}: an option of the "
                           f"quadrotor model, not of '{name}'")
    return kind.build(parameter_set=vehicle or kind.default_set, **options)


def _export(args) -> int:
    from toolbox.fmi.export import export_fmu

    if args.out.suffix != ".fmu":
        raise ToolboxError(f"--out {args.out}: the file name must end in .fmu")
    model = _model(args.model, args.vehicle, args.rotor_dynamics, args.rigid_body)
    path = export_fmu(model, args.out, args.fmi, substeps=args.substeps, step_size=args.step)
    print(f"wrote {path} (FMI {args.fmi}.0 co-simulation, {model.nx} states, "
          f"{model.nu} inputs, {model.ny} outputs, {len(model.params)} parameters)")
    return 0


def _linearize(args) -> int:
    import numpy as np

    from toolbox.files import atomic_write
    from toolbox.plants import model_kind

    model = _model(args.model, args.vehicle)
    kind = model_kind(args.model)
    points = ("trim", "hover") if args.model == "quadrotor" else ("trim",)
    if args.at not in points:
        raise ToolboxError(f"--at {args.at!r}: the operating points of '{args.model}' are: "
                           + ", ".join(points))
    x0, u0 = kind.trim(model)
    ss = model.linearize(x0, u0)
    names = {"A": (ss.state_labels, ss.state_labels), "B": (ss.state_labels, ss.input_labels),
             "C": (ss.output_labels, ss.state_labels), "D": (ss.output_labels, ss.input_labels)}
    np.set_printoptions(linewidth=200)
    for key, (rows, cols) in names.items():
        mat = getattr(ss, key)
        print(f"{key} ({mat.shape[0]} x {mat.shape[1]})")
        width = max(9, max(len(c) for c in cols) + 1)
        print(" " * 11 + "".join(c.rjust(width) for c in cols))
        for r, vals in zip(rows, mat):
            print(r.ljust(11) + "".join(f"{v + 0.0:{width}.4g}" for v in vals))
        print()
    if args.out:
        doc = {key: getattr(ss, key).tolist() for key in "ABCD"}
        doc.update(states=list(ss.state_labels), inputs=list(ss.input_labels),
                   outputs=list(ss.output_labels),
                   parameters={q.name: {"value": v, "unit": q.unit}
                               for q, v in zip(model.params, model.p_values())},
                   operating_point={"x": dict(zip(ss.state_labels, x0.tolist())),
                                    "u": dict(zip(ss.input_labels, u0.tolist()))},
                   vehicle=args.vehicle or kind.default_set)
        atomic_write(args.out, json.dumps(doc, indent=1) + "\n")
        print(f"wrote {args.out}")
    return 0


def _build_fmus(args) -> int:
    from toolbox.fmi.export import export_fmu

    out = Path(args.out)
    model = _model("quadrotor", "os4")
    for version in (2, 3):
        path = export_fmu(model, out / f"quadrotor_fmi{version}.fmu", version)
        print(f"wrote {path}")
    from toolbox.fmi.examples import build_standalone

    # the plant of README "Your own plant": a motor as a modelling tool exports it
    print(f"wrote {build_standalone('dc_motor', out, 2)}")
    return 0


def _num(v, spec: str) -> str:
    """A figure for the printout: ``-`` where there is none (NaN, None)."""
    return "-" if v is None or (isinstance(v, float) and v != v) else format(v, spec)


def _loop_study(args, out: Path) -> int:
    """``study step|compare --loop FILE``: the loop file's plant and
    controllers (:mod:`toolbox.loops`)."""
    from toolbox.analysis.loop_studies import loop_compare_study, loop_step_study

    if args.study_command == "step":
        s = loop_step_study(args.loop, out, controller=args.controller)
        bad = []
        for o, f in s["figures"].items():
            if f["diverged"]:
                bad.append(o)
                print(f"{s['controller']} step of {o}: DIVERGED (final value "
                      f"{_num(f['final_value'], '.4g')}, target {s['targets'][o]:.4g})")
                continue
            print(f"{s['controller']} step of {o}: rise {_num(f['rise_time_s'], '.3f')} s, "
                  f"settling {_num(f['settling_time_s'], '.3f')} s, overshoot "
                  f"{_num(f['overshoot_percent'], '.2f')} %, final value "
                  f"{_num(f['final_value'], '.5g')} (target {s['targets'][o]:.5g})")
        for n, t in s["saturation_s"].items():
            print(f"  {n} at its limit {t:.3f} s")
        print(f"outputs in {out.resolve()}")
        return 1 if bad else 0
    s = loop_compare_study(args.loop, out, workers=args.workers, scheduler=args.scheduler,
                           progress=_progress(args))

    print(f"{s['title']}: {len(s['runs'])} runs ({len(s['controllers'])} controllers x "
          f"{len(s['variants'])} plants)")
    sys.stdout.write(_loop_table(s["runs"]))
    print(f"outputs in {out.resolve()}")
    return 0


def _loop_table(runs) -> str:
    import math

    lines = []
    for r in runs:
        for o, m in r["figures"].items():
            status = "DIVERGED" if m["diverged"] else "not settled" if math.isnan(
                m["settling_time_s"]) else f"settles {m['settling_time_s']:.3f} s"
            lines.append(f"  {r['controller']:<10} {r['variant']:<14} {o}: {status}, overshoot "
                         f"{_num(m['overshoot_percent'], '.2f')} %, final "
                         f"{_num(m['final_value'], '.5g')}")
    return "\n".join(lines) + "\n"


def _study(args) -> int:
    from toolbox.analysis import studies

    out = Path(args.out)
    if args.study_command == "margins" and getattr(args, "loop", None) is not None:
        from toolbox.analysis.loop_studies import loop_margins_study

        names = tuple(c.strip() for c in args.controllers.split(",") if c.strip()) \
            if args.controllers else None
        s = loop_margins_study(args.loop, out, names)
        for c, r in s["controllers"].items():
            for m in r["loops"]:
                at = f" at {m['input']}" if len(r["loops"]) > 1 else ""
                print(f"{c}{at}: gain margin {m['gain_margin']:.3g}, phase margin "
                      f"{m['phase_margin_deg']:.3g} deg at {m['gain_crossover_rad_s']:.3g} "
                      f"rad/s, delay margin {m['delay_margin_s']:.3g} s"
                      + ("" if r["closed_loop_stable"] else " (closed loop UNSTABLE)"))
        print(f"table {out.resolve() / 'table.md'}")
        return 0
    if args.study_command == "margins":
        from toolbox.analysis.margins import margins_study

        args.controllers = args.controllers or "fuzzy,fuzzy_i,pid,lqr"
        gains = studies.tuned_gains(args.tuned) if args.tuned is not None else {}
        summary = margins_study(out, tuple(args.controllers.split(",")), gains=gains)
        for c, s in summary["controllers"].items():
            worst = min(s["loops"].items(), key=lambda kv: kv[1]["gain_margin"])
            pm = min(s["loops"].items(), key=lambda kv: abs(kv[1]["phase_margin_deg"]))
            print(f"{c}: smallest gain margin {worst[1]['gain_margin']:.2f} at {worst[0]}, "
                  f"smallest phase margin {pm[1]['phase_margin_deg']:.1f} deg at {pm[0]}")
        print(f"table {out.resolve() / 'table.md'}")
        return 0
    if args.study_command == "montecarlo" and getattr(args, "loop", None) is not None:
        from toolbox.analysis.loop_studies import loop_montecarlo_study

        names = None
        if args.controllers is not None:
            names = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
            if not names:
                raise ToolboxError(f"--controllers {args.controllers!r} names no controller")
        s = loop_montecarlo_study(args.loop, out, samples=args.samples, seed=args.seed,
                                  controllers=names, workers=args.workers,
                                  scheduler=args.scheduler, progress=_progress(args))
        print(f"{s['title']}: {s['samples']} random plants per controller, seed {s['seed']}")
        for c, f in s["controllers"].items():
            parts = []
            for o, per in f["percentiles"].items():
                st = per["settling_time_s"]
                parts.append(f"{o} settling median {_num(st and st['p50'], '.3g')} s "
                             f"[{_num(st and st['p5'], '.3g')}, {_num(st and st['p95'], '.3g')}]")
            print(f"  {c}: failed {100 * f['failure_rate']:.1f} %; " + "; ".join(parts))
        print(f"outputs in {out.resolve()}")
        return 0
    if args.study_command == "montecarlo":
        from toolbox.analysis.montecarlo import METRICS, montecarlo_study

        args.controllers = args.controllers or "fuzzy,fuzzy_i,pid,lqr"

        controllers = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
        if not controllers:
            raise ToolboxError(f"--controllers {args.controllers!r} names no controller: give "
                               f"a comma-separated list of {_choices('controllers')}")
        r = montecarlo_study(out, controllers=controllers, study=args.study,
                             samples=args.samples, seed=args.seed, scheduler=args.scheduler,
                             workers=args.workers, progress=_progress(args))
        print(f"{r.samples} flights per controller, seed {r.seed}, in {r.wall_time_s:.1f} s")
        for c, f in r.controllers.items():
            pct = ", ".join(f"{m.split('_')[0]} {_num(f.percentiles[m]['p50'], '.3g')} "
                            f"[{_num(f.percentiles[m]['p5'], '.3g')}, "
                            f"{_num(f.percentiles[m]['p95'], '.3g')}]" for m in METRICS)
            print(f"{c}: failed {100 * f.failure_rate:.1f} % "
                  f"({', '.join(f'{k} {v}' for k, v in f.failures.items()) or 'none'}), "
                  f"overshoot above the limit {100 * f.overshoot_above_limit_rate:.1f} %; "
                  f"median [5 %, 95 %]: {pct}")
        print(f"outputs in {out.resolve()}")
        return 0
    if getattr(args, "loop", None) is not None:
        if args.study_command == "compare":
            given = [f"--{k}" for k in ("controllers", "axis", "size", "variants")
                     if getattr(args, k, None) is not None]
            if given:
                return _fail(f"{given[0]}: a loop file gives its own controllers, step and "
                             "variants; leave it out with --loop")
        return _loop_study(args, out)
    if args.study_command == "step":
        import math

        from toolbox.control import CONTROLLERS

        args.controller = args.controller or "fuzzy"
        if args.controller not in CONTROLLERS and not args.controller.endswith(".fmu"):
            return _fail(f"--controller {args.controller!r} is not one of "
                         f"{', '.join(CONTROLLERS)} or a PATH.fmu (a loop file's controllers "
                         "go with --loop FILE)")
        limit = math.pi if args.axis == "yaw" else 1000.0
        if not (math.isfinite(args.size) and 0 < abs(args.size) <= limit):
            return _fail(f"--size {args.size}: give a non-zero step of at most {limit:g} "
                         f"{'rad' if args.axis == 'yaw' else 'm'}")
        summary = studies.step_study(args.controller, args.axis, args.size, out,
                                     gains=args.gains or "", plant=args.plant)
        diverged = []
        for axis, f in summary.figures.items():
            if f.get("diverged"):
                diverged.append(axis)
                print(f"{args.controller} step in {axis}: DIVERGED (ends "
                      f"{_num(f['steady_state_error'], '.3g')} from the target)")
                continue
            print(f"{args.controller} step in {axis}: rise {_num(f['rise_time_s'], '.2f')} s, "
                  f"settling {_num(f['settling_time_s'], '.2f')} s, overshoot "
                  f"{_num(f['overshoot_percent'], '.1f')} %")
        if diverged:
            print(f"outputs in {out.resolve()}")
            print(f"toolbox: the closed loop diverged in {', '.join(diverged)}: the figures "
                  "are no step response (summary.json: diverged)", file=sys.stderr)
            return 1
    else:
        def listed(text):
            return None if text is None else [v.strip() for v in text.split(",") if v.strip()]

        cases = studies.select_cases(controllers=listed(args.controllers), axis=args.axis,
                                     size=args.size, variants=listed(args.variants),
                                     tuned=args.tuned)
        summary = studies.compare_study(out, scheduler=args.scheduler, workers=args.workers,
                                        progress=_progress(args), cases=cases)
        print(f"{len(summary.runs)} runs in {summary.wall_time_s:.1f} s: " + ", ".join(
            f"{len(v)} {k}" for k, v in summary.outcomes.items()))
        for k in ("not settled", "tumbled", "diverged"):
            if k in summary.outcomes:
                print(f"  {k}: {', '.join(summary.outcomes[k])}")
        for f in summary.figures_failed:
            print(f"toolbox: a figure failed and was left out (the data are written): {f}",
                  file=sys.stderr)
    print(f"outputs in {out.resolve()}")
    return 0


def _tune(args) -> int:
    from toolbox.analysis.tuning import tune

    if args.max_evaluations is not None and args.max_evaluations < 1:
        return _fail(f"--max-evaluations {args.max_evaluations}: give at least 1")
    if args.loop is not None:
        from toolbox.analysis.loop_studies import loop_tune

        s = loop_tune(args.loop, args.controller, args.out,
                      max_evaluations=args.max_evaluations,
                      progress=None if args.quiet else
                      (lambda text: print(text, file=sys.stderr, flush=True)))
        print(f"{args.controller}: objective {s['objective_before']:.6g} -> "
              f"{s['objective_after']:.6g} in {s['evaluations']} evaluations")
        for name, p in s["parameters"].items():
            print(f"  {name}: {p['before']:.6g} -> {p['after']:.6g}")
        print(f"tuned table {Path(args.out).resolve() / (args.controller + '_tuned.toml')}")
        return 0
    from toolbox.control import CONTROLLERS

    if args.controller not in CONTROLLERS:
        return _fail(f"--controller {args.controller!r} is not one of {', '.join(CONTROLLERS)} "
                     "(a loop file's controllers go with --loop FILE)")
    s = tune(args.controller, args.out, args.objective, gains=args.gains or "",
             workers=args.workers, max_evaluations=args.max_evaluations,
             progress=lambda text: print(text, file=sys.stderr, flush=True))
    print(f"{args.controller}: objective {s['objective_before']:.4f} -> "
          f"{s['objective_after']:.4f} ({s['improvement_percent']:.1f} % lower) in "
          f"{s['evaluations']} evaluations, {s['wall_time_s']:.0f} s")
    for name, p in s["parameters"].items():
        print(f"  {name}: {p['before']:.6g} -> {p['after']:.6g}")
    print(f"gain file {s['gain_file']}; outputs in {Path(args.out).resolve()}")
    return 0


def _test(args) -> int:
    from toolbox import testing
    from toolbox.files import atomic_write

    specs = testing.select(testing.load_spec(args.file), args.k, args.file)   # exit 2 first
    if args.accept:
        for name, path in testing.accept_baselines(args.file, workers=args.workers,
                                                   pattern=args.k):
            print(f"{name}: baseline recorded in {path}")
        return 0
    results = testing.run_spec(args.file, workers=args.workers, scheduler=args.scheduler,
                               progress=_progress(args), pattern=args.k)
    sys.stdout.write(testing.table(results))
    if args.out:      # the folder and the JUnit file put in place together
        folder = testing.write_outputs(results, args.file, args.out, junit=args.junit)
        print(f"responses, plots and summary.json in {folder}")
    elif args.junit:
        atomic_write(args.junit, testing.junit_xml(results, Path(args.file).stem))
    if args.junit:
        print(f"JUnit XML in {args.junit}")
    return 0 if all(testing.passed(r) for r in results) and len(results) == len(specs) else 1


def _fuzzy(args) -> int:
    from toolbox.control import fuzzy_io
    from toolbox.control.fuzzy import seed_module

    if args.fuzzy_command == "export":
        modules = {"seed": seed_module()}
        if args.module != "seed":
            modules = fuzzy_io.controller_modules(args.gains)
            if args.module != "all":
                if args.module not in modules:
                    raise ToolboxError(f"--module {args.module}: use seed, all or one of "
                                       f"{', '.join(modules)}")
                modules = {args.module: modules[args.module]}
        out = Path(args.out)
        if len(modules) == 1 and out.suffix:
            if out.suffix.lstrip(".") != args.format:
                raise ToolboxError(f"--out {out}: the suffix must be .{args.format}")
            (name, m), = modules.items()
            print(f"wrote {fuzzy_io.export_module(m, out, name)}")
            return 0
        from toolbox.report import output_folder, write_json

        with output_folder(out) as folder:          # all the modules, or none of them
            for name, m in modules.items():
                fuzzy_io.export_module(m, folder / f"{name}.{args.format}", name)
            write_json(folder / "summary.json", {"format": args.format,
                                                 "modules": list(modules)})
        for name in modules:
            print(f"wrote {out / f'{name}.{args.format}'}")
        return 0
    m = fuzzy_io.import_module(args.path)
    print(f"{args.path}: Mamdani, {m.defuzz}, default {m.default:g}")
    for v in (m.e, m.de, m.out):
        print(f"  {v.name:<10} [{v.lo:g}, {v.hi:g}]  {' '.join(v.names)}")
    print(f"  {len(m.rules.as_list())} rules")
    for e, de in args.at or []:
        print(f"  u({e:g}, {de:g}) = {float(m(e, de))!r}")
    return 0


def _ssp(args) -> int:
    from toolbox.core import Master, Result
    from toolbox.fmi.ssp import load_ssp, to_ssp

    if args.ssp_command == "simulate":
        system = load_ssp(args.path)
        try:
            start = system.start_time or 0.0
            stop = args.stop if args.stop is not None else (system.stop_time or 1.0)
            step = args.step if args.step is not None else (system.step or (stop - start) / 500)
            _run_size(start, stop, step)
            res = Master(system.diagram, step, t0=start).run(stop)
            out = Result(res.time, res.signals, res.status, res.reason, res.units,
                         labels=res.labels)
            if args.out:
                print(f"wrote {len(out)} samples of {len(out.signals)} outputs to "
                      f"{out.save(args.out, header=False)}")
            else:
                sys.stdout.write(out.to_csv(header=False))
        finally:
            system.close()
        return 0
    import shutil

    from toolbox.control.fuzzy_controller import FuzzyController
    from toolbox.core import closed_loop
    from toolbox.fmi import FmuBlock
    from toolbox.fmi.export import export_fmu
    from toolbox.plants import model_kind
    from toolbox.runtime import temp_dir

    kind = model_kind("quadrotor")
    tmp = temp_dir("ssp")
    try:
        plant = export_fmu(_model("quadrotor", "os4"), Path(tmp) / "plant.fmu", 2)
        ctrl_model = FuzzyController("ctrl").model
        ctrl = export_fmu(ctrl_model, Path(tmp) / "ctrl.fmu", 2)
        p = FmuBlock(plant, "plant", vectors=False)
        c = FmuBlock(ctrl, "ctrl", vectors=False, sample_period=ctrl_model.sample_period)
        d = closed_loop("quadrotor_fuzzy", p, c,    # the FMUs' ports are their elements
                        measure={f"{s}[{i}]": f"{s}[{i}]" for s in kind.measured
                                 for i in range(3)},
                        actuate={f"F[{i}]": f"F[{i}]" for i in range(4)})
        for i, axis in enumerate("xyz"):
            d.expose_input(f"ref_{axis}", f"ctrl.ref[{i}]", default=[2.0, 3.0, 10.0][i])
            d.expose_output(axis, f"plant.pos[{i}]")
        path = to_ssp(d, args.out, stop_time=20.0)
        p.close()
        c.close()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"wrote {path}: the quad-rotor plant and the fuzzy controller as FMUs, reference "
          "inputs ref_x, ref_y, ref_z, outputs x, y, z")
    return 0


def _plan(args) -> int:
    from toolbox.navigation.study import plan_scenario

    summary = plan_scenario(args.scenario, args.out, progress=_progress(args))
    for i, p in enumerate(summary["paths"]):
        print(f"path {i}: {p['path_length_m']:.2f} m (straight {p['straight_line_length_m']:.2f} "
              f"m), choice {p['choice'] or '-'}, clearance "
              f"{p['clearance_m'] if p['clearance_m'] is None else round(p['clearance_m'], 2)} m, "
              f"{1e3 * p['planning_time_s']:.1f} ms")
    print(f"outputs in {Path(args.out).resolve()}")
    return 0


def _mission(args) -> int:
    from toolbox.navigation.mission import run_mission

    s = run_mission(args.scenario, controller=args.controller, plant=args.plant, out=args.out,
                    progress=_progress(args), mode=args.mode, radius=args.radius,
                    start_index=args.start_index, cruise_speed=args.speed,
                    stop_time=args.stop_time)
    print(f"{s.scenario}: reached {s.reached}, arrival {_num(s.arrival_time_s, '.1f')}"
          f" s, flown {_num(s.path_length_flown_m, '.1f')} m (planned "
          f"{_num(s.path_length_planned_m, '.1f')} m), tracking RMS "
          f"{_num(s.tracking_error_rms_m, '.2f')} m, speed variation "
          f"{_num(s.speed_variation, '.3f')} (mean {_num(s.speed_mean_m_s, '.2f')} m/s), "
          f"waits {s.wait_intervals_s or '-'}, real-time factor "
          f"{_num(s.real_time_factor, '.0f')}")
    print(f"outputs in {Path(args.out).resolve()}")
    for c in s.collisions:       # never hidden: the flight is not a success
        print(f"toolbox: COLLISION with {c['obstacle']} from {c['start_s']:.2f} to "
              f"{c['end_s']:.2f} s, {c['depth_m']:.2f} m deep (summary.json: collisions)",
              file=sys.stderr)
    return 1 if s.collisions else 0


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Help with each option's default (where it has one and its text does
    not say it already) and the examples kept as written."""

    def _get_help_string(self, action):
        text = action.help or ""
        d = action.default
        if action.option_strings and d not in (None, False, argparse.SUPPRESS) \
                and "default" not in text and action.nargs != 0:
            text += f" (default: {d})"
        return text


class _Parser(argparse.ArgumentParser):
    """argparse with a usage error on one line (exit status 2)."""

    def __init__(self, *args, **kw):
        kw.setdefault("formatter_class", _Formatter)
        super().__init__(*args, **kw)

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


#: an example (or two) per command, shown under its --help
EXAMPLES = {
    "": "toolbox demo\ntoolbox study compare --axis z --controllers fuzzy,pid --out out/cmp\n"
        "toolbox study step --loop studies/loops/dcmotor.toml --controller pi --out out/step\n"
        "toolbox fmu simulate motor.fmu --stop-time 5 --start V=1 --out motor.csv\n"
        "toolbox test studies/specs/fmu_lag.toml --junit lag.xml",
    "fmu": "toolbox fmu info motor.fmu\ntoolbox fmu simulate motor.fmu --stop-time 5",
    "fmu info": "toolbox fmu info fmus/dc_motor_fmi2.fmu",
    "fmu validate": "toolbox fmu validate fmus/dc_motor_fmi2.fmu",
    "fmu simulate": "toolbox fmu simulate fmus/dc_motor_fmi2.fmu --stop-time 5 --start V=1 "
                    "--out w.csv\n"
                    "toolbox fmu simulate stiff.fmu --interface me --solver cvode --stop 1\n"
                    "toolbox fmu simulate lag.fmu --input u.csv --output-interval 0.1",
    "demo": "toolbox demo --out studies/out/demo",
    "export": "toolbox export quadrotor --fmi 3 --out fmus/quadrotor_fmi3.fmu\n"
              "toolbox export dc_motor --out motor.fmu",
    "linearize": "toolbox linearize quadrotor --out hover.json\ntoolbox linearize dc_motor",
    "study": "toolbox study compare --out out/cmp\ntoolbox study margins --out out/margins",
    "study step": "toolbox study step --controller lqr --axis z --size 2 --out out/z\n"
                  "toolbox study step --loop studies/loops/dcmotor.toml --controller pi "
                  "--out out/pi",
    "study compare": "toolbox study compare --out out/cmp\n"
                     "toolbox study compare --axis x --size 3 --controllers pid,lqr "
                     "--variants nominal,wind --out out/x\n"
                     "toolbox study compare --loop studies/loops/dcmotor.toml --out out/motor",
    "study montecarlo": "toolbox study montecarlo --samples 200 --out out/mc\n"
                        "toolbox study montecarlo --loop studies/loops/dcmotor.toml --out "
                        "out/motor-mc",
    "study margins": "toolbox study margins --controllers fuzzy,pid --out out/margins\n"
                     "toolbox study margins --loop studies/loops/dcmotor.toml --out out/m",
    "tune": "toolbox tune --controller pid --max-evaluations 40 --out out/tune\n"
            "toolbox tune --loop studies/loops/dcmotor.toml --controller pi --out out/pi",
    "test": "toolbox test studies/specs/fuzzy.toml --junit fuzzy.xml --out out/spec\n"
            "toolbox test spec.toml -k 'lag and not fmi 3'\ntoolbox test spec.toml --accept",
    "fuzzy": "toolbox fuzzy export --format fcl --out seed.fcl",
    "fuzzy export": "toolbox fuzzy export --format fis --out seed.fis\n"
                    "toolbox fuzzy export --module all --format fll --out modules/",
    "fuzzy import": "toolbox fuzzy import seed.fis --at 0.5 -0.2",
    "ssp": "toolbox ssp export --out quad.ssp\ntoolbox ssp simulate quad.ssp --stop 5",
    "ssp simulate": "toolbox ssp simulate quad.ssp --stop 5 --out quad.csv",
    "ssp export": "toolbox ssp export --out quad.ssp",
    "plan": "toolbox plan --scenario fig2_11 --out out/plan",
    "mission": "toolbox mission --scenario fig4_11 --controller fuzzy --out out/mission\n"
               "toolbox mission --scenario fig4_18 --mode spheres --radius 2 --out out/m",
    "build-fmus": "toolbox build-fmus --out fmus",
}


def _explain(parser: argparse.ArgumentParser, path: str = "", help_text: str = "") -> None:
    """Every command's --help: its one-line help as the description and its
    examples as the epilog."""
    if help_text and not parser.description:
        parser.description = help_text
    if path in EXAMPLES:
        parser.epilog = "examples:\n" + "\n".join(f"  {line}"
                                                  for line in EXAMPLES[path].splitlines())
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            helps = {c.dest: c.help for c in a._choices_actions}
            for name, sp in a.choices.items():
                _explain(sp, f"{path} {name}".strip(), helps.get(name, ""))


def _parser() -> argparse.ArgumentParser:
    from toolbox.analysis.studies import AXES
    from toolbox.navigation.scenario import MODES

    ap = _Parser(prog="toolbox", description="Co-simulation and control design: FMUs, CasADi "
                 "models, fuzzy, PID and LQR controllers, studies, path planning and missions "
                 "(the quad-rotor of Min's dissertation, and your own plant through a loop "
                 "file).")
    from toolbox import __version__

    ap.add_argument("--version", action="version", version=f"toolbox {__version__}")
    ap.add_argument("--quiet", "-q", action="store_true",
                    help="no progress bars (they are drawn on stderr, and only on a terminal)")
    sub = ap.add_subparsers(dest="command", required=True)
    fmu = sub.add_parser("fmu", help="inspect and run FMUs").add_subparsers(dest="fmu_command",
                                                                           required=True)
    info = fmu.add_parser("info", help="variables and default experiment of an FMU")
    info.add_argument("path", type=Path, help="the FMU (.fmu)")
    info.set_defaults(func=_fmu_info)
    val = fmu.add_parser("validate", help="check an FMU: its model description (as fmpy "
                         "validate does) and the toolbox's loading of every interface")
    val.add_argument("path", type=Path, help="the FMU (.fmu)")
    val.set_defaults(func=_fmu_validate)
    sim = fmu.add_parser("simulate", help="run one FMU through the master, write a CSV")
    sim.add_argument("path", type=Path, help="the FMU (.fmu), FMI 2 or 3, co-simulation or "
                     "model exchange")
    sim.add_argument("--stop", "--stop-time", dest="stop", type=float,
                     help="stop time in s (default experiment)")
    sim.add_argument("--output-interval", type=float,
                     help="s between recorded points, a multiple of --step (default: every step)")
    sim.add_argument("--output-variables", metavar="A,B,...",
                     help="the outputs to record (default: all)")
    sim.add_argument("--step", type=float, help="communication step in s (default experiment)")
    sim.add_argument("--start", nargs="*", metavar="NAME=VALUE",
                     help="start values of parameters, or constant values of inputs")
    sim.add_argument("--out", type=Path, help="CSV file (default: standard output)")
    sim.add_argument("--interface", choices=("cs", "me"),
                     help="co-simulation or model exchange (default: co-simulation if present)")
    sim.add_argument("--solver", choices=("euler", "rk4", "cvode"), default="euler",
                     help="model exchange: euler or rk4 (fixed step; euler as FMPy's Euler, "
                          "the default) or cvode (variable step, implicit: stiff models)")
    sim.add_argument("--substeps", type=int, default=1,
                     help="model exchange: solver steps per communication step")
    sim.add_argument("--input", type=Path, metavar="FILE.csv",
                     help="input signals: a time column and one column per input")
    sim.add_argument("--isolate", action="store_true",
                     help="run the FMU in a worker process: a crash becomes an error")
    sim.add_argument("--timeout", type=float, metavar="SECONDS",
                     help="with --isolate: the longest any FMI call may take")
    sim.set_defaults(func=_fmu_simulate)
    demo = sub.add_parser("demo", help="run the most complete study available")
    demo.add_argument("--out", type=Path, default=Path("studies/out/demo"),
                      help="output folder (replaced whole when the demo ends)")
    demo.set_defaults(func=_demo)
    ex = sub.add_parser("export", help="export a model as a co-simulation FMU")
    ex.add_argument("model", help="a built-in model: quadrotor, dc_motor")
    ex.add_argument("--vehicle", default=None, help="its parameter file models/<model>/<NAME>"
                    ".toml (default: os4 for the quad-rotor, tutorial for the DC motor)")
    ex.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version")
    ex.add_argument("--out", type=Path, required=True, help="the FMU to write (PATH.fmu)")
    ex.add_argument("--substeps", type=int, default=10, help="RK4 steps per communication step")
    ex.add_argument("--step", type=float, default=1e-3, help="default experiment step (s)")
    ex.add_argument("--rotor-dynamics", action="store_true", help="quadrotor: each rotor "
                    "thrust follows its command as a first-order lag (tau_m)")
    ex.add_argument("--rigid-body", action="store_true", help="quadrotor: Euler's equations "
                    "for the body rates with the gyroscopic terms")
    ex.set_defaults(func=_export)
    li = sub.add_parser("linearize", help="exact linearisation: A, B, C, D with names")
    li.add_argument("model", help="a built-in model: quadrotor, dc_motor")
    li.add_argument("--vehicle", default=None, help="its parameter file (as for export)")
    li.add_argument("--at", default="trim", help="the operating point: trim (the model's "
                    "own: hover for the quad-rotor; the start for the DC motor)")
    li.add_argument("--out", type=Path, help="JSON file")
    li.set_defaults(func=_linearize)
    st = sub.add_parser("study", help="control-design studies").add_subparsers(
        dest="study_command", required=True)
    sp = st.add_parser("step", help="one step response")
    sp.add_argument("--controller", default=None,
                    metavar=_choices("controllers") + "|PATH.fmu|NAME",
                    help="a controller of the registry (default fuzzy), or with --loop one of "
                         "the file's (default: its first)")
    sp.add_argument("--loop", type=Path, help="a loop file (studies/loops/*.toml): your own "
                    "plant and controllers")
    sp.add_argument("--plant", default="native", type=_named("plants"),
                    metavar=_choices("plants") + "|PATH.fmu",
                    help="native (the CasADi block), fmu (exported here) or a plant FMU")
    sp.add_argument("--axis", default="xyz", choices=AXES, help="the step's axis")
    sp.add_argument("--size", type=float, default=1.0,
                    help="step size in m (rad for yaw); xyz steps (0.2, 0.3, 1) times it")
    sp.add_argument("--gains", help="the controller's gain file (a name in models/ or a path; "
                    "default: the design rule's)")
    sp.add_argument("--out", type=Path, default=Path("studies/out/step"),
                    help="output folder")
    sp.set_defaults(func=_study)
    cp = st.add_parser("compare", help="fuzzy against PID and LQR, with robustness cases")
    cp.add_argument("--out", type=Path, default=Path("studies/out/compare"),
                    help="output folder")
    cp.add_argument("--loop", type=Path, help="a loop file: every controller of it under every "
                    "variant")
    cp.add_argument("--scheduler", help="tcp://HOST:PORT of a Dask scheduler")
    cp.add_argument("--workers", type=int, help="local processes (default: all cores)")
    cp.add_argument("--tuned", nargs="?", const="", metavar="DIR",
                    help="add the tuned controllers: <controller>_tuned.toml in DIR "
                         "(default: the ones in models/)")
    cp.add_argument("--controllers", metavar="A,B", help="comma-separated controllers "
                    "(default: " + _choices("controllers").strip("{}") + ")")
    cp.add_argument("--axis", choices=AXES, help="one step axis (default: every axis, and "
                    "the xyz step under every variant)")
    cp.add_argument("--size", type=float, help="the step size, m (rad for yaw; default 1, "
                    "0.5 for yaw, 10 for xyz)")
    cp.add_argument("--variants", metavar="A,B", help="comma-separated robustness variants "
                    "(default: all for xyz, nominal otherwise)")
    cp.set_defaults(func=_study)
    mc = st.add_parser("montecarlo", help="robustness: many flights with random mass, inertia, "
                       "wind and sensor noise")
    mc.add_argument("--samples", type=int, help="flights per controller (default: the study's)")
    mc.add_argument("--loop", type=Path, help="a loop file: its controllers on random plants "
                    "drawn from its [montecarlo.parameters]")
    mc.add_argument("--controllers", default=None,
                    help="comma-separated (default: all)")
    mc.add_argument("--seed", type=int, help="random seed (default: the study's)")
    mc.add_argument("--study", type=Path, help="study file (default studies/montecarlo.toml)")
    mc.add_argument("--scheduler", help="tcp://HOST:PORT of a Dask scheduler")
    mc.add_argument("--workers", type=int, help="local processes (default: all cores)")
    mc.add_argument("--out", type=Path, default=Path("studies/out/montecarlo"),
                    help="output folder")
    mc.set_defaults(func=_study)
    mg = st.add_parser("margins", help="gain, phase and delay margins of every loop at hover")
    mg.add_argument("--loop", type=Path, help="a loop file: margins of its controllers at the "
                    "actuated input")
    mg.add_argument("--controllers", default=None,
                    help="comma-separated (default: all)")
    mg.add_argument("--tuned", nargs="?", const="", metavar="DIR",
                    help="analyse the tuned gains (DIR, default models/)")
    mg.add_argument("--out", type=Path, default=Path("studies/out/margins"),
                    help="output folder")
    mg.set_defaults(func=_study)
    tu = sub.add_parser("tune", help="tune a controller's design parameters on the common "
                        "objective")
    tu.add_argument("--controller", required=True,
                    metavar=_choices("controllers") + "|NAME",
                    help="a controller of the registry, or with --loop one of the file's")
    tu.add_argument("--loop", type=Path, help="a loop file: tune one of its controllers on "
                    "the ITAE of its step under every variant")
    tu.add_argument("--objective", type=Path, help="objective file (default studies/tune.toml)")
    tu.add_argument("--gains", help="gain file to start from (default: the controller's)")
    tu.add_argument("--max-evaluations", type=int, help="budget (default: the objective's)")
    tu.add_argument("--workers", type=int, help="local processes (default: all cores)")
    tu.add_argument("--out", type=Path, required=True, help="output folder (the tuned gain "
                    "file, history.csv, summary.json)")
    tu.set_defaults(func=_tune)
    te = sub.add_parser("test", help="check step responses against a requirement file")
    te.add_argument("file", type=Path, help="requirement file (TOML, [[test]] tables)")
    te.add_argument("--junit", type=Path, help="write JUnit XML for CI")
    te.add_argument("--out", type=Path, help="folder for responses, plots and summary.json")
    te.add_argument("--workers", type=int, help="local processes (default: all cores)")
    te.add_argument("--scheduler", help="tcp://HOST:PORT of a Dask scheduler")
    te.add_argument("--accept", action="store_true", help="record (or refresh) the baseline "
                    "files of the tests that have one, instead of checking them")
    te.add_argument("-k", metavar="PATTERN", help="only the tests whose name contains PATTERN "
                    "(case-insensitive; 'not X', 'A or B', 'A and B' as in pytest)")
    te.set_defaults(func=_test)
    fz = sub.add_parser("fuzzy", help="fuzzy systems as MATLAB FIS, IEC 61131-7 FCL, FLL"
                        ).add_subparsers(dest="fuzzy_command", required=True)
    fe = fz.add_parser("export", help="write the seed module or the controller's modules")
    fe.add_argument("--module", default="seed", help="seed, all, or one of the nine (pos_x ...)")
    fe.add_argument("--format", choices=("fis", "fcl", "fll"), default="fis",
                    help="MATLAB FIS, IEC 61131-7 FCL or fuzzylite FLL")
    fe.add_argument("--gains", default="seed", help="gain file of the nine modules")
    fe.add_argument("--out", type=Path, required=True, help="a file, or a folder for 'all'")
    fe.set_defaults(func=_fuzzy)
    fi = fz.add_parser("import", help="read a .fis, .fcl or .fll file and describe it")
    fi.add_argument("path", type=Path, help="a .fis, .fcl or .fll file")
    fi.add_argument("--at", type=float, nargs=2, action="append", metavar=("E", "DE"),
                    help="evaluate the module at (e, de)")
    fi.set_defaults(func=_fuzzy)
    ss = sub.add_parser("ssp", help="systems of FMUs as SSP files").add_subparsers(
        dest="ssp_command", required=True)
    sps = ss.add_parser("simulate", help="run an .ssp through the master, write a CSV")
    sps.add_argument("path", type=Path, help="the SSP archive (.ssp)")
    sps.add_argument("--stop", type=float, help="stop time in s (default experiment)")
    sps.add_argument("--step", type=float, help="master step in s (smallest component step)")
    sps.add_argument("--out", type=Path, help="CSV file (default: standard output)")
    sps.set_defaults(func=_ssp)
    spe = ss.add_parser("export", help="the mission's plant and fuzzy controller as an .ssp")
    spe.add_argument("--out", type=Path, required=True, help="the archive to write (.ssp)")
    spe.set_defaults(func=_ssp)
    pl = sub.add_parser("plan", help="plan a scenario file (studies/scenarios/*.toml)")
    pl.add_argument("--scenario", type=Path, required=True, help="a scenario file, or its "
                    "name in studies/scenarios (fig2_11 ...)")
    pl.add_argument("--out", type=Path, default=Path("studies/out/plan"), help="output folder")
    pl.set_defaults(func=_plan)
    mi = sub.add_parser("mission", help="fly a scenario: planner, sequencer, controller, plant")
    mi.add_argument("--scenario", type=Path, required=True, help="a scenario file, or its "
                    "name in studies/scenarios (fig4_11 ...)")
    mi.add_argument("--controller", default="fuzzy", type=_named("controllers"),
                    metavar=_choices("controllers") + "|PATH.fmu",
                    help="a controller of the registry or a controller FMU")
    mi.add_argument("--plant", default="native", type=_named("plants"),
                    metavar=_choices("plants") + "|PATH.fmu",
                    help="native (the CasADi block) or fmu (exported here)")
    mi.add_argument("--mode", choices=MODES,
                    help="spheres (acceptance spheres), stop (stop-and-go) or cruise (a target "
                         "moving along the path at --speed)")
    mi.add_argument("--speed", type=float, help="cruise speed, m/s")
    mi.add_argument("--radius", type=float, help="acceptance-sphere radius, m")
    mi.add_argument("--start-index", type=int, help="which start of the scenario")
    mi.add_argument("--stop-time", type=float, help="the longest the flight may take, s")
    mi.add_argument("--out", type=Path, default=Path("studies/out/mission"),
                    help="output folder")
    mi.set_defaults(func=_mission)
    bf = sub.add_parser("build-fmus", help="build the FMUs the toolbox exports")
    bf.add_argument("--out", type=Path, default=Path("fmus"), help="output folder")
    bf.set_defaults(func=_build_fmus)
    _explain(ap)
    return ap


_reported = False         # "toolbox: interrupted" printed by this process


def _report_signal(signum: int) -> int:
    global _reported
    import signal

    if not _reported:
        _reported = True
        word = "interrupted" if signum == signal.SIGINT else "terminated"
        print(f"toolbox: {word}", file=sys.stderr, flush=True)
    return 128 + signum


def _dispatch(argv) -> int:
    from toolbox import runtime

    runtime.checkpoint()             # a signal that came before the command began
    try:       # building the parser imports the toolbox: Ctrl-C may come here too
        args = _parser().parse_args(argv)
    except SystemExit as exc:        # a usage error (2) or --help (0)
        if runtime.interrupted():      # not argparse's: a signal's
            raise
        return exc.code if isinstance(exc.code, int) else 2
    runtime.sweep_stale()            # what killed runs left in the temporary directory
    return args.func(args)


def main(argv: list[str] | None = None) -> int:
    """Run one ``toolbox`` command; its exit status. SIGINT and SIGTERM end
    it with 130 and 143 and one line, whenever they come (an exception a
    library dropped included); user errors are one line and 2."""
    from toolbox import runtime

    with runtime.handling_signals():
        try:
            code = _dispatch(argv)
            runtime.checkpoint()          # a signal whose exception was dropped
            return code
        except BaseException as exc:
            sig = runtime.interrupted()
            if sig is not None:           # whatever it surfaced as
                return _report_signal(sig)
            if isinstance(exc, KeyboardInterrupt):     # not through our handler
                return _report_signal(2)
            if isinstance(exc, ToolboxError):
                return _fail(str(exc))
            if isinstance(exc, BrokenPipeError):   # `toolbox ... | head`: the reader has gone
                import os

                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())   # no flush error
                return 0
            if isinstance(exc, OSError) and exc.filename is not None:
                return _fail(f"{exc.strerror or exc}: '{exc.filename}'")
            if isinstance(exc, OSError) and exc.errno == 28:      # ENOSPC on a stream
                import os

                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
                return _fail(f"standard output could not be written: {exc.strerror}")
            raise


def _late(signum, frame):
    """After the command: a signal ends the process at once, with its line."""
    import os

    try:
        sys.stdout.flush()
    except Exception:
        pass
    _report_signal(signum)
    os._exit(128 + signum)


def console() -> int:
    """The ``toolbox`` executable: :func:`main`, with signals that come
    after the command (while the interpreter exits) ending the process with
    their status and line, not a traceback."""
    import signal

    for s in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(s) is not signal.SIG_IGN:
            signal.signal(s, _late)
    try:
        code = main()
    except KeyboardInterrupt:          # raised while main's handlers were being swapped
        code = _report_signal(signal.SIGINT)
    if code in (128 + signal.SIGINT, 128 + signal.SIGTERM):
        # a signal ended the command: its exit handlers run (temporary folders
        # are removed), but not the interpreter's teardown, where libraries
        # interrupted midway may fail (seen: a fatal error in CasADi's finaliser)
        import atexit
        import os

        try:
            atexit._run_exitfuncs()
            sys.stdout.flush()
            sys.stderr.flush()
        except BaseException:
            pass
        os._exit(code)
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except OSError as exc:              # stdout on a full disk (or /dev/full)
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return _fail(f"standard output could not be written: {exc.strerror}")
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(console())
