"""``toolbox ssp simulate | export``: systems of FMUs as SSP archives."""
from __future__ import annotations

import sys
from pathlib import Path


def add_parser(sub) -> None:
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


def _ssp(args) -> int:
    from toolbox.core import Master, Result
    from toolbox.core.master import run_steps
    from toolbox.fmi.ssp import load_ssp

    if args.ssp_command == "simulate":
        system = load_ssp(args.path)
        try:
            start = system.start_time or 0.0
            stop = args.stop if args.stop is not None else (system.stop_time or 1.0)
            step = args.step if args.step is not None else (system.step or (stop - start) / 500)
            run_steps(start, stop, step, names=("--stop", "--step", "--substeps"))
            res = Master(system.diagram, step, t0=start, algebraic=system.algebraic).run(stop)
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
    from toolbox.navigation.mission import export_ssp

    path = export_ssp(args.out)
    print(f"wrote {path}: the quad-rotor plant, the fuzzy controller and the reference "
          "(parameters ref_x, ref_y, ref_z = 2, 3, 10 m) as FMUs, outputs x, y, z")
    return 0
