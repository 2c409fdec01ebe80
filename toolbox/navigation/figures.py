"""Figures of chapters 2 and 4 that compare methods, for the demo and reports.

- :func:`methods_figure`: one scenario planned by the three methods, the
  extended limit-cycle method of Sec. 2.3 (its 2D plan dashed at the start's
  altitude and the path the angle Psi lifts from it, Fig. 2.3), the
  dissertation's ray tracing as written (Sec. 2.5.2) and ours, in 3D, from
  above and from the side (the horizontal distance travelled against the
  altitude): Figs. 2.2(b), 2.3, 2.4 and 2.5.
- :func:`enlarged_views`: Figs. 4.12 and 4.16, a few waypoints of one flight
  with stop-and-go and with acceptance spheres, seen closely: how near the
  vehicle comes to each waypoint, and the spheres it passes.

Each returns the numbers it draws, so the fidelity table quotes the figure.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from toolbox.report import figure, save

__all__ = ["methods_figure", "enlarged_views"]

_STYLE = {"extended": ("tab:red", "-"), "dissertation": ("tab:green", "-"),
          "enhanced": ("tab:blue", "-")}


def _plan_all(sc, start):
    """The three methods' paths from ``start`` (name -> Path, or the reason
    it failed)."""
    from toolbox.navigation import PlanningError, plan_extended
    from toolbox.navigation.study import plan_start

    out = {}
    for name, fn in (("extended", lambda: plan_extended(start, sc.goal, sc.shapes,
                                                        spacing=sc.spacing, margin=sc.margin)),
                     ("dissertation", lambda: plan_start(sc, start, "dissertation")),
                     ("enhanced", lambda: plan_start(sc, start, "enhanced"))):
        try:
            out[name] = fn()
        except PlanningError as exc:
            out[name] = str(exc)
    return out


def _projected(sc, shapes, to2d):
    """Each shape's outline in a plane (``to2d`` maps (N, 3) points to (N, 2))."""
    from toolbox.navigation.study import _outline

    out = []
    for shape in shapes:
        X, Y, Z = shape.surface()
        out.append(_outline(to2d(np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1))))
    return out


def methods_figure(sc, path: Path, start_index: int = 0, title: str = "") -> dict:
    """Draw ``sc`` (a :class:`~toolbox.navigation.scenario.Scenario`) from
    its start ``start_index`` planned by the three methods (module docs) and
    write ``path`` (.png). Returns per method its length and clearance (m),
    what it chose, or why it failed; for the extended method also how far
    its horizontal track strays from its 2D plan (0 by Fig. 2.3's
    construction) and the altitude it ends at."""
    start = np.asarray(sc.starts[start_index], float)
    goal = np.asarray(sc.goal, float)
    paths = _plan_all(sc, start)
    flat = np.array([goal[0] - start[0], goal[1] - start[1], 0.0])
    flat /= np.linalg.norm(flat)

    def side(P):          # the horizontal distance along the travel, and the altitude
        P = np.asarray(P, float)
        return np.column_stack([(P - start) @ flat, P[:, 2]])

    fig = figure(figsize=(13.5, 4.6))
    ax3 = fig.add_subplot(1, 3, 1, projection="3d")
    top = fig.add_subplot(1, 3, 2)
    prof = fig.add_subplot(1, 3, 3)
    pts = [start[None], goal[None]]
    for shape in sc.shapes:
        X, Y, Z = shape.surface()
        ax3.plot_surface(X, Y, Z, alpha=0.2, color="tab:gray", linewidth=0)
        pts.append(np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1))
    for ax, to2d in ((top, lambda P: P[:, :2]), (prof, side)):
        for n, poly in enumerate(_projected(sc, sc.shapes, to2d)):
            ax.fill(poly[:, 0], poly[:, 1], color="0.6", alpha=0.45, lw=0.5, edgecolor="0.35",
                    label="obstacle (cover)" if n == 0 else None)
    summary = {}
    for name, p in paths.items():
        if isinstance(p, str):
            summary[name] = {"failed": p}
            continue
        color, ls = _STYLE[name]
        w = p.waypoints
        went = ", ".join(str(v) for v in p.choice.values()) or "straight"
        label = f"{name}: {p.length:.1f} m ({went})"
        ax3.plot(w[:, 0], w[:, 1], w[:, 2], ls, color=color, lw=1.3, label=label)
        top.plot(w[:, 0], w[:, 1], ls, color=color, lw=1.3, label=label)
        q = side(w)
        prof.plot(q[:, 0], q[:, 1], ls, color=color, lw=1.3, label=label)
        pts.append(w)
        summary[name] = {"length_m": p.length, "clearance_m": p.clearance,
                         "choice": {str(k): v for k, v in p.choice.items()}}
        if name == "extended":
            # Fig. 2.3: the 2D plan (A to B, dashed) at the start's altitude
            from toolbox.navigation.extended import horizontal_circle
            from toolbox.navigation.limit_cycle import plan_2d

            plan = plan_2d(start[:2], goal[:2], [horizontal_circle(s) for s in sc.shapes],
                           spacing=sc.spacing, margin=sc.margin).waypoints
            ax3.plot(plan[:, 0], plan[:, 1], np.full(len(plan), start[2]), "--", color=color,
                     lw=0.8, label="extended: its 2D plan (Fig. 2.3, dashed)")
            n = min(len(plan), len(w)) - 1
            summary[name]["track_vs_2d_plan_m"] = float(np.abs(w[:n, :2] - plan[:n]).max())
            summary[name]["end_altitude_m"] = float(w[-1, 2])
    for ax in (ax3,):
        ax.scatter(*start, color="k", s=15)
        ax.scatter(*goal, marker="*", s=80, color="k")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
    from toolbox.navigation.study import equal_axes

    equal_axes(ax3, np.vstack(pts))
    for ax, (a, b), lab in ((top, (start[:2], goal[:2]), ("x [m]", "y [m]")),
                            (prof, (side(start[None])[0], side(goal[None])[0]),
                             ("horizontal distance along the travel [m]", "z [m]"))):
        ax.plot(*a, "ko", ms=4, mfc="none", label="start")
        ax.plot(*b, "k*", ms=9, label="goal")
        ax.set_xlabel(lab[0])
        ax.set_ylabel(lab[1])
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    top.set_title("from above", fontsize=9)
    prof.set_title("from the side", fontsize=9)
    prof.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    fig.suptitle(title or f"{sc.name}: {sc.description}", fontsize=9)
    fig.tight_layout()
    # the 3D panel's z label sits outside its axes box, where tight_layout does
    # not look: the top view moves right of it
    fig.subplots_adjust(wspace=0.45)
    save(fig, path)
    return summary


def _widest_miss(loaded: dict, count: int) -> int:
    """The first of ``count`` waypoints centred on the one the sphere flight
    (``loaded``: title -> (waypoints, time, positions, velocities, radius);
    the one with a radius) passes farthest from, of those it passed (within
    twice the radius): where the spheres cut a corner."""
    wp, _, pos, _, radius = next(f for f in loaded.values() if f[4])
    miss = np.array([np.linalg.norm(pos - w, axis=1).min() for w in wp[1:-1]])
    miss = np.where(miss < 2 * radius, miss, -np.inf)   # a shortened flight leaves some far
    k = 1 + int(np.argmax(miss))
    return int(np.clip(k - count // 2, 1, max(1, len(wp) - count - 1)))


def enlarged_views(flights: dict, path: Path, around: float | None = None,
                   count: int = 6) -> dict:
    """Figs. 4.12 and 4.16: ``flights`` maps a title to ``(mission folder,
    acceptance radius or None)``; for each, ``count`` waypoints seen closely
    from above -- about the fraction ``around`` of the path, or (None, the
    default) centred on the waypoint the sphere flight misses most, where the
    spheres cut a corner -- the flown
    position every 0.25 s (dots bunch where the vehicle slows), the spheres
    round them, and below it the speed along that stretch. Returns per
    flight the closest approach to each of those waypoints (m) and the
    speed's smallest and largest values there (m/s)."""
    from toolbox.core import Result

    loaded = {}
    for title, (folder, radius) in flights.items():
        res = Result.load(Path(folder) / "trajectory.csv")
        loaded[title] = (np.loadtxt(Path(folder) / "waypoints.csv", delimiter=",", skiprows=1,
                                    ndmin=2)[:, -3:],
                         res.time, res["plant.pos"], res["plant.vel"], radius)
    fig = figure(figsize=(5.4 * len(flights), 6.4))
    summary, speeds = {}, []
    for j, (title, (wp, t, pos, vel, radius)) in enumerate(loaded.items()):
        ax = fig.add_subplot(2, len(flights), j + 1)
        sp = fig.add_subplot(2, len(flights), len(flights) + j + 1)
        i0 = _widest_miss(loaded, count) if around is None else \
            int(np.clip(round(around * len(wp)), 1, max(1, len(wp) - count - 1)))
        sel = wp[i0:i0 + count]
        near = np.linalg.norm(pos[:, None, :] - sel[None], axis=2)
        miss = near.min(axis=0)
        k0 = int(near[:, 0].argmin())
        k1 = max(int(near[:, -1].argmin()), k0 + 1)
        span = slice(k0, k1 + 1)
        every = max(1, int(round(0.25 / float(np.median(np.diff(t))))))
        lo, hi = sel[:, :2].min(axis=0) - 1.5, sel[:, :2].max(axis=0) + 1.5
        keep = np.all((pos[:, :2] >= lo - 3) & (pos[:, :2] <= hi + 3), axis=1)
        ax.plot(pos[keep, 0], pos[keep, 1], "-", lw=0.6, color="tab:blue", alpha=0.5)
        q = pos[::every][keep[::every]]
        ax.plot(q[:, 0], q[:, 1], ".", ms=3, color="tab:blue", label="flown, every 0.25 s")
        ax.plot(sel[:, 0], sel[:, 1], ">", color="k", ms=6, label="waypoints")
        if radius:
            th = np.linspace(0, 2 * np.pi, 90)
            for n, c in enumerate(sel):
                ax.plot(c[0] + radius * np.cos(th), c[1] + radius * np.sin(th), ":",
                        color="tab:orange", lw=0.8,
                        label=f"acceptance spheres, r = {radius:g} m" if n == 0 else None)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"{title}: closest approach {np.median(miss):.2f} m (median)",
                     fontsize=8)
        ax.legend(fontsize=7, loc="upper left")
        speed = np.linalg.norm(vel[span], axis=1)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pos[span], axis=0),
                                                            axis=1))])
        sp.plot(s, speed, lw=1.0)
        at = [float(s[np.linalg.norm(pos[span] - c, axis=1).argmin()]) for c in sel]
        for n, a in enumerate(at):
            sp.axvline(a, color="k", lw=0.6, ls="--", label="at a waypoint" if n == 0 else None)
        sp.set_xlabel("distance flown from the first of them [m]")
        sp.set_ylabel("speed [m/s]")
        speeds.append(sp)
        sp.grid(True, alpha=0.3)
        sp.legend(fontsize=7)
        summary[title] = {"waypoints": [int(i0), int(i0 + len(sel))],
                          "closest_approach_m": miss.tolist(),
                          "median_m": float(np.median(miss)), "max_m": float(miss.max()),
                          "speed_min_m_s": float(speed.min()),
                          "speed_max_m_s": float(speed.max())}
    top = 1.1 * max(v["speed_max_m_s"] for v in summary.values())
    for sp in speeds:                  # one speed scale: the two flights side by side
        sp.set_ylim(0.0, top)
    fig.tight_layout()
    save(fig, path)
    return summary
