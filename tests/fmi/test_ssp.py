"""SSP: a system of FMUs written by the toolbox validates against the SSP
schema, is read by FMPy and pyssp-standard, and simulates back to the same
result; hand-written SSDs with transformations, unit conversions and
parameter bindings give the results those imply."""
import zipfile

import numpy as np
import pytest
from lxml import etree

from toolbox.cli import main
from toolbox.core import Diagram, Master
from toolbox.core.library import Constant
from toolbox.errors import FmuError
from toolbox.fmi import FmuBlock
from toolbox.fmi.ssp import NS, load_ssp, to_ssp


@pytest.fixture
def chain(fmus):
    d = Diagram("chain")
    d.add(FmuBlock(fmus["gain", 2], "gain", {"k": 2.0}), FmuBlock(fmus["lag", 3], "lag",
                                                                   {"T": 0.5}))
    d.connect("gain.y", "lag.u")
    d.expose_input("u", "gain.u", default=1.5)
    d.expose_output("y", "lag.y")
    yield d
    for b in d.blocks.values():
        if hasattr(b, "close"):
            b.close()


def test_an_ssp_of_two_fmus_round_trips(chain, tmp_path, capsys):
    path = to_ssp(chain, tmp_path / "chain.ssp", stop_time=3.0)
    with zipfile.ZipFile(path) as zf:
        assert set(zf.namelist()) == {"SystemStructure.ssd", "resources/gain.fmu",
                                      "resources/lag.fmu"}
        zf.extract("SystemStructure.ssd", tmp_path)
    from fmpy.ssp.ssd import read_ssd, validate_tree

    validate_tree(etree.parse(str(tmp_path / "SystemStructure.ssd")).getroot(),
                  "SystemStructureDescription.xsd")       # the SSP 1.0 schema
    ssd = read_ssd(str(path))                              # FMPy reads it (and validates)
    assert [e.name for e in ssd.system.elements] == ["gain", "lag"]
    assert {(c.startElement, c.startConnector, c.endElement, c.endConnector)
            for c in ssd.system.connections} == {("gain", "y", "lag", "u"),
                                                 (None, "u", "gain", "u"),
                                                 ("lag", "y", None, "y")}
    from pyssp_standard.ssd import SSD

    with SSD(tmp_path / "SystemStructure.ssd") as s:       # and pyssp-standard
        assert s.name == "chain" and len(s.connections()) == 3
    ours = Master(chain, 0.01).run(3.0)
    system = load_ssp(path)
    back = Master(system.diagram, system.step).run(system.stop_time)
    system.close()
    np.testing.assert_allclose(back["lag.y"], ours["lag.y"], rtol=0, atol=1e-12)
    assert main(["ssp", "simulate", str(path), "--out", str(tmp_path / "r.csv")]) == 0
    rows = np.genfromtxt(tmp_path / "r.csv", delimiter=",", names=True)
    np.testing.assert_allclose(rows["lagy"], ours["lag.y"], rtol=0, atol=1e-12)
    # the lag of 2 x 1.5 with T = 0.5 s
    np.testing.assert_allclose(ours["lag.y"][-1], 3.0 * (1 - np.exp(-6.0)), rtol=1e-3)


SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="{ssc}" xmlns:ssd="{ssd}" xmlns:ssv="{ssv}"
    version="1.0" name="handmade">
  <ssd:System name="root">
    <ssd:ParameterBindings>
      <ssd:ParameterBinding source="resources/params.ssv"/>
    </ssd:ParameterBindings>
    <ssd:Elements>
      <ssd:Component name="gain" source="resources/gain.fmu">
        <ssd:Connectors>
          <ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="y" kind="output"><ssc:Real unit="km"/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
          <ssv:ParameterSet version="1.0" name="g"><ssv:Parameters>
            <ssv:Parameter name="k"><ssv:Real value="0.5"/></ssv:Parameter>
          </ssv:Parameters></ssv:ParameterSet>
        </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="lag" source="resources/lag.fmu">
        <ssd:Connectors>
          <ssd:Connector name="u" kind="input"><ssc:Real unit="m"/></ssd:Connector>
          <ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
      <ssd:Component name="one" source="resources/gain.fmu">
        <ssd:Connectors>
          <ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="one" startConnector="y" endElement="gain" endConnector="u">
        <ssc:LinearTransformation factor="2" offset="1"/>
      </ssd:Connection>
      <ssd:Connection startElement="gain" startConnector="y" endElement="lag" endConnector="u"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:Units>
    <ssc:Unit name="km"><ssc:BaseUnit m="1" factor="1000"/></ssc:Unit>
    <ssc:Unit name="m"><ssc:BaseUnit m="1"/></ssc:Unit>
  </ssd:Units>
  <ssd:DefaultExperiment startTime="0" stopTime="20"/>
</ssd:SystemStructureDescription>
"""
SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="{ssv}" version="1.0" name="p"><ssv:Parameters>
  <ssv:Parameter name="lag.T"><ssv:Real value="2.0"/></ssv:Parameter>
  <ssv:Parameter name="one.k"><ssv:Real value="0.0"/></ssv:Parameter>
</ssv:Parameters></ssv:ParameterSet>
"""


def _handmade(tmp_path, fmus, ssd=SSD, extra=None):
    p = tmp_path / "handmade.ssp"
    with zipfile.ZipFile(p, "w") as zf:
        zf.writestr("SystemStructure.ssd", ssd.format(**NS))
        zf.writestr("resources/params.ssv", SSV.format(**NS))
        zf.write(fmus["gain", 2], "resources/gain.fmu")
        zf.write(fmus["lag", 2], "resources/lag.fmu")
        for k, v in (extra or {}).items():
            zf.writestr(k, v)
    return p


def test_transformations_units_and_parameter_bindings(tmp_path, fmus):
    """one.y = 0 (k = 0 from the .ssv); gain.u = 2 * 0 + 1 = 1; gain.y = 0.5
    (k inline) in km is 500 m into the lag (T = 2 s from the .ssv)."""
    system = load_ssp(_handmade(tmp_path, fmus))
    assert system.stop_time == 20.0
    res = Master(system.diagram, 0.01).run(20.0)
    system.close()
    t = res.time
    np.testing.assert_allclose(res["lag.y"], 500.0 * (1 - np.exp(-t / 2.0)), rtol=1e-6,
                               atol=1e-6)


@pytest.mark.parametrize("edit,match", [
    (("<ssd:Elements>", "<ssd:Elements><ssd:System name='inner'/>"),
     "nested system 'inner' is not supported"),
    (('<ssc:LinearTransformation factor="2" offset="1"/>',
      '<ssc:BooleanMappingTransformation><ssc:MapEntry source="true" target="false"/>'
      '</ssc:BooleanMappingTransformation>'), "BooleanMappingTransformation is not supported"),
    (('source="resources/lag.fmu"', 'source="../../lag.fmu"'), "is not an FMU of the archive"),
    (('<ssc:Real unit="m"/>', '<ssc:Real unit="s"/>'), "units 'km' and 's' are of different"),
    (("<ssd:Units>", "<ssd:Uniits>"), "Failed to validate"),
])
def test_bad_ssps_are_clear_errors(tmp_path, fmus, edit, match):
    ssd = SSD.replace(*edit)
    if "Uniits" in ssd:
        ssd = ssd.replace("</ssd:Units>", "</ssd:Uniits>")
    with pytest.raises(FmuError, match=match):
        load_ssp(_handmade(tmp_path, fmus, ssd))


def test_an_unsafe_archive_is_refused(tmp_path, fmus):
    with pytest.raises(FmuError, match="zip-slip"):
        load_ssp(_handmade(tmp_path, fmus, extra={"../evil.txt": "x"}))
    assert not (tmp_path.parent / "evil.txt").exists()


def test_a_diagram_with_python_blocks_is_refused(chain):
    chain.add(Constant("c", 1.0))
    with pytest.raises(FmuError, match=r"holds blocks that are not FMUs \(c\)"):
        to_ssp(chain, "never.ssp")


@pytest.mark.compile
@pytest.mark.slow
def test_the_mission_system_exports_and_flies_as_its_fmus(tmp_path):
    """The exported SSP flies the fuzzy climb to its reference in our master
    and in FMPy's simulate_ssp, which gives the system's own inputs 0: the
    reference is a component (its parameters ref_x, ref_y, ref_z), so FMPy
    flies it too (at FMPy's one step for every FMU, the controller's 10 ms,
    and its own coupling order: close to ours, not equal)."""
    import fmpy.ssp.simulation as fmpy_ssp

    path = tmp_path / "quad.ssp"
    assert main(["ssp", "export", "--out", str(path)]) == 0
    system = load_ssp(path)
    res = Master(system.diagram, system.step).run(10.0, record=["plant.pos[2]", "ctrl.F[0]"])
    ref_z = system.diagram.blocks["reference"].p["ref_z"]
    system.close()
    assert system.step == 1e-3 and ref_z == 10.0
    # the fuzzy climb towards 10 m, no overshoot (the native loop's figures)
    z = res["plant.pos[2]"]
    assert 8.5 < z[-1] < 10.0 and z.max() <= 10.0
    theirs = fmpy_ssp.simulate_ssp(str(path), stop_time=10.0, step_size=0.01)
    z_fmpy = theirs["plant.pos[2]"] if "plant.pos[2]" in theirs.dtype.names else theirs["z"]
    assert 8.5 < z_fmpy[-1] < 10.0 and abs(z_fmpy[-1] - z[-1]) < 0.3


@pytest.mark.parametrize("edit,match", [
    (('stopTime="20"', 'stopTime="1e300"'), r'stopTime="1e300" is not a finite time of at most'),
    (('stopTime="20"', 'stopTime="soon"'), r'Failed to validate|stopTime="soon" is not'),
    (('<ssv:Real value="0.5"/>', '<ssv:Real value="NaN"/>'), "'NaN', which is not a finite"),
    (('<ssv:Real value="0.5"/>', '<ssv:Real value="INF"/>'), "'INF', which is not a finite"),
    (('<ssv:Real value="0.5"/>', '<ssv:Real value="half"/>'), "'half', which is not a number"),
    (('<ssv:Real value="0.5"/>', '<ssv:Boolean value="maybe"/>'),
     "'maybe', which is not true, false, 1 or 0"),
    (('<ssv:Real value="0.5"/>', '<ssv:Integer value="2.5"/>'), "'2.5', which is not a whole"),
])
def test_ssd_times_and_ssv_values_are_checked_by_type(tmp_path, fmus, edit, match):
    with pytest.raises(FmuError, match=match):
        load_ssp(_handmade(tmp_path, fmus, SSD.replace(*edit)))


@pytest.mark.compile
@pytest.mark.slow
def test_an_ssp_carries_the_algebraic_loop_settings(fmus, tmp_path):
    """A summing junction and a gain FMU in a loop (e = r - k e): the SSD
    holds the toolbox's annotation (the SSP 1.0 schema and FMPy's reader
    accept it), ``ssp simulate`` solves the loop with it, to e = r / (1 + k);
    without it the loop is refused."""
    from toolbox.fmi.examples import build_example

    d = Diagram("loop")
    d.add(FmuBlock(build_example("sum2", tmp_path, 2), "s"),
          FmuBlock(fmus["gain", 2], "g", {"k": 0.25}))
    d.connect("g.y", "s.u2")
    d.connect("s.y", "g.u")
    d.expose_input("r", "s.u1", default=2.0)
    d.expose_output("e", "s.y")
    try:
        setting = {"method": "fixed-point", "tolerance": 1e-12, "max_iterations": 80,
                   "relaxation": 0.9}
        path = to_ssp(d, tmp_path / "loop.ssp", stop_time=0.5, algebraic=setting)
        plain = to_ssp(d, tmp_path / "plain.ssp", stop_time=0.5)
    finally:
        for b in d.blocks.values():
            b.close()
    from fmpy.ssp.ssd import read_ssd

    read_ssd(str(path))                                    # FMPy reads it (and validates)
    system = load_ssp(path)
    try:
        assert system.algebraic == {**setting, "jacobian": "auto"}
    finally:
        system.close()
    out = tmp_path / "r.csv"
    assert main(["ssp", "simulate", str(path), "--out", str(out)]) == 0
    rows = np.genfromtxt(out, delimiter=",", names=True)
    np.testing.assert_allclose(rows["sy"], 2.0 / 1.25, rtol=1e-10)
    assert main(["ssp", "simulate", str(plain)]) == 2
