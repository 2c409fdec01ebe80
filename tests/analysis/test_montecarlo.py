"""The Monte Carlo study: draws from the documented distributions, each
flight's figures equal to the same flight flown alone without fusion and
worked out by hand, failures classified, reruns identical, bad study files
refused with the key."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from toolbox.analysis import montecarlo
from toolbox.analysis.metrics import step_metrics
from toolbox.analysis.montecarlo import default_study, draw, montecarlo_study
from toolbox.cli import main
from toolbox.config import ConfigError
from toolbox.core import Master
from toolbox.errors import ToolboxError
from toolbox.loops import load_loop, loop_diagram
from toolbox.plants import MODELS

STUDY = default_study().read_text()
DCMOTOR = default_study().parent / "loops" / "dcmotor.toml"


def _study(tmp_path, *edits, name="mc.toml"):
    text = STUDY
    for a, b in edits:
        assert a in text, a
        text = text.replace(a, b)
    path = tmp_path / name
    path.write_text(text)
    return path


def test_the_draws_follow_the_study_file(tmp_path):
    loop = load_loop(default_study())
    mc = loop.montecarlo
    nominal = MODELS["quadrotor"].nominal("os4")
    flights = draw(loop, 20000)
    for name, spec in mc["parameters"].items():
        v = np.array([f["drawn"][name] for f in flights])
        assert v.min() >= spec["low"] and v.max() <= spec["high"]
        n, a, b = len(v), spec["low"], spec["high"]        # a uniform law's mean and spread
        assert abs(v.mean() - (a + b) / 2) < 3 * (b - a) / math.sqrt(12 * n)
        assert v.std() == pytest.approx((b - a) / math.sqrt(12), rel=0.03)
        for f in flights[:50]:                              # a factor on the design values
            for p in spec["scales"]:
                assert f["parameters"][p] == nominal[p] * f["drawn"][name]
    for f in flights[:50]:                                  # the wind: magnitude and direction
        fx, fy, fz = f["force"]
        assert math.hypot(fx, fy) == pytest.approx(f["drawn"]["force"], rel=1e-12)
        assert fz == 0 and 0 <= f["drawn"]["direction"] <= 2 * math.pi
        assert math.atan2(fy, fx) % (2 * math.pi) == pytest.approx(
            f["drawn"]["direction"], abs=1e-9) or f["drawn"]["force"] == 0
        assert f["noise"] == mc["noise"] and 0 <= f["seed"] < 2 ** 31
    assert draw(loop, 20000) == flights
    assert draw(loop, 10, seed=2) != flights[:10]


def test_a_normal_law_is_clipped_to_its_bounds(tmp_path):
    path = _study(tmp_path, ('mass = { dist = "uniform", low = 0.7, high = 1.3,',
                             'mass = { dist = "normal", mean = 1.0, std = 0.2, low = 0.7, '
                             'high = 1.3,'))
    v = np.array([f["drawn"]["mass"] for f in draw(load_loop(path), 20000)])
    assert v.min() == 0.7 and v.max() == 1.3
    # the share clipped at each bound: P(Z > 1.5) = 0.0668 for a standard normal
    tail = 0.5 * math.erfc(1.5 / math.sqrt(2))
    for share in ((v == 0.7).mean(), (v == 1.3).mean()):
        assert share == pytest.approx(tail, abs=4 * math.sqrt(tail * (1 - tail) / len(v)))


@pytest.mark.compile
def test_a_flight_equals_the_same_flight_flown_alone(tmp_path):
    """Flight 3 of the batch (its vehicle, wind and noise seeds) flown alone
    through the master without fusion: the same response; its figures
    worked out by hand from that response."""
    path = _study(tmp_path, ("duration = 15.0", "duration = 6.0"))
    loop = load_loop(path)
    flights = draw(loop, 8)
    batch = montecarlo._on_one_loop(loop, "pid", flights, 0.02)
    row = montecarlo.flight_figures(loop, batch[3])
    d, _, targets, _ = loop_diagram(loop, "pid", flights[3])
    res = Master(d, loop.step, fuse=False).run(6.0)
    pos, att, F = res["plant.pos"], res["plant.att"], res["plant.thrust"]
    np.testing.assert_allclose(np.column_stack([batch[3].y[o] for o in "xyz"]), pos,
                               rtol=0, atol=1e-12)
    figs = [step_metrics(res.time, pos[:, k], 0.0, targets[o]) for k, o in enumerate("xyz")]
    assert row["overshoot_of_target_percent"] == pytest.approx(
        max(m["overshoot_of_target_percent"] for m in figs), abs=1e-9)
    assert row["iae"] == pytest.approx(sum(m["iae"] for m in figs), rel=1e-12)
    assert row["peak_tilt_rad"] == pytest.approx(np.abs(att[:, :2]).max(), abs=1e-12)
    hover = flights[3]["parameters"]["m"] * MODELS["quadrotor"].nominal("os4")["g"] / 4
    effort = np.trapezoid(((F - hover) ** 2).sum(axis=1), res.time)
    assert row["control_effort_N2s"] == pytest.approx(effort, rel=1e-9)
    assert flights[3]["force"] != [0.0, 0.0, 0.0]


def test_failures_are_classified(tmp_path):
    path = _study(tmp_path, ("duration = 15.0", "duration = 4.0"),
                  ("peak_tilt_rad = 1.2", "peak_tilt_rad = 0.05"))
    loop = load_loop(path)
    rows = montecarlo._chunk((str(path), "lqr", draw(loop, 4), 0.02))
    # 4 s is too short to settle a 10 m step; every flight tilts past 0.05 rad
    for r in rows:
        assert montecarlo._reasons(r, loop, loop.montecarlo["failure"]) == [
            "not settled", "peak_tilt_rad above 0.05"]
        assert math.isnan(r["figures"]["settling_to_target_s"])


@pytest.mark.slow
def test_the_command_writes_the_study_and_reruns_are_identical(tmp_path, capsys):
    args = ["study", "montecarlo", "--samples", "12", "--controllers", "pid,lqr", "--seed", "3"]
    assert main(args + ["--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert "12 flights per controller, seed 3" in out and "pid: failed" in out
    assert main(args + ["--out", str(tmp_path / "b")]) == 0
    a, b = ((tmp_path / x / "summary.json").read_bytes() for x in "ab")
    assert a == b
    s = json.loads(a)
    assert set(s["controllers"]) == {"pid", "lqr"} and s["samples"] == 12
    pid = s["controllers"]["pid"]
    per = {f"{o}.{m}" for o in "xyz" for m in montecarlo.PER_OUTPUT}
    assert 0 <= pid["failure_rate"] <= 1 and set(pid["percentiles"]) == per | set(
        montecarlo.ACROSS) | {"control_effort_N2s", "peak_tilt_rad", "time_in_saturation_s"}
    p = pid["percentiles"]["settling_to_target_s"]
    assert p["p5"] <= p["p50"] <= p["p95"]
    rows = (tmp_path / "a" / "flights.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 12
    for f in ("metrics.png", "worst.png"):
        assert (tmp_path / "a" / f).stat().st_size > 10_000


@pytest.mark.parametrize("edit, message", [
    (('mass = { dist = "uniform", low = 0.7, high = 1.3,',
      'mass = { dist = "uniform", low = 1.3, high = 0.7,'),
     "montecarlo.parameters.mass: expected low <= high; given low 1.3, high 0.7"),
    (('mass = { dist = "uniform", low = 0.7, high = 1.3,',
      'mass = { dist = "normal", low = 0.7, high = 1.3, mean = 1.0,'),
     "montecarlo.parameters.mass: expected mean and std for a normal distribution; given no std"),
    (("samples = 1000", "samples = 10.5"),
     "montecarlo.samples: expected a whole number >= 1 and <= 1e+06; given 10.5"),
    (('mass = { dist = "uniform"', 'mass = { dist = "beta"'),
     'montecarlo.parameters.mass.dist: expected one of "uniform", "normal"; given "beta"'),
    (('scales = ["m"]', 'scales = ["mass"]'),
     'montecarlo.parameters.mass.scales: expected parameters of the quadrotor model: '),
    (('low = 0.7, high = 1.3, scales = ["m"]', 'low = 0.0, high = 1.3, scales = ["m"]'),
     "montecarlo.parameters.mass.low: expected a factor > 0; given 0"),
    (("pos = 0.02     # m", "gps = 0.02"),
     'montecarlo.noise.gps: expected a measured output of a built-in model: pos, vel, att, '
     'rates; given "gps"'),
])
def test_bad_study_files_name_the_key(tmp_path, edit, message):
    path = _study(tmp_path, edit)
    with pytest.raises(ConfigError) as e:
        load_loop(path)
    assert str(e.value).startswith(f"{path}: {message}")


def test_a_disturbance_needs_a_model_with_a_disturbance_input(tmp_path):
    path = tmp_path / "motor.toml"
    path.write_text(DCMOTOR.read_text() + "[montecarlo.disturbance]\n"
                    "force = { low = 0.0, high = 1.0 }\ndirection = { low = 0.0, high = 1.0 }\n")
    with pytest.raises(ConfigError, match="montecarlo.disturbance: a steady force needs a "
                                          "built-in model with a disturbance input"):
        load_loop(path)


def test_a_limit_on_a_figure_the_flights_lack_is_refused_before_they_fly(tmp_path):
    path = _study(tmp_path, ("peak_tilt_rad = 1.2", "peak_roll_rad = 1.2"))
    with pytest.raises(ConfigError, match=r"montecarlo\.failure\.above\.peak_roll_rad: expected "
                                          r"a figure of a flight: x\.settling_to_target_s, "):
        montecarlo_study(path, tmp_path / "out", samples=2, controllers=["pid"], workers=1,
                         progress=False)
    assert not (tmp_path / "out").exists()


def test_noise_on_a_plant_of_generic_controllers_is_refused(tmp_path):
    """The built-in DC motor's controllers are generic kinds, which take no
    sensor noise (only a model's own controllers have the noise blocks)."""
    path = tmp_path / "motor.toml"
    path.write_text('[plant]\nbuiltin = "dc_motor"\ninputs = ["V"]\noutputs = ["w"]\n'
                    'step = 0.001\n[controllers.pi]\nkind = "pid"\nperiod = 0.01\nkp = 1.0\n'
                    'ki = 2.0\n[step]\nsize = 1.0\nduration = 1.0\n[montecarlo]\nsamples = 2\n'
                    '[montecarlo.noise]\nw = 0.01\n')
    with pytest.raises(ConfigError, match="montecarlo.noise: sensor noise and a steady "
                                          "disturbance reach a built-in model's own controllers"):
        load_loop(path)
    flight = {"name": "noisy", "parameters": {}, "noise": {"w": 0.01}, "seed": 3}
    path.write_text(path.read_text().split("[montecarlo]")[0])
    with pytest.raises(ToolboxError, match="controller 'pi' is a generic pid: a steady "
                                           "disturbance and sensor noise reach only"):
        loop_diagram(load_loop(path), "pi", flight)


def test_every_figure_is_drawn_with_its_unit():
    """The box plots' units: a figure's by its name, an IAE in the outputs'
    unit times s (the quad-rotor's positions in m; the motor's speed in rad/s
    gives rad), the ports of a built-in model by their elements' names."""
    from toolbox.loops import port_units

    quad, motor = load_loop(default_study()), load_loop(DCMOTOR)
    assert (port_units(quad)["x"], port_units(quad)["F"]) == ("m", "N")
    assert [montecarlo._unit(quad, m) for m in (
        "settling_to_target_s", "overshoot_of_target_percent", "iae", "z.steady_state_error",
        "control_effort_N2s", "peak_tilt_rad")] == ["s", "%", "m s", "m", "N2 s", "rad"]
    assert [montecarlo._unit(motor, m) for m in ("w.iae", "saturation_s.V")] == ["rad", "s"]
