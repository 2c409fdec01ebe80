"""``toolbox fmu info | validate | simulate``: inspect, check and run an FMU."""
from __future__ import annotations

import sys
from pathlib import Path

from toolbox.cli.common import _progress, _show
from toolbox.errors import ToolboxError


def add_parser(sub) -> None:
    fmu = sub.add_parser("fmu", help="inspect and run FMUs").add_subparsers(dest="fmu_command",
                                                                           required=True)
    info = fmu.add_parser("info", help="variables and default experiment of an FMU")
    info.add_argument("path", type=Path, help="the FMU (.fmu)")
    info.set_defaults(func=_fmu_info)
    val = fmu.add_parser("validate", help="check an FMU: its model description (as fmpy "
                         "validate does) and the toolbox's loading of every interface")
    val.add_argument("path", type=Path, help="the FMU (.fmu)")
    val.add_argument("--timeout", type=float, default=30.0,
                     help="s the FMU may take to load, instantiate and initialise in its worker "
                     "(default 30)")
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
    sim.add_argument("--start", nargs="*", action="extend", metavar="NAME=VALUE",
                     help="start values of parameters, or constant values of inputs")
    sim.add_argument("--out", type=Path, help="CSV file (default: standard output)")
    sim.add_argument("--interface", choices=("cs", "me"),
                     help="co-simulation or model exchange (default: co-simulation if present)")
    sim.add_argument("--solver", choices=("euler", "rk4", "cvode"), default="euler",
                     help="model exchange: euler or rk4 (fixed step; euler as FMPy's Euler, "
                          "the default) or cvode (variable step, implicit: stiff models)")
    sim.add_argument("--substeps", type=int, default=1,
                     help="model exchange: solver steps per communication step")
    sim.add_argument("--rtol", type=float, help="cvode: relative tolerance (default: the "
                     "default experiment's, else 1e-6)")
    sim.add_argument("--atol", type=float, help="cvode: absolute tolerance (default: each "
                     "state's nominal times --rtol)")
    sim.add_argument("--max-step", type=float, metavar="SECONDS",
                     help="cvode: the longest step (default: none)")
    sim.add_argument("--fmu-log", metavar="CATEGORIES",
                     help="switch on the FMU's log categories (comma-separated, as its model "
                          "description declares them, or 'all') and print its messages; its "
                          "errors and warnings are in every error anyway")
    sim.add_argument("--recording", choices=("toolbox", "fmpy"), default="toolbox",
                     help="co-simulation: outputs after the inputs of their time are set "
                          "(toolbox, the default), or before, as FMPy records them (fmpy)")
    sim.add_argument("--input-derivatives", action="store_true",
                     help="FMI 2 co-simulation FMUs that interpolate their inputs "
                          "(canInterpolateInputs): give them each input's slope")
    sim.add_argument("--input", type=Path, metavar="FILE.csv",
                     help="input signals: a time column and one column per input")
    sim.add_argument("--isolate", action="store_true",
                     help="run the FMU in a worker process: a crash becomes an error")
    sim.add_argument("--timeout", type=float, metavar="SECONDS",
                     help="with --isolate: the longest any FMI call may take")
    sim.set_defaults(func=_fmu_simulate)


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


def _fmu_validate(args) -> int:
    """The FMU's problems, one line each (exit 1), or one line saying it is
    valid (exit 0): FMPy's schema and structure checks of the model
    description, then the toolbox's (archive safety, identifiers, the binary
    for this platform, ports and types), then each interface it offers
    loaded, instantiated and initialised in a worker process."""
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
        # loaded, instantiated (with the model description's GUID) and initialised with its
        # start values in a worker process: a binary that is no library, a GUID that is not
        # its own, a constructor that crashes or hangs are problems, not the validator's end
        blk = None
        try:
            blk = FmuBlock(path, "fmu", interface=kind, isolate=True, timeout=args.timeout)
            blk.start(0.0)
        except FmuError as exc:
            problems.append(f"{'co-simulation' if kind == 'cs' else 'model exchange'}: {exc}")
        finally:
            if blk is not None:
                blk.close()
    for p in problems:
        print(f"{path}: {p}")
    if not problems:
        print(f"{path}: valid (FMI {md.fmiVersion}, {' and '.join(offered)}; "
              f"{len(md.modelVariables)} variables)")
    return 1 if problems else 0


def _parse_start(items, texts=()):
    """NAME=VALUE pairs: true/false, integers and numbers as such; anything
    else stays a string (for enumeration items), and so does every value of
    a variable named in ``texts`` (String and Binary variables: ``007``
    stays ``"007"``)."""
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ToolboxError(f"--start {item!r}: write NAME=VALUE")
        if name in texts:
            out[name] = value
            continue
        v = value.strip()
        if v.lower() in ("true", "false"):
            out[name] = v.lower() == "true"
            continue
        try:
            out[name] = int(v) if v.lstrip("+-").isdigit() else float(v)
        except ValueError:
            out[name] = value
    return out


def _fmu_simulate(args) -> int:
    """``toolbox fmu simulate``: :func:`toolbox.fmi.simulate.simulate_fmu`
    and its CSV (FMPy's and pandas' format: no metadata line)."""
    from toolbox.fmi.block import open_fmu
    from toolbox.fmi.simulate import simulate_fmu

    wanted = args.output_variables.split(",") if args.output_variables is not None else None
    _, md, _, _ = open_fmu(str(args.path), args.interface)
    texts = {v.name for v in md.modelVariables if v.type in ("String", "Binary")}
    try:
        res = simulate_fmu(args.path, stop=args.stop, step=args.step,
                           start=_parse_start(args.start, texts), interface=args.interface,
                           solver=args.solver, substeps=args.substeps, input=args.input,
                           output_variables=wanted, output_interval=args.output_interval,
                           isolate=args.isolate, timeout=args.timeout,
                           progress=_progress(args), rtol=args.rtol, atol=args.atol,
                           max_step=args.max_step, log_categories=args.fmu_log,
                           recording=args.recording,
                           input_derivatives=args.input_derivatives)
    except ToolboxError as exc:
        if args.out and exc.result is not None and len(exc.result):
            exc.result.save(args.out, header=False)
            print(f"toolbox: kept {len(exc.result)} samples up to the error in {args.out}",
                  file=sys.stderr)
        raise
    others = res.meta.pop("final_values", {})
    if args.out:
        path = res.save(args.out, header=False)
        print(f"wrote {len(res)} samples of {len(res.signals)} outputs to {path}")
    else:
        sys.stdout.write(res.to_csv(header=False))
    if res.status == "terminated":
        print(f"toolbox: the FMU ended the simulation at t = {res.time[-1]:g} s: "
              f"{res.reason}", file=sys.stderr)
    if others:
        print("toolbox: final values of outputs that are not numbers: " + ", ".join(
            f"{k} = {_show(v)}" for k, v in others.items()), file=sys.stderr)
    return 0
