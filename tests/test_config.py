"""The configuration layer: every file the toolbox reads refuses bad input
with one line naming the file, the key, what was expected and what was
given (exit status 2 on the command line, no traceback)."""
from __future__ import annotations

import pytest

from toolbox import config
from toolbox.cli import main
from toolbox.config import ConfigError
from toolbox.resources import models_dir, scenario_path

FIG4_11 = scenario_path("fig4_11").read_text()


def _cli_error(capsys, argv):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1, err
    return err


STARTS = "starts = [[15.0, 35.0, 60.0], [30.0, 25.0, 40.0], [20.0, 65.0, 20.0]]"
GOAL = "goal = [90.0, 55.0, 70.0]"
NO_OBSTACLES = FIG4_11[:FIG4_11.index("[[obstacles]]")] + FIG4_11[FIG4_11.index("[mission]"):]

# (scenario text, the message)
SCENARIOS = [
    (NO_OBSTACLES.replace(GOAL, GOAL + "\nobstacles = 5"),
     "obstacles: expected a list of tables; given 5"),
    (FIG4_11.replace(STARTS, "starts = 3"),
     "starts: expected a list of at least 1 lists of 3 finite numbers [m]; given 3"),
    (FIG4_11.replace(STARTS, "start = [true, false, true]"),
     "start: expected a list of 3 finite numbers [m]; given [true, false, true]"),
    (FIG4_11.replace(GOAL, GOAL + "\nplanner = [1, 2]").replace("[planner]", "[planner_]"),
     "planner: expected a table; given [1, 2]"),
    (FIG4_11.replace('mode = "spheres"', 'mode = "spheres"\nstart_index = "abc"'),
     "mission.start_index: expected a whole number >= 0 (which of the scenario's starts to fly "
     'from); given "abc"'),
    (FIG4_11.replace('mode = "spheres"', 'mode = "spheres"\nstart_index = 0.7'),
     "mission.start_index: expected a whole number >= 0 (which of the scenario's starts to fly "
     "from); given 0.7"),
    (FIG4_11.replace("stop_time = 400.0", "stop_time = 1e300"),
     "mission.stop_time: expected a finite number > 0 and <= 36000 [s] (the longest the mission "
     "may take); given 1e+300"),
    (FIG4_11.replace("spacing = 1.0", "spacing = true"),
     "planner.spacing: expected a finite number > 0 [m] (waypoint spacing); given true"),
    (FIG4_11.replace("spacing = 1.0", "spacing = nan"),
     "planner.spacing: expected a finite number > 0 [m] (waypoint spacing); given nan"),
    (FIG4_11.replace('type = "box"', 'type = "cube"'),
     'obstacles[0].type: expected one of "sphere", "cylinder", "capsule", "box"; given "cube"'),
]


@pytest.mark.parametrize("text, message", SCENARIOS, ids=[m for _, m in SCENARIOS])
def test_bad_scenarios_are_one_line_naming_file_key_expected_and_given(tmp_path, capsys, text,
                                                                       message):
    assert text != FIG4_11
    f = tmp_path / "s.toml"
    f.write_text(text)
    for command in ("plan", "mission"):
        err = _cli_error(capsys, [command, "--scenario", str(f), "--out", str(tmp_path / "o")])
        assert err == f"toolbox: error: {f}: {message}\n", err
    assert not (tmp_path / "o").exists()


def test_a_start_index_beyond_the_starts(tmp_path, capsys):
    err = _cli_error(capsys, ["mission", "--scenario", "fig4_11", "--start-index", "3",
                              "--out", str(tmp_path / "o")])
    assert err == f"toolbox: error: {scenario_path('fig4_11')}: mission.start_index: expected " \
                  "one of the 3 starts (0 to 2); given 3\n"
    err = _cli_error(capsys, ["mission", "--scenario", "fig4_11", "--radius", "-1"])
    assert err == "toolbox: error: --radius: expected a finite number > 0 [m] " \
                  "(acceptance-sphere radius); given -1.0\n"


def test_decoding_and_syntax_errors_give_the_line(tmp_path, capsys):
    f = tmp_path / "s.toml"
    lines = FIG4_11.splitlines()
    lines[8] = 'description = "caf\xe9"'
    f.write_bytes("\n".join(lines).encode("latin-1"))
    err = _cli_error(capsys, ["plan", "--scenario", str(f)])
    assert err == f"toolbox: error: {f}, line 9: not UTF-8 text (byte 0xe9); save the file as " \
                  "UTF-8\n"
    lines[8] = "description = "
    f.write_text("\n".join(lines))
    err = _cli_error(capsys, ["plan", "--scenario", str(f)])
    assert err.startswith(f"toolbox: error: {f}, line 9: not valid TOML: ")
    err = _cli_error(capsys, ["plan", "--scenario", str(tmp_path)])
    assert "give a scenario file (.toml), not a folder" in err


def test_gain_files_refuse_booleans_strings_and_unknown_keys(tmp_path, capsys):
    pid = (models_dir() / "control" / "pid.toml").read_text()
    f = tmp_path / "p.toml"
    for edit, message in ((("omega_p = 0.5", "omega_p = true"),
                           "pid.omega_p: expected a finite number > 0 [rad/s] (position loops); "
                           "given true"),
                          (("omega_p = 0.5", 'omega_p = "0.5"'),
                           'pid.omega_p: expected a finite number > 0 [rad/s] (position loops); '
                           'given "0.5"'),
                          (("omega_p = 0.5", "omega_q = 0.5"),
                           "pid.omega_q: unknown key; the keys here are: omega_att, omega_yaw"),
                          (("[pid]", "[pdi]"), "pdi: unknown key; the keys here are: pid")):
        f.write_text(pid.replace(*edit))
        err = _cli_error(capsys, ["study", "step", "--controller", "pid", "--gains", str(f),
                                  "--out", str(tmp_path / "o")])
        assert err.startswith(f"toolbox: error: {f}: {message}"), err
    fuzzy = (models_dir() / "fuzzy" / "seed.toml").read_text()
    f = tmp_path / "g.toml"
    f.write_text(fuzzy.replace("G = 1.2553734375000003", "G = true", 1))
    err = _cli_error(capsys, ["study", "step", "--controller", "fuzzy", "--gains", str(f),
                              "--out", str(tmp_path / "o")])
    assert err == f"toolbox: error: {f}: modules.att_roll.G: expected a finite number >= 0 " \
                  "(unit of the output); given true\n"
    f.write_text(fuzzy.replace("[modules.vel_z]", "[modules.vel_w]"))
    err = _cli_error(capsys, ["study", "step", "--controller", "fuzzy", "--gains", str(f)])
    assert "modules.vel_w: unknown key; the keys here are: pos_x" in err
    assert not (tmp_path / "o").exists()


def test_vehicle_files_through_the_command_line(tmp_path, capsys):
    text = (models_dir() / "quadrotor" / "os4.toml").read_text()
    f = tmp_path / "v.toml"
    f.write_text(text.replace("value = 0.65", "value = true"))
    err = _cli_error(capsys, ["export", "quadrotor", "--vehicle", str(f), "--out",
                              str(tmp_path / "q.fmu")])
    assert err == f"toolbox: error: {f}: params.m.value: expected a finite number > 0 [kg]; " \
                  "given true\n"
    assert not (tmp_path / "q.fmu").exists()


def test_numbers_never_take_booleans_nor_fractions_for_whole_numbers():
    whole = config.Number(integer=True, min=0)
    assert whole.check(3, "f", "k") == 3
    for bad in (True, False, 0.7, 3.0, "3", None, [3]):
        with pytest.raises(ConfigError, match="f: k: expected a whole number >= 0; given "):
            whole.check(bad, "f", "k")
    real = config.Number("m", gt=0)
    assert real.check(2, "f", "k") == 2.0 and isinstance(real.check(2, "f", "k"), float)
    for bad in (True, float("inf"), float("nan"), 0, -1.0):
        with pytest.raises(ConfigError):
            real.check(bad, "f", "k")


def test_a_dataclass_is_its_own_schema():
    from toolbox.control.lqr import LQR_UNITS, LqrWeights

    schema = config.schema_of(LqrWeights)
    assert set(schema.fields) == set(LQR_UNITS) and LQR_UNITS["integral_max"] == "m s"
    assert config.build(LqrWeights, schema.check({"pos_max": 2}, "f", "lqr")) == \
        LqrWeights(pos_max=2.0)
    with pytest.raises(ConfigError, match=r"f: lqr.vel_max: expected a finite number > 0 "
                                          r"\[m/s\] \(velocity\); given -1"):
        schema.check({"vel_max": -1}, "f", "lqr")
