"""Waypoint tracking and the navigation mission: the sequencer's rules, the
missions of Figs. 4.11 and 4.18, spheres against stop-and-go, the FMU plant,
and bad scenario files."""
import json
from pathlib import Path

import numpy as np
import pytest

from toolbox.config import ConfigError
from toolbox.core import run_block
from toolbox.navigation import MovingSphere
from toolbox.navigation.mission import run_mission
from toolbox.navigation.tracking import WaypointSequencer

SCENARIOS = Path(__file__).resolve().parents[2] / "studies" / "scenarios"
FIG4_11 = SCENARIOS / "fig4_11.toml"


def test_acceptance_spheres_switch_on_entry_and_stop_mode_waits():
    wp = np.array([[0, 0, 0], [10, 0, 0], [20, 0, 0], [30, 0, 0]], float)
    xs = np.linspace(0, 30, 61)                        # the vehicle flies along x
    pos = np.stack([xs, np.zeros_like(xs), np.zeros_like(xs)], axis=1)
    seq = WaypointSequencer("s", wp, radius=3.0, sample_period=None)
    idx = run_block(seq, {"pos": pos}, dt=0.1)["index"]
    # the target moves on as soon as the vehicle is within 3 m of it
    assert idx[xs.tolist().index(6.5)] == 1 and idx[xs.tolist().index(7.5)] == 2
    # stop mode (Sec. 4.4's stop-and-go): passing a waypoint at speed does not
    # move the target on; stopping there (slower than 0.02 m/s) for the dwell does
    stop = WaypointSequencer("s", wp, radius=3.0, mode="stop", stop_tolerance=0.3,
                             stop_speed=0.02, dwell=0.5, sample_period=None)
    vel = np.tile([5.0, 0.0, 0.0], (len(xs), 1))
    idx = run_block(stop, {"pos": pos, "vel": vel}, dt=0.1)["index"]
    assert idx.max() == 1                               # flown through, never stopped
    at = np.repeat(wp[1:2], 12, axis=0)                 # 1.2 s at rest on waypoint 1
    idx = run_block(stop, {"pos": at, "vel": np.zeros_like(at)}, dt=0.1)["index"]
    # moved on after 0.5 s stopped: five advances of 0.1 s, seen at the next output
    assert list(idx[:5]) == [1] * 5 and idx[5] == 2 and idx[-1] == 2


def test_the_sequencer_holds_for_crossing_traffic_and_not_for_traffic_behind():
    wp = np.array([[0, 0, 0], [40, 0, 0]], float)
    crossing = MovingSphere((5.0, -10.0, 0.0), (0.5, 1.0, 0.0), 1.0)    # at (10, 0) at
    # t = 10 s, when the vehicle would be there; 63 degrees between headings: yield
    away = MovingSphere((-10.0, 0.0, 0.0), (-1.0, 0.0, 0.0), 1.0)       # behind, leaving
    for ob, expect in ((crossing, True), (away, False)):
        seq = WaypointSequencer("s", wp, moving=[ob], speed=1.0, uav_radius=0.5,
                                sample_period=None)
        seq.start(0.0)
        p = np.zeros(3)
        y = seq.output(0.0, {"pos": p, "obstacles_pos": np.array([ob.p0]),
                             "obstacles_vel": np.array([ob.velocity])})
        assert y["holding"] is expect
        if expect:
            np.testing.assert_allclose(y["ref"], p)        # hold where it is


@pytest.fixture(scope="module")
def fig4_11_runs():
    return [run_mission(FIG4_11, start_index=i, jit=False) for i in range(3)]


@pytest.mark.slow
def test_fig_4_11_every_start_reaches_the_goal_outside_the_cover(fig4_11_runs):
    for s in fig4_11_runs:
        assert s.reached and s.final_distance_m < 1.0
        assert min(s.min_separation_m.values()) > 0.0      # the cover is the margin
        assert s.max_saturation_N == 0.0
        assert s.tracking_error_max_m < 2.0


@pytest.mark.slow
def test_acceptance_spheres_beat_stop_and_go(fig4_11_runs, tmp_path):
    """Stop-and-go stops at every waypoint (below 0.02 m/s before the target
    moves on, Sec. 4.4); the spheres keep their speed, and arrive sooner."""
    from toolbox.core import Result

    spheres = fig4_11_runs[0]
    stop = run_mission(FIG4_11, start_index=0, mode="stop", stop_time=1500.0, jit=False,
                       out=tmp_path / "stop")
    assert stop.reached
    res = Result.load(tmp_path / "stop" / "trajectory.csv")
    v = np.linalg.norm(res["plant.vel"], axis=1)
    switch = np.flatnonzero(np.any(np.diff(res["seq.ref"], axis=0) != 0, axis=1))
    assert len(switch) > 50
    assert max(v[k] for k in switch) < 0.02            # stopped at each, when it moved on
    assert spheres.speed_variation < 0.5 * stop.speed_variation
    assert spheres.arrival_time_s < 0.5 * stop.arrival_time_s


@pytest.mark.slow
def test_fig_4_18_waits_for_the_crossing_obstacle_then_arrives():
    """Sec. 4.5 flown with acceptance spheres: one wait "from around 20 sec to
    40 sec", "at the predicted position of a collision (43, 58, 61)"."""
    s = run_mission(SCENARIOS / "fig4_18.toml", jit=False)
    assert s.mode == "spheres" and s.reached and not s.collisions
    (w,) = s.waits
    assert 15.0 <= w["start_s"] <= 25.0 and 15.0 <= w["duration_s"] <= 25.0
    P = np.array([43.0, 58.0, 61.0])
    # the prediction that started the hold: the obstacle's centre at contact
    assert np.linalg.norm(np.array(w["predicted_collision_m"]) - P) < 3.0
    # the vehicle waits on its straight path, short of the contact: never
    # nearer to (43, 58, 61) than the line's distance from it (5.48 m)
    a, b = np.array(s.start_m), np.array(s.goal_m)
    u = (b - a) / np.linalg.norm(b - a)
    off = lambda q: np.linalg.norm((q - a) - ((q - a) @ u) * u)      # noqa: E731
    q = np.array(w["position_m"])
    assert off(q) < 1.0 and np.linalg.norm(q - P) >= off(P) - 1.0
    assert (np.array(w["predicted_vehicle_m"]) - q) @ u > 0          # the contact lay ahead
    assert s.min_separation_m["moving 0"] > 0.5          # the scenario's margin


@pytest.mark.slow
def test_fig_4_18_in_cruise_mode_passes_ahead_of_the_traffic_as_planned():
    """At the cruise speed the vehicle is past the crossing before the
    obstacle arrives: the planner (timed at that speed) predicts no wait and
    the flight holds none, with the vehicle clear of the obstacle."""
    s = run_mission(SCENARIOS / "fig4_18.toml", mode="cruise", jit=False)
    assert s.reached and not s.collisions
    assert s.planned_waits == [] and s.waits == []
    assert s.min_separation_m["moving 0"] > 0.5


def test_cruise_mode_flies_the_cruise_speed_without_ripple(fig4_11_runs):
    spheres = fig4_11_runs[0]
    cruise = run_mission(FIG4_11, start_index=0, mode="cruise", cruise_speed=1.5, jit=False)
    assert cruise.reached
    # the middle of the flight: at the cruise speed, and a third of the
    # acceptance spheres' ripple (their target jumps at every waypoint)
    assert cruise.speed_cruise_m_s == pytest.approx(1.5, rel=0.03)
    # (0.0065 before the planner kept the whole margin; 0.0107 since: the corners moved)
    assert cruise.speed_ripple < 0.015 and cruise.speed_ripple < 0.5 * spheres.speed_ripple
    assert cruise.arrival_time_s < 0.7 * spheres.arrival_time_s


@pytest.mark.compile
@pytest.mark.slow
def test_the_fmu_plant_flies_the_same_mission():
    native = run_mission(FIG4_11, start_index=1, jit=False, stop_time=60.0)
    fmu = run_mission(FIG4_11, start_index=1, jit=False, stop_time=60.0, plant="fmu")
    assert fmu.path_length_flown_m == pytest.approx(native.path_length_flown_m, abs=1e-6)
    assert fmu.final_distance_m == pytest.approx(native.final_distance_m, abs=1e-6)


@pytest.mark.parametrize("controller", ["pid", "lqr"])
def test_linear_controllers_fly_the_mission_by_name(controller):
    s = run_mission(FIG4_11, start_index=0, controller=controller, jit=False)
    assert s.reached and s.controller == controller


QUAD_LOOP = SCENARIOS.parent / "loops" / "quadrotor.toml"


def test_a_loop_files_controller_flies_the_mission_as_the_one_by_name(tmp_path):
    """``--loop studies/loops/quadrotor.toml --controller pid`` is the design
    vehicle under the design PID: the flight of ``--controller pid``; a
    scenario's ``[vehicle]`` naming the same file flies it too."""
    by_name = run_mission(FIG4_11, controller="pid", jit=False, stop_time=15.0)
    by_loop = run_mission(FIG4_11, loop=QUAD_LOOP, controller="pid", jit=False, stop_time=15.0)
    scenario = tmp_path / "s.toml"
    scenario.write_text(FIG4_11.read_text() + f'\n[vehicle]\nloop = "{QUAD_LOOP}"\n'
                        'controller = "pid"\n')
    by_scenario = run_mission(scenario, jit=False, stop_time=15.0)
    for s in (by_loop, by_scenario):
        assert s.controller == "pid" and s.loop_file == str(QUAD_LOOP)
        assert s.path_length_flown_m == by_name.path_length_flown_m
        assert s.final_distance_m == by_name.final_distance_m
    assert by_name.loop_file is None


def test_a_loop_files_vehicle_and_gains_are_the_ones_flown(tmp_path):
    """A heavier vehicle and another gain file in the loop file: the plant
    block has the file's mass and the controller the gain file's targets."""
    from toolbox.control.pid import load_pid_targets
    from toolbox.navigation.mission import build_mission, mission_settings, vehicle
    from toolbox.navigation.scenario import load_scenario
    from toolbox.resources import models_dir

    gains = tmp_path / "slow.toml"
    gains.write_text((models_dir() / "control" / "pid.toml").read_text())
    loop = tmp_path / "heavy.toml"
    loop.write_text(QUAD_LOOP.read_text().replace(
        'kind = "pid"                    # gains = "pid" (models/control/pid.toml)',
        f'kind = "pid"\ngains = "{gains}"') + "\n[plant.parameters]\nm = 0.8\n")
    sc = load_scenario(FIG4_11)
    v = vehicle(sc, "pid", loop, jit=False)
    assert v.loop == str(loop) and v.parameters == {"m": 0.8}
    assert dict(zip(v.model.param_names, v.model.p_values()))["m"] == 0.8
    assert v.block.targets == load_pid_targets(str(gains))
    d, _, _ = build_mission(sc, mission_settings(sc), plant="native", jit=False, flown=v)
    assert d.blocks["plant"].p["m"] == 0.8
    heavy = run_mission(FIG4_11, loop=loop, controller="pid", jit=False, stop_time=15.0)
    design = run_mission(FIG4_11, controller="pid", jit=False, stop_time=15.0)
    assert heavy.path_length_flown_m != design.path_length_flown_m


@pytest.mark.parametrize("text, says", [
    ('[vehicle]\nloop = "nowhere.toml"\n', "vehicle.loop: expected a loop file that exists"),
    ('[vehicle]\nloop = "{motor}"\n', "a mission flies the built-in quad-rotor"),
    ('[vehicle]\nloop = "{quad}"\ncontroller = "pi"\n', "no controller 'pi'; the file has "
     "fuzzy, fuzzy_i, pid, lqr"),
])
def test_a_vehicle_that_cannot_fly_is_one_line(tmp_path, capsys, text, says):
    from toolbox.cli import main

    scenario = tmp_path / "s.toml"
    scenario.write_text(FIG4_11.read_text() + "\n" + text.format(
        motor=SCENARIOS.parent / "loops" / "dcmotor.toml", quad=QUAD_LOOP))
    assert main(["mission", "--scenario", str(scenario), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert says in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()


def test_jit_blocks_equal_the_interpreted_ones():
    from toolbox.core import Diagram, Master
    from toolbox.core.library import Constant
    from toolbox.plants import CasadiBlock, build_model

    out = []
    for jit in (False, True):
        d = Diagram()
        d.add(Constant("F", np.array([1.7, 1.5, 1.6, 1.58]), unit="N"),
              CasadiBlock(build_model(), "plant", jit=jit))
        d.connect("F.y", "plant.F")
        out.append(Master(d, 0.01).run(3.0)["plant.pos"])
    np.testing.assert_allclose(out[1], out[0], rtol=0, atol=1e-9)


def test_bad_mission_settings_are_named(tmp_path):
    base = FIG4_11.read_text()
    f = tmp_path / "m.toml"
    f.write_text(base.replace('mode = "spheres"', 'mode = "zigzag"'))
    with pytest.raises(ConfigError, match='m.toml: mission.mode: expected one of "spheres", '
                                          '"stop", "cruise"; given "zigzag"'):
        run_mission(f, jit=False)
    f.write_text(base.replace("radius = 3.0", "radius = -3.0"))
    with pytest.raises(ConfigError, match=r"mission.radius: expected a finite number > 0 \[m\] "
                                          r"\(acceptance-sphere radius\); given -3.0"):
        run_mission(f, jit=False)
    f.write_text(base + "speedy = true\n")
    with pytest.raises(ConfigError, match="mission.speedy: unknown key; the keys here are: "
                                          "radius, mode"):
        run_mission(f, jit=False)
    with pytest.raises(ConfigError, match=r"--radius: expected a finite number > 0 \[m\] "
                                          r"\(acceptance-sphere radius\); given 0"):
        run_mission(FIG4_11, jit=False, radius=0)


@pytest.mark.slow
def test_mission_command_writes_its_outputs(tmp_path, capsys):
    from toolbox.cli import main

    assert main(["mission", "--scenario", str(SCENARIOS / "fig4_18.toml"), "--out",
                 str(tmp_path)]) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    for key in ("reached", "arrival_time_s", "path_length_flown_m", "tracking_error_rms_m",
                "tracking_error_max_m", "min_separation_m", "speed_variation",
                "wait_intervals_s"):
        assert key in s
    assert "real_time_factor" not in s          # wall-clock figures: timing.json
    assert json.loads((tmp_path / "timing.json").read_text())["real_time_factor"] > 1
    for name in ("trajectory.csv", "waypoints.csv", "mission_3d.png", "mission_time.png",
                 "mission_traffic.png"):
        assert (tmp_path / name).is_file()
    assert "reached True" in capsys.readouterr().out


@pytest.mark.slow
def test_head_on_traffic_the_plan_did_not_know_is_re_planned_in_flight():
    """The path is planned with no traffic; an intruder comes head-on, 1 m to
    the left of the line. The sequencer predicts the head-on contact in
    flight, re-plans with the intruder where it is, and the vehicle passes
    it on its right, keeping r_P + r_O apart."""
    from toolbox.control import make_controller
    from toolbox.core import Diagram, Master
    from toolbox.navigation import MovingSphere, plan_path
    from toolbox.navigation.tracking import MovingObstacles, WaypointSequencer
    from toolbox.plants import CasadiBlock, build_model

    start, goal = np.array([0.0, 0.0, 10.0]), np.array([60.0, 0.0, 10.0])
    intruder = MovingSphere((70.0, 1.0, 10.0), (-1.5, 0.0, 0.0), 1.5)
    rp = 1.0
    path = plan_path(start, goal, (), spacing=1.0, margin=0.5)      # no traffic known
    ctrl = make_controller("fuzzy")
    seq = WaypointSequencer("seq", path.waypoints, radius=3.0, mode="spheres", speed=0.9,
                            moving=[intruder], uav_radius=rp, margin=0.5, horizon=10.0,
                            sample_period=5 * ctrl.sample_period,
                            replan={"goal": goal, "obstacles": (), "spacing": 1.0,
                                    "margin": 0.5})
    d = Diagram("head_on")
    d.add(seq, ctrl, CasadiBlock(build_model(), "plant", substeps=10, x0={"pos": start}),
          MovingObstacles("traffic", [intruder]))
    d.connect("seq.ref", "ctrl.ref")
    d.connect("plant.pos", "seq.pos", "ctrl.pos")
    for s in ("vel", "att", "rates"):
        d.connect(f"plant.{s}", f"ctrl.{s}")
    d.connect("ctrl.F", "plant.F")
    d.connect("traffic.pos", "seq.obstacles_pos")
    d.connect("traffic.vel", "seq.obstacles_vel")
    res = Master(d, ctrl.sample_period).run(100.0)
    t, pos = res.time, res["plant.pos"]
    assert len(seq.replans) >= 1
    gap = np.linalg.norm(pos - (np.array(intruder.p0) + t[:, None] * np.array(intruder.velocity)),
                         axis=1) - intruder.radius - rp
    assert gap.min() > 0.0
    # heading +x, right is -y: it swerved right, never left of the line by more
    # than the tracking error
    assert pos[:, 1].min() < -1.0 and pos[:, 1].max() < 0.3
    assert np.linalg.norm(pos[-1] - goal) < 3.0


@pytest.mark.compile
def test_a_static_mission_fuses_whole_with_the_same_flight():
    """With no moving obstacles the sequencer (acceptance spheres, and
    stop-and-go) describes itself to loop fusion: the whole mission runs as
    one compiled loop, and flies the block-by-block flight (the recorded
    signals to 1e-9; the index and hold flags in their own types)."""
    from toolbox.core import Master
    from toolbox.navigation.mission import RECORD, build_mission, mission_settings
    from toolbox.navigation.scenario import load_scenario

    sc = load_scenario("fig4_11")
    for mode in ("spheres", "stop"):
        d, _, T = build_mission(sc, mission_settings(sc, {"mode": mode}), jit=False)
        rec = RECORD + ["seq.index"]
        ref = Master(d, T, fuse=False).run(30.0, record=rec)
        k_ref, x_ref = d.blocks["seq"].k, d.blocks["plant"].x.copy()
        fused = Master(d, T, fuse=True).run(30.0, record=rec)
        assert fused.meta["executor"] == "fused loop"
        # the blocks end where the run ended (Piece.set_state), as block by block
        assert d.blocks["seq"].k == k_ref
        np.testing.assert_allclose(d.blocks["plant"].x, x_ref, rtol=0, atol=1e-9)
        for s in rec:
            assert fused[s].dtype == ref[s].dtype, s
            np.testing.assert_allclose(fused[s].astype(float), ref[s].astype(float),
                                       rtol=0, atol=1e-9, err_msg=s)
        # it moved on through the waypoints (stopping at each, in stop mode)
        assert fused["seq.index"][-1] > (5 if mode == "spheres" else 2)


def test_the_sequencers_settings_are_in_the_fused_loops_content_key():
    """The cached fused mission is found by content: the same scenario and
    settings give the same key, another acceptance radius or mode another."""
    import toolbox.core.fused_loop as fused_loop
    import toolbox.core.fusion as fusion
    from toolbox.core import schedule
    from toolbox.navigation.mission import build_mission, mission_settings
    from toolbox.navigation.scenario import load_scenario

    sc = load_scenario("fig4_11")

    def key(**over):
        d, _, T = build_mission(sc, mission_settings(sc, over), jit=False)
        system, ratios = schedule.runnable(d, T)
        lay = fusion._layout(system, ratios)
        return fusion.content_key(system, lay, T, schedule.superstep(ratios), True,
                                  (fused_loop.__file__,))

    base = key()
    assert base is not None and key() == base
    assert key(radius=1.5) != base and key(mode="stop") != base


@pytest.mark.slow
def test_the_mission_command_flies_fused_with_its_arrival_check(monkeypatch):
    """``run_mission`` stops at the arrival (its ``stop_when``): compiled
    (``TOOLBOX_FUSE=1``) it runs as one fused loop that calls the check at
    every step, and gives the block-by-block mission's figures: the same
    arrival time and status, the flown length to 1e-9 m."""
    from toolbox.core.fused_loop import FusedLoop

    runs = {}
    made = []
    real = FusedLoop.run
    monkeypatch.setattr(FusedLoop, "run",
                        lambda self, *a, **k: made.append(k.get("stop_when")) or
                        real(self, *a, **k))
    for env in ("0", "1"):
        monkeypatch.setenv("TOOLBOX_FUSE", env)
        runs[env] = run_mission("fig4_11", jit=False)
    a, b = runs["0"], runs["1"]
    assert len(made) == 1 and made[0] is not None       # the fused run had the check
    assert a.status == b.status == "stopped" and a.reached and b.reached
    assert a.arrival_time_s == b.arrival_time_s and a.simulated_s == b.simulated_s
    assert abs(a.path_length_flown_m - b.path_length_flown_m) < 1e-9
    assert a.collisions == b.collisions == []
