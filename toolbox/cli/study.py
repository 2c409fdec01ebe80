"""``toolbox study step | compare | montecarlo | margins``, on the quad-rotor or a loop file."""
from __future__ import annotations

import sys
from pathlib import Path

from toolbox.cli.common import _choices, _fail, _named, _num, _progress
from toolbox.errors import ToolboxError


def add_parser(sub) -> None:
    from toolbox.analysis.studies import AXES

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
    cp.add_argument("--study", type=Path, help="a study file whose [compare] table gives "
                    "controllers, axis, size, variants, tuned (the options override it)")
    cp.set_defaults(func=_study)
    mc = st.add_parser("montecarlo", help="robustness: many flights with random mass, inertia, "
                       "wind and sensor noise")
    mc.add_argument("--samples", type=int, help="flights per controller (default: the file's)")
    mc.add_argument("--loop", type=Path, help="a loop file: its controllers on the random "
                    "plants of its [montecarlo] (default studies/montecarlo.toml, the "
                    "quad-rotor's study)")
    mc.add_argument("--controllers", default=None,
                    help="comma-separated (default: all)")
    mc.add_argument("--seed", type=int, help="random seed (default: the file's)")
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


def _names(args, choices: str = "") -> tuple | None:
    """``--controllers A,B`` as names (None when not given); an empty list is refused."""
    if getattr(args, "controllers", None) is None:
        return None
    names = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    if not names:
        raise ToolboxError(f"--controllers {args.controllers!r} names no controller: give a "
                           f"comma-separated list{' of ' + choices if choices else ''}")
    return names


def _study(args) -> int:
    """``toolbox study COMMAND``: the loop file's study with ``--loop``, else the quad-rotor's."""
    loop = getattr(args, "loop", None) is not None
    if loop and args.study_command == "compare":
        given = [f"--{k}" for k in ("axis", "size", "variants", "study")
                 if getattr(args, k, None) is not None]
        if given:
            return _fail(f"{given[0]}: a loop file gives its own step and variants; leave "
                         "it out with --loop (--controllers picks among its controllers)")
    run = {("step", True): _loop_step, ("compare", True): _loop_compare,
           ("montecarlo", True): _montecarlo, ("margins", True): _loop_margins,
           ("step", False): _step, ("compare", False): _compare,
           ("montecarlo", False): _montecarlo, ("margins", False): _margins}
    return run[args.study_command, loop](args, Path(args.out))


# ------------------------------------------------------------ on a loop file
def _loop_step(args, out: Path) -> int:
    """``study step --loop FILE``: the loop file's plant and controllers (:mod:`toolbox.loops`)."""
    from toolbox.analysis.compare import loop_step_study

    s = loop_step_study(args.loop, out, controller=args.controller)
    bad = []
    for o, f in s["figures"].items():
        if f["diverged"]:
            bad.append(o)
            print(f"{s['controller']} step of {o}: DIVERGED (final value "
                  f"{_num(f['final_value'], '.4g')}, target {s['targets'][o]:.4g})")
            continue
        info = f.get("step_info", {})
        print(f"{s['controller']} step of {o}: to the target: rise "
              f"{_num(f['rise_to_target_s'], '.3f')} s, settling "
              f"{_num(f['settling_to_target_s'], '.3f')} s, overshoot "
              f"{_num(f['overshoot_of_target_percent'], '.2f')} %, final value "
              f"{_num(f['final_value'], '.5g')} (target {s['targets'][o]:.5g}); "
              f"python-control's step_info: Overshoot {_num(info.get('Overshoot'), '.2f')} "
              f"%, SettlingTime {_num(info.get('SettlingTime'), '.3f')} s")
    for n, t in s["saturation_s"].items():
        print(f"  {n} at its limit {t:.3f} s")
    print(f"outputs in {out.resolve()}")
    return 1 if bad else 0


def _loop_compare(args, out: Path) -> int:
    from toolbox.analysis.compare import loop_compare_study

    s = loop_compare_study(args.loop, out, workers=args.workers, scheduler=args.scheduler,
                           progress=_progress(args), controllers=_names(args))
    print(f"{s.title}: {len(s.rows)} runs ({len(s.about['controllers'])} controllers x "
          f"{len(s.variants)} plants)")
    sys.stdout.write(_loop_table(s.rows))
    _failed_figures(s)
    print(f"outputs in {out.resolve()}")
    return 0


def _loop_table(runs) -> str:
    import math

    lines = []
    for r in runs:
        for o, m in r["figures"].items():
            status = "DIVERGED" if m["diverged"] else "not settled" if math.isnan(
                m["settling_to_target_s"]) else f"settles {m['settling_to_target_s']:.3f} s"
            lines.append(f"  {r['controller']:<10} {r['variant']:<14} {o}: {status}, overshoot "
                         f"{_num(m['overshoot_of_target_percent'], '.2f')} %, final "
                         f"{_num(m['final_value'], '.5g')}")
    return "\n".join(lines) + "\n"


def _montecarlo(args, out: Path) -> int:
    """``study montecarlo [--loop FILE]``: the file's flights (default the quad-rotor's study)."""
    from toolbox.analysis.montecarlo import ACROSS, default_study, montecarlo_study

    loop = args.loop if args.loop is not None else default_study()
    s = montecarlo_study(loop, out, samples=args.samples, seed=args.seed,
                         controllers=_names(args), workers=args.workers,
                         scheduler=args.scheduler, progress=_progress(args))
    print(f"{s.title}: {s.samples} flights per controller, seed {s.seed}, "
          f"in {s.wall_time_s:.1f} s")
    for c, f in s.controllers.items():
        shown = [m for m in f.percentiles if m in ACROSS or "." not in m]
        pct = ", ".join(f"{m} {_num(f.percentiles[m]['p50'], '.3g')} "
                        f"[{_num(f.percentiles[m]['p5'], '.3g')}, "
                        f"{_num(f.percentiles[m]['p95'], '.3g')}]" for m in shown)
        print(f"  {c}: failed {100 * f.failure_rate:.1f} % "
              f"({', '.join(f'{k} {v}' for k, v in f.failures.items()) or 'none'}), "
              f"overshoot above the limit {100 * f.overshoot_above_limit_rate:.1f} %; "
              f"median [5 %, 95 %]: {pct}")
    print(f"outputs in {out.resolve()}")
    return 0


def _loop_margins(args, out: Path) -> int:
    from toolbox.analysis.loop_studies import loop_margins_study

    s = loop_margins_study(args.loop, out, _names(args))
    for c, r in s["controllers"].items():
        for m in r["loops"]:
            at = f" at {m['input']}" if len(r["loops"]) > 1 else ""
            print(f"{c}{at}: gain margin {m['gain_margin']:.3g}, phase margin "
                  f"{m['phase_margin_deg']:.3g} deg at {m['gain_crossover_rad_s']:.3g} "
                  f"rad/s, delay margin {m['delay_margin_s']:.3g} s"
                  + ("" if r["closed_loop_stable"] else " (closed loop UNSTABLE)"))
    print(f"table {out.resolve() / 'table.md'}")
    return 0


# ------------------------------------------------------------ on the quad-rotor
def _step(args, out: Path) -> int:
    import math

    from toolbox.analysis import studies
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
    for axis, f in summary["figures"].items():
        if f.get("diverged"):
            diverged.append(axis)
            print(f"{args.controller} step in {axis}: DIVERGED (ends "
                  f"{_num(f['steady_state_error'], '.3g')} from the target)")
            continue
        print(f"{args.controller} step in {axis}: rise {_num(f['rise_to_target_s'], '.2f')} s, "
              f"settling {_num(f['settling_to_target_s'], '.2f')} s, overshoot "
              f"{_num(f['overshoot_of_target_percent'], '.1f')} %")
    print(f"outputs in {out.resolve()}")
    if diverged:
        print(f"toolbox: the closed loop diverged in {', '.join(diverged)}: the figures "
              "are no step response (summary.json: diverged)", file=sys.stderr)
        return 1
    return 0


def _compare(args, out: Path) -> int:
    from toolbox.analysis import studies

    def listed(text):
        return None if text is None else [v.strip() for v in text.split(",") if v.strip()]

    chosen = {"controllers": listed(args.controllers), "axis": args.axis,
              "size": args.size, "variants": listed(args.variants), "tuned": args.tuned}
    if args.study is not None:           # the file's [compare], the options over it
        chosen = {k: v if v is not None else studies.load_compare(args.study)[k]
                  for k, v in chosen.items()}
    cases = studies.select_cases(**chosen)
    summary = studies.compare_study(out, scheduler=args.scheduler, workers=args.workers,
                                    progress=_progress(args), cases=cases)
    print(f"{len(summary.runs)} runs in {summary.wall_time_s:.1f} s: " + ", ".join(
        f"{len(v)} {k}" for k, v in summary.outcomes.items()))
    for k in ("not settled", "tumbled", "diverged"):
        if k in summary.outcomes:
            print(f"  {k}: {', '.join(summary.outcomes[k])}")
    _failed_figures(summary)
    print(f"outputs in {out.resolve()}")
    return 0


def _failed_figures(comparison) -> None:
    for f in comparison.figures_failed:
        print(f"toolbox: a figure failed and was left out (the data are written): {f}",
              file=sys.stderr)


def _margins(args, out: Path) -> int:
    from toolbox.analysis import studies
    from toolbox.analysis.margins import margins_study

    controllers = _names(args, _choices("controllers")) or ("fuzzy", "fuzzy_i", "pid", "lqr")
    gains = studies.tuned_gains(args.tuned) if args.tuned is not None else {}
    summary = margins_study(out, controllers, gains=gains)
    for c, s in summary["controllers"].items():
        loops = {m["input"]: m for m in s["loops"]}
        worst = min(loops.items(), key=lambda kv: kv[1]["gain_margin"])
        pm = min(loops.items(), key=lambda kv: abs(kv[1]["phase_margin_deg"]))
        dm = min(loops.items(), key=lambda kv: kv[1]["delay_margin_s"])
        print(f"{c}: smallest gain margin {worst[1]['gain_margin']:.2f} at {worst[0]}, "
              f"smallest phase margin {pm[1]['phase_margin_deg']:.1f} deg at {pm[0]}, "
              f"smallest delay margin {1e3 * dm[1]['delay_margin_s']:.0f} ms at {dm[0]}")
        lead = [(p, m) for p, m in loops.items() if m["phase_margin_deg"] < 0]
        if lead:           # table.md shows them: say what they are
            print("  negative phase margins (a low-frequency crossover of a conditionally "
                  "stable loop: a margin against phase lead, not lag): " + ", ".join(
                      f"{p} {m['phase_margin_deg']:.1f} deg at "
                      f"{m['gain_crossover_rad_s']:.2f} rad/s" for p, m in lead))
    print(f"table {out.resolve() / 'table.md'}")
    return 0
