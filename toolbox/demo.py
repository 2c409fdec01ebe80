"""The demo behind ``make demo``.

First the navigation missions of chapter 4: Fig. 4.11 (three starts, one
goal, a building; acceptance spheres) and Fig. 4.18 (waiting for crossing
traffic), in ``mission_fig4_11_<start>/`` and ``mission_fig4_18/``. Then:

1. a co-simulation check: a mass-spring-damper FMU of our own C source,
   built for FMI 2.0 and FMI 3.0, under a step force, run through the
   master, against the analytic step response and against FMPy's
   ``simulate_fmu`` on the same FMU;
2. the quad-rotor of chapter 3: hover trim and exact linearisation, then
   the same 10 s open-loop flight (time-varying rotor thrusts) through the
   CasADi block and through its exported FMI 2.0 FMU, compared;
3. the nine-module fuzzy controller of chapter 4 on the quad-rotor: the
   ascending and descending steps of Figs. 4.5 to 4.10, with overshoot and
   settling time per axis and the plots of the dissertation (3D trace,
   velocity and position per axis);
4. the comparison of the fuzzy controller against PID and LQR
   (``toolbox study compare --tuned``) in ``compare/``: the design-rule
   controllers and the ones tuned on the common objective
   (``models/*/*_tuned.toml``, made by ``toolbox tune``), each scored by that
   objective; a short ``toolbox tune`` of the PID in ``tune_pid/``; the loop
   margins at hover (``toolbox study margins``) in ``margins/`` and
   ``margins/tuned/``;
5. the path-planning scenarios of chapter 2 (``toolbox plan``) in ``plan/``.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from toolbox.core import Diagram, Master
from toolbox.core.library import Step
from toolbox.core.result import atomic_write
from toolbox.fmi import FmuBlock
from toolbox.fmi.examples import build_example

__all__ = ["run_demo", "msd_step_response"]


def msd_step_response(t, m, c, k, force):
    """Analytic x(t) of ``m x'' + c x' + k x = force`` from rest (underdamped)."""
    wn = math.sqrt(k / m)
    zeta = c / (2 * math.sqrt(k * m))
    wd = wn * math.sqrt(1 - zeta ** 2)
    return force / k * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t)
                                                      + zeta * wn / wd * np.sin(wd * t)))


def run_demo(out: Path) -> dict:
    """Run the demo, write its outputs to ``out`` and return its summary."""
    from fmpy import simulate_fmu

    out.mkdir(parents=True, exist_ok=True)
    missions = mission_part(out)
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
            "overshoot_percent": float((res["msd.x"].max() / (force / k) - 1) * 100),
            "overshoot_analytic_percent": float(100 * math.exp(
                -(c / (2 * math.sqrt(k * m))) * math.pi / math.sqrt(1 - c * c / (4 * k * m)))),
            "wall_time_s": wall,
        }
        fig = res.plot(["F.y", "msd.x", "msd.v"])
        fig.axes[1].plot(res.time, exact, "k--", lw=0.8, label="analytic")
        fig.axes[1].legend(fontsize=8)
        fig.suptitle(f"mass-spring-damper FMU, FMI {version}.0", fontsize=9)
        figs.append((fig, out / f"msd_fmi{version}.png"))
    summary["quadrotor"] = quadrotor_part(out, figs)
    summary["fuzzy_steps"] = fuzzy_part(out, figs)
    from toolbox.analysis.studies import compare_study

    cmp = compare_study(out / "compare", progress=False, tuned="")
    summary["compare"] = {"runs": len(cmp["runs"]), "wall_time_s": cmp["wall_time_s"],
                          "table": str(out / "compare" / "table.md"),
                          "objective": tuned_part(cmp["runs"])}
    summary["tune_pid"] = tune_part(out / "tune_pid")
    summary["margins"] = margins_part(out / "margins")
    from toolbox.navigation.study import plan_scenario

    scen = Path(__file__).resolve().parents[1] / "studies" / "scenarios"
    summary["plan"] = {}
    for f in sorted(scen.glob("*.toml")):
        s = plan_scenario(f, out / "plan" / f.stem)
        summary["plan"][f.stem] = [{"length_m": p["path_length_m"],
                                    "straight_m": p["straight_line_length_m"],
                                    "choice": p["choice"], "waits": p["waits"]}
                                   for p in s["paths"]]
    summary["requirements"] = requirements_part(out)
    summary["external_fmus"] = external_part(out)
    for fig, p in figs:
        fig.savefig(p.with_suffix(".tmp.png"), dpi=110)
        p.with_suffix(".tmp.png").replace(p)
    summary = {"missions": missions, **summary}
    atomic_write(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary


def tuned_part(runs) -> dict:
    """The common objective of ``toolbox tune`` (``studies/tune.toml``) for
    each controller, design rule against tuned, from the comparison's runs
    (the same runs the tuner scored, so the tuned figures are the tuner's)."""
    from toolbox.analysis.tuning import load_objective, margin_cost, plant_margins, run_cost

    obj = load_objective()
    wanted = {(a, float(s), v) for a, s, v in obj.runs}
    out, gains = {}, {}
    for r in runs:
        c = r["case"]
        if (c["axis"], float(c["size"]), c["variant"]) in wanted and c["stop"] == obj.stop:
            out.setdefault(r["name"], 0.0)
            out[r["name"]] += run_cost(r, obj)["cost"]
            gains[r["name"]] = (c["controller"], c["gains"], tuple(map(tuple, c["design"])))
    for name, task in gains.items():          # the margin terms, as the tuner adds them
        out[name] += margin_cost(plant_margins(task), obj)["cost"]
    return out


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
        res[label] = {c: {"smallest_gain_margin": min(m["gain_margin"]
                                                      for m in v["loops"].values()),
                          "smallest_phase_margin_deg": min(abs(m["phase_margin_deg"])
                                                           for m in v["loops"].values()),
                          "plant_input": {p: {"gain_margin": v["loops"][p]["gain_margin"],
                                              "phase_margin_deg":
                                                  v["loops"][p]["phase_margin_deg"]}
                                          for p in ("u1", "u2", "u4")}}
                      for c, v in s["controllers"].items()}
    return res


def requirements_part(out: Path) -> dict:
    """The dissertation's claims for the fuzzy controller as a requirement
    file (studies/specs/fuzzy.toml), checked, with JUnit XML."""
    from toolbox import testing

    spec = Path(__file__).resolve().parents[1] / "studies" / "specs" / "fuzzy.toml"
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

    scen = Path(__file__).resolve().parents[1] / "studies" / "scenarios"
    res = {}
    for i in range(3):
        res[f"fig4_11_start{i}"] = run_mission(scen / "fig4_11.toml", start_index=i,
                                               out=out / f"mission_fig4_11_{i}")
    res["fig4_18"] = run_mission(scen / "fig4_18.toml", out=out / "mission_fig4_18")
    keep = ("reached", "arrival_time_s", "path_length_flown_m", "tracking_error_rms_m",
            "min_separation_m", "speed_variation", "wait_intervals_s", "real_time_factor")
    return {k: {q: v[q] for q in keep} for k, v in res.items()}


def quadrotor_part(out: Path, figs: list) -> dict:
    """Trim, linearise, export and fly the quad-rotor; returns its figures."""
    from toolbox.core.library import Source
    from toolbox.fmi.export import export_fmu
    from toolbox.plants import CasadiBlock, build_model, hover

    model = build_model()
    x0, u0 = hover(model, position=(0.0, 0.0, 10.0))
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
    fig = runs["casadi"].plot(["cmd.y", "plant.pos", "plant.att"])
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


def fuzzy_part(out: Path, figs: list) -> dict:
    """The fuzzy controller's ascending and descending steps (Figs. 4.5-4.10)."""
    import matplotlib.pyplot as plt

    from toolbox.control.fuzzy_controller import FuzzyController
    from toolbox.core.library import Constant
    from toolbox.plants import CasadiBlock, build_model

    cases = {"ascending": ((0.0, 0.0, 0.0), (2.0, 3.0, 10.0)),
             "descending": ((2.0, 3.0, 10.0), (0.0, 0.0, 0.0))}
    summary = {}
    for label, (start, target) in cases.items():
        d = Diagram(f"fuzzy_{label}")
        d.add(Constant("ref", np.array(target), unit="m"), FuzzyController("ctrl"),
              CasadiBlock(build_model(), "plant", x0={"pos": start}))
        d.connect("ref.y", "ctrl.ref")
        for sig in ("pos", "vel", "att"):
            d.connect(f"plant.{sig}", f"ctrl.{sig}")
        d.connect("ctrl.F", "plant.F")
        wall = time.perf_counter()
        res = Master(d, 1e-3).run(20.0)
        wall = time.perf_counter() - wall
        res.save(out / f"fuzzy_{label}.npz")
        axes = {}
        for k, axis in enumerate("xyz"):
            y = (res["plant.pos"][:, k] - start[k]) / (target[k] - start[k])
            outside = np.flatnonzero(np.abs(y - 1) > 0.02)
            axes[axis] = {"overshoot_percent": float(max(0.0, y.max() - 1) * 100),
                          "settling_time_2pct_s": float(res.time[outside[-1] + 1])
                          if len(outside) else 0.0}
        ts = [a["settling_time_2pct_s"] for a in axes.values()]
        summary[label] = {"start_m": list(start), "target_m": list(target), "axes": axes,
                          "settling_spread_percent": 100 * (max(ts) - min(ts)) / min(ts),
                          "max_saturation_N": float(np.abs(res["plant.saturation"]).max()),
                          "max_tilt_rad": float(np.abs(res["plant.att"][:, :2]).max()),
                          "final_position_m": res["plant.pos"][-1].tolist(),
                          "real_time_factor": 20.0 / wall}
        fig = plt.figure(figsize=(12.5, 3.8))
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
        figs.append((fig, out / f"fuzzy_{label}.png"))
    return summary
