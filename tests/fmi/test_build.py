"""The FMU builder: FMPy's validator finds no problem; bad specs are refused
with clear errors."""
import zipfile

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from toolbox.errors import FmuError
from toolbox.fmi.build import FmuSpec, Variable, build_fmu
from toolbox.fmi.examples import EXAMPLES, example_spec


@pytest.mark.parametrize("name", list(EXAMPLES))
def test_validator_reports_no_problem(fmus, version, name):
    assert validate_fmu(str(fmus[name, version])) == []


def test_archive_layout_and_description(fmus, version):
    path = fmus["msd", version]
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
    plat = "linux64" if version == 2 else "x86_64-linux"
    assert f"binaries/{plat}/msd.so" in names
    assert "sources/model.c" in names and f"sources/tb_fmi{version}.c" in names
    md = read_model_description(str(path))
    assert float(md.defaultExperiment.stopTime) == 10.0
    assert float(md.defaultExperiment.stepSize) == 0.01
    units = {u.name for u in md.unitDefinitions}
    assert {"N", "m", "m/s", "kg"} <= units
    deps = {u.variable.name: [d.name for d in u.dependencies] for u in md.outputs}
    assert deps == {"x": [], "v": []}


@pytest.mark.compile
@pytest.mark.slow
def test_builds_are_reproducible(tmp_path):
    a = build_fmu(example_spec("lag"), tmp_path / "a.fmu")
    b = build_fmu(example_spec("lag"), tmp_path / "b.fmu")
    assert read_model_description(str(a)).guid == read_model_description(str(b)).guid


def _spec(variables, code="int x;"):
    return FmuSpec("m", variables, code)


@pytest.mark.parametrize("variables,match", [
    ([Variable("a", causality="output"), Variable("a", causality="output")], "declared twice"),
    ([Variable("", causality="output")], "is not allowed"),
    ([Variable("a b", causality="output")], "is not allowed"),
    ([Variable("p", causality="parameter", start=float("nan"))], "not finite"),
    ([Variable("p", causality="parameter")], "needs a start value"),
    ([Variable("y", causality="output", depends_on=("u",))], "not inputs"),
])
def test_bad_variables_are_refused(tmp_path, variables, match):
    with pytest.raises(FmuError, match=match):
        build_fmu(_spec(variables), tmp_path / "m.fmu")
    assert not (tmp_path / "m.fmu").exists()


def test_no_compiler_is_a_clear_error(tmp_path):
    with pytest.raises(FmuError, match="no C compiler 'no-such-cc'.*install gcc"):
        build_fmu(example_spec("lag"), tmp_path / "m.fmu", cc="no-such-cc")


@pytest.mark.compile
@pytest.mark.slow
def test_compile_errors_are_reported_and_leave_no_file(tmp_path):
    spec = example_spec("lag")
    spec.model_c = spec.model_c.replace("return TB_OK;", "return TB_OK", 1)
    with pytest.raises(FmuError, match="compiling FMU 'lag' failed"):
        build_fmu(spec, tmp_path / "m.fmu")
    assert list(tmp_path.iterdir()) == []


def test_fmu_state_can_be_saved_restored_and_serialised(fmus, version):
    """Our wrappers declare canGetAndSetFMUstate: check it through FMPy's own
    classes (an independent importer of the C API)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    path = fmus["msd", version]
    md = read_model_description(str(path))
    folder = extract(str(path))
    cls = FMU2Slave if version == 2 else FMU3Slave
    fmu = cls(guid=md.guid, unzipDirectory=folder,
              modelIdentifier=md.coSimulation.modelIdentifier, instanceName="s")
    fmu.instantiate()
    if version == 2:
        fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    get = fmu.getReal if version == 2 else fmu.getFloat64
    h = 0.01

    def run(t0, n):
        for k in range(n):
            fmu.doStep(t0 + k * h, h)
        return get([vr["x"], vr["v"]])

    run(0.0, 100)
    saved = fmu.getFMUstate() if version == 2 else fmu.getFMUState()
    blob = fmu.serializeFMUstate(saved) if version == 2 else fmu.serializeFMUState(saved)
    first = run(1.0, 50)
    if version == 2:
        fmu.setFMUstate(saved)
    else:
        fmu.setFMUState(saved)
    again = run(1.0, 50)
    restored = fmu.deSerializeFMUstate(blob) if version == 2 else fmu.deserializeFMUState(blob)
    if version == 2:
        fmu.setFMUstate(restored)
    else:
        fmu.setFMUState(restored)
    third = run(1.0, 50)
    assert first == again == third
    fmu.terminate()
    fmu.freeInstance()


@pytest.mark.compile
@pytest.mark.slow
def test_the_model_description_says_when_it_was_generated(tmp_path, monkeypatch):
    """generationDateAndTime (UTC, ISO 8601): now, or SOURCE_DATE_EPOCH for a
    reproducible build; the GUID does not change with it."""
    import datetime as dt

    a = build_fmu(example_spec("lag"), tmp_path / "a.fmu")
    stamp = read_model_description(str(a)).generationDateAndTime
    when = dt.datetime.strptime(stamp, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=dt.UTC)
    assert abs((dt.datetime.now(dt.UTC) - when).total_seconds()) < 600
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    b = build_fmu(example_spec("lag"), tmp_path / "b.fmu", fmi_version=3)
    assert read_model_description(str(b)).generationDateAndTime == "2023-11-14T22:13:20Z"
    c = build_fmu(example_spec("lag"), tmp_path / "c.fmu")
    assert read_model_description(str(c)).guid == read_model_description(str(a)).guid


@pytest.mark.compile
@pytest.mark.slow
def test_one_wrapper_family_builds_every_fmu(fmus, standalone, version, tmp_path):
    """An example, a standalone FMU of another tool's kind and an exported
    CasADi model carry the same wrapper sources (toolbox/fmi/c), and no
    other FMI wrapper."""
    from pathlib import Path

    import toolbox.fmi
    from toolbox.fmi.export import export_fmu
    from toolbox.plants import MODELS

    here = Path(toolbox.fmi.__file__).with_name("c")
    wrapper = (here / f"tb_fmi{version}.c").read_text().replace(
        '#include "tb_common.c"', '#include "tb_common.c.inc"')
    common = (here / "tb_common.c").read_text()
    exported = export_fmu(MODELS["dc_motor"].build(), tmp_path / "motor.fmu", version,
                          model_exchange=True)
    for path in (fmus["lag", version], standalone["bouncing_ball", version], exported):
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            assert zf.read(f"sources/tb_fmi{version}.c").decode() == wrapper
            assert zf.read("sources/tb_common.c.inc").decode() == common
        wrappers = {n for n in names if n.startswith("sources/fmi") and n.endswith(".c")}
        assert wrappers == {f"sources/fmi{version}_stubs.c"}, path


def test_a_co_simulation_only_fmu_refuses_model_exchange(fmus, version, capfd):
    """The builder's CS-only models (no ModelExchange in their description)
    say so when instantiated for model exchange anyway."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Model
    from fmpy.fmi3 import FMU3Model

    path = fmus["gain", version]
    md = read_model_description(str(path))
    assert md.modelExchange is None and md.coSimulation is not None
    cls = FMU2Model if version == 2 else FMU3Model
    guid = md.guid if version == 2 else md.instantiationToken
    fmu = cls(guid=guid, unzipDirectory=extract(str(path)),
              modelIdentifier=md.coSimulation.modelIdentifier, instanceName="g")
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate()
    assert "supports co-simulation only" in capfd.readouterr().out
    fmu.freeLibrary()
