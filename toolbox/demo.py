"""The demo behind ``make demo``.

First the navigation missions of chapter 4: Fig. 4.11 (three starts, one
goal, a building; acceptance spheres) and Fig. 4.18 (waiting for crossing
traffic, with acceptance spheres and, beside it, in cruise mode), in
``mission_fig4_11_<start>/``, ``mission_fig4_11_stop_<start>/`` (stop-and-go,
Figs. 4.12-4.13), ``mission_fig4_18/`` and ``mission_fig4_18_cruise/``. Then:

1. a co-simulation check: a mass-spring-damper FMU of our own C source,
   built for FMI 2.0 and FMI 3.0, under a step force, run through the
   master, against the analytic step response and against FMPy's
   ``simulate_fmu`` on the same FMU;
2. the quad-rotor of chapter 3: hover trim and exact linearisation, then
   the same 10 s open-loop flight (time-varying rotor thrusts) through the
   CasADi block and through its exported FMI 2.0 FMU, compared;
3. the nine-module fuzzy controller of chapter 4: its module's terms
   (Fig. 4.4, ``fig4_4_terms.png``) and rule base (Table 4.1,
   ``table4_1.md``), and on the quad-rotor the ascending and descending
   steps of Figs. 4.5 to 4.10 (``fig4_5_4_7_ascending.png``,
   ``fig4_8_4_10_descending.png``), with overshoot and settling time per
   axis and the plots of the dissertation (3D trace, velocity and position
   per axis);
4. the comparison of the fuzzy controller against PID and LQR
   (``toolbox study compare --tuned``) in ``compare/``, and a Monte Carlo
   robustness study of 100 flights per controller in ``montecarlo/``: the design-rule
   controllers and the ones tuned on the common objective
   (``models/*/*_tuned.toml``, made by ``toolbox tune``), each scored by that
   objective; a short ``toolbox tune`` of the PID in ``tune_pid/``; the loop
   margins at hover (``toolbox study margins``) in ``margins/`` and
   ``margins/tuned/``;
5. the path-planning scenarios of chapter 2 (``toolbox plan``) in ``plan/``,
   the three planning methods drawn together (``fig2_2b_methods.png``,
   ``fig2_3_extended.png``, ``fig2_4_methods.png``, ``fig2_5_methods.png``)
   and the enlarged views of Figs. 4.12 and 4.16
   (``fig4_12_4_16_enlarged.png``); ``fidelity.md`` lists every simulated
   figure of the dissertation, published against reproduced.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from toolbox.core import Diagram, Master
from toolbox.core.library import Step
from toolbox.files import atomic_write
from toolbox.fmi import FmuBlock
from toolbox.fmi.examples import build_example
from toolbox.report import plot_result, save
from toolbox.resources import studies_dir

__all__ = ["run_demo", "msd_step_response"]


def msd_step_response(t, m, c, k, force):
    """Analytic x(t) of ``m x'' + c x' + k x = force`` from rest (underdamped)."""
    wn = math.sqrt(k / m)
    zeta = c / (2 * math.sqrt(k * m))
    wd = wn * math.sqrt(1 - zeta ** 2)
    return force / k * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t)
                                                      + zeta * wn / wd * np.sin(wd * t)))


#: the demo's parts, for its progress
PARTS = 14


def run_demo(out: Path, progress=False) -> dict:
    """Run the demo, write its outputs to ``out`` (as a whole: see
    :func:`toolbox.report.output_folder`) and return its summary.
    ``progress`` as :mod:`toolbox.progress` (one unit per part)."""
    from toolbox.progress import progress_bar
    from toolbox.report import output_folder, write_summary

    bar = progress_bar(PARTS, progress, "part", "demo")
    with output_folder(out) as folder, bar:
        summary = _relocated(_run(folder, bar.update), str(folder), str(Path(out)))
        write_summary(folder, summary)
    return summary


def _relocated(obj, old: str, new: str):
    """The summary with the paths inside the temporary folder ``old`` given
    where they end up (``new``)."""
    if isinstance(obj, dict):
        return {k: _relocated(v, old, new) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_relocated(v, old, new) for v in obj]
    if isinstance(obj, str) and obj.startswith(old):
        return new + obj[len(old):]
    return obj


def _run(out: Path, done=lambda n=1: None) -> dict:
    from fmpy import simulate_fmu

    missions = mission_part(out)
    done()
    m, c, k, force, stop, h = 1.0, 0.4, 4.0, 4.0, 10.0, 0.01
    summary = {"study": "mass-spring-damper FMU step response (FMI 2.0 and 3.0)",
               "parameters": {"m_kg": m, "c_N_s_per_m": c, "k_N_per_m": k, "force_N": force,
                              "stop_s": stop, "step_s": h}, "runs": {}}
    figs = []
    for version in (2, 3):
        path = build_example("msd", out / "fmus", version)
        d = Diagram(f"msd_fmi{version}")
        d.add(Step("F", 0.0, 0.0, force, unit="N"),
              FmuBlock(path, "msd", {"x0": 0.0, "v0": 0.0, "m": m, "c": c, "k": k}))
        d.connect("F.y", "msd.F")
        wall = time.perf_counter()
        res = Master(d, h).run(stop)
        wall = time.perf_counter() - wall
        exact = msd_step_response(res.time, m, c, k, force)
        ref = simulate_fmu(str(path), stop_time=stop, output_interval=h, output=["x"],
                           start_values={"x0": 0.0, "v0": 0.0},
                           input=np.array([(0.0, force), (stop, force)],
                                          dtype=[("time", float), ("F", float)]))
        res.save(out / f"msd_fmi{version}.csv")
        res.save(out / f"msd_fmi{version}.npz")
        summary["runs"][f"fmi{version}"] = {
            "fmu": str(path),
            "samples": len(res),
            "max_abs_error_vs_analytic_m": float(np.max(np.abs(res["msd.x"] - exact))),
            "max_abs_difference_vs_fmpy_m": float(np.max(np.abs(res["msd.x"] - ref["x"]))),
            "overshoot_of_target_percent": float((res["msd.x"].max() / (force / k) - 1) * 100),
            "overshoot_analytic_percent": float(100 * math.exp(
                -(c / (2 * math.sqrt(k * m))) * math.pi / math.sqrt(1 - c * c / (4 * k * m)))),
            "wall_time_s": wall,
        }
        fig = plot_result(res, ["F.y", "msd.x", "msd.v"])
        fig.axes[1].plot(res.time, exact, "k--", lw=0.8, label="analytic")
        fig.axes[1].legend(fontsize=8)
        fig.suptitle(f"mass-spring-damper FMU, FMI {version}.0", fontsize=9)
        figs.append((fig, out / f"msd_fmi{version}.png"))
    done()
    summary["limit_cycles"] = limit_cycle_part(out, figs)
    summary["quadrotor"] = quadrotor_part(out, figs)
    done()
    summary["fuzzy_module"] = fig4_4_part(out, figs)
    summary["fuzzy_steps"] = fuzzy_part(out, figs)
    done()
    from toolbox.analysis.studies import compare_cases, compare_study

    cases = compare_cases(tuned="")
    cmp = compare_study(out / "compare", progress=False, cases=cases)
    summary["compare"] = {"runs": len(cmp.runs), "wall_time_s": cmp.wall_time_s,
                          "table": str(out / "compare" / "table.md"),
                          "outcomes": cmp.outcomes, "objective": tuned_part(cases, cmp.runs)}
    done()
    summary["tune_pid"] = tune_part(out / "tune_pid")
    done()
    summary["montecarlo"] = montecarlo_part(out / "montecarlo")
    done()
    summary["margins"] = margins_part(out / "margins")
    done()
    summary["dc_motor"] = dcmotor_part(out / "dc_motor")
    done()
    from toolbox.navigation.study import plan_scenario

    scen = studies_dir() / "scenarios"
    summary["plan"] = {}
    for f in sorted(scen.glob("*.toml")):
        s = plan_scenario(f, out / "plan" / f.stem)
        summary["plan"][f.stem] = [{"length_m": p["path_length_m"],
                                    "straight_m": p["straight_line_length_m"],
                                    "choice": p["choice"], "waits": p["waits"]}
                                   for p in s["paths"]]
    done()
    summary["planners"] = planners_part(out)
    summary["figures"] = figures_part(out)
    done()
    summary["requirements"] = requirements_part(out)
    done()
    summary["external_fmus"] = external_part(out)
    done()
    for fig, p in figs:
        save(fig, p)
    summary = {"title": "toolbox demo: the dissertation's quad-rotor, its controllers, "
               "planner and missions, FMUs, and a plant of your own", "missions": missions,
               **summary}
    summary["fidelity"] = str(fidelity_part(out, summary))
    done()
    return summary


def tuned_part(cases, runs) -> dict:
    """The common objective of ``toolbox tune`` (``studies/tune.toml``) for
    each controller, design rule against tuned, from the comparison's runs
    (the same runs the tuner scored, so the tuned figures are the tuner's)."""
    from toolbox.analysis.tuning import load_objective, margin_cost, plant_margins, run_cost

    obj = load_objective()
    wanted = {(a, float(s), v) for a, s, v in obj.runs}
    out, gains = {}, {}
    for c, r in zip(cases, runs):
        if (c.axis, float(c.size), c.variant) in wanted and c.stop == obj.stop:
            out.setdefault(c.name, 0.0)
            out[c.name] += run_cost(r, obj)["cost"]
            gains[c.name] = (c.controller, c.gains, tuple(map(tuple, c.design)))
    for name, task in gains.items():          # the margin terms, as the tuner adds them
        out[name] += margin_cost(plant_margins(task), obj)["cost"]
    return out


def dcmotor_part(out: Path) -> dict:
    """The second plant, through a loop file only (``studies/loops/dcmotor.toml``):
    P, PI, PID, LQR and fuzzy PI compared on a 1 rad/s speed step, nominal,
    with a heavier rotor and a weaker magnet, and their margins."""
    from toolbox.analysis.compare import loop_compare_study, table
    from toolbox.analysis.loop_studies import loop_margins_study

    loop = studies_dir() / "loops" / "dcmotor.toml"
    s = loop_compare_study(loop, out / "compare", progress=False)
    m = loop_margins_study(loop, out / "margins")
    return {"loop_file": str(loop), "runs": len(s.rows),
            "table": str(out / "compare" / "table.md"), "table_md": table(s.rows),
            "margins": {c: {"gain_margin": v["gain_margin"],
                            "phase_margin_deg": v["phase_margin_deg"]}
                        for c, v in m["controllers"].items()}}


def montecarlo_part(out: Path, samples: int = 100) -> dict:
    """A small ``toolbox study montecarlo`` (100 flights per controller, the
    study file's distributions): failure rates and median settling times."""
    from toolbox.analysis.montecarlo import default_study, montecarlo_study

    r = montecarlo_study(default_study(), out, samples=samples, progress=False)
    return {"samples": r.samples, "wall_time_s": r.wall_time_s,
            "controllers": {c: {"failure_rate": f.failure_rate, "failures": f.failures,
                                "overshoot_above_limit_rate": f.overshoot_above_limit_rate,
                                "settling_to_target_s": f.percentiles["settling_to_target_s"]}
                            for c, f in r.controllers.items()}}


def tune_part(out: Path) -> dict:
    """A short ``toolbox tune --controller pid`` (8 evaluations)."""
    from toolbox.analysis.tuning import tune

    s = tune("pid", out, max_evaluations=8)
    return {k: s[k] for k in ("objective_before", "objective_after", "evaluations",
                              "wall_time_s", "gain_file")}


def margins_part(out: Path) -> dict:
    """Loop margins at hover of the design-rule and the tuned controllers."""
    from toolbox.analysis.margins import margins_study
    from toolbox.analysis.studies import tuned_gains

    res = {}
    for label, folder, gains in (("design", out, None), ("tuned", out / "tuned", tuned_gains())):
        s = margins_study(folder, gains=gains)
        res[label] = {c: {"smallest_gain_margin": min(m["gain_margin"] for m in v["loops"]),
                          "smallest_phase_margin_deg": min(abs(m["phase_margin_deg"])
                                                           for m in v["loops"]),
                          "plant_input": {m["input"]: {"gain_margin": m["gain_margin"],
                                                       "phase_margin_deg": m["phase_margin_deg"]}
                                          for m in v["loops"] if m["input"] in ("u1", "u2", "u4")}}
                      for c, v in s["controllers"].items()}
    return res


def requirements_part(out: Path) -> dict:
    """The dissertation's claims for the fuzzy controller as a requirement
    file (studies/specs/fuzzy.toml), checked, with JUnit XML."""
    from toolbox import testing

    spec = studies_dir() / "specs" / "fuzzy.toml"
    results = testing.run_spec(spec)
    folder = testing.write_outputs(results, spec, out / "requirements")
    atomic_write(folder / "junit.xml", testing.junit_xml(results, spec.stem))
    return {"file": str(spec), "table": testing.table(results),
            "passed": sum(testing.passed(r) for r in results), "tests": len(results)}


def external_part(out: Path) -> dict:
    """FMUs as other tools build them (our standalone examples): the
    bouncing ball in model exchange, against FMPy's Euler at the same step."""
    from toolbox.fmi.examples import build_standalone

    res = {}
    for version in (2, 3):
        path = str(build_standalone("bouncing_ball", out / "fmus", version))
        blk = FmuBlock(path, "ball", interface="me", solver="euler")
        d = Diagram("ball")
        d.add(blk)
        ours = Master(d, 0.01).run(3.0)
        blk.close()
        ref = simulate_fmu_me(path, 0.01, 3.0)
        last = [np.flatnonzero(np.isclose(ref["time"], t, atol=1e-12))[-1] for t in ours.time]
        res[f"fmi{version}"] = {
            "impacts": int(np.sum((ours["ball.v"][:-1] < 0) & (ours["ball.v"][1:] > 0))),
            "ticks": int(ours["ball.ticks"][-1]),
            "max_abs_difference_vs_fmpy_euler_m": float(np.max(np.abs(
                ours["ball.h"] - ref["h"][last])))}
    return res


def simulate_fmu_me(path, h, stop):
    from fmpy import simulate_fmu

    return simulate_fmu(path, fmi_type="ModelExchange", solver="Euler", step_size=h,
                        output_interval=h, stop_time=stop)


def mission_part(out: Path) -> dict:
    """The missions of Figs. 4.11 and 4.18."""
    from toolbox.navigation.mission import run_mission

    scen = studies_dir() / "scenarios"
    res = {}
    for i in range(3):
        res[f"fig4_11_start{i}"] = run_mission(scen / "fig4_11.toml", start_index=i,
                                               out=out / f"mission_fig4_11_{i}")
    # the same flights planned by the dissertation's method as written
    for i in range(3):
        res[f"fig4_11_start{i}_dissertation"] = run_mission(scen / "fig4_11.toml", start_index=i,
                                                            method="dissertation")
    # Figs. 4.12-4.17: the stop-and-go baseline beside the acceptance spheres
    # for every start, and the cruise mode (a target moving at cruise_speed)
    for i in range(3):
        res[f"fig4_11_start{i}_stop"] = run_mission(
            scen / "fig4_11.toml", start_index=i, mode="stop", stop_time=1500.0,
            out=out / f"mission_fig4_11_stop_{i}")
    res["fig4_11_start0_cruise"] = run_mission(scen / "fig4_11.toml", start_index=0,
                                               mode="cruise", cruise_speed=1.5,
                                               out=out / "mission_fig4_11_cruise")
    # Sec. 4.5 with the acceptance spheres of Sec. 4.4, and in cruise mode beside it
    res["fig4_18"] = run_mission(scen / "fig4_18.toml", out=out / "mission_fig4_18")
    res["fig4_18_cruise"] = run_mission(scen / "fig4_18.toml", mode="cruise",
                                        out=out / "mission_fig4_18_cruise")
    _three_starts(out, scen / "fig4_11.toml", [res[f"fig4_11_start{i}_stop"] for i in range(3)],
                  "mission_fig4_11_stop_{}")
    _three_starts(out, scen / "fig4_11.toml", [res[f"fig4_11_start{i}"] for i in range(3)],
                  "mission_fig4_11_{}", "fig4_15_three_starts.png",
                  "Fig. 4.15: the three starts flown with acceptance spheres (Sec. 4.4; "
                  "dashed: the planned waypoints)")
    keep = ("mode", "reached", "arrival_time_s", "path_length_flown_m", "tracking_error_rms_m",
            "waypoint_miss_median_m", "waypoint_miss_max_m", "min_separation_m", "speed_mean_m_s", "speed_variation",
            "speed_cruise_m_s", "speed_ripple", "wait_intervals_s", "waits", "planned_waits", "collisions",
            "planner_method", "real_time_factor", "target_moves",
            "speed_when_moving_on_max_m_s")
    return {k: {q: getattr(v, q) for q in keep} for k, v in res.items()}


def _three_starts(out: Path, scenario, results, folder: str = "mission_fig4_11_{}",
                  name: str = "fig4_11_three_starts.png",
                  title: str = "Fig. 4.11: the three starts flown waypoint by waypoint "
                               "(stop-and-go, Sec. 4.4; dashed: the planned waypoints)") -> Path:
    """The three starts' flights around the building in one figure (from
    their trajectory.csv in ``folder``), the planned waypoints dashed: Fig.
    4.11 (stop-and-go: the text's tracking) or Fig. 4.15 (acceptance
    spheres)."""
    from toolbox.core import Result
    from toolbox.navigation.scenario import load_scenario
    from toolbox.navigation.study import equal_axes
    from toolbox.report import figure, save

    sc = load_scenario(scenario)
    fig = figure(figsize=(7.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    pts = []
    for shape in sc.shapes:
        X, Y, Z = shape.surface()
        ax.plot_surface(X, Y, Z, alpha=0.2, color="tab:gray", linewidth=0)
        pts.append(np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1))
    for i, r in enumerate(results):
        res = Result.load(out / folder.format(i) / "trajectory.csv")
        p = res["plant.pos"]
        arr = "-" if r.arrival_time_s is None else f"{r.arrival_time_s:.1f} s"
        line, = ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.3,
                        label=f"start {i}: arrives {arr}, {r.path_length_flown_m:.1f} m")
        wp = np.loadtxt(out / folder.format(i) / "waypoints.csv", delimiter=",",
                        skiprows=1, ndmin=2)[:, -3:]
        ax.plot(wp[:, 0], wp[:, 1], wp[:, 2], "--", lw=0.7, color=line.get_color())
        ax.scatter(*p[0], color=line.get_color(), s=15)
        pts.append(p)
    ax.scatter(*sc.goal, marker="*", s=80, color="k", label="goal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(title, fontsize=8)
    equal_axes(ax, np.vstack(pts))
    return save(fig, out / name)


def figures_part(out: Path) -> dict:
    """The methods drawn together (Figs. 2.2(b), 2.3, 2.4, 2.5) and the
    enlarged views of Figs. 4.12 and 4.16 (from the missions' folders)."""
    from toolbox.navigation.figures import enlarged_views, methods_figure
    from toolbox.navigation.scenario import load_scenario

    res = {}
    for key, name, title in (
            ("fig2_2b", "fig2_2b", "Fig. 2.2(b): three buildings A, B, C; the 2D limit-cycle "
             "method (= the extended one at one altitude) and the ray-tracing methods"),
            ("fig2_3", "fig2_12", "Fig. 2.3: the extended method's 2D plan (dashed) lifted by "
             "the angle Psi to the goal's altitude (Fig. 2.12's first start)"),
            ("fig2_4", "fig2_4", "Fig. 2.4: the extended method goes round the side at the "
             "line's height, leaving a wide gap; ray tracing goes over"),
            ("fig2_5", "fig2_5", "Fig. 2.5: (a) the extended method round the side, (b) "
             "over the roof just above the line")):
        png = out / (f"{key}_extended.png" if key == "fig2_3" else f"{key}_methods.png")
        sc = load_scenario(name)
        res[key] = methods_figure(sc, png, title=title)
        res[key].update(figure=str(png), margin_m=sc.margin)
    r = load_scenario("fig4_11").mission.get("radius", 3.0)
    png = out / "fig4_12_4_16_enlarged.png"
    res["fig4_12_4_16"] = enlarged_views(
        {"Fig. 4.12, stop-and-go": (out / "mission_fig4_11_stop_0", None),
         "Fig. 4.16, acceptance spheres": (out / "mission_fig4_11_0", r)}, png)
    res["fig4_12_4_16"]["figure"] = str(png)
    return res


def planners_part(out: Path) -> dict:
    """The ray-tracing planner (Secs. 2.5-2.6) against the extended
    limit-cycle method it improves on (Sec. 2.3), on the chapter's scenarios
    and on random spheres across the line: lengths, clearance, failures;
    ``planners.md``."""
    from toolbox.navigation import PlanningError, Sphere, plan_extended, plan_path
    from toolbox.navigation.clearance import penetrations
    from toolbox.navigation.dissertation import plan_dissertation
    from toolbox.navigation.scenario import load_scenario
    from toolbox.navigation.study import random_sphere_scenarios

    scen = studies_dir() / "scenarios"
    cases = []
    for name in ("fig2_2b", "fig2_4", "fig2_5", "fig2_11", "fig2_12", "fig2_13"):
        sc = load_scenario(scen / f"{name}.toml")
        for i, st in enumerate(sc.starts):
            cases.append((f"{name} start {i}", st, sc.goal, sc.shapes, sc.spacing, sc.margin,
                          sc.candidates, sc.ground, sc.depths))
    for k, (P, G, C, R, m) in enumerate(random_sphere_scenarios(40, seed=5)):
        ball = Sphere(tuple(C), R)
        cases.append((f"random {k}", P, G, [ball], 1.0, m, ("over", "beside", "plane"), None,
                      lambda pts, ball=ball: penetrations(pts, [ball], [])))
    rows, csv = [], ["case,method,x,y,z"]
    for label, P, G, shapes, spacing, margin, cands, ground, depths in cases:
        row = {"case": label, "straight_m": float(np.linalg.norm(np.asarray(G) - P))}
        diss = [c for c in cands if c in ("over", "beside")] or ["over", "beside"]
        for method, fn in (("proposed", lambda: plan_path(P, G, shapes, spacing=spacing,
                                                          margin=margin, candidates=cands,
                                                          ground=ground)),
                           ("dissertation", lambda: plan_dissertation(P, G, shapes,
                                                                      spacing=spacing,
                                                                      candidates=diss)),
                           ("extended", lambda: plan_extended(P, G, shapes, spacing=spacing,
                                                              margin=margin))):
            try:
                path = fn()
                csv += [f"{label},{method}," + ",".join(repr(float(v)) for v in w)
                        for w in path.waypoints]
                d = depths(path.waypoints)
                deepest_body = min(d["bodies"], key=lambda b: b["clearance_m"])
                row[method] = {"length_m": path.length, "clearance_m": path.clearance,
                               "body_clearance_m": d["body_clearance_m"],
                               "deepest_body": deepest_body,
                               "collides": bool(path.clearance < 0),
                               "hits_body": bool(d["body_clearance_m"] < 0),
                               "choice": {str(k): v for k, v in path.choice.items()},
                               "candidates_m": {str(k): v for k, v in path.candidates.items()}}
            except PlanningError as exc:
                row[method] = {"failed": str(exc)}
        rows.append(row)

    methods = ("proposed", "dissertation", "extended")
    for r in rows:
        p, x = r["proposed"], r["extended"]
        r["longer_than_extended"] = bool("length_m" in p and "length_m" in x
                                         and p["length_m"] > x["length_m"] + 1e-6)
    lines = ["# The ray-tracing planner against the extended limit-cycle method", "",
             "Sec. 2.3's extended limit-cycle method goes round every obstacle's widest "
             "horizontal section, the altitude following the angle Psi; the ray-tracing "
             "methods (Secs. 2.5-2.6) trace the line to the goal and go over or beside. "
             "*proposed*: ours (`method = \"enhanced\"`: every candidate plane and circle, "
             "the safety margin beyond the covers, the extended method's path kept where it is "
             "shorter); *dissertation*: Sec. 2.5.2 as written (the covers are the margin, over "
             "or beside by the distance rule, the midpoint circle). Lengths in m; clearance "
             "in m, the smallest signed distance over the whole path, to the covers and, "
             "after the slash, to the bodies themselves (negative: minus the depth of the "
             "deepest cut; `summary.json` says where, `planners_paths.csv` holds every "
             "path). A row marked **longer** "
             "is one where ours is longer than the extended method.", "",
             "| case | straight | proposed | clearance cover / body | dissertation | "
             "clearance cover / body | extended | clearance cover / body |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        def cell(m):
            x = r[m]
            return ("failed", "-") if "failed" in x else (
                f"{x['length_m']:.2f}", f"{x['clearance_m']:.2f} / {x['body_clearance_m']:.2f}")
        cells = " | ".join(" | ".join(cell(m)) for m in methods)
        flag = " **longer**" if r["longer_than_extended"] else ""
        lines.append(f"| {r['case']}{flag} | {r['straight_m']:.2f} | {cells} |")
    failures = [(r["case"], r["extended"]["failed"]) for r in rows if "failed" in r["extended"]]
    if failures:
        lines += ["", "Where the extended method fails:", ""]
        lines += [f"- {case}: {why}" for case, why in failures]
    summary = {}
    for chapter in (True, False):
        key = "chapter" if chapter else "random"
        sel = [(r, c) for r, c in zip(rows, cases) if c[0].startswith("fig") == chapter]
        out_ = {}
        for m in methods:
            ok = [(r[m], r["straight_m"]) for r, _ in sel if "length_m" in r[m]]
            out_[m] = {"planned": len(ok), "of": len(sel),
                       "collisions": sum(x["collides"] for x, _ in ok),
                       "mean_length_over_straight": float(np.mean([x["length_m"] / L
                                                                   for x, L in ok]))
                       if ok else None}
        out_["proposed_longer_than_extended"] = sum(r["longer_than_extended"] for r, _ in sel)
        summary[key] = out_
    lines += ["", "| cases | method | planned | collisions | mean length / straight |",
              "|---|---|---|---|---|"]
    for key, v in summary.items():
        for m in methods:
            a = v[m]
            ratio = "-" if a["mean_length_over_straight"] is None else \
                f"{a['mean_length_over_straight']:.4f}"
            lines.append(f"| {key} | {m} | {a['planned']}/{a['of']} | {a['collisions']} | "
                         f"{ratio} |")
    lines += ["", "Cases where ours is longer than the extended method: "
              + ", ".join(f"{k} {v['proposed_longer_than_extended']}" for k, v in summary.items())
              + "."]
    atomic_write(out / "planners_paths.csv", "\n".join(csv) + "\n")
    atomic_write(out / "planners.md", "\n".join(lines) + "\n")
    return {"summary": summary, "table": str(out / "planners.md"),
            "cases": {r["case"]: r for r in rows if r["case"].startswith("fig")}}


def limit_cycle_part(out: Path, figs: list) -> dict:
    """Fig. 2.1: the phase portraits of Eq. 2.10, clockwise (s = +1) and
    counter-clockwise (s = -1): trajectories from inside and outside the unit
    circle wind onto it."""
    from toolbox.navigation.limit_cycle import limit_cycle_trajectory
    from toolbox.report import figure

    starts = [(0.05, 0.0), (0.0, -0.3), (1.8, 1.2), (-1.6, -1.4), (0.2, 1.9), (-2.0, 0.4)]
    fig = figure(figsize=(9, 4.4))
    summary = {}
    for j, (s, name) in enumerate(((1, "clockwise (s = +1)"), (-1, "counter-clockwise (s = -1)"))):
        ax = fig.add_subplot(1, 2, j + 1)
        ends, turn = [], []
        for st in starts:
            q = limit_cycle_trajectory(st, s, duration=12.0, h=1e-3)
            ax.plot(q[:, 0], q[:, 1], lw=0.9)
            ax.plot(*st, "ko", ms=3)
            k = len(q) // 2          # the sense of rotation once on the cycle
            ang = np.unwrap(np.arctan2(q[k:, 1], q[k:, 0]))
            turn.append(float((ang[-1] - ang[0]) / (6.0)))
            ends.append(float(abs(np.hypot(*q[-1]) - 1.0)))
        th = np.linspace(0, 2 * np.pi, 200)
        ax.plot(np.cos(th), np.sin(th), "k--", lw=0.8, label="the limit cycle r = 1")
        ax.set_aspect("equal")
        ax.set_xlim(-2.2, 2.2)
        ax.set_ylim(-2.2, 2.2)
        ax.grid(True, alpha=0.3)
        ax.set_title(f"Eq. 2.10, {name}", fontsize=9)
        ax.set_xlabel("x / r")
        ax.set_ylabel("y / r")
        ax.legend(fontsize=7, loc="lower right")
        summary["cw" if s == 1 else "ccw"] = {
            "largest_distance_from_the_cycle_after_12": max(ends),
            "mean_angular_rate_rad_per_unit_time": float(np.mean(turn))}
    fig.suptitle("Fig. 2.1: every trajectory winds onto the cycle (dots: the starts)",
                 fontsize=9)
    fig.tight_layout()
    figs.append((fig, out / "fig2_1_limit_cycles.png"))
    return summary


def fidelity_part(out: Path, s: dict) -> str:
    """``fidelity.md``: every simulated figure of the dissertation, its
    published number and ours (from this demo's summary ``s``)."""
    import json as _json

    plan = s["plan"]
    m = s["missions"]
    f = s["fuzzy_steps"]
    p211 = _json.loads((out / "plan" / "fig2_11" / "summary.json").read_text())["paths"][0]
    c211 = next(iter(p211["candidate_lengths_m"].values()))
    p217 = _json.loads((out / "plan" / "fig2_17" / "summary.json").read_text())["paths"][0]
    con = p217["conflicts"][0] if p217["conflicts"] else {}
    p217r = _json.loads((out / "plan" / "fig2_17_right" / "summary.json").read_text())["paths"][0]
    con_r = p217r["conflicts"][0] if p217r["conflicts"] else {}
    right_min_y = float(np.genfromtxt(out / "plan" / "fig2_17_right" / "waypoints.csv",
                                      delimiter=",", names=True)["y"].min())
    w418 = m["fig4_18"]["waits"][0] if m["fig4_18"]["waits"] else None
    asc, desc = f["ascending"], f["descending"]
    lengths_212 = ", ".join(f"{p['length_m']:.1f}" for p in plan["fig2_12"])
    enl = s["figures"]["fig4_12_4_16"]
    enl_stop, enl_sph = enl["Fig. 4.12, stop-and-go"], enl["Fig. 4.16, acceptance spheres"]
    lc = s["limit_cycles"]
    pc = s["planners"]["cases"]

    def lengths(case, methods=("proposed", "extended")):
        r = pc[case]
        return tuple("failed" if "failed" in r[m] else f"{r[m]['length_m']:.1f} m"
                     for m in methods)

    def diss(case):
        r = pc[case]["dissertation"]
        if "failed" in r:
            return "failed"
        went = ", ".join(r["choice"].values()) or "straight"
        cut = ""
        if r["clearance_m"] < 0:
            cut = f", cuts {-r['clearance_m']:.2f} m into a cover"
            b = r["deepest_body"]
            if b["clearance_m"] < 0:
                cut += (f" and {b['depth_m']:.2f} m into {b['name']} at ("
                        + ", ".join(f"{v:.1f}" for v in b["at_m"]) + ")")
        return f"{r['length_m']:.1f} m ({went}{cut})"

    choice = {k: ", ".join(str(v) for v in plan[k][0]["choice"].values()) or "straight"
              for k in ("fig2_4", "fig2_5")}
    p213 = plan["fig2_13"]
    ext213 = sum("failed" not in pc[f"fig2_13 start {i}"]["extended"] for i in range(3))
    d211 = pc["fig2_11 start 0"]["dissertation"]
    dc211 = next(iter(d211.get("candidates_m", {}).values()), {})
    static = "(planned here for static covers only; the rules of the air run in ours)"
    tracking = "(a tracking figure: flown on our plan)"
    over_res = c211.get("over", float("nan")) - 82.43
    beside_res = c211.get("beside", float("nan")) - 89.1
    fitted = (f"fitted: the box's five parameters to the two published lengths (residual "
              f"{over_res:+.2f} m over, {beside_res:+.2f} m beside, with today's planner)")
    kept_ext = sum(1 for p in plan["fig2_12"] if "extended" in p["choice"].values())
    rows = [
        ("Fig. 2.1, Eq. 2.10", "trajectories from inside and outside wind onto the cycle, "
         "cw (s = +1) and ccw (s = -1)", "both senses, every start", "(the same field)",
         f"after 12 time units at most {max(v['largest_distance_from_the_cycle_after_12'] for v in lc.values()):.1e}"
         f" from r = 1; turning {lc['cw']['mean_angular_rate_rad_per_unit_time']:+.3f} (cw) "
         f"and {lc['ccw']['mean_angular_rate_rad_per_unit_time']:+.3f} (ccw) rad per unit "
         "time", "predicted"),
        ("Fig. 2.2(b), Sec. 2.2", "the rightmost aircraft avoids buildings A, B and C on "
         "the way to the destination", "a drawing: all three avoided",
         diss("fig2_2b start 0"),
         f"the 2D limit-cycle method {lengths('fig2_2b start 0')[1]} ("
         + ", ".join(f"{'ABC'[int(k)]} {v}" for k, v in
                     pc["fig2_2b start 0"]["extended"].get("choice", {}).items())
         + f", clearance {pc['fig2_2b start 0']['extended'].get('clearance_m', float('nan')):.2f}"
         f" m); ray tracing {lengths('fig2_2b start 0')[0]} (clearance "
         f"{pc['fig2_2b start 0']['proposed'].get('clearance_m', float('nan')):.2f} m, margin "
         f"{s['figures']['fig2_2b']['margin_m']:g} m); `fig2_2b_methods.png`",
         "predicted (on towers we placed)"),
        ("Fig. 2.3, Sec. 2.3", "the extended method: the 2D plan A to B lifted by the angle "
         "Psi to C", "a drawing", "-",
         f"the 3D track's horizontal projection equals the 2D plan to "
         f"{s['figures']['fig2_3']['extended']['track_vs_2d_plan_m']:.1e} m; it ends at "
         f"z = {s['figures']['fig2_3']['extended']['end_altitude_m']:.2f} m (the goal's 70 m); "
         "`fig2_3_extended.png`", "designed (the method lifts the 2D plan: equal by "
         "construction)"),
        ("Fig. 2.4, Sec. 2.4", "the extended method's beside path at mid-height is "
         "unsuitable; many paths are possible", "no number (a drawing)",
         diss("fig2_4 start 0"),
         f"extended (beside) {lengths('fig2_4 start 0')[1]}; ray tracing "
         f"{lengths('fig2_4 start 0')[0]} going {choice['fig2_4']}",
         "predicted (on a sphere we placed)"),
        ("Fig. 2.5, Sec. 2.4", "(a) the extended method goes round the side; (b) going "
         "over may be better", "no number (a drawing)", diss("fig2_5 start 0"),
         f"ray tracing {lengths('fig2_5 start 0')[0]} going {choice['fig2_5']} (the roof "
         "1 m above the line) against the extended method's side path "
         f"{lengths('fig2_5 start 0')[1]}; `fig2_5_methods.png`",
         "predicted (on a building we placed)"),
        ("Fig. 2.10, Sec. 2.5.2", "a cycle sized on the obstacle's centre leaves a huge gap; "
         "sized on the chord, a slight one", "no number (a drawing)",
         f"clearance {pc['fig2_4 start 0']['dissertation']['clearance_m']:.2f} m (the covers "
         "are the margin)",
         f"clearance {pc['fig2_4 start 0']['proposed']['clearance_m']:.2f} m (margin "
         f"{s['figures']['fig2_4']['margin_m']:g} m) against the extended method's "
         f"{pc['fig2_4 start 0']['extended']['clearance_m']:.2f} m (Fig. 2.4's sphere)",
         "predicted (on a sphere we placed)"),
        ("Fig. 2.13, Sec. 2.6", "three paths round a long horizontal box (capsule cover)",
         "3 of 3 generated",
         "; ".join(diss(f"fig2_13 start {i}") for i in range(3)),
         f"{len(p213)} of 3, " + ", ".join(
             f"{p['length_m']:.1f} m ({', '.join(str(v) for v in p['choice'].values())})"
             for p in p213) + f"; the extended method {ext213} of 3 (its circle round the "
         "capsule holds the starts)", "predicted (on a box we placed)"),
        ("Fig. 2.11, Sec. 2.6", "path over the building, kept", "82.43 m",
         f"{dc211.get('over', float('nan')):.2f} m, kept: "
         + (", ".join(d211.get("choice", {}).values()) or "straight"),
         f"{c211.get('over', float('nan')):.2f} m, kept: "
         + (", ".join(str(v) for v in p211['choice'].values()) or "the straight line"),
         fitted + "; the dissertation's method is predicted "
         "on it"),
        ("Fig. 2.11, Sec. 2.6", "path beside the building", "89.1 m",
         f"{dc211.get('beside', float('nan')):.2f} m",
         f"{c211.get('beside', float('nan')):.2f} m", fitted),
        ("Fig. 2.12", "three starts, every path round the building, no gap",
         "3 of 3", "; ".join(diss(f"fig2_12 start {i}") for i in range(3)),
         f"{sum(1 for p in plan['fig2_12'] if p['choice'])} of 3 go round it, "
         f"lengths {lengths_212} m (extended: "
         + ", ".join(lengths(f"fig2_12 start {i}", ("extended",))[0] for i in range(3)) + ")",
         f"predicted on the fitted building; designed: the fit made all three straight "
         f"lines meet the cover, and {kept_ext} of 3 kept paths are the extended method's "
         "(choice: extended)"),
        ("Fig. 2.17, Sec. 2.7.3", "predicted collision position, head-on: turn right",
         "(42, 52)", static,
         f"({con.get('obstacle_point', [float('nan')] * 2)[0]:.1f}, "
         f"{con.get('obstacle_point', [float('nan')] * 2)[1]:.1f}), rule "
         f"'{con.get('rule', '-')}'", "chosen traffic (placed to meet the vehicle there, "
         "on its left: turning right and away from the centre give the same path)"),
        ("Fig. 4.4, Table 4.1", "seven triangular sets on each input and the output; the "
         "49 rules", "a drawing; the table",
         "(the same module)",
         f"`fig4_4_terms.png`: {s['fuzzy_module']['variables']} variables of "
         f"{', '.join(map(str, s['fuzzy_module']['terms_per_variable']))} terms; "
         f"`table4_1.md`: {s['fuzzy_module']['rules']} rules, the published table cell for "
         "cell", "the text's module"),
        ("Fig. 2.17 mirrored (ours)", "the obstacle on the vehicle's right, head on: "
         "the rule still turns right", "(not in the text)", static,
         f"rule '{con_r.get('rule', '-')}': the path goes down to y = {right_min_y:.1f} m, "
         "beyond the obstacle's track (y = 48 m), never to the left of the line; "
         f"{p217r['path_length_m']:.1f} m against {p217['path_length_m']:.1f} m with the "
         "obstacle on the left; `plan/fig2_17_right/`",
         "designed (a test of the rule: with the obstacle on the right, turning right and "
         "turning away differ)"),
        ("Figs. 4.5-4.7", "ascending 3D step: overshoot, axes arrive together",
         "none; together", "(no planning)",
         f"{max(a['overshoot_of_target_percent'] for a in asc['axes'].values()):.2f} %; settling "
         f"spread {asc['settling_spread_percent']:.1f} %", "overshoot predicted; arriving "
         "together designed (each axis normalised by its own step; the text does not "
         "prescribe it); the controller designed by the text's rules"),
        ("Figs. 4.8-4.10", "descending 3D step", "none; together", "(no planning)",
         f"{max(a['overshoot_of_target_percent'] for a in desc['axes'].values()):.2f} %; spread "
         f"{desc['settling_spread_percent']:.1f} %", "overshoot predicted; arriving together "
         "designed (as above)"),
        ("Fig. 4.11", "three starts reach the goal through the waypoints", "3 of 3",
         f"{sum(m[f'fig4_11_start{i}_dissertation']['reached'] for i in range(3))} of 3, "
         "arrivals " + ", ".join(f"{m[f'fig4_11_start{i}_dissertation']['arrival_time_s']:.1f}"
                                 for i in range(3)) + " s" + "".join(
             f"; start {i} enters the {c['obstacle'].split('(')[-1].rstrip(')').lower()} "
             f"{c['depth_m']:.2f} m deep for {c['end_s'] - c['start_s']:.1f} s"
             for i in range(3) for c in m[f"fig4_11_start{i}_dissertation"]["collisions"]),
         f"waypoint by waypoint (stop-and-go, the text's tracking; "
         f"`fig4_11_three_starts.png`): "
         f"{sum(m[f'fig4_11_start{i}_stop']['reached'] for i in range(3))} of 3, arrivals "
         + ", ".join(f"{m[f'fig4_11_start{i}_stop']['arrival_time_s'] or float('nan'):.1f}"
                     for i in range(3))
         + " s; with acceptance spheres (Fig. 4.15's condition, `fig4_15_three_starts.png`) "
         f"{sum(m[f'fig4_11_start{i}']['reached'] for i in range(3))} of 3, arrivals "
         + ", ".join(f"{m[f'fig4_11_start{i}']['arrival_time_s']:.1f}" for i in range(3))
         + " s", "predicted"),
        ("Figs. 4.12-4.13, 4.15-4.17", "acceptance spheres remove the stop-and-go, every "
         "start", "smoother, faster (no number)", tracking,
         "; ".join(f"start {i}: speed variation {m[f'fig4_11_start{i}']['speed_variation']:.3f}"
                   f" (spheres) against {m[f'fig4_11_start{i}_stop']['speed_variation']:.3f} "
                   f"(stop), arrival {m[f'fig4_11_start{i}']['arrival_time_s']:.1f} s against "
                   f"{m[f'fig4_11_start{i}_stop']['arrival_time_s'] or float('nan'):.1f} s"
                   for i in range(3)) + "; stop-and-go stops at every waypoint: "
         + ", ".join(f"{m[f'fig4_11_start{i}_stop']['target_moves']} stops at most "
                     f"{m[f'fig4_11_start{i}_stop']['speed_when_moving_on_max_m_s'] or 0:.3f} "
                     "m/s" for i in range(3))
         + " when the target moves on (Sec. 4.4: below 0.02 m/s for 0.5 s)"
         + "; Fig. 4.13 (stop-and-go velocities) "
         "`mission_fig4_11_stop_0/mission_time.png`, Fig. 4.15 (the spheres' flights) "
         "`mission_fig4_11_0/mission_3d.png` (and `_1`, `_2`), Fig. 4.17 (their "
         "velocities) `mission_fig4_11_0/mission_time.png`", "predicted"),
        ("Figs. 4.12 and 4.16", "enlarged: stop-and-go throttles down at every waypoint; "
         "the spheres pass them less closely", "no number (two drawings)", tracking,
         f"closest approach to the waypoints (median) {enl_stop['median_m']:.3f} m (stop) "
         f"against {enl_sph['median_m']:.3f} m (spheres); the speed there "
         f"{enl_stop['speed_min_m_s']:.2f}-{enl_stop['speed_max_m_s']:.2f} m/s against "
         f"{enl_sph['speed_min_m_s']:.2f}-{enl_sph['speed_max_m_s']:.2f} m/s; "
         "`fig4_12_4_16_enlarged.png`", "predicted"),
        ("Figs. 4.18-4.21, Sec. 4.5", "wait for crossing traffic (acceptance spheres): start, "
         "duration", "about 20 s, about 20 s", static,
         f"{w418['start_s']:.1f} s, {w418['duration_s']:.1f} s; in cruise mode "
         + ("no wait (the vehicle passes ahead of the obstacle, "
            f"{min(m['fig4_18_cruise']['min_separation_m'].values()):.2f} m clear)"
            if not m["fig4_18_cruise"]["waits"] else
            f"{m['fig4_18_cruise']['waits'][0]['start_s']:.1f} s, "
            f"{m['fig4_18_cruise']['waits'][0]['duration_s']:.1f} s")
         if w418 else "no wait",
         "chosen traffic (and sphere radius) for the published wait"),
        ("Figs. 4.18-4.21, Sec. 4.5", "the predicted position of a collision, where the "
         "vehicle waits", "(43, 58, 61)", static,
         "predicted collision (the obstacle's centre at contact, as Fig. 2.17's) ("
         + ", ".join(f"{v:.1f}" for v in w418["predicted_collision_m"]) + ") m, "
         f"{float(np.linalg.norm(np.array(w418['predicted_collision_m']) - (43, 58, 61))):.1f}"
         " m away; the vehicle holds short of it on its path at ("
         + ", ".join(f"{v:.1f}" for v in w418["position_m"]) + ") m, "
         f"{float(np.linalg.norm(np.array(w418['position_m']) - (43, 58, 61))):.1f} m away "
         "(the straight path passes 5.5 m from the published point)" if w418 else "-",
         "chosen traffic for the published point"),
        ("Figs. 4.18-4.21", "reaches the destination (80, 30, 50)", "yes", static,
         f"{m['fig4_18']['reached']}, at {m['fig4_18']['arrival_time_s']:.1f} s",
         "predicted (on chosen traffic)"),
    ]
    lines = ["# The dissertation's simulated figures: published and reproduced", "",
             "Every number from `make demo` (this folder's summary.json). Geometry the "
             "dissertation does not give (the building, the moving obstacles) is fitted or "
             "chosen in the scenario files, which say how.", "",
             "Two planners: *dissertation*, Sec. 2.5.2 as written "
             "(`toolbox.navigation.dissertation`: the covers are the margin, over or beside "
             "by the distance rule, the circle on the chord's midpoint), and *enhanced*, ours "
             "(`plan_static`: every candidate plane and circle, a 2 m margin beyond the covers "
             "where the scenario says so, the extended method's path where it is shorter). "
             "*Basis*, in four words: **predicted** (the method's outcome on inputs the "
             "text gives, or that we placed where it gives none: then said), **fitted** "
             "(geometry fitted to a published number: what was fitted and the residual; a "
             "fitted number proves nothing about the method), **designed** (true because of "
             "a choice: which), **chosen traffic** (moving obstacles placed so that the "
             "published event happens).", "",
             "| figure | what | published | dissertation method | enhanced (here) | basis |",
             "|---|---|---|---|---|---|"]
    lines += [f"| {a} | {b} | {c} | {d} | {e} | {f} |" for a, b, c, d, e, f in rows]
    return atomic_write(out / "fidelity.md", "\n".join(lines) + "\n")




def quadrotor_part(out: Path, figs: list) -> dict:
    """Trim, linearise, export and fly the quad-rotor; returns its figures."""
    from toolbox.core.library import Source
    from toolbox.fmi.export import export_fmu
    from toolbox.plants import CasadiBlock, model_kind

    kind = model_kind("quadrotor")
    model = kind.build()
    x0, u0 = kind.trim(model, position=(0.0, 0.0, 10.0))
    ss = model.linearize(x0, u0)
    path = export_fmu(model, out / "fmus" / "quadrotor_fmi2.fmu", 2)
    hover_f = float(u0[0])

    def thrusts(t):
        # a collective climb and sink, with a small differential part that
        # tilts and turns the vehicle slowly (open loop, so kept small)
        return hover_f + 0.1 * math.sin(1.3 * t) + 1e-4 * np.array(
            [math.sin(2.1 * t), math.sin(1.7 * t + 1.0), -math.sin(2.1 * t),
             math.sin(0.9 * t + 2.0)])

    runs = {}
    starts = {f"state.{n}": float(v) for n, v in zip(model.state_names, x0)}
    for label, plant in (("casadi", CasadiBlock(model, "plant", x0=x0)),
                         ("fmu", FmuBlock(path, "plant", start=starts))):
        d = Diagram(f"quadrotor_{label}")
        d.add(Source("cmd", thrusts, shape=(4,), unit="N"), plant)
        d.connect("cmd.y", "plant.F")
        wall = time.perf_counter()
        runs[label] = Master(d, 1e-3).run(10.0)
        runs[label].meta["wall"] = time.perf_counter() - wall
        runs[label].save(out / f"quadrotor_{label}.csv")
    diff = max(float(np.max(np.abs(runs["fmu"][f"plant.{g}"] - runs["casadi"][f"plant.{g}"])))
               for g in ("pos", "vel", "att", "rates"))
    runs["casadi"].labels["cmd.y"] = ("F1", "F2", "F3", "F4")     # the rotor commands
    fig = plot_result(runs["casadi"], ["cmd.y", "plant.pos", "plant.att"])
    fig.suptitle("quad-rotor open loop: CasADi block (FMU identical to "
                 f"{diff:.1e})", fontsize=9)
    figs.append((fig, out / "quadrotor_open_loop.png"))
    eig = np.linalg.eigvals(ss.A)
    return {
        "vehicle": model.vehicle.name,
        "hover_thrust_per_rotor_N": hover_f,
        "hover_thrust_expected_m_g_over_4_N": 0.65 * 9.81 / 4,
        "linearisation": {"d_xddot_d_theta": float(ss.A[6, 4]),
                          "d_yddot_d_phi": float(ss.A[7, 3]),
                          "d_zddot_d_F1": float(ss.B[8, 0]),
                          "max_real_eigenvalue": float(eig.real.max())},
        "fmu": str(path),
        "max_abs_difference_fmu_vs_casadi": diff,
        "final_position_m": runs["casadi"]["plant.pos"][-1].tolist(),
        "wall_time_casadi_s": runs["casadi"].meta["wall"],
        "wall_time_fmu_s": runs["fmu"].meta["wall"],
    }


def fig4_4_part(out: Path, figs: list) -> dict:
    """Fig. 4.4 (the module's inputs' and output's terms, drawn from the
    seed's FuzzySystem as any fuzzy system is) and Table 4.1 (its rule base
    as Markdown, from the rules themselves)."""
    from toolbox.control.fuzzy.figures import draw_terms, rule_grid, rules_markdown
    from toolbox.control.fuzzy.module import seed_system

    system = seed_system()
    fig = draw_terms(system)
    fig.suptitle("Fig. 4.4: the fuzzy module's memberships, inputs e, de and output u "
                 "(normalised universes)", fontsize=10)
    figs.append((fig, out / "fig4_4_terms.png"))
    text = rules_markdown(system).replace(f"# {system.name}: rules",
                                          "# Table 4.1: the rule base of every module", 1)
    atomic_write(out / "table4_1.md", text)
    _, _, _, rows = rule_grid(system, 0)
    return {"figure": str(out / "fig4_4_terms.png"), "table": str(out / "table4_1.md"),
            "variables": len(system.inputs) + len(system.outputs),
            "terms_per_variable": [len(v.terms) for v in (*system.inputs, *system.outputs)],
            "rules": sum(len(b.rules) for b in system.blocks), "table_rows": rows}


def fuzzy_part(out: Path, figs: list) -> dict:
    """The fuzzy controller's ascending and descending steps (Figs. 4.5-4.10)."""
    from toolbox.analysis.metrics import step_metrics
    from toolbox.control.fuzzy_controller import FuzzyController
    from toolbox.core import closed_loop
    from toolbox.core.library import Constant
    from toolbox.plants import CasadiBlock, model_kind
    from toolbox.report import figure

    kind = model_kind("quadrotor")
    cases = {"ascending": ((0.0, 0.0, 0.0), (2.0, 3.0, 10.0)),
             "descending": ((2.0, 3.0, 10.0), (0.0, 0.0, 0.0))}
    summary = {}
    for label, (start, target) in cases.items():
        d = closed_loop(f"fuzzy_{label}", CasadiBlock(kind.build(), "plant", x0={"pos": start}),
                        FuzzyController("ctrl"), measure={s: s for s in ("pos", "vel", "att")},
                        actuate={"F": "F"},
                        inputs={"ctrl.ref": Constant("ref", np.array(target), unit="m")})
        wall = time.perf_counter()
        res = Master(d, 1e-3).run(20.0)
        wall = time.perf_counter() - wall
        res.save(out / f"fuzzy_{label}.npz")
        axes = {axis: step_metrics(res.time, res["plant.pos"][:, k], start[k], target[k])
                for k, axis in enumerate("xyz")}
        ts = [a["settling_to_target_s"] for a in axes.values()]
        summary[label] = {"start_m": list(start), "target_m": list(target), "axes": axes,
                          "settling_spread_percent": 100 * (max(ts) - min(ts)) / min(ts),
                          "max_saturation_N": float(np.abs(res["plant.saturation"]).max()),
                          "max_tilt_rad": float(np.abs(res["plant.att"][:, :2]).max()),
                          "final_position_m": res["plant.pos"][-1].tolist(),
                          "real_time_factor": 20.0 / wall}
        fig = figure(figsize=(12.5, 3.8))
        ax3 = fig.add_subplot(1, 3, 1, projection="3d")
        p = res["plant.pos"]
        ax3.plot(p[::200, 0], p[::200, 1], p[::200, 2], "+", ms=4)
        ax3.set_xlabel("x [m]")
        ax3.set_ylabel("y [m]")
        ax3.set_zlabel("z [m]")
        ax3.set_title(f"trace, {label}", fontsize=9)
        for j, (sig, name, unit) in enumerate((("plant.vel", "velocity", "m/s"),
                                               ("plant.pos", "position", "m"))):
            ax = fig.add_subplot(1, 3, 2 + j)
            for k, axis in enumerate("xyz"):
                ax.plot(res.time, res[sig][:, k], label=axis)
            ax.set_xlabel("t [s]")
            ax.set_ylabel(f"{name} [{unit}]")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
        fig.subplots_adjust(left=0.03, right=0.98, bottom=0.15, wspace=0.35)
        name = "fig4_5_4_7_ascending" if label == "ascending" else "fig4_8_4_10_descending"
        fig.suptitle(f"Figs. {'4.5-4.7' if label == 'ascending' else '4.8-4.10'}: the fuzzy "
                     f"controller's {label} step", fontsize=10)
        figs.append((fig, out / f"{name}.png"))
    return summary
