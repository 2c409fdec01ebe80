"""``toolbox test``: requirement files checked, JUnit for CI, baselines recorded."""
from __future__ import annotations

import sys
from pathlib import Path

from toolbox.cli.common import _progress


def add_parser(sub) -> None:
    te = sub.add_parser("test", help="check step responses against a requirement file")
    te.add_argument("file", type=Path, help="requirement file (TOML, [[test]] tables)")
    te.add_argument("--junit", type=Path, help="write JUnit XML for CI")
    te.add_argument("--out", type=Path, help="folder for responses, plots and summary.json")
    te.add_argument("--workers", type=int, help="local processes (default: all cores)")
    te.add_argument("--scheduler", help="tcp://HOST:PORT of a Dask scheduler")
    te.add_argument("--accept", action="store_true", help="record (or refresh) the baseline "
                    "files of the tests that have one, instead of checking them")
    te.add_argument("--baselines-anywhere", action="store_true",
                    help="let baseline files lie outside the requirement file's folder "
                    "(absolute paths, '..'); --accept writes them there")
    te.add_argument("-k", metavar="PATTERN", help="only the tests whose name contains PATTERN "
                    "(case-insensitive; 'not X', 'A or B', 'A and B' as in pytest)")
    te.set_defaults(func=_test)


def _test(args) -> int:
    from toolbox import testing
    from toolbox.files import atomic_write, write_target
    from toolbox.report import check_output_folder

    anywhere = args.baselines_anywhere
    if args.junit:                # what would be refused at the end, refused before the run
        write_target(args.junit)
    if args.out:
        check_output_folder(args.out)
    specs = testing.select(testing.load_spec(args.file, baselines_anywhere=anywhere), args.k,
                           args.file)   # exit 2 first
    if args.accept:
        for name, path in testing.accept_baselines(args.file, workers=args.workers,
                                                   pattern=args.k, baselines_anywhere=anywhere):
            print(f"{name}: baseline recorded in {path}")
        return 0
    results = testing.run_spec(args.file, workers=args.workers, scheduler=args.scheduler,
                               progress=_progress(args), pattern=args.k,
                               baselines_anywhere=anywhere)
    sys.stdout.write(testing.table(results))
    if args.out:      # the folder and the JUnit file put in place together
        folder = testing.write_outputs(results, args.file, args.out, junit=args.junit)
        print(f"responses, plots and summary.json in {folder}")
    elif args.junit:
        atomic_write(args.junit, testing.junit_xml(results, Path(args.file).stem))
    if args.junit:
        print(f"JUnit XML in {args.junit}")
    return 0 if all(testing.passed(r) for r in results) and len(results) == len(specs) else 1
