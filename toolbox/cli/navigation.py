"""``toolbox plan | mission``: path planning and the navigation mission."""
from __future__ import annotations

import sys
from pathlib import Path

from toolbox.cli.common import _choices, _named, _num, _progress


def add_parser(sub) -> None:
    from toolbox.navigation.scenario import METHODS, MODES

    pl = sub.add_parser("plan", help="plan a scenario file (studies/scenarios/*.toml)")
    pl.add_argument("--scenario", type=Path, required=True, help="a scenario file, or its "
                    "name in studies/scenarios (fig2_11 ...)")
    pl.add_argument("--method", choices=METHODS,
                    help="enhanced (ours, the default) or dissertation (Sec. 2.5.2 as written: "
                         "the covers are the margin, over or beside by the distance rule, the "
                         "midpoint circle); default: the scenario's [planner] method")
    pl.add_argument("--out", type=Path, default=Path("studies/out/plan"), help="output folder")
    pl.set_defaults(func=_plan)
    mi = sub.add_parser("mission", help="fly a scenario: planner, sequencer, controller, plant")
    mi.add_argument("--scenario", type=Path, required=True, help="a scenario file, or its "
                    "name in studies/scenarios (fig4_11 ...)")
    mi.add_argument("--controller", default=None,
                    metavar=_choices("controllers") + "|PATH.fmu|NAME",
                    help="a controller of the registry or a controller FMU (default fuzzy); "
                    "with --loop, one of the loop file's controllers (default its first)")
    mi.add_argument("--loop", type=Path, help="a loop file of the built-in quad-rotor: its "
                    "vehicle ([plant] parameter_file, [plant.parameters]) and controllers "
                    "(gains included) fly the mission; default the scenario's [vehicle]")
    mi.add_argument("--plant", default="native", type=_named("plants"),
                    metavar=_choices("plants") + "|PATH.fmu",
                    help="native (the CasADi block) or fmu (exported here)")
    mi.add_argument("--mode", choices=MODES,
                    help="spheres (acceptance spheres), stop (stop-and-go) or cruise (a target "
                         "moving along the path at --cruise-speed)")
    mi.add_argument("--method", choices=METHODS,
                    help="the planner: enhanced or dissertation; default: the scenario's "
                         "[planner] method")
    mi.add_argument("--cruise-speed", "--speed", dest="speed", type=float,
                    help="the speed flown in cruise mode, m/s")
    mi.add_argument("--radius", type=float, help="acceptance-sphere radius, m")
    mi.add_argument("--start-index", type=int, help="which start of the scenario")
    mi.add_argument("--stop-time", type=float, help="the longest the flight may take, s")
    mi.add_argument("--out", type=Path, default=Path("studies/out/mission"),
                    help="output folder")
    mi.set_defaults(func=_mission)


def _plan(args) -> int:
    from toolbox.navigation.study import plan_scenario

    summary = plan_scenario(args.scenario, args.out, progress=_progress(args),
                            method=args.method)
    for i, p in enumerate(summary["paths"]):
        print(f"path {i}: {p['path_length_m']:.2f} m (straight {p['straight_line_length_m']:.2f} "
              f"m), choice {p['choice'] or '-'}, clearance "
              f"{p['clearance_m'] if p['clearance_m'] is None else round(p['clearance_m'], 2)} m, "
              f"{1e3 * p['planning_time_s']:.1f} ms")
    print(f"outputs in {Path(args.out).resolve()}")
    return 0


def _mission(args) -> int:
    from toolbox.navigation.mission import run_mission

    s = run_mission(args.scenario, controller=args.controller, loop=args.loop, plant=args.plant,
                    out=args.out,
                    progress=_progress(args), method=args.method, mode=args.mode,
                    radius=args.radius,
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
    if not s.reached:            # nor is a flight that never arrives
        print(f"toolbox: the flight did not reach the goal in {_num(s.simulated_s, '.1f')} s "
              f"({_num(s.final_distance_m, '.2f')} m from it at the end; {s.status}): it is "
              "not a success (summary.json: reached)", file=sys.stderr)
    return 1 if s.collisions or not s.reached else 0
