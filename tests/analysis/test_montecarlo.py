"""The Monte Carlo study: draws from the documented distributions, each
flight's figures equal to the same flight run block by block, failures
classified, reruns identical, bad study files refused with the key."""
from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from toolbox.analysis.metrics import step_metrics
from toolbox.analysis.montecarlo import _diagram, draw, load_study, run_chunk
from toolbox.cli import main
from toolbox.config import ConfigError
from toolbox.core import Master
from toolbox.resources import studies_dir

STUDY = (studies_dir() / "montecarlo.toml").read_text()


def test_the_draws_follow_the_study_file():
    s = load_study()
    d = draw(replace(s, samples=20000))
    for name, spec in s.parameters.items():
        v = d[name]
        assert v.min() >= spec["low"] and v.max() <= spec["high"]
        if spec["dist"] == "uniform":        # mean and spread of a uniform law, 3 sigma
            n, a, b = len(v), spec["low"], spec["high"]
            assert abs(v.mean() - (a + b) / 2) < 3 * (b - a) / math.sqrt(12 * n)
            assert v.std() == pytest.approx((b - a) / math.sqrt(12), rel=0.03)
    again = draw(replace(s, samples=20000))
    assert all(np.array_equal(d[k], again[k]) for k in d)
    assert not np.array_equal(draw(s, seed=2)["mass"], draw(s)["mass"][:s.samples])


@pytest.mark.compile
def test_a_flight_equals_the_same_flight_block_by_block():
    """Flight 3 of the batch (its mass, inertia, wind and noise seeds) flown
    alone through the master without fusion: the same figures."""
    s = replace(load_study(), stop=6.0)
    draws = draw(s, n=8)
    (row,) = [r for r in run_chunk(("pid", s, draws, list(range(8)), True)) if r["flight"] == 3]
    d, ref, p = _diagram("pid", s)
    plant = d.blocks["plant"]
    plant.set_param("m", p["m"] * draws["mass"][3])
    for k in ("Ixx", "Iyy", "Izz"):
        plant.set_param(k, p[k] * draws["inertia"][3])
    f, a = draws["wind_force"][3], draws["wind_direction"][3]
    d.blocks["wind"].value = np.array([f * math.cos(a), f * math.sin(a), 0.0])
    for k, q in enumerate(q for q in d.blocks if q.startswith("noise_")):
        d.blocks[q].seed = int(draws["noise_seed"][3]) * 10 + k
    res = Master(d, s.step, fuse=False).run(s.stop)
    np.testing.assert_allclose(np.array(row["response"]["pos"]), res["plant.pos"], rtol=0,
                               atol=1e-12)
    figs = [step_metrics(res.time, res["plant.pos"][:, k], 0.0, ref[k]) for k in range(3)]
    assert row["overshoot_of_target_percent"] == pytest.approx(max(m["overshoot_of_target_percent"] for m in figs),
                                                     abs=1e-9)
    assert row["iae_m_s"] == pytest.approx(sum(m["iae"] for m in figs), rel=1e-12)
    assert row["peak_tilt_rad"] == pytest.approx(np.abs(res["plant.att"][:, :2]).max(),
                                                 abs=1e-12)


def test_failures_are_classified():
    s = load_study()
    strict = replace(s, stop=4.0, failure={**s.failure, "max_tilt": 0.05})
    rows = run_chunk(("lqr", strict, draw(strict, n=4), list(range(4)), False))
    # 4 s is too short to settle a 10 m step; every flight tilts past 0.05 rad
    assert all(r["failed"] and set(r["reasons"]) == {"not settled", "tumbling"} for r in rows)
    assert all(math.isnan(r["settling_to_target_s"]) for r in rows)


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
    assert 0 <= pid["failure_rate"] <= 1 and set(pid["percentiles"]) == {
        "settling_to_target_s", "overshoot_of_target_percent", "iae_m_s", "peak_tilt_rad", "effort_N2s"}
    p = pid["percentiles"]["settling_to_target_s"]
    assert p["p5"] <= p["p50"] <= p["p95"]
    rows = (tmp_path / "a" / "flights.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 12
    for f in ("metrics.png", "worst.png"):
        assert (tmp_path / "a" / f).stat().st_size > 10_000


@pytest.mark.parametrize("edit, message", [
    (('mass = { dist = "uniform", low = 0.7, high = 1.3 }',
      'mass = { dist = "uniform", low = 1.3, high = 0.7 }'),
     "montecarlo.parameters.mass: expected low <= high; given low 1.3, high 0.7"),
    (('mass = { dist = "uniform", low = 0.7, high = 1.3 }',
      'mass = { dist = "normal", low = 0.7, high = 1.3, mean = 1.0 }'),
     "montecarlo.parameters.mass: expected mean and std for a normal distribution; given no std"),
    (("samples = 1000", "samples = 10.5"),
     "montecarlo.samples: expected a whole number >= 1 and <= 1e+06; given 10.5"),
    (('mass = { dist = "uniform"', 'mass = { dist = "beta"'),
     'montecarlo.parameters.mass.dist: expected one of "uniform", "normal"; given "beta"'),
])
def test_bad_study_files_name_the_key(tmp_path, edit, message):
    f = tmp_path / "mc.toml"
    assert edit[0] in STUDY
    f.write_text(STUDY.replace(*edit))
    with pytest.raises(ConfigError, match="mc.toml: " + message.replace("(", r"\(")
                       .replace(")", r"\)").replace("[", r"\[").replace("+", r"\+")):
        load_study(f)
