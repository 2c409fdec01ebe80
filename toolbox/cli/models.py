"""``toolbox export | linearize | build-fmus``: the built-in models as FMUs and linearisations."""
from __future__ import annotations

import json
from pathlib import Path

from toolbox.cli.common import _choices
from toolbox.errors import ToolboxError


def add_parser(sub) -> None:
    ex = sub.add_parser("export", help="export a model or a controller as a co-simulation "
                        "FMU")
    ex.add_argument("model", help="a built-in model (quadrotor, dc_motor), or controller (one "
                    "of the quad-rotor's: --controller)")
    ex.add_argument("--controller", default=None, metavar=_choices("controllers"),
                    help="with `export controller`: which (default fuzzy; with --loop: a "
                    "controller of the loop file)")
    ex.add_argument("--loop", type=Path, default=None, help="with `export controller`: a "
                    "loop file, whose controller --controller is exported")
    ex.add_argument("--gains", default=None, help="with `export controller`: its gain file "
                    "(a name in models/ or a path; default the design rule's)")
    ex.add_argument("--vehicle", default=None, help="its parameter file models/<model>/<NAME>"
                    ".toml (default: os4 for the quad-rotor, tutorial for the DC motor)")
    ex.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version")
    ex.add_argument("--out", type=Path, required=True, help="the FMU to write (PATH.fmu)")
    ex.add_argument("--substeps", type=int, default=10, help="RK4 steps per communication step")
    ex.add_argument("--step", type=float, default=1e-3, help="default experiment step (s)")
    ex.add_argument("--model-exchange", action="store_true", help="offer model exchange "
                    "too (the derivatives, for a tool's own solver and for linearize_fmu; the "
                    "default for a continuous model, an error for a sampled one)")
    ex.add_argument("--co-simulation-only", action="store_true", help="leave model exchange "
                    "out (a continuous model gets both interfaces otherwise)")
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
    bf = sub.add_parser("build-fmus", help="build the FMUs the toolbox exports")
    bf.add_argument("--out", type=Path, default=Path("fmus"), help="output folder")
    bf.set_defaults(func=_build_fmus)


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
    if args.model == "controller" and args.loop is not None:
        if args.controller is None or args.gains is not None:
            raise ToolboxError("--loop: give --controller NAME (one of the loop file's "
                               "controllers); a loop's controller takes no --gains")
        from toolbox.loops import export_model

        model = export_model(args.loop, args.controller)
        model.description = (f"{model.description}. Drive it as "
                             + DRIVE.format(period=model.sample_period))
    elif args.model == "controller":
        model = controller_model(args.controller or "fuzzy", args.gains or "")
    else:
        if args.loop is not None:
            raise ToolboxError("--loop: for `toolbox export controller`")
        if args.controller is not None or args.gains is not None:
            raise ToolboxError(f"--{'controller' if args.controller else 'gains'}: for "
                               "`toolbox export controller`; a model takes --vehicle")
        model = _model(args.model, args.vehicle, args.rotor_dynamics, args.rigid_body)
    if args.model_exchange and args.co_simulation_only:
        raise ToolboxError("--model-exchange and --co-simulation-only: give one of them")
    me = args.model_exchange or (not args.co_simulation_only and not model.discrete)
    path = export_fmu(model, args.out, args.fmi, substeps=args.substeps, step_size=args.step,
                      model_exchange=me)
    if args.model == "controller":
        print(DRIVE.format(period=model.sample_period))
    kinds = "model exchange and co-simulation" if me else "co-simulation"
    print(f"wrote {path} (FMI {args.fmi}.0 {kinds}, {model.nx} states, "
          f"{model.nu} inputs, {model.ny} outputs, {len(model.params)} parameters)")
    return 0


#: how another master drives an exported controller (also in its description)
DRIVE = ("a sampled controller (period {period:g} s) whose outputs depend directly on its "
         "inputs at the same instant: at each communication point set its inputs, read its "
         "outputs, then call doStep (the Gauss-Seidel order of the toolbox's master); reading "
         "the outputs only after doStep delays the commands by one period")


def controller_model(name: str, gains: str = ""):
    """The quad-rotor controller ``name`` (``toolbox.control.CONTROLLERS``)
    as the discrete CasADi model that exports, its description saying how a
    master drives it."""
    from toolbox.control import controller_kind

    kind = controller_kind(name)
    blk = kind.build("ctrl", gains or kind.default_gains, {}, False)
    model = getattr(blk, "model", None)
    if model is None:
        raise ToolboxError(f"controller '{name}' is no CasADi model: it cannot be exported")
    model.description = (f"{model.description or name}. Drive it as "
                         + DRIVE.format(period=model.sample_period))
    return model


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

    # the plant of docs/guide/own-plant.md: a motor as a modelling tool exports it
    print(f"wrote {build_standalone('dc_motor', out, 2)}")
    return 0
