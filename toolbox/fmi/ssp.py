"""Systems of FMUs as SSP files (System Structure and Parameterization 1.0).

:func:`load_ssp` reads an ``.ssp`` archive (extracted with the rules of
:mod:`toolbox.fmi.archive`) into a :class:`~toolbox.core.Diagram`: each
component an :class:`~toolbox.fmi.FmuBlock` (scalar ports, named after the
FMI variables, so every SSD connector is a port), each connection a wire, a
connection's ``LinearTransformation`` or a unit conversion between the
connectors' units an affine block in between, each component stepped at its
default experiment's step size (SSP 1.0 has no rate per component; the
master step is the smallest), parameter bindings (``.ssv``
files and inline values, at system and component level) as parameters and
start values, the system's connectors as the diagram's inputs and outputs,
and the default experiment, with the toolbox's annotation (type
``org.toolbox.algebraic``: ``<AlgebraicLoops method= tolerance=
maxIterations= relaxation= jacobian=/>``) for how algebraic loops are solved.
:func:`to_ssp` writes a diagram of FMU blocks
back: the SSD with every component, connector, connection, unit and the
blocks' parameter values, checked against the SSP schemas FMPy ships, and
the FMUs in ``resources/``. Signal dictionaries, nested systems, mapping
transformations and parameter mappings are refused, naming the element.
"""
from __future__ import annotations

import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

from toolbox.core.block import Block
from toolbox.core.diagram import Diagram
from toolbox.core.ports import Param, Port, parse_unit
from toolbox.errors import FmuError, ToolboxError

__all__ = ["load_ssp", "to_ssp", "SspSystem", "Affine"]

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
      "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary"}
_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")


class Affine(Block):
    """``y = factor * u + offset`` between two connectors (a connection's
    linear transformation or unit conversion), in the units of each side."""

    params = (Param("factor", 1.0), Param("offset", 0.0))
    feedthrough = {"y": ("u",)}

    def __init__(self, name, factor, offset, in_unit="", out_unit=""):
        self.inputs = (Port("u", (), in_unit),)
        self.outputs = (Port("y", (), out_unit),)
        super().__init__(name, {"factor": float(factor), "offset": float(offset)})

    def _output(self, t, u):
        return {"y": self.p["factor"] * u["u"] + self.p["offset"]}


#: the longest start or stop time an SSD may declare, s (a year: a stop time of
#: 1e300 s would otherwise set a step of 2e297 s and never end)
MAX_TIME = 3.2e7

@dataclass
class SspSystem:
    """What :func:`load_ssp` returns: the diagram, and what else the SSD says."""

    diagram: Diagram
    start_time: float | None = None
    stop_time: float | None = None
    step: float | None = None          # the components' smallest default step
    algebraic: dict | None = None      # the master's algebraic= (the annotation), or None
    folder: Path | None = None
    fmus: dict = field(default_factory=dict)     # component -> FmuBlock

    def close(self):
        for b in self.fmus.values():
            b.close()
        if self.folder is not None:
            shutil.rmtree(self.folder, ignore_errors=True)


def _q(tag):
    p, t = tag.split(":")
    return f"{{{NS[p]}}}{t}"


def _units(root, path):
    """SSD unit name -> (factor, offset, base-unit exponents)."""
    out = {}
    for u in root.iter(_q("ssc:Unit")):
        b = u.find(_q("ssc:BaseUnit"))
        attrs = dict(b.attrib) if b is not None else {}
        factor = float(attrs.pop("factor", 1.0))
        offset = float(attrs.pop("offset", 0.0))
        out[u.get("name")] = (factor, offset, {k: int(v) for k, v in attrs.items()})
    return out


def _conversion(u_from, u_to, units, where):
    """(factor, offset) taking values in u_from to u_to, or None when equal."""
    if not u_from or not u_to or u_from == u_to:
        return None
    a, b = units.get(u_from), units.get(u_to)
    if a is None or b is None:
        pa, pb = parse_unit(u_from), parse_unit(u_to)
        if pa is None or pb is None:
            raise FmuError(f"{where}: units '{u_from}' and '{u_to}' are not defined in the SSD "
                           "(ssd:Units) and not known SI units")
        a, b = (pa[0], 0.0, pa[1]), (pb[0], 0.0, pb[1])
    if {k: v for k, v in a[2].items() if v} != {k: v for k, v in b[2].items() if v}:
        raise FmuError(f"{where}: units '{u_from}' and '{u_to}' are of different dimensions")
    # SI value = factor * x + offset
    return a[0] / b[0], (a[1] - b[1]) / b[0]


def _value(el, path, what):
    """The value of an ssv:Parameter (or ssc type element)."""
    for t in _TYPES:
        v = el.find(_q(f"ssv:{t}"))
        if v is not None:
            raw = v.get("value")
            if raw is None:
                raise FmuError(f"'{path}': parameter {what} ({t}) has no value attribute")

            def bad(expected):
                return FmuError(f"'{path}': parameter {what} is ssv:{t} value {raw!r}, which is "
                                f"not {expected}")
            if t == "Real":
                try:
                    x = float(raw)
                except ValueError:
                    raise bad("a number") from None
                if not math.isfinite(x):
                    raise bad("a finite number")
                return x
            if t == "Integer":
                try:
                    return int(raw.strip())
                except ValueError:
                    raise bad("a whole number") from None
            if t == "Boolean":
                if raw.strip() not in ("true", "false", "1", "0"):
                    raise bad("true, false, 1 or 0")
                return raw.strip() in ("true", "1")
            return raw
    raise FmuError(f"'{path}': parameter {what} has no value of a supported type "
                   f"({', '.join(_TYPES)})")


def _parameters(binding, folder, path, where):
    """{name: value} of a ParameterBinding (inline ParameterValues or an .ssv)."""
    from lxml import etree

    if binding.find(_q("ssd:ParameterMapping")) is not None:
        raise FmuError(f"'{path}': {where} has a ParameterMapping, which is not supported; "
                       "give the parameters by their names")
    prefix = binding.get("prefix", "")
    values = binding.find(_q("ssd:ParameterValues"))
    if values is not None:
        pset = values.find(_q("ssv:ParameterSet"))
    else:
        src = binding.get("source")
        if not src:
            raise FmuError(f"'{path}': {where} has neither inline values nor a source")
        f = (folder / src).resolve()
        if folder.resolve() not in f.parents or not f.is_file():
            raise FmuError(f"'{path}': {where} source '{src}' is not a file of the archive")
        pset = etree.parse(str(f)).getroot()
    out = {}
    for p in pset.iter(_q("ssv:Parameter")):
        out[prefix + p.get("name")] = _value(p, path, f"'{p.get('name')}' of {where}")
    return out


def load_ssp(path, *, validate: bool = True) -> SspSystem:
    """Read an SSP archive (or an extracted folder) into a diagram of FMUs."""
    from lxml import etree

    from toolbox.fmi.archive import extract_fmu

    src = Path(path)
    if not src.exists():
        raise FmuError(f"no SSP at '{src}': the file does not exist", path=str(src))
    folder = src if src.is_dir() else extract_fmu(src)
    system = SspSystem(Diagram(src.stem), folder=None if src.is_dir() else folder)
    try:
        ssd = folder / "SystemStructure.ssd"
        if not ssd.is_file():
            raise FmuError(f"'{src}' has no SystemStructure.ssd at its top level, so it is not "
                           "an SSP", path=str(src))
        try:
            root = etree.parse(str(ssd)).getroot()
        except etree.XMLSyntaxError as exc:
            raise FmuError(f"'{src}': SystemStructure.ssd is not well-formed XML: {exc}",
                           path=str(src)) from None
        if validate:
            from fmpy.ssp.ssd import validate_tree

            try:
                validate_tree(root, "SystemStructureDescription.xsd")
            except Exception as exc:
                raise FmuError(f"'{src}': {exc}", path=str(src)) from None
        _build(system, root, folder, src)
        return system
    except BaseException:
        system.close()
        raise


def _build(system, root, folder, src):
    from toolbox.fmi.block import FmuBlock, open_fmu
    from toolbox.fmi.description import interface

    path = str(src)
    sysel = root.find(_q("ssd:System"))
    for tag in ("ssd:SignalDictionaries",):
        if sysel.find(_q(tag)) is not None:
            raise FmuError(f"'{path}': {tag} is not supported", path=path)
    units = _units(root, path)
    sys_params = {}
    for b in sysel.findall(f"{_q('ssd:ParameterBindings')}/{_q('ssd:ParameterBinding')}"):
        sys_params.update(_parameters(b, folder, path, "the system's ParameterBinding"))
    d = system.diagram
    conn_units: dict[tuple[str, str], str] = {}
    steps = []
    elements = sysel.find(_q("ssd:Elements"))
    for el in list(elements) if elements is not None else []:
        tag = etree_tag(el)
        if tag == "System":
            raise FmuError(f"'{path}': nested system '{el.get('name')}' is not supported; "
                           "flatten it into the top-level system", path=path)
        if tag == "SignalDictionaryReference":
            raise FmuError(f"'{path}': SignalDictionaryReference '{el.get('name')}' is not "
                           "supported", path=path)
        if tag != "Component":
            continue
        name = el.get("name")
        kind = el.get("type", "application/x-fmu-sharedlibrary")
        if kind != "application/x-fmu-sharedlibrary":
            raise FmuError(f"'{path}': component '{name}' is of type '{kind}'; only FMUs "
                           "are supported", path=path)
        fmu = (folder / el.get("source", "")).resolve()
        if folder.resolve() not in fmu.parents or not fmu.is_file():
            raise FmuError(f"'{path}': component '{name}' source '{el.get('source')}' is not an "
                           "FMU of the archive", path=path)
        params = {k[len(name) + 1:]: v for k, v in sys_params.items()
                  if k.startswith(name + ".")}
        for b in el.findall(f"{_q('ssd:ParameterBindings')}/{_q('ssd:ParameterBinding')}"):
            params.update(_parameters(b, folder, path, f"component '{name}'"))
        _, md, _, _ = open_fmu(fmu)            # the description only: nothing extracted
        pnames = {p.name for p, _ in interface(md, vectors=False, path=str(fmu)).params}
        de = md.defaultExperiment
        period = float(de.stepSize) if de is not None and de.stepSize is not None else None
        # SSP 1.0 gives no rate per component: each is stepped at its own
        # default experiment step (a sampled controller keeps its period)
        blk = FmuBlock(fmu, name, vectors=False, sample_period=period,
                       params={k: v for k, v in params.items() if k in pnames},
                       start={k: v for k, v in params.items() if k not in pnames})
        d.add(blk)
        system.fmus[name] = blk
        if period is not None:
            steps.append(period)
        for c in el.findall(f"{_q('ssd:Connectors')}/{_q('ssd:Connector')}"):
            conn_units[name, c.get("name")] = _connector_unit(c)
    for c in sysel.findall(f"{_q('ssd:Connectors')}/{_q('ssd:Connector')}"):
        conn_units["", c.get("name")] = _connector_unit(c)
    sys_in = {c.get("name"): c for c in sysel.findall(
        f"{_q('ssd:Connectors')}/{_q('ssd:Connector')}") if c.get("kind") in
        ("input", "parameter")}
    fed: dict[str, list[str]] = {}
    for k, c in enumerate(sysel.findall(f"{_q('ssd:Connections')}/{_q('ssd:Connection')}")):
        a_el, a_c = c.get("startElement", ""), c.get("startConnector")
        b_el, b_c = c.get("endElement", ""), c.get("endConnector")
        where = f"'{path}': connection {a_el or '(system)'}.{a_c} -> {b_el or '(system)'}.{b_c}"
        for bad in ("ssc:BooleanMappingTransformation", "ssc:IntegerMappingTransformation",
                    "ssc:EnumerationMappingTransformation"):
            if c.find(_q(bad)) is not None:
                raise FmuError(f"{where}: {bad.split(':')[1]} is not supported", path=path)
        lin = c.find(_q("ssc:LinearTransformation"))
        factor, offset = (float(lin.get("factor", 1.0)), float(lin.get("offset", 0.0))) \
            if lin is not None else (1.0, 0.0)
        if c.get("suppressUnitConversion", "false") != "true":
            conv = _conversion(conn_units.get((a_el, a_c), ""), conn_units.get((b_el, b_c), ""),
                               units, where)
            if conv is not None:
                factor, offset = factor * conv[0], factor * conv[1] + offset
        if not a_el:                      # from a system input
            if a_c not in sys_in:
                raise FmuError(f"{where}: the system has no input connector '{a_c}'", path=path)
            target = f"{b_el}.{b_c}"
            if (factor, offset) != (1.0, 0.0):
                d.add(Affine(f"_conn{k}", factor, offset))
                d.connect(f"_conn{k}.y", target)
                target = f"_conn{k}.u"
            fed.setdefault(a_c, []).append(target)
            continue
        if not b_el:                      # to a system output
            d.expose_output(b_c, f"{a_el}.{a_c}")
            continue
        if (factor, offset) != (1.0, 0.0):
            aff = Affine(f"_conn{k}", factor, offset,
                         conn_units.get((a_el, a_c), ""), conn_units.get((b_el, b_c), ""))
            d.add(aff)
            d.connect(f"{a_el}.{a_c}", f"_conn{k}.u")
            d.connect(f"_conn{k}.y", f"{b_el}.{b_c}")
        else:
            d.connect(f"{a_el}.{a_c}", f"{b_el}.{b_c}")
    for name, targets in fed.items():
        default = sys_params.get(name)
        if default is None:
            start = sys_in[name].find(_q("ssc:Real"))
            default = 0.0 if start is not None else None
        d.expose_input(name, *targets, default=default)
    de = root.find(_q("ssd:DefaultExperiment"))
    if de is not None:
        for attr, key in (("start_time", "startTime"), ("stop_time", "stopTime")):
            raw = de.get(key)
            if not raw:
                continue
            try:
                value = float(raw)
            except ValueError:
                value = math.nan
            if not math.isfinite(value) or abs(value) > MAX_TIME:
                raise FmuError(f"'{path}': DefaultExperiment {key}=\"{raw}\" is not a finite "
                               f"time of at most {MAX_TIME:g} s: correct the SSD, or give --stop")
            setattr(system, attr, value)
        system.algebraic = _algebraic_annotation(path, de)
    system.step = min(steps) if steps else None


#: the annotation type of the toolbox's settings for algebraic loops
ALGEBRAIC = "org.toolbox.algebraic"


def _algebraic_annotation(path, de) -> dict | None:
    """The ``AlgebraicLoops`` settings of the default experiment's
    annotation, checked, or None."""
    from toolbox.core.algebraic import settings

    for ann in de.findall(f"{_q('ssd:Annotations')}/{_q('ssc:Annotation')}"):
        if ann.get("type") != ALGEBRAIC:
            continue
        el = next(iter(ann), None)
        if el is None or etree_tag(el) != "AlgebraicLoops":
            raise FmuError(f"'{path}': the {ALGEBRAIC} annotation holds no AlgebraicLoops "
                           "element", path=str(path))
        out = {"method": el.get("method", "newton")}
        if el.get("jacobian") is not None:
            out["jacobian"] = el.get("jacobian")
        try:
            for key, attr, cast in (("tolerance", "tolerance", float),
                                    ("max_iterations", "maxIterations", int),
                                    ("relaxation", "relaxation", float)):
                if el.get(attr) is not None:
                    out[key] = cast(el.get(attr))
            settings(out)
        except (ValueError, ToolboxError) as exc:
            raise FmuError(f"'{path}': AlgebraicLoops of the {ALGEBRAIC} annotation: {exc}",
                           path=str(path)) from None
        return out
    return None


def _algebraic_xml(algebraic) -> str:
    from toolbox.core.algebraic import settings

    st = settings(algebraic)
    return (f'    <ssd:Annotations><ssc:Annotation type="{ALGEBRAIC}">'
            f'<AlgebraicLoops xmlns="urn:toolbox" method="{st.method}" '
            f'tolerance="{st.tolerance!r}" maxIterations="{st.max_iterations}" '
            f'relaxation="{st.relaxation!r}" jacobian="{st.jacobian}"/>'
            '</ssc:Annotation></ssd:Annotations>\n')


def etree_tag(el) -> str:
    return el.tag.split("}")[-1] if isinstance(el.tag, str) else ""


def _connector_unit(c) -> str:
    for t in _TYPES:
        e = c.find(_q(f"ssc:{t}"))
        if e is not None:
            return e.get("unit", "")
    return ""


# ------------------------------------------------------------------ export
def _ssv_parameter(name: str, kind: str, value) -> str:
    """One ``ssv:Parameter`` element of a value of port kind ``kind``."""
    tag = {"float": "Real", "int": "Integer", "bool": "Boolean"}[kind]
    text = ("true" if value else "false") if kind == "bool" else \
        repr(float(value)) if kind == "float" else str(int(value))
    return (f'            <ssv:Parameter name={quoteattr(name)}><ssv:{tag} value="{text}"/>'
            "</ssv:Parameter>")


def to_ssp(diagram: Diagram, path, *, start_time: float = 0.0,
           stop_time: float | None = None, algebraic=None) -> Path:
    """Write a diagram of FMU blocks as an SSP archive (atomically);
    ``algebraic`` (the master's setting) as the toolbox's annotation."""
    import io
    import zipfile

    from toolbox.files import atomic_write
    from toolbox.fmi.block import FmuBlock

    others = [n for n, b in diagram.blocks.items() if not isinstance(b, FmuBlock)]
    if others:
        raise FmuError(f"diagram '{diagram.name}' holds blocks that are not FMUs ("
                       f"{', '.join(others)}): an SSP holds FMUs only; export those blocks as "
                       "FMUs first (toolbox.fmi.export)")
    comps, conns, used_units = [], [], set()

    def elements(blk, port_name):
        for spec in blk._iface.inputs + blk._iface.outputs:
            if spec.port.name == port_name:
                names = []
                for e in spec.elements:
                    names += [e.name] if not e.shape else \
                        [f"{e.name}[{i}]" for i in range(e.count)]
                return names, spec.port
        raise FmuError(f"no port '{port_name}' on '{blk.name}'")

    def type_el(kind, unit):
        tag = {"float": "Real", "int": "Integer", "bool": "Boolean"}[kind]
        if unit and tag == "Real":
            used_units.add(unit)
            return f'<ssc:{tag} unit={quoteattr(unit)}/>'
        return f"<ssc:{tag}/>"

    for name, blk in diagram.blocks.items():
        if any(e.shape for s in blk._iface.inputs + blk._iface.outputs for e in s.elements):
            raise FmuError(f"block '{name}' has FMI 3 array variables; SSP 1.0 connectors "
                           "are scalars", path=blk.path)
        rows = []
        for side, ports in (("input", blk.inputs), ("output", blk.outputs)):
            for p in ports:
                names, _ = elements(blk, p.name)
                for n in names:
                    rows.append(f'          <ssd:Connector name={quoteattr(n)} kind="{side}">'
                                f'{type_el(p.kind, p.unit)}</ssd:Connector>')
        pvals = []
        for q in blk.params:
            v = blk.p[q.name]
            if v is None:
                continue
            kind = "bool" if isinstance(v, bool) else "float" if blk._param_el[q.name].access \
                in ("Real", "Float64", "Float32") else "int"
            pvals.append("    " + _ssv_parameter(q.name, kind, v))
        binding = ""
        if pvals:
            binding = ("        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>\n"
                       f'            <ssv:ParameterSet version="1.0" name="{name}"><ssv:Parameters>\n'
                       + "\n".join(pvals) + "\n"
                       "            </ssv:Parameters></ssv:ParameterSet>\n"
                       "        </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>\n")
        comps.append(f'      <ssd:Component name={quoteattr(name)} '
                     f'type="application/x-fmu-sharedlibrary" source="resources/{name}.fmu">\n'
                     "        <ssd:Connectors>\n" + "\n".join(rows) + "\n        </ssd:Connectors>\n"
                     + binding + "      </ssd:Component>")
    wires = diagram.connections()
    exposed_in, exposed_out = diagram.exposed()
    for dst, srcp in wires.items():
        (a, ap), (b, bp) = srcp.split(".", 1), dst.split(".", 1)
        na, _ = elements(diagram.blocks[a], ap)
        nb, _ = elements(diagram.blocks[b], bp)
        for x, y in zip(na, nb):
            conns.append(f'      <ssd:Connection startElement={quoteattr(a)} '
                         f'startConnector={quoteattr(x)} endElement={quoteattr(b)} '
                         f'endConnector={quoteattr(y)}/>')
    sys_conn, sys_vals = [], []
    for name, targets in exposed_in.items():
        port = next(p for p in diagram.inputs if p.name == name)
        if port.shape != ():
            raise FmuError(f"exposed input '{name}' is a vector; expose scalars for SSP")
        if port.default is not None:          # the input's value when nothing feeds it
            sys_vals.append(_ssv_parameter(name, port.kind, port.default))
        sys_conn.append(f'        <ssd:Connector name={quoteattr(name)} kind="input">'
                        f'{type_el(port.kind, port.unit)}</ssd:Connector>')
        for t in targets:
            b, bp = t.split(".", 1)
            (y,), _ = elements(diagram.blocks[b], bp)
            conns.append(f'      <ssd:Connection startConnector={quoteattr(name)} '
                         f'endElement={quoteattr(b)} endConnector={quoteattr(y)}/>')
    for name, srcp in exposed_out.items():
        a, ap = srcp.split(".", 1)
        (x,), port = elements(diagram.blocks[a], ap)
        sys_conn.append(f'        <ssd:Connector name={quoteattr(name)} kind="output">'
                        f'{type_el(port.kind, port.unit)}</ssd:Connector>')
        conns.append(f'      <ssd:Connection startElement={quoteattr(a)} '
                     f'startConnector={quoteattr(x)} endConnector={quoteattr(name)}/>')
    unit_rows = []
    for u in sorted(used_units):
        parsed = parse_unit(u)
        if parsed is None:
            continue
        scale, dims = parsed
        attrs = " ".join(f'{k}="{v}"' for k, v in dims.items() if v)
        if scale != 1.0:
            attrs += f' factor="{scale!r}"'
        unit_rows.append(f'    <ssc:Unit name={quoteattr(u)}><ssc:BaseUnit {attrs}/></ssc:Unit>')
    stop = f' stopTime="{stop_time!r}"' if stop_time is not None else ""
    xml = ('<?xml version="1.0" encoding="UTF-8"?>\n'
           f'<ssd:SystemStructureDescription xmlns:ssc="{NS["ssc"]}" xmlns:ssd="{NS["ssd"]}" '
           f'xmlns:ssv="{NS["ssv"]}" version="1.0" name={quoteattr(diagram.name)} '
           'generationTool="toolbox">\n'
           f'  <ssd:System name={quoteattr(diagram.name)}>\n'
           + ("    <ssd:Connectors>\n" + "\n".join(sys_conn) + "\n    </ssd:Connectors>\n"
              if sys_conn else "")
           + ("    <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>\n"
              '          <ssv:ParameterSet version="1.0" name="inputs"><ssv:Parameters>\n'
              + "\n".join(sys_vals) + "\n          </ssv:Parameters></ssv:ParameterSet>\n"
              "    </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>\n"
              if sys_vals else "")
           + "    <ssd:Elements>\n" + "\n".join(comps) + "\n    </ssd:Elements>\n"
           + ("    <ssd:Connections>\n" + "\n".join(conns) + "\n    </ssd:Connections>\n"
              if conns else "")
           + "  </ssd:System>\n"
           + ("  <ssd:Units>\n" + "\n".join(unit_rows) + "\n  </ssd:Units>\n" if unit_rows else "")
           + f'  <ssd:DefaultExperiment startTime="{start_time!r}"{stop}'
           + (f'>\n{_algebraic_xml(algebraic)}  </ssd:DefaultExperiment>\n'
              if algebraic is not None else '/>\n')
           + "</ssd:SystemStructureDescription>\n")
    from fmpy.ssp.ssd import validate_tree
    from lxml import etree

    validate_tree(etree.fromstring(xml.encode()), "SystemStructureDescription.xsd")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", xml)
        for name, blk in diagram.blocks.items():
            zf.write(blk.path, f"resources/{name}.fmu")
    return atomic_write(path, buf.getvalue())
