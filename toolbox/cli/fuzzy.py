"""``toolbox fuzzy export | import``: fuzzy systems in other tools' formats."""
from __future__ import annotations

from pathlib import Path

from toolbox.errors import ToolboxError


def add_parser(sub) -> None:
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
