"""The toolbox outside the repository: a wheel built from this tree,
installed into a folder of its own, runs a mission of a packaged scenario
(by name), a step study and an FMU export from a folder that is not the
repository, finding its vehicles, gains and scenarios inside the package."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    wheels = tmp_path_factory.mktemp("wheels")
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w",
                            str(wheels), str(ROOT)], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr[-2000:]
    (wheel,) = wheels.glob("toolbox-*.whl")
    target = tmp_path_factory.mktemp("site")
    inst = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                           "--target", str(target), str(wheel)], capture_output=True, text=True)
    assert inst.returncode == 0, inst.stderr[-2000:]
    return target


def run(target, cwd, *args):
    env = {**os.environ, "PYTHONPATH": str(target)}
    return subprocess.run([sys.executable, "-m", "toolbox.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_the_wheel_runs_outside_the_repository(installed, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(installed)}
    where = subprocess.run([sys.executable, "-c", "import toolbox.resources as r; "
                            "print(r.models_dir()); print(r.studies_dir())"], cwd=tmp_path,
                           env=env, capture_output=True, text=True)
    models, studies = where.stdout.split()
    assert Path(models).is_relative_to(installed) and Path(studies).is_relative_to(installed)
    m = run(installed, tmp_path, "mission", "--scenario", "fig4_11", "--out", "mission")
    assert m.returncode == 0, m.stderr[-2000:]
    assert json.loads((tmp_path / "mission" / "summary.json").read_text())["reached"]
    s = run(installed, tmp_path, "study", "step", "--controller", "pid", "--axis", "z",
            "--out", "step")
    assert s.returncode == 0, s.stderr[-2000:]
    fig = json.loads((tmp_path / "step" / "summary.json").read_text())["figures"]["z"]
    assert fig["overshoot_of_target_percent"] < 5.0
    e = run(installed, tmp_path, "export", "quadrotor", "--out", "q.fmu")
    assert e.returncode == 0, e.stderr[-2000:]
    from fmpy import read_model_description
    assert read_model_description(str(tmp_path / "q.fmu")).coSimulation is not None
    # a name that is not packaged is refused with the list of those that are
    bad = run(installed, tmp_path, "mission", "--scenario", "fig9_99", "--out", "x")
    assert bad.returncode != 0 and "packaged scenarios (by name): fig2_11" in bad.stderr
    assert "Traceback" not in bad.stderr
