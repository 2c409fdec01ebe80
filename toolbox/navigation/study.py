"""``toolbox plan``: plan a scenario file and write its outputs.

Writes ``waypoints.csv`` (a ``start`` index column, then ``t`` when timed,
``x, y, z`` in m), ``summary.json`` (per start: path length, straight-line
length, the choice per obstacle with every candidate's length, clearance
to the covers the planner saw, and the path against every body and every
cover of a box: its smallest signed distance over the whole path (minus the
depth where it cuts in) and where (:mod:`toolbox.navigation.clearance`),
the method (``enhanced`` or ``dissertation``), Sec. 2.5.2's two distances
(dissertation), the extended method's length it was compared with
(enhanced), planning time, waits and conflicts) and ``paths.png``, a 3D plot with the
obstacle surfaces (the covers the planner used, and the moving obstacles'
tracks), the candidate not kept dashed (Fig. 2.11), and ``views.png``, the
xy, xz and yz views (Figs. 2.12(b), 2.17).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from toolbox.files import atomic_write
from toolbox.navigation.dynamic import plan_path
from toolbox.navigation.scenario import load_scenario
from toolbox.report import figure, output_folder, save, subplots, write_summary

__all__ = ["plan_scenario", "plan_start", "random_sphere_scenarios", "random_field"]


def random_sphere_scenarios(n: int, seed: int = 0, margin: float = 0.5):
    """``n`` scenarios ``(P, G, C, R, margin)`` with one sphere across the
    straight line from P to G (its centre within 0.9 of the grown radius
    from the line), for the quality figures of the planner."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        P = rng.uniform(0, 100, 3)
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        G = P + rng.uniform(20, 80) * d
        R = rng.uniform(2, 8)
        off = rng.normal(size=3)
        off -= (off @ d) * d
        off /= np.linalg.norm(off)
        C = P + rng.uniform(0.3, 0.7) * (G - P) + off * rng.uniform(0, 0.9) * (R + margin)
        if min(np.linalg.norm(P - C), np.linalg.norm(G - C)) < R + margin + 1:
            continue
        out.append((P, G, C, R, margin))
    return out


def random_field(n: int, seed: int = 0, size=(120.0, 120.0, 60.0), kinds=("sphere",),
                 clear: float = 3.0):
    """``(P, G, obstacles)``: ``n`` obstacles of radius 1-3 m at random in a
    box of ``size`` (m), none within ``clear`` m (plus its radius) of the
    start ``P`` or the goal ``G`` (5 m in from opposite corners, at half
    height); ``kinds`` in turn: spheres, vertical cylinders as tall as wide,
    capsules along x. For the planner's scale figures and tests."""
    from toolbox.navigation.geometry import Capsule, Cylinder, Sphere

    rng = np.random.default_rng(seed)
    size = np.array(size, float)
    P, G = np.array([5.0, 5.0, size[2] / 2]), np.array([size[0] - 5, size[1] - 5, size[2] / 2])
    obs = []
    while len(obs) < n:
        c, r = rng.uniform(0, size), rng.uniform(1.0, 3.0)
        if np.linalg.norm(c - P) <= r + clear or np.linalg.norm(c - G) <= r + clear:
            continue
        kind = kinds[len(obs) % len(kinds)]
        if kind == "sphere":
            obs.append(Sphere(tuple(c), r))
        elif kind == "cylinder":
            obs.append(Cylinder((c[0], c[1], max(0.0, c[2] - r)), r, 2 * r))
        else:
            obs.append(Capsule(tuple(c - (r, 0, 0)), tuple(c + (r, 0, 0)), r / 2))
    return P, G, obs


def _check_ends(sc, start, method: str) -> None:
    """A start or goal inside what the planner flies around, said in the
    scenario's words: inside an obstacle (by its name and type), or outside
    it but inside its cover (a box's) or its margin. The planner's own check
    speaks of the shapes it sees (the covers, by index)."""
    from toolbox.navigation.limit_cycle import PlanningError, point
    from toolbox.navigation.planner import _sag

    margin = sc.margin if method == "enhanced" else 0.0
    for name, q in (("start", np.asarray(start, float)), ("goal", sc.goal)):
        for shape, (i, label, cover) in zip(sc.shapes, sc.owners or
                                            [(k, f"{k}", None) for k in range(len(sc.shapes))]):
            grow = margin + (_sag(sc.spacing, shape, margin) if method == "enhanced" else 0.0)
            if (shape.inflated(grow) if grow > 0 else shape).distance(q) >= 0:
                continue
            ob = sc.obstacles[i]
            inside = ob.distance(q) < 0 if hasattr(ob, "distance") else \
                bool(np.all(q > np.asarray(ob.lo)) and np.all(q < np.asarray(ob.hi)))   # a box
            if inside:
                raise PlanningError(f"the {name} {point(q)} is inside obstacle {label}: move it "
                                    "or the obstacle")
            where = (f"inside its cover ({cover}" + (f", grown by the margin {margin:g} m)"
                                                     if margin else ")")
                     if cover else f"within its margin ({margin:g} m, and the waypoints' sag)")
            raise PlanningError(f"the {name} {point(q)} is outside obstacle {label} but {where}, "
                                "which the planner flies around: move it"
                                + (", or give the obstacle another cover" if cover else
                                   ", or plan with a smaller margin"))


def plan_start(sc, start, method: str | None = None):
    """The path of scenario ``sc`` from ``start`` by ``method`` (the
    scenario's own by default): ``enhanced`` (:func:`plan_path`, with the
    margin and the moving obstacles) or ``dissertation``
    (:func:`~toolbox.navigation.dissertation.plan_dissertation`: the covers
    are the margin; over and beside of the scenario's candidates)."""
    from toolbox.navigation.dissertation import DISSERTATION_CANDIDATES, plan_dissertation
    from toolbox.navigation.limit_cycle import PlanningError
    from toolbox.navigation.scenario import METHODS

    method = method or sc.method
    if method not in METHODS:
        raise PlanningError(f"planner method {method!r} is not one of {', '.join(METHODS)}")
    _check_ends(sc, start, method)
    if method == "enhanced":
        return plan_path(start, sc.goal, sc.shapes, spacing=sc.spacing, margin=sc.margin,
                         moving=sc.moving, speed=sc.speed, uav_radius=sc.uav_radius,
                         horizon=sc.horizon, candidates=sc.candidates, accel=sc.accel,
                         ground=sc.ground)
    if sc.moving:
        raise PlanningError(f"scenario '{sc.name}' has moving obstacles: the dissertation's "
                            "method is planned here around static covers only; use "
                            "method = \"enhanced\"")
    cands = [c for c in sc.candidates if c in DISSERTATION_CANDIDATES] or \
        list(DISSERTATION_CANDIDATES)
    return plan_dissertation(start, sc.goal, sc.shapes, spacing=sc.spacing, candidates=cands)


def plan_scenario(file, out, progress=False, method: str | None = None) -> dict:
    """Plan every start of a scenario and write the outputs (see the module);
    ``progress`` as :mod:`toolbox.progress` (a unit per start, and one for
    the figures); ``method`` overrides the scenario's ``[planner] method``."""
    from toolbox.progress import progress_bar

    sc = load_scenario(file)
    method = method or sc.method
    out = Path(out)
    paths = []
    bar = progress_bar(len(sc.starts) + 1, progress, "stage", "plan")
    for s in sc.starts:
        paths.append(plan_start(sc, s, method))
        bar.update()
    timed = any(p.times is not None for p in paths)
    rows = ["start," + ("t," if timed else "") + "x,y,z"]
    for i, p in enumerate(paths):
        for k, w in enumerate(p.waypoints):
            t = f"{float(p.times[k])!r}," if timed and p.times is not None else ("," if timed else "")
            rows.append(f"{i},{t}{float(w[0])!r},{float(w[1])!r},{float(w[2])!r}")
    summary = {"scenario": sc.name, "file": sc.path, "description": sc.description,
               "source": sc.source, "method": method, "spacing_m": sc.spacing,
               "margin_m": sc.margin if method == "enhanced" else 0.0,
               "obstacles": [type(s).__name__ for s in sc.shapes], "paths": []}
    for s, p in zip(sc.starts, paths):
        depth = sc.depths(p.waypoints)
        summary["paths"].append({
            "start_m": s.tolist(), "goal_m": sc.goal.tolist(),
            "path_length_m": p.length,
            "straight_line_length_m": float(np.linalg.norm(sc.goal - s)),
            "choice": {str(k): v for k, v in p.choice.items()},
            "candidate_lengths_m": {str(k): v for k, v in p.candidates.items()},
            "clearance_m": p.clearance if np.isfinite(p.clearance) else None,
            # the deepest cut (or the nearest pass) into every body and cover, and where
            "body_clearance_m": _finite(depth["body_clearance_m"]),
            "cover_clearance_m": _finite(depth["cover_clearance_m"]),
            "bodies": depth["bodies"], "covers": depth["covers"],
            "sec_2_5_2_rule": {str(k): v for k, v in p.rule.items()} or None,
            "extended_method_m": p.baseline_m,
            "planning_time_s": p.planning_time,
            "waypoints": len(p.waypoints),
            "arrival_time_s": float(p.times[-1]) if p.times is not None else None,
            "waits": [{"from_s": a, "to_s": b, "position_m": q} for a, b, q in p.waits],
            "conflicts": [{k: (float(v) if isinstance(v, (np.floating, float)) else v)
                           for k, v in c.items()} for c in p.conflicts]})
    with output_folder(out) as folder:
        atomic_write(folder / "waypoints.csv", "\n".join(rows) + "\n")
        _plot(folder / "paths.png", sc, paths)
        write_summary(folder, summary)
    bar.update()
    bar.close()
    return summary


def _finite(x):
    return float(x) if np.isfinite(x) else None


def equal_axes(ax, pts: np.ndarray, pad: float = 5.0) -> None:
    """The same scale on the three axes of a 3D plot, around ``pts``, so that
    obstacles and paths are seen as they are."""
    span = (pts.max(axis=0) - pts.min(axis=0)).max() / 2 + pad
    mid = (pts.max(axis=0) + pts.min(axis=0)) / 2
    lo = np.array([mid[0] - span, mid[1] - span, max(0.0, mid[2] - span)])
    ax.set_xlim(lo[0], lo[0] + 2 * span)
    ax.set_ylim(lo[1], lo[1] + 2 * span)
    ax.set_zlim(lo[2], lo[2] + 2 * span)
    ax.set_box_aspect((1, 1, 1))


#: obstacles drawn as surfaces in a plan's figures (the nearest to the paths);
#: the others are drawn as one cloud of centre points
DRAWN = 150


def _split_shapes(sc, paths, limit: int = DRAWN):
    """The obstacles nearest to the paths (at most ``limit``, by distance from
    the centre to the nearest waypoint less the obstacle's size) and the
    centres of the rest: 10,000 obstacles plot in seconds."""
    shapes = list(sc.shapes)
    if len(shapes) <= limit:
        return shapes, np.zeros((0, 3))
    centres = np.array([s.c for s in shapes])
    size = np.array([getattr(s, "radius", 0.0) + getattr(s, "height", 0.0) / 2
                     for s in shapes])
    pts = np.vstack([p.waypoints for p in paths])[::2]
    near = np.full(len(shapes), np.inf)
    for k in range(0, len(pts), 256):                  # bounded memory
        d = np.linalg.norm(centres[:, None, :] - pts[None, k:k + 256, :], axis=2).min(axis=1)
        near = np.minimum(near, d)
    order = np.argsort(near - size)
    keep = set(order[:limit].tolist())
    return ([shapes[i] for i in sorted(keep)],
            centres[[i for i in range(len(shapes)) if i not in keep]])


def _plot(path: Path, sc, paths) -> None:
    fig = figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    extent = []
    drawn, far = _split_shapes(sc, paths)
    if len(far):
        ax.scatter(far[:, 0], far[:, 1], far[:, 2], s=1, color="0.6",
                   label=f"{len(far)} farther obstacles (centres)")
    for shape in drawn:                      # a capsule's surface holds its end caps
        X, Y, Z = shape.surface()
        ax.plot_surface(X, Y, Z, alpha=0.25, color="tab:gray", linewidth=0)
        extent.append(np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1))
    for mv in sc.moving:
        T = paths[0].times[-1] if paths[0].times is not None else 30.0
        tr = np.array([mv.at(t) for t in np.linspace(0, T, 50)])
        ax.plot(tr[:, 0], tr[:, 1], tr[:, 2], "r--", lw=1, label="moving obstacle")
    for i, p in enumerate(paths):
        w = p.waypoints
        line, = ax.plot(w[:, 0], w[:, 1], w[:, 2], "-", lw=1.2, label=_kept_label(i, p))
        ax.plot(w[::3, 0], w[::3, 1], w[::3, 2], ">", ms=3, color=line.get_color())
        for name, q in _others(p):            # Fig. 2.11: the candidate not kept, dashed
            ax.plot(q[:, 0], q[:, 1], q[:, 2], "--", lw=1.0, color=line.get_color(),
                    label=_other_label(i, p, name, q))
    ax.scatter(*sc.goal, marker="*", s=80, color="k")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(f"{sc.name}: {sc.description}", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")     # "best" scans every point drawn
    equal_axes(ax, np.vstack([p.waypoints for p in paths] + extent))
    save(fig, path)
    _plot_views(path.with_name("views.png"), sc, paths)


def _kept_label(i, p) -> str:
    """``path i: over, 82.78 m``: the choice per obstacle and the length."""
    went = ", ".join(str(v) for v in p.choice.values()) or "straight"
    return f"path {i}: {went}, {p.length:.2f} m"


def _other_label(i, p, name, q) -> str:
    """``path i: beside, 89.79 m (not kept)``: the planner's length of that
    candidate (the summary's candidate_lengths_m)."""
    first = next(iter(p.candidate_paths))
    L = (p.candidates.get(first) or {}).get(name)
    if L is None:
        L = float(np.linalg.norm(np.diff(np.asarray(q, float), axis=0), axis=1).sum())
    return f"path {i}: {name}, {L:.2f} m (not kept)"


def _others(p):
    """The candidates of the first obstacle met that were not kept."""
    if not p.candidate_paths:
        return []
    first = next(iter(p.candidate_paths))
    # a moving obstacle's choice is keyed "v<k>" (the planner's name for it)
    kept = p.choice.get(first, p.choice.get(f"v{first}"))
    if kept is None:
        return []
    return [(n, q) for n, q in p.candidate_paths[first].items() if n != kept]


def _outline(P: np.ndarray) -> np.ndarray:
    """The convex outline of 2D points (their hull, closed), or the points
    themselves where they are degenerate (a flat shape seen edge-on)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(P)
    except (QhullError, ValueError):
        return P
    v = P[hull.vertices]
    return np.vstack([v, v[:1]])


def _plot_views(path: Path, sc, paths) -> None:
    """The three planar views (Fig. 2.12(b) is the yz one, Fig. 2.17 the xy
    one): paths, the not-kept candidates dashed, the covers' outlines."""

    fig, axes = subplots(1, 3, figsize=(13, 4.3))
    drawn, far = _split_shapes(sc, paths)
    for ax, (a, b) in zip(axes, ((0, 1), (0, 2), (1, 2))):
        if len(far):
            ax.plot(far[:, a], far[:, b], ",", color="0.75")
        for n, shape in enumerate(drawn):       # filled projections (convex shapes)
            X, Y, Z = shape.surface()
            P = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)[:, [a, b]]
            outline = _outline(P)
            ax.fill(outline[:, 0], outline[:, 1], color="0.55", alpha=0.45, lw=0.5,
                    edgecolor="0.35", label="obstacle" if n == 0 else None)
        for n, mv in enumerate(sc.moving):
            T = paths[0].times[-1] if paths[0].times is not None else 30.0
            tr = np.array([mv.at(t) for t in np.linspace(0, T, 50)])
            ax.plot(tr[:, a], tr[:, b], "r:", lw=1.2,
                    label="moving obstacle (track, arrow: its way)" if n == 0 else None)
            if np.ptp(tr[:, [a, b]], axis=0).max() > 0:      # its direction, at the end
                ax.annotate("", xy=tr[-1, [a, b]], xytext=tr[-6, [a, b]],
                            arrowprops={"arrowstyle": "->", "color": "r"})
        for i, p in enumerate(paths):
            w = p.waypoints
            line, = ax.plot(w[:, a], w[:, b], "-", lw=1.2, label=_kept_label(i, p))
            for name, q in _others(p):
                ax.plot(q[:, a], q[:, b], "--", lw=1.0, color=line.get_color(),
                        label=_other_label(i, p, name, q))
            for n, c in enumerate(p.conflicts):     # the rules of the air: where and whom
                pt, ob = np.asarray(c["point"], float), np.asarray(c["obstacle_point"], float)
                # Sec. 2.7.3's "predicted position of a collision": the obstacle's
                # centre at contact; the vehicle's point then, smaller
                ax.plot(ob[a], ob[b], "rx", ms=8, mew=2,
                        label=f"predicted collision ({c['rule']}, t = {c['time']:.1f} s)"
                        if i == 0 and n == 0 else None)
                ax.plot(pt[a], pt[b], "r+", ms=6, mew=1,
                        label="the vehicle at contact" if i == 0 and n == 0 else None)
                # the virtual obstacle of Sec. 2.7.3: r_P + r_O about the obstacle's
                # centre at contact (head-on: the planner goes round it)
                r = sc.moving[c["obstacle"]].radius + sc.uav_radius \
                    if c["obstacle"] < len(sc.moving) else 0
                if r > 0:
                    th = np.linspace(0, 2 * np.pi, 60)
                    ax.plot(ob[a] + r * np.cos(th), ob[b] + r * np.sin(th), "r-", lw=0.8,
                            label="virtual obstacle (r_P + r_O at contact)"
                            if i == 0 and n == 0 else None)
        ax.plot(sc.goal[a], sc.goal[b], "k*", ms=8, label="goal")
        for n, st in enumerate(sc.starts):
            ax.plot(st[a], st[b], "ko", ms=4, mfc="none", label="start" if n == 0 else None)
        ax.set_xlabel("xyz"[a] + " [m]")
        ax.set_ylabel("xyz"[b] + " [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.set_title(f"{'xyz'[a]}{'xyz'[b]} view", fontsize=9)
    axes[-1].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    waits = sum(len(p.waits) for p in paths)
    fig.suptitle(f"{sc.name}: {sc.description}"
                 + (f" (this plan: {waits} wait{'s' if waits != 1 else ''})" if sc.moving
                    else ""), fontsize=9)
    fig.tight_layout()
    save(fig, path)
