"""Waypoint tracking (Sec. 4.4) and the wait rule during flight (Sec. 4.5).

:class:`WaypointSequencer` feeds the controller one waypoint at a time:

- ``mode="spheres"``: the current target moves to the next waypoint as soon
  as the vehicle enters the acceptance sphere of radius ``radius`` around
  the current one (Fig. 4.14), so the vehicle keeps its speed;
- ``mode="stop"``: the baseline of Figs. 4.12 and 4.13 (Sec. 4.4: the
  vehicle "repeats stop-and-go"), the target moves on only when the vehicle
  has stopped at the waypoint: within ``stop_tolerance`` of it, slower than
  ``stop_speed``, for ``dwell`` seconds (its ``vel`` input);
- ``mode="cruise"``: the target is a point moving along the path at
  ``cruise_speed`` (m/s), never more than ``lead`` metres (along the path)
  ahead of the vehicle, so the vehicle flies at that speed with no ripple at
  the waypoints; the acceptance spheres still count the waypoints passed.

With moving obstacles connected, the sequencer applies the second rule of
the air while flying: when carrying on along the waypoints at ``speed``
would bring the vehicle within ``uav_radius + radius_O + margin`` of a
moving obstacle inside ``horizon`` seconds, and the two headings are within
90 degrees, it holds the vehicle where it is until the whole horizon is
clear with the obstacles grown by ``release_extra`` (hysteresis, so that
the hold does not chatter) at the cruise speed and at half of it (the
vehicle starts from rest). It runs at 20 Hz by default.
Head-on encounters are resolved by the planner (a virtual obstacle passed
on the right); with ``replan`` (a mapping of the planner's settings and
``goal``, ``obstacles``) the sequencer re-checks them in flight: a head-on
contact predicted within the horizon on the waypoints still ahead (traffic
the plan did not know, or that is not where it was predicted) re-plans from
the vehicle's position with the obstacles where they are now, at most once
a second, and flies the new path (``replans`` counts them). ``holds``
keeps, for every hold, its time and the prediction that started it (a
:class:`~toolbox.navigation.dynamic.Contact`: where the vehicle and the
obstacle's centre would have met, Sec. 4.5's "predicted position of a
collision").

:class:`MovingObstacles` is a source block for moving spheres.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from toolbox.core.block import Block
from toolbox.core.ports import Port
from toolbox.errors import ConfigurationError
from toolbox.navigation.dynamic import MovingSphere, predict_contacts, timestamps

__all__ = ["WaypointSequencer", "MovingObstacles"]


class MovingObstacles(Block):
    """Positions ``pos`` (n, 3, m) and velocities ``vel`` (n, 3, m/s) of
    moving spheres at time t; ``sample_period`` (s) that of the block that
    reads them (the sequencer), so that it is evaluated only then."""

    feedthrough = {"pos": (), "vel": ()}

    def __init__(self, name: str, obstacles: Sequence[MovingSphere], *,
                 sample_period: float | None = None):
        self.obstacles = list(obstacles)
        n = max(1, len(self.obstacles))
        self.outputs = (Port("pos", (n, 3), "m", "centres"), Port("vel", (n, 3), "m/s"))
        super().__init__(name, sample_period=sample_period)
        self._p0 = np.array([o.p0 for o in self.obstacles] or [[1e9, 1e9, 1e9]])
        self._v = np.array([o.velocity for o in self.obstacles] or [[0.0, 0.0, 0.0]])

    def _output(self, t, u):
        return {"pos": self._p0 + t * self._v, "vel": self._v.copy()}


class WaypointSequencer(Block):
    """The current target for the controller.

    Inputs: ``pos`` (3, m), and optionally ``obstacles_pos`` / ``obstacles_vel``
    (n, 3) from :class:`MovingObstacles`. Outputs: ``ref`` (3, m), ``index``
    (the waypoint being flown to), ``holding`` (True while waiting for a
    conflict to clear) and ``done`` (the last waypoint is the target and the
    vehicle is within ``radius`` of it).
    """

    def __init__(self, name: str, waypoints, *, radius: float = 1.0, mode: str = "spheres",
                 stop_tolerance: float = 0.1, moving: Sequence[MovingSphere] = (),
                 speed: float = 1.0, uav_radius: float = 0.5, margin: float = 0.5,
                 horizon: float = 15.0, release_extra: float = 1.0,
                 sample_period: float = 0.05, lead: float | None = None,
                 replan: dict | None = None, stop_speed: float = 0.02, dwell: float = 0.5):
        wp = np.asarray(waypoints, dtype=float)
        if wp.ndim != 2 or wp.shape[1] != 3 or len(wp) < 1 or not np.all(np.isfinite(wp)):
            raise ConfigurationError(f"sequencer '{name}': waypoints must be an (N, 3) array "
                                     "of finite positions in m")
        if mode not in ("spheres", "stop", "cruise"):
            raise ConfigurationError(f"sequencer '{name}': mode {mode!r} is not 'spheres', "
                                     "'stop' or 'cruise'")
        if not (math.isfinite(speed) and speed > 0):
            raise ConfigurationError(f"sequencer '{name}': speed {speed!r} must be a positive "
                                     "number of m/s")
        if not (math.isfinite(radius) and radius > 0):
            raise ConfigurationError(f"sequencer '{name}': radius {radius!r} must be positive")
        self.waypoints = self._planned = wp
        self.replan = dict(replan) if replan else None
        self.replans = []                # (time, waypoints) of the in-flight re-plans
        self.holds = []                  # (time, Contact) that started each hold
        self.radius, self.mode, self.tol = float(radius), mode, float(stop_tolerance)
        self.stop_speed, self.dwell_time = float(stop_speed), float(dwell)
        self.moving = list(moving)
        self.speed, self.rp, self.margin, self.horizon = speed, uav_radius, margin, horizon
        self.release_extra = float(release_extra)
        # cruise: arc length at every waypoint, and the largest lead of the target
        self._S = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp, axis=0),
                                                                  axis=1))])
        self.lead = float(lead) if lead is not None else max(2 * self.radius, 6.0 * speed)
        n = max(1, len(self.moving))
        ins = [Port("pos", (3,), "m", "vehicle position")]
        if mode == "stop":
            ins.append(Port("vel", (3,), "m/s", "vehicle velocity (stopped at a waypoint?)"))
        if self.moving:
            ins += [Port("obstacles_pos", (n, 3), "m"), Port("obstacles_vel", (n, 3), "m/s")]
        self.inputs = tuple(ins)
        self.outputs = (Port("ref", (3,), "m", "current target"),
                        Port("index", (), "", "waypoint being flown to", kind="int"),
                        Port("holding", (), "", "waiting for a conflict", kind="bool"),
                        Port("done", (), "", "arrived", kind="bool"))
        super().__init__(name, sample_period=sample_period)

    def _start(self, t0):
        self._set_path(self._planned)
        self.replans = []
        self.holds = []
        self._last_replan = -math.inf
        self.k = 1 if len(self.waypoints) > 1 else 0
        self.hold_at = None
        self.dwell = 0.0            # stop: how long the vehicle has been stopped there, s
        self.s_ref = 0.0            # cruise: the target's arc length, m
        self.s_veh = 0.0            # cruise: the vehicle's, projected on the path

    def _set_path(self, wp):
        self.waypoints = np.asarray(wp, float)
        self._S = np.concatenate([[0.0], np.cumsum(np.linalg.norm(
            np.diff(self.waypoints, axis=0), axis=1))])

    def _head_on_ahead(self, p, k, u) -> bool:
        """A head-on contact predicted within the horizon on the way ahead."""
        pts = np.vstack([p, self.waypoints[k:]])
        keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9])
        pts = pts[keep]
        if len(pts) < 2:
            return False
        times = timestamps(pts, self.speed)
        radii = [self.rp + ob.radius + self.margin for ob in self.moving]
        return any(c.rule == "turn right" for c in predict_contacts(
            pts, times, u["obstacles_pos"], u["obstacles_vel"], radii, self.horizon))

    def _replan(self, t, p, u) -> None:
        from toolbox.navigation.dynamic import plan_path
        from toolbox.navigation.limit_cycle import PlanningError

        cfg = dict(self.replan)
        goal, static = cfg.pop("goal"), cfg.pop("obstacles", ())
        # grown by the margin the head-on check keeps: a path planned at r_P + r_O
        # alone is found in conflict again at once, and re-planned every second
        now = [MovingSphere(tuple(u["obstacles_pos"][j]), tuple(u["obstacles_vel"][j]),
                            ob.radius + self.margin) for j, ob in enumerate(self.moving)]
        try:
            path = plan_path(p, goal, static, moving=now, speed=self.speed,
                             uav_radius=self.rp, **cfg)
        except PlanningError:
            return                          # keep the path; the hold rule still applies
        self._set_path(path.waypoints)
        self.replans.append((float(t), path.waypoints))
        self.k = 1 if len(self.waypoints) > 1 else 0
        self.s_ref = self.s_veh = 0.0

    def _point_at(self, s: float) -> np.ndarray:
        S, wp = self._S, self.waypoints
        if len(wp) == 1 or s >= S[-1]:
            return wp[-1].copy()
        i = int(np.clip(np.searchsorted(S, s, side="right") - 1, 0, len(S) - 2))
        L = S[i + 1] - S[i]
        f = 0.0 if L <= 0 else (s - S[i]) / L
        return wp[i] + f * (wp[i + 1] - wp[i])

    def _project(self, p) -> float:
        """The vehicle's arc length: its nearest point on the path, looked for
        from a little behind its last one to a little past the target."""
        S, wp = self._S, self.waypoints
        if len(wp) == 1:
            return 0.0
        lo = max(0, int(np.searchsorted(S, self.s_veh - 2 * self.radius)) - 1)
        hi = min(len(S) - 1, int(np.searchsorted(S, self.s_ref + self.lead)) + 1)
        a, b = wp[lo:hi], wp[lo + 1:hi + 1]
        d = b - a
        dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-18)
        f = np.clip(np.einsum("ij,ij->i", p - a, d) / dd, 0.0, 1.0)
        dist = np.linalg.norm(a + f[:, None] * d - p, axis=1)
        j = int(np.argmin(dist))
        return float(S[lo + j] + f[j] * (S[lo + j + 1] - S[lo + j]))

    def _conflict(self, p, k, u, grow: float = 0.0, slow: float = 1.0):
        """The first contact (:class:`Contact`, times from now) that flying
        on from ``p`` through the waypoints from ``k`` at ``speed`` (times
        ``slow``) would have with a moving obstacle (radius grown by
        ``margin + grow``) within ``horizon`` s, the headings within 90
        degrees; None if there is none. The planner's prediction
        (:func:`predict_contacts`), from the obstacles' positions and
        velocities now."""
        pts = np.vstack([p, self.waypoints[k:]])
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        keep = np.concatenate([[True], seg > 1e-9])
        pts = pts[keep]
        if len(pts) < 2:
            return None
        times = timestamps(pts, self.speed * slow)
        radii = [self.rp + ob.radius + self.margin + grow for ob in self.moving]
        contacts = predict_contacts(pts, times, u["obstacles_pos"], u["obstacles_vel"], radii,
                                    self.horizon)
        return next((c for c in contacts if c.rule == "wait"), None)

    def _next_index(self, p) -> int:
        k, last = self.k, len(self.waypoints) - 1
        if self.mode == "stop":         # moves on at an advance, after the dwell
            return k
        reach = self.radius
        while k < last and np.linalg.norm(p - self.waypoints[k]) < reach:
            k += 1
        return k

    def _decide(self, u):
        """(position, index, hold position or None, the cruise target's next
        arc length, the contact that holds or None) from the state and the
        inputs, with no side effect: the outputs and the advance share it."""
        p = np.asarray(u["pos"], float)
        k = self._next_index(p)
        hold = contact = None
        s_next = self.s_ref
        if self.mode == "cruise":
            s_veh = self._project(p)
            # the target runs ahead at the cruise speed, at most `lead` ahead
            s_next = min(self.s_ref + self.speed * self.sample_period, s_veh + self.lead,
                         float(self._S[-1]))
            s_next = max(s_next, self.s_ref)
            k = max(k, min(int(np.searchsorted(self._S, self.s_ref, side="right")),
                           len(self.waypoints) - 1))
        if self.moving:
            # hysteresis: a hold ends only when the horizon is clear with
            # the obstacles grown by `release_extra`
            held = self.hold_at is not None
            grow = self.release_extra if held else 0.0
            # released only when clear at the cruise speed and at half of it (the
            # vehicle accelerates from rest, slower than predicted)
            contact = self._conflict(p, k, u, grow)
            if contact is None and held:
                contact = self._conflict(p, k, u, grow, 0.5)
            if contact is not None:
                hold = self.hold_at if held else p.copy()
        return p, k, hold, s_next, contact

    # --------------------------------------------------------- fusion
    @property
    def _fusion(self):
        """The block as loop fusion sees it (:mod:`toolbox.core.fusion`),
        for a path with no moving obstacles in ``spheres`` or ``stop`` mode:
        the waypoint index and the time stopped there as its state, the rule
        of :meth:`_next_index` (spheres) or :meth:`_stopped` (stop) written
        with CasADi; the waypoints are constants of the expression. Otherwise
        None (the block stays in Python: the traffic's prediction, the cruise
        target)."""
        if self.moving or self.mode not in ("spheres", "stop"):
            return None
        return self._piece

    def _piece(self):
        import casadi as ca

        from toolbox.core.fusion import Piece

        wp = self._planned
        last = len(wp) - 1
        W = ca.DM(wp)
        Wm = ca.MX(W)

        def at(k):
            return Wm[k, :].T       # wp[k]: a lookup by the index's value (k is whole)

        def dist(a, b):
            d = a - b
            return ca.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])

        if self.mode == "stop":
            rule = self._stop_rule(at, dist, last)
        else:
            rule = self._sphere_rule(at, dist, last)

        def both(x, u, p, t, w, dt):
            k, nxt = rule(x, u, dt)      # the waypoint flown to; the next state
            done = ca.logic_and(k == last, dist(u["pos"], W[last, :].T) < self.radius)
            return {"ref": at(k), "index": k, "holding": 0 * k, "done": done}, nxt

        def output(x, u, p, t, w):
            return both(x, u, p, t, w, 0.0)[0]

        def advance(x, u, p, t, w, dt):
            return both(x, u, p, t, w, dt)[1]

        def set_state(x):
            self.k = int(round(float(x[0])))
            self.dwell = float(x[1])

        def key():                # every number the rules above read
            return "\n".join(["WaypointSequencer", self.mode, repr(self.radius),
                              repr(self.tol), repr(self.stop_speed), repr(self.dwell_time),
                              np.asarray(wp, float).tobytes().hex()])

        # the state: the waypoint index and (stop mode) the time stopped there
        x0 = np.array([1.0 if last > 0 else 0.0, 0.0])
        return Piece(x0, np.zeros(0), output, advance, both=both, set_state=set_state, key=key)

    def _sphere_rule(self, at, dist, last):
        """Spheres: :meth:`_next_index` in CasADi, at most ``B`` waypoints a
        sample (every run of consecutive waypoints within ``2 reach`` of the
        first, so the bound never binds)."""
        import casadi as ca

        wp, reach = self._planned, self.radius
        B = 1
        for k in range(len(wp)):        # the longest run a sample can pass
            d = np.linalg.norm(wp[k:k + 1000] - wp[k], axis=1) < 2 * reach
            B = max(B, int(np.argmin(d)) if not d.all() else len(d))
        B = max(1, min(B + 1, last))

        def rule(x, u, dt):
            k = x[0]
            for _ in range(B):
                k = k + ca.logic_and(k < last, dist(u["pos"], at(k)) < reach)
            return k, ca.vertcat(k, 0.0)
        return rule

    def _stop_rule(self, at, dist, last):
        """Stop mode: :meth:`_stopped` in CasADi (the target moves on at an
        advance, after the dwell)."""
        import casadi as ca

        tol, vstop, dwell = self.tol, self.stop_speed, self.dwell_time

        def rule(x, u, dt):
            k, stopped = x[0], x[1]
            v = u["vel"]
            here = ca.logic_and(dist(u["pos"], at(k)) < tol,
                                ca.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) < vstop)
            s1 = ca.if_else(here, stopped + dt, 0.0)
            move = ca.logic_and(s1 >= dwell - 1e-9, k < last)
            return k, ca.vertcat(k + move, ca.if_else(move, 0.0, s1))
        return rule

    def _output(self, t, u):
        p, k, hold, _, _ = self._decide(u)
        if hold is not None:
            ref = hold
        elif self.mode == "cruise":
            ref = self._point_at(self.s_ref)
        else:
            ref = self.waypoints[k]
        done = k == len(self.waypoints) - 1 and \
            float(np.linalg.norm(p - self.waypoints[-1])) < self.radius
        return {"ref": ref.copy(), "index": int(k), "holding": hold is not None,
                "done": bool(done)}

    def _stopped(self, p, v, dt: float) -> None:
        """Stop mode at an advance over ``dt``: the time stopped at the
        waypoint grows by ``dt`` (or starts again), and after ``dwell`` the
        target moves on."""
        w = self.waypoints[self.k]
        d, speed = p - w, np.asarray(v, float)
        here = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) < self.tol and \
            math.sqrt(speed[0] * speed[0] + speed[1] * speed[1] + speed[2] * speed[2]) \
            < self.stop_speed
        self.dwell = self.dwell + dt if here else 0.0
        if self.dwell >= self.dwell_time - 1e-9 and self.k < len(self.waypoints) - 1:
            self.k += 1
            self.dwell = 0.0

    def _advance(self, t, dt, u):
        p, self.k, hold, s_next, contact = self._decide(u)
        if self.mode == "stop" and hold is None:
            self._stopped(p, u["vel"], dt)
        if hold is not None and self.hold_at is None:
            self.holds.append((float(t), contact))
        if self.replan and self.moving and hold is None and t - self._last_replan >= 1.0 \
                and self._head_on_ahead(p, self.k, u):
            self._last_replan = t
            self._replan(t, p, u)
            self.hold_at = None
            return
        if self.mode == "cruise":
            self.s_veh = self._project(p)
            if hold is not None:
                self.s_ref = self.s_veh      # after the hold the target starts from here
            else:
                self.s_ref = s_next
        self.hold_at = hold
