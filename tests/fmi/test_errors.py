"""Each way an FMU can be bad gets an FmuError that names the file, the FMI
call and the status; a failing run keeps its partial result."""
import zipfile

import numpy as np
import pytest

from toolbox.core import Diagram, Master
from toolbox.errors import FmuError
from toolbox.fmi import FmuBlock, extract_fmu

MD2 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="{version}" modelName="m" guid="{{1}}">
  {interface}
  <ModelVariables>
    <ScalarVariable name="y" valueReference="0" causality="output"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="1"/></Outputs></ModelStructure>
</fmiModelDescription>
"""


def _zip(path, members):
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return path


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(FmuError, match="does not exist"):
        FmuBlock(tmp_path / "nope.fmu")
    with pytest.raises(FmuError, match="is not a file"):
        FmuBlock(tmp_path)


def test_not_a_zip(tmp_path):
    p = tmp_path / "text.fmu"
    p.write_text("hello")
    with pytest.raises(FmuError, match="'.*text.fmu' is not a zip archive") as info:
        FmuBlock(p)
    assert info.value.path == str(p)


def test_no_model_description(tmp_path):
    p = _zip(tmp_path / "empty.fmu", {"readme.txt": "x"})
    with pytest.raises(FmuError, match="no modelDescription.xml"):
        FmuBlock(p)


def test_malformed_model_description(tmp_path):
    p = _zip(tmp_path / "bad.fmu", {"modelDescription.xml": "<fmiModelDescription"})
    with pytest.raises(FmuError, match="modelDescription.xml could not be read"):
        FmuBlock(p)


def test_unsupported_fmi_version(tmp_path):
    md = MD2.format(version="1.0", interface="").replace('guid="{1}"', 'guid="{1}" modelIdentifier="m"')
    p = _zip(tmp_path / "old.fmu", {"modelDescription.xml": md})
    with pytest.raises(FmuError, match="FMI 1.0 FMU; the toolbox runs FMI 2.0 and 3.0"):
        FmuBlock(p)


def test_an_interface_the_fmu_lacks_is_refused(tmp_path):
    md = MD2.format(version="2.0", interface='<ModelExchange modelIdentifier="m"/>')
    p = _zip(tmp_path / "me.fmu", {"modelDescription.xml": md})
    with pytest.raises(FmuError, match=r"has no co-simulation interface \(it offers model "
                                       r"exchange\); choose interface='me'"):
        FmuBlock(p, interface="cs")


def test_no_binary_for_this_platform(tmp_path, fmus):
    src = fmus["lag", 2]
    p = tmp_path / "nobin.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(p, "w") as zout:
        for info in zin.infolist():
            if not info.filename.startswith("binaries/"):
                zout.writestr(info, zin.read(info))
    with pytest.raises(FmuError, match=r"no binary for this platform \(linux64\)"):
        FmuBlock(p)


def test_zip_slip_is_refused_and_nothing_is_written_outside(tmp_path):
    p = _zip(tmp_path / "slip.fmu", {"modelDescription.xml": "x", "../../evil.txt": "owned"})
    dest = tmp_path / "a" / "b"
    with pytest.raises(FmuError, match="zip-slip"):
        extract_fmu(p, dest)
    assert not (tmp_path / "evil.txt").exists()
    with pytest.raises(FmuError, match="zip-slip"):
        FmuBlock(p)


def test_absolute_member_path_is_refused(tmp_path):
    p = _zip(tmp_path / "abs.fmu", {"/etc/evil": "x"})
    with pytest.raises(FmuError, match="outside the extraction folder"):
        extract_fmu(p, tmp_path / "out")


def test_archive_that_expands_beyond_the_limit_is_refused(tmp_path):
    p = tmp_path / "bomb.fmu"
    with zipfile.ZipFile(p, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("modelDescription.xml", "x")
        zf.writestr("big.bin", b"\0" * (4 << 20))    # 4 MiB of zeros: a few kB zipped
    assert p.stat().st_size < 100_000
    with pytest.raises(FmuError, match="would expand to .* more than the limit"):
        extract_fmu(p, max_bytes=1 << 20)


@pytest.mark.parametrize("status,label", [(3, "error"), (2, "discard")])
def test_do_step_failure_stops_the_run_keeps_results_and_frees(fmus, version, status, label):
    blk = FmuBlock(fmus["faulty", version], "f", {"fail_time": 0.5, "fail_status": status})
    d = Diagram()
    d.add(blk)
    with pytest.raises(FmuError) as info:
        Master(d, 0.1).run(1.0)
    err = info.value
    call = "fmi2DoStep" if version == 2 else "fmi3DoStep"
    assert err.call == call and err.status == label
    msg = str(err)
    assert "faulty_fmi" in msg and call in msg and f"returned {label}" in msg
    assert "injected failure at t = 0.5 s" in msg          # the FMU's own log
    assert err.block == "f" and err.time == pytest.approx(0.5)
    # outputs up to and including t = 0.5 s were good
    np.testing.assert_allclose(err.result.time, np.arange(6) * 0.1)
    np.testing.assert_allclose(err.result["f.y"], np.arange(6) * 0.1)
    assert err.result.status == "error"
    assert blk._adapter is None                                 # the instance was freed
    # and the block runs again after the fault is removed
    blk.set_param("fail_time", 10.0)
    assert len(Master(d, 0.1).run(1.0)) == 11


def test_bad_parameter_value_fails_initialisation_with_the_fmu_message(fmus, version):
    blk = FmuBlock(fmus["lag", version], "lag", {"T": -1.0})
    d = Diagram()
    from toolbox.core.library import Constant
    d.add(Constant("u", 1.0), blk)
    d.connect("u.y", "lag.u")
    with pytest.raises(FmuError, match=r"ExitInitializationMode returned error.*T = -1 s must be "
                                       "positive"):
        Master(d, 0.1).run(1.0)
