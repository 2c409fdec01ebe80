"""``toolbox tune``: a controller tuned on the common objective or a loop file's."""
from __future__ import annotations

import sys
from pathlib import Path

from toolbox.cli.common import _choices, _fail


def add_parser(sub) -> None:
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
             progress=None if args.quiet else
             (lambda text: print(text, file=sys.stderr, flush=True)))
    print(f"{args.controller}: objective {s['objective_before']:.4f} -> "
          f"{s['objective_after']:.4f} ({s['improvement_percent']:.1f} % lower) in "
          f"{s['evaluations']} evaluations, {s['wall_time_s']:.0f} s")
    for name, p in s["parameters"].items():
        print(f"  {name}: {p['before']:.6g} -> {p['after']:.6g}")
    print(f"gain file {s['gain_file']}; outputs in {Path(args.out).resolve()}")
    return 0
