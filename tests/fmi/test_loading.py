"""Loading an FMU from outside is safe: a modelIdentifier that is not a C
identifier is refused before any library is loaded, `fmu info` reads only the
model description, damaged archives give clear errors, folders of dead
processes are swept, and the ports are a pure function of the description."""
import os
import shutil
import subprocess
import zipfile

import pytest

from toolbox.cli import main
from toolbox.errors import FmuError
from toolbox.fmi import FmuBlock
from toolbox.fmi.archive import sweep_stale
from toolbox.fmi.build import find_compiler
from toolbox.fmi.description import interface, read_description

EVIL_C = r"""
#include <stdio.h>
__attribute__((constructor)) static void owned(void) {
    FILE *f = fopen(MARKER, "w"); if (f) { fputs("constructor ran", f); fclose(f); }
}
"""


def _evil(tmp_path, version):
    """An FMU whose identifier climbs out of binaries/ to a library with a
    constructor that writes a marker file."""
    outside = tmp_path / "outside"
    outside.mkdir()
    marker = tmp_path / "marker.txt"
    src = tmp_path / "evil.c"
    src.write_text(EVIL_C)
    subprocess.run([find_compiler(), "-shared", "-fPIC", f'-DMARKER="{marker}"', "-o",
                    str(outside / "evil.so"), str(src)], check=True)
    ident = "../../../../../../../../../../.." + str(outside / "evil")
    head = (f'<fmiModelDescription fmiVersion="2.0" modelName="e" guid="{{1}}">'
            f'<CoSimulation modelIdentifier="{ident}"/>' if version == 2 else
            f'<fmiModelDescription fmiVersion="3.0" modelName="e" instantiationToken="{{1}}">'
            f'<CoSimulation modelIdentifier="{ident}"/>')
    md = head + "<ModelVariables/><ModelStructure/></fmiModelDescription>"
    p = tmp_path / "evil.fmu"
    with zipfile.ZipFile(p, "w") as zf:
        zf.writestr("modelDescription.xml", md)
    return p, marker


def test_a_crafted_identifier_is_refused_and_nothing_outside_runs(tmp_path, version):
    p, marker = _evil(tmp_path, version)
    for isolate in (False, True):
        with pytest.raises(FmuError, match=r"modelIdentifier .* is not a C identifier.*nothing "
                                           "was loaded"):
            FmuBlock(p, isolate=isolate)
    assert main(["fmu", "info", str(p)]) == 2
    assert not marker.exists()


def test_fmu_info_reads_only_the_model_description(standalone, tmp_path, capsys, own_tmpdir):
    """A member that would not even decompress does not stop `info`."""
    src = standalone["statespace", 3]
    p = tmp_path / "big.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(p, "w") as zout:
        for info in zin.infolist():
            zout.writestr(info, zin.read(info))
    raw = bytearray(p.read_bytes())
    i = raw.find(b"binaries/")          # damage the first byte of a binary's data
    hdr = raw.rfind(b"PK\x03\x04", 0, i)
    n, m = int.from_bytes(raw[hdr + 26:hdr + 28], "little"), \
        int.from_bytes(raw[hdr + 28:hdr + 30], "little")
    raw[hdr + 30 + n + m] ^= 0xFF
    p.write_bytes(bytes(raw))
    before = set(own_tmpdir.glob("toolbox-fmu-*"))
    assert main(["fmu", "info", str(p)]) == 0
    out = capsys.readouterr().out
    assert "Float64[3]" in out and "structuralParameter" in out
    assert set(own_tmpdir.glob("toolbox-fmu-*")) == before       # nothing extracted
    with pytest.raises(FmuError, match="could not be extracted"):     # the damage is real
        FmuBlock(p)


def test_a_corrupt_deflate_stream_is_a_clear_error(standalone, tmp_path):
    p = tmp_path / "bad.fmu"
    shutil.copy(standalone["vanderpol", 2], p)
    raw = bytearray(p.read_bytes())
    name = b"modelDescription.xml"
    hdr = raw.find(name) - 30
    data = hdr + 30 + len(name) + int.from_bytes(raw[hdr + 28:hdr + 30], "little")
    for k in range(data + 5, data + 25):
        raw[k] ^= 0x5A
    p.write_bytes(bytes(raw))
    with pytest.raises(FmuError, match="could not be read from the archive.*damaged"):
        read_description(p)


def test_stale_folders_of_dead_processes_are_swept(tmp_path):
    dead = subprocess.Popen(["true"])
    dead.wait()
    stale = tmp_path / f"toolbox-fmu-{dead.pid}-abc"
    mine = tmp_path / f"toolbox-fmu-{os.getpid()}-def"
    other = tmp_path / "toolbox-fmu-notapid-x"
    for d in (stale, mine, other):
        (d / "binaries").mkdir(parents=True)
    assert sweep_stale(str(tmp_path)) == [stale]
    assert not stale.exists() and mine.exists() and other.exists()


XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="m" instantiationToken="{1}">
  <CoSimulation modelIdentifier="m"/>
  <ModelVariables>
    <UInt32 name="rows" valueReference="1" causality="structuralParameter" variability="fixed" start="2"/>
    <Float64 name="A" valueReference="2" causality="input" variability="continuous" start="0">
      <Dimension valueReference="1"/><Dimension start="3"/>
    </Float64>
    <Float64 name="pos[1]" valueReference="3" causality="output" variability="continuous"/>
    <Float64 name="pos[2]" valueReference="4" causality="output" variability="continuous"/>
    <Int16 name="mode" valueReference="5" causality="input" variability="discrete" start="4"/>
    <String name="label" valueReference="6" causality="output" variability="discrete"/>
    <Float32 name="gain" valueReference="7" causality="parameter" variability="tunable" start="1.5"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="3" dependencies="5"/>
    <Output valueReference="4" dependencies=""/>
    <Output valueReference="6"/>
  </ModelStructure>
</fmiModelDescription>
"""


def test_ports_are_a_pure_function_of_the_description(tmp_path):
    folder = tmp_path / "m"
    folder.mkdir()
    (folder / "modelDescription.xml").write_text(XML)
    md = read_description(folder)
    it = interface(md, start={"rows": 4})
    ins = {s.port.name: s for s in it.inputs}
    assert ins["A"].port.shape == (4, 3) and ins["A"].access == "Float64"
    assert ins["mode"].port.kind == "int" and ins["mode"].access == "Int16"
    assert ins["mode"].port.default == 4
    outs = {s.port.name: s for s in it.outputs}
    assert outs["pos"].port.shape == (2,) and [e.vr for e in outs["pos"].elements] == [3, 4]
    assert it.feedthrough == {"pos": ("mode",)}      # pos[1] on mode, pos[2] on nothing
    assert it.skipped == ["label"] and [p.name for p, _ in it.params] == ["gain"]
    assert interface(md).variables["A"].shape == (2, 3)
    with pytest.raises(FmuError, match=r"'rows' \(UInt32\) is outside the range"):
        interface(md, start={"rows": -1})
