"""Dynamic obstacles (Sec. 2.7): collision prediction and the rules of the air.

A moving obstacle is a sphere with a constant velocity. The vehicle, a
sphere of radius ``uav_radius``, flies the planned path at ``speed``. On
each segment both move in straight lines, so with ``A = P - O`` and
``B = V_P - V_O`` at the start of the segment (ERRATA: the squared distance
is ``|A + t B|^2``), the first contact is the smaller root of
``|A + t B|^2 = (r_P + r_O)^2``, sought within the look-ahead ``horizon``
(s, real time).

:func:`predict_contacts` is the one implementation of the prediction and
of the rule it calls for, used by the planner here and by the waypoint
sequencer in flight (:mod:`toolbox.navigation.tracking`).

For the earliest predicted contact:

- the headings differ by more than 90 degrees (they meet from opposite
  sides): turn right — a virtual static sphere of radius ``r_P + r_O``
  (ERRATA) centred where the obstacle will be at the predicted contact
  (Sec. 2.7.3: "at the predicted position of a collision"), passed on the
  vehicle's right whatever the offset, and re-plan;
- 90 degrees or less (crossing or overtaking): wait at the last waypoint
  before the conflict until the path is clear, then continue.

Several moving obstacles are handled pairwise, the earliest conflict first,
until none is left (a bounded number of rounds).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from toolbox.navigation.geometry import Capsule, Sphere, _positive, _vec
from toolbox.navigation.limit_cycle import PlanningError
from toolbox.navigation.planner import CANDIDATES, Path, plan_static

__all__ = ["MovingSphere", "Contact", "first_contact", "predict_contacts", "plan_path",
           "timestamps", "timed_path"]


@dataclass(frozen=True)
class MovingSphere:
    """A sphere at ``p0`` (m) at t = 0, moving at ``velocity`` (m/s)."""

    p0: tuple
    velocity: tuple
    radius: float

    def __post_init__(self):
        object.__setattr__(self, "p0", tuple(_vec(self.p0, "moving obstacle p0")))
        object.__setattr__(self, "velocity", tuple(_vec(self.velocity,
                                                        "moving obstacle velocity")))
        object.__setattr__(self, "radius", _positive(self.radius, "moving obstacle radius"))

    def at(self, t: float) -> np.ndarray:
        return np.array(self.p0) + t * np.array(self.velocity)


def first_contact(A, B, R: float, t_max: float) -> float | None:
    """Smallest t in [0, t_max] with ``|A + t B| = R`` when the spheres
    approach, 0 if they already overlap, or None."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    c = float(A @ A) - R * R
    if c <= 0:
        return 0.0
    a, b = float(B @ B), float(A @ B)
    if a <= 1e-18:
        return None                      # same velocity: the distance never changes
    disc = b * b - a * c
    if disc < 0:
        return None
    t = (-b - math.sqrt(disc)) / a
    return t if 0.0 <= t <= t_max else None


def leg_time(s, speed: float, accel: float | None = None, v0: float = 0.0):
    """Time (s) to fly the distance ``s`` (m) starting at ``v0`` and
    accelerating at ``accel`` (m/s², None: at once) up to ``speed``."""
    s = np.asarray(s, float)
    if accel is None or v0 >= speed:
        return s / speed
    ramp_t = (speed - v0) / accel
    ramp_s = (speed * speed - v0 * v0) / (2 * accel)
    with np.errstate(invalid="ignore"):
        t_in = (np.sqrt(v0 * v0 + 2 * accel * np.maximum(s, 0.0)) - v0) / accel
    return np.where(s <= ramp_s, t_in, ramp_t + (s - ramp_s) / speed)


def timestamps(points: np.ndarray, speed: float, waits=(), accel: float | None = None,
               v0: float = 0.0) -> np.ndarray:
    """Times (s) at the waypoints flying at ``speed``, each wait
    ``(index, duration)`` delaying the waypoints after ``index`` (the arrival
    times; :func:`timed_path` has the holds as segments of their own). With
    ``accel`` the vehicle starts at ``v0`` and, after every wait, from rest,
    and reaches ``speed`` at that acceleration."""
    points = np.asarray(points, float)
    S = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    hold = sorted((int(i), float(d)) for i, d in waits if d > 0)
    t = np.zeros(len(S))
    start, t0, v_start = 0, 0.0, v0
    for i, d in hold + [(len(S) - 1, 0.0)]:
        # the leg from waypoint `start` (left at t0) to waypoint i; the arrival
        # at `start` itself belongs to the leg before
        t[start + 1:i + 1] = t0 + leg_time(S[start + 1:i + 1] - S[start], speed, accel,
                                           v_start)
        t0, start, v_start = t[i] + d, i, 0.0
    return t


def timed_path(points: np.ndarray, speed: float, waits=(), accel: float | None = None,
               v0: float = 0.0):
    """``(points, times, source)``: the path flown at ``speed`` with every
    wait ``(index, duration)`` as a segment of its own, the vehicle at rest
    on waypoint ``index`` (a repeated point), so that a piecewise-linear
    interpolation in time is where the vehicle is; ``source[n]`` is the
    waypoint the n-th point repeats."""
    points = np.asarray(points, float)
    arrive = timestamps(points, speed, waits, accel, v0)
    hold = {i: d for i, d in waits if d > 0}
    P, T, src = [], [], []
    for i, q in enumerate(points):
        P.append(q)
        T.append(arrive[i])
        src.append(i)
        if i in hold:
            P.append(q)
            T.append(arrive[i] + hold[i])
            src.append(i)
    return np.array(P), np.array(T), np.array(src)


@dataclass(frozen=True)
class Contact:
    """A predicted first contact between the vehicle and a moving obstacle."""

    time: float              # s, on the path's time line
    obstacle: int            # index of the moving obstacle
    segment: int             # the path segment during which it happens
    point: tuple             # m, the vehicle's centre at contact
    obstacle_point: tuple    # m, the obstacle's centre at contact
    angle_deg: float         # between the two headings
    rule: str                # "turn right" (more than 90 degrees) or "wait"


def predict_contacts(points, times, obstacles_p0, obstacles_v, radii, horizon: float
                     ) -> list[Contact]:
    """The first contact with each moving obstacle along a timed polyline,
    earliest first.

    ``points`` (N, 3, m) are flown at the ``times`` (N, s); obstacle ``j`` is
    at ``obstacles_p0[j] + t obstacles_v[j]`` (m, m/s) and touches the
    vehicle at the distance ``radii[j]`` (m: r_P + r_O, and any margin).
    Contacts after ``horizon`` (s) are not looked for. A segment of zero
    duration is skipped; a segment of zero length is a hold (the vehicle at
    rest). The rule: more than 90 degrees between the headings turns right,
    otherwise the vehicle waits (a hold meeting an obstacle is a wait)."""
    pts = np.asarray(points, float)
    times = np.asarray(times, float)
    po = np.asarray(obstacles_p0, float).reshape(-1, 3)
    vo = np.asarray(obstacles_v, float).reshape(-1, 3)
    R = np.broadcast_to(np.asarray(radii, float), (len(po),))
    if len(pts) < 2 or not len(po):
        return []
    t0, dt = times[:-1], np.diff(times)
    live = (dt > 0) & (t0 <= horizon)
    idx = np.flatnonzero(live)
    q, t0, dt = pts[:-1][live], t0[live], dt[live]
    vp = (pts[1:][live] - q) / dt[:, None]
    out = []
    for j in range(len(po)):
        A = q - (po[j] + t0[:, None] * vo[j])
        B = vp - vo[j]
        a = np.einsum("ij,ij->i", B, B)
        b = np.einsum("ij,ij->i", A, B)
        c = np.einsum("ij,ij->i", A, A) - R[j] * R[j]
        disc = b * b - a * c
        with np.errstate(invalid="ignore", divide="ignore"):
            tc = np.where(c <= 0, 0.0, (-b - np.sqrt(np.maximum(disc, 0.0))) / a)
        hit = (c <= 0) | ((a > 1e-18) & (disc >= 0) & (tc >= 0)
                          & (tc <= np.minimum(dt, horizon - t0)))
        if not hit.any():
            continue
        i = int(np.flatnonzero(hit)[0])
        v_i, v_o = vp[i], vo[j]
        nv, no = float(np.linalg.norm(v_i)), float(np.linalg.norm(v_o))
        if nv < 1e-12 or no < 1e-12:
            angle = 0.0                     # at rest, or a still obstacle: nothing to pass
        else:
            angle = math.degrees(math.acos(max(-1.0, min(1.0, float(v_i @ v_o) / (nv * no)))))
        t = float(t0[i] + tc[i])
        out.append(Contact(t, j, int(idx[i]), tuple(q[i] + v_i * tc[i]),
                           tuple(po[j] + t * v_o), angle,
                           "turn right" if angle > 90.0 else "wait"))
    return sorted(out, key=lambda c: c.time)


def _conflicts(points, times, moving, rp, horizon):
    """The planner's contacts with ``moving`` (MovingSphere list)."""
    return predict_contacts(points, times, [ob.p0 for ob in moving],
                            [ob.velocity for ob in moving],
                            [rp + ob.radius for ob in moving], horizon)


def plan_path(start, goal, obstacles: Sequence = (), *, spacing: float = 1.0,
              margin: float = 0.5, moving: Sequence[MovingSphere] = (),
              speed: float | None = None, uav_radius: float = 0.5,
              accel: float | None = None,
              horizon: float | None = None, candidates: Sequence[str] = CANDIDATES,
              max_rounds: int = 12, max_steps: int | None = None,
              ground: float | None = None) -> Path:
    """Plan from ``start`` to ``goal`` (m) around static ``obstacles`` and,
    with ``speed`` (m/s), around ``moving`` obstacles.

    ``accel`` (m/s², default: none) times the path with the vehicle
    starting from rest and after every wait reaching ``speed`` at that
    acceleration, as a controller flies it. ``ground`` (m, or None) as
    :func:`~toolbox.navigation.planner.plan_static`.

    Returns a :class:`Path`; with moving obstacles it has ``times`` (s),
    ``waits`` as ``(t_start, t_end, position)`` and ``conflicts``, one entry
    per predicted contact and the rule applied.
    """
    moving = list(moving)
    if not moving:
        return plan_static(start, goal, obstacles, spacing=spacing, margin=margin,
                           candidates=candidates, max_steps=max_steps, ground=ground)
    if speed is None or not (math.isfinite(speed) and speed > 0):
        raise PlanningError("moving obstacles need the vehicle's speed (m/s, > 0) to predict "
                            "collisions: pass speed=")
    rp = _positive(uav_radius, "uav_radius")
    if horizon is not None and not (math.isfinite(horizon) and horizon > 0):
        raise PlanningError(f"horizon {horizon!r} s must be a positive number of seconds")
    static = list(obstacles)
    virtual: list = []
    track: dict = {}                    # moving obstacle -> (virtual index, first, last point)
    forced: dict = {}
    holds: list = []                    # (waypoint index, duration) on the current path
    log = []
    for _ in range(max_rounds):
        path = plan_static(start, goal, static + virtual, spacing=spacing, margin=margin,
                           candidates=candidates, forced=forced, max_steps=max_steps,
                           soft=range(len(static), len(static) + len(virtual)),
                           ground=ground)
        pts = path.waypoints
        hold_list = [h for h in holds if h[0] < len(pts) - 1]
        P, times, src = timed_path(pts, speed, hold_list, accel)
        # the planner looks over the whole path: a shorter look-ahead (the
        # sequencer's, in flight) must not hide a contact it will meet
        look = max(horizon or 0.0, times[-1] + 1.0)
        found = _conflicts(P, times, moving, rp, look)
        if not found:
            arrive = timestamps(pts, speed, hold_list, accel)
            path.waypoints, path.times = P, times
            path.waits = [(float(arrive[i]), float(arrive[i] + d), pts[i].tolist())
                          for i, d in hold_list if d > 0]
            path.conflicts = log
            path.choice = {(k if k < len(static) else f"v{k - len(static)}"): c
                           for k, c in path.choice.items()}
            return path
        con = found[0]
        entry = {"obstacle": con.obstacle, "time": con.time, "point": list(con.point),
                 "obstacle_point": list(con.obstacle_point), "angle_deg": con.angle_deg,
                 "rule": con.rule}
        if con.rule == "turn right":
            j = con.obstacle
            R = rp + moving[j].radius
            here = np.array(con.obstacle_point)
            if j in track:
                # met again after turning: the virtual obstacle grows along the
                # obstacle's track (a capsule from its first to its latest
                # predicted position), so the re-plans converge
                k, first, last = track[j]
                ends = [first, last, here]
                along = np.array(moving[j].velocity)
                along = along / max(np.linalg.norm(along), 1e-12)
                ts = [float(e @ along) for e in ends]
                a, b = ends[int(np.argmin(ts))], ends[int(np.argmax(ts))]
                v = Sphere(tuple(a), R) if np.linalg.norm(b - a) < 1e-9 else \
                    Capsule(tuple(a), tuple(b), R)
            else:
                k, a, b = len(static) + len(virtual), here, here
                v = Sphere(tuple(here), R)
            if v.inflated(margin).distance(np.asarray(start, float)) < 0 or \
                    v.inflated(margin).distance(np.asarray(goal, float)) < 0:
                entry["rule"] = "wait"       # too close to start or goal to turn away
            else:
                forced[k] = "right"          # passed on the right
                if k - len(static) < len(virtual):
                    virtual[k - len(static)] = v
                else:
                    virtual.append(v)
                track[j] = (k, a, b)
                log.append(entry)
                holds = []
                continue
        # wait at the segment's first waypoint (or earlier) for the shortest
        # time that clears it
        log.append(entry)
        holds = _plan_wait(pts, speed, moving, rp, holds, int(src[con.segment]), con.obstacle,
                           accel=accel)
    raise PlanningError(f"conflicts with the moving obstacles remain after {max_rounds} rounds "
                        "of re-planning: lower the speed or widen the horizon")


def _plan_wait(pts, speed, moving, rp, holds, i, j, dt: float = 0.1, t_max: float = 600.0,
               accel: float | None = None):
    """The holds after adding the shortest wait (a multiple of ``dt`` up to
    ``t_max``) at a waypoint at or before ``i`` that removes every contact
    with obstacle ``j`` from the rest of the path, the hold itself safe from
    every obstacle; conflicts with the others are the next rounds' business.
    All the waits are scored at once (numpy over waits and segments)."""
    ds = np.arange(0.0, t_max + dt / 2, dt)
    # restarting from rest costs speed / (2 accel) beyond the ramp: the rest
    # of the path is taken as shifted by the wait plus that (the next round
    # checks the exact timing)
    restart = speed / (2 * accel) if accel else 0.0
    for k in range(i, -1, -1):
        base = [h for h in holds if h[0] != k]
        extra = dict(holds).get(k, 0.0)
        cand = ds[ds >= extra - 1e-12]
        P, T, src = timed_path(pts, speed, base, accel)
        at = int(np.flatnonzero(src == k)[0])     # waypoint k on the timed path
        ok = _clear_after_hold(P, T, at, cand + restart * (cand > 0), moving[j],
                               rp + moving[j].radius)
        for ob in moving:
            ok &= _hold_safe(P[at], T[at], cand, ob, rp + ob.radius)
        if ok.any():
            return sorted(base + [(k, float(cand[int(np.argmax(ok))]))])
    raise PlanningError("no wait at any waypoint before the conflict clears it")


def _clear_after_hold(pts, times, k, ds, ob, R) -> np.ndarray:
    """For each hold ``d`` in ``ds`` at point ``k`` of a timed path: no
    contact (distance ``R``) with ``ob`` on the path, the segments from ``k``
    on flown ``d`` later."""
    p0, vo = np.array(ob.p0), np.array(ob.velocity)
    if k > 0 and predict_contacts(pts[:k + 1], times[:k + 1], [p0], [vo], [R], np.inf):
        return np.zeros(len(ds), bool)            # met before the hold: waiting there is late
    t0, dur = times[:-1], np.diff(times)
    seg = np.flatnonzero((dur > 0) & (np.arange(len(dur)) >= k))
    if not len(seg):
        return np.ones(len(ds), bool)
    q, t0, dur = pts[seg], t0[seg], dur[seg]
    vp = (pts[seg + 1] - q) / dur[:, None]
    A0 = q - (p0 + t0[:, None] * vo)              # at d = 0
    B = vp - vo
    a = np.einsum("ij,ij->i", B, B)
    AB, vB = np.einsum("ij,ij->i", A0, B), B @ vo
    AA, Av, vv = np.einsum("ij,ij->i", A0, A0), A0 @ vo, float(vo @ vo)
    d = ds[:, None]
    b = AB - d * vB                               # (A0 - d vo) . B
    c = AA - 2 * d * Av + d * d * vv - R * R      # |A0 - d vo|^2 - R^2
    disc = b * b - a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        tc = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
    hit = (c <= 0) | ((a > 1e-18) & (disc >= 0) & (tc >= 0) & (tc <= dur))
    return ~hit.any(axis=1)


def _hold_safe(p, t0, ds, ob, R) -> np.ndarray:
    """For each hold ``d``: the obstacle stays at least ``R`` from ``p``
    during ``[t0, t0 + d]``."""
    p0, vo = np.array(ob.p0), np.array(ob.velocity)
    vv = float(vo @ vo)
    t_star = float((p - p0) @ vo) / vv if vv > 0 else t0
    t = np.clip(t_star, t0, t0 + ds)
    gap = np.linalg.norm(p - (p0 + t[:, None] * vo), axis=1)
    return gap >= R
