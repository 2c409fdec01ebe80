"""What an FMU offers, read from its model description alone.

:func:`read_description` reads ``modelDescription.xml`` from an ``.fmu``
archive (without extracting anything else) or from an extracted folder, and
refuses FMUs that cannot be loaded safely: a ``modelIdentifier`` that is not
a C identifier would let the binary path escape the FMU's folder.

:func:`interface` turns a model description into the block's ports,
parameters and feedthrough: a pure function of the description (and of the
start values of structural parameters, which size arrays), so it can be
tested without a binary, and an isolated block computes the same ports in
both processes.
"""
from __future__ import annotations

import re
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from toolbox.core.ports import Param, Port
from toolbox.errors import FmuError

__all__ = ["Element", "PortSpec", "Interface", "read_description", "read_xml_attributes",
           "interface", "access_type", "coerce_start", "INT_RANGES"]

MAX_ELEMENTS = 10 ** 7     # per array dimension
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_ARRAY = re.compile(r"^(.+)\[(\d+)\]$")
FLOAT_TYPES = {"Real", "Float64", "Float32"}
INT_TYPES = {"Integer", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64",
             "UInt64", "Enumeration"}
INT_RANGES = {"Int8": (-2 ** 7, 2 ** 7 - 1), "UInt8": (0, 2 ** 8 - 1),
              "Int16": (-2 ** 15, 2 ** 15 - 1), "UInt16": (0, 2 ** 16 - 1),
              "Int32": (-2 ** 31, 2 ** 31 - 1), "Integer": (-2 ** 31, 2 ** 31 - 1),
              "UInt32": (0, 2 ** 32 - 1), "Int64": (-2 ** 63, 2 ** 63 - 1),
              "UInt64": (0, 2 ** 64 - 1)}


def kind_of(fmi_type: str) -> str | None:
    """The port kind of an FMI type: "float", "int", "bool", or None."""
    if fmi_type in FLOAT_TYPES:
        return "float"
    if fmi_type in INT_TYPES:
        return "int"
    return "bool" if fmi_type == "Boolean" else None


def access_type(fmi_type: str, version: int) -> str:
    """The suffix of the FMI get/set functions of a type: an Enumeration is
    got and set as Integer (FMI 2) or Int64 (FMI 3)."""
    if fmi_type == "Enumeration":
        return "Integer" if version == 2 else "Int64"
    return fmi_type


# ----------------------------------------------------------------- reading
def _xml_text(source: Path, path: str) -> bytes:
    """The bytes of ``modelDescription.xml`` of an archive or a folder."""
    try:
        if source.is_dir():
            xml_file = source / "modelDescription.xml"
            if not xml_file.is_file():
                raise FmuError(f"'{path}' has no modelDescription.xml at its top level, so it "
                               "is not an FMU", path=path)
            return xml_file.read_bytes()
        with zipfile.ZipFile(source) as zf:
            try:
                return zf.read("modelDescription.xml")
            except KeyError:
                raise FmuError(f"'{path}' has no modelDescription.xml at its top level, so "
                               "it is not an FMU", path=path) from None
    except (zipfile.BadZipFile, zlib.error, OSError, EOFError, NotImplementedError) as exc:
        raise FmuError(f"'{path}': modelDescription.xml could not be read from the archive "
                       f"({type(exc).__name__}: {exc}); the FMU file is damaged", path=path) \
            from None


def read_xml_attributes(source, tag: str) -> dict:
    """The XML attributes of the element ``tag`` (``ModelExchange``...) of an
    FMU's description, as written (FMPy maps some FMI 3 ones to FMI 2 names
    and drops others)."""
    import xml.etree.ElementTree as ET

    source = Path(source)
    el = ET.fromstring(_xml_text(source, str(source))).find(tag)
    return dict(el.attrib) if el is not None else {}


def read_description(source, path: str | None = None):
    """Read and check the model description of an FMU.

    Parameters
    ----------
    source : str or Path
        An ``.fmu`` archive (only its ``modelDescription.xml`` is read) or
        the folder it was extracted into.
    path : str, optional
        The FMU's name in messages (``source`` by default).
    """
    import xml.etree.ElementTree as ET

    from fmpy import read_model_description

    source = Path(source)
    path = path or str(source)
    text = _xml_text(source, path)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise FmuError(f"'{path}': modelDescription.xml could not be read: it is not well-formed XML ({exc})",
                       path=path) from None
    version = root.get("fmiVersion")
    if version != "2.0" and not str(version).startswith("3."):
        raise FmuError(f"'{path}' is an FMI {version} FMU; the toolbox runs FMI 2.0 and 3.0 "
                       "FMUs (convert it with its exporting tool)", path=path)
    for tag in ("CoSimulation", "ModelExchange", "ScheduledExecution"):
        for el in root.findall(tag):
            ident = el.get("modelIdentifier") or ""
            if not _IDENT.match(ident):
                raise FmuError(f"'{path}' is refused: its {tag} modelIdentifier {ident!r} is not "
                               "a C identifier, so its binary would not lie inside the FMU; "
                               "nothing was loaded", path=path)
    try:
        md = read_model_description(str(source), validate=False)
    except Exception as exc:
        raise FmuError(f"'{path}': modelDescription.xml could not be read: {exc}",
                       path=path) from None
    _fill_ranges(md, root)
    return md


def _fill_ranges(md, root) -> None:
    """FMPy leaves out ``min``/``max`` of some types (FMI 3 integers and
    structural parameters, FMI 2 ``<Integer>``): read them from the XML so
    that :func:`declared_range` sees every declared range."""
    version2 = md.fmiVersion == "2.0"
    elements = {}
    if version2:
        for sv in root.iter("ScalarVariable"):
            typed = next(iter(sv), None)
            if typed is not None:
                elements[sv.get("name")] = typed
    else:
        mv = root.find("ModelVariables")
        for el in (mv if mv is not None else []):
            elements[el.get("name")] = el
    for v in md.modelVariables:
        el = elements.get(v.name)
        if el is None:
            continue
        for attr in ("min", "max"):
            if getattr(v, attr, None) in (None, "") and el.get(attr) not in (None, ""):
                try:
                    setattr(v, attr, el.get(attr))
                except Exception:        # an attrs class that refuses it: leave it
                    pass


# --------------------------------------------------------------- interface
@dataclass(frozen=True)
class Element:
    """One FMI variable behind (part of) a port, a parameter or a start value.

    ``access`` is the suffix of its get/set functions (``Float64``,
    ``Integer``, ``Int64`` for an FMI 3 Enumeration...); ``count`` is the
    number of values it holds (the product of ``shape``, 1 for a scalar).
    """

    name: str
    vr: int
    access: str
    shape: tuple = ()
    type: str = ""

    @property
    def count(self) -> int:
        return int(np.prod(self.shape)) if self.shape else 1


@dataclass(frozen=True)
class PortSpec:
    """A port and the variables it reads or writes, all of one access type."""

    port: Port
    elements: tuple[Element, ...]

    @property
    def access(self) -> str:
        return self.elements[0].access


@dataclass
class Interface:
    """Ports, parameters and feedthrough of an FMU, from its description."""

    version: int
    inputs: tuple[PortSpec, ...]
    outputs: tuple[PortSpec, ...]
    params: tuple[tuple[Param, Element], ...]
    feedthrough: dict[str, tuple[str, ...]]
    variables: dict[str, Element]           # every variable, by FMI name
    skipped: list[str] = field(default_factory=list)   # variables that are not ports
    # the outputs whose dependencies the description does not declare (read
    # as depending on every input): the ones a user may state otherwise
    undeclared: frozenset = frozenset()

    def port_of(self, name: str) -> str | None:
        """The port a variable belongs to, or None."""
        for spec in self.inputs + self.outputs:
            if any(e.name == name for e in spec.elements):
                return spec.port.name
        return None


def _unit(v) -> str:
    if v.unit:
        return v.unit
    dt = v.declaredType
    return (getattr(dt, "unit", None) or "") if dt is not None else ""


def _scalar_start(v, text):
    if text is None:
        return None
    t = v.type
    if t in FLOAT_TYPES:
        return float(text)
    if t in INT_TYPES:
        return int(float(text))
    if t == "Boolean":
        return text in ("true", "1", True)
    return text


def _start_values(v, count: int):
    """The start value of a variable as a scalar, or a list for an array;
    None when it has none (or its count does not match)."""
    if v.start is None:
        return None
    if count == 1 and not v.dimensions:
        return _scalar_start(v, v.start)
    parts = str(v.start).split()
    if len(parts) == 1:
        parts = parts * count
    if len(parts) != count:
        return None
    return [_scalar_start(v, p) for p in parts]


def _shape(v, md_vars: dict, starts: Mapping[str, Any], path: str) -> tuple:
    if not v.dimensions:
        return ()
    shape = []
    by_vr = {w.valueReference: w for w in md_vars.values()}
    for d in v.dimensions:
        if d.start is not None:
            n = int(d.start)
        else:
            ref = by_vr.get(d.valueReference)
            if ref is None:
                raise FmuError(f"'{path}': variable '{v.name}' has a dimension from value "
                               f"reference {d.valueReference}, which is no variable", path=path)
            n = starts.get(ref.name, ref.start)
            try:
                n = int(n)
            except (TypeError, ValueError):
                raise FmuError(f"'{path}': the size of '{v.name}' comes from '{ref.name}', "
                               f"which has no integer value ({n!r}): give it a start value",
                               path=path) from None
        if not 0 <= n <= MAX_ELEMENTS:
            raise FmuError(f"'{path}': variable '{v.name}' would have dimension {n}; "
                           f"dimensions must be 0 to {MAX_ELEMENTS}", path=path)
        shape.append(n)
    return tuple(shape)


def _portname(name: str) -> str:
    """FMI names may hold dots (``body.pos[1]``); port names may not."""
    return name.replace(".", "_")


def interface(md, *, vectors: bool = True, start: Mapping[str, Any] | None = None,
              path: str = "") -> Interface:
    """The block's view of a model description.

    Numeric inputs and outputs become ports (FMI 3 arrays, and structured
    names ``pos[0]``, ``pos[1]``... when ``vectors``, become vector ports);
    scalar numeric parameters become block parameters; strings, binaries,
    clocks and empty arrays are left out of the ports (``skipped``) but stay
    readable and settable by name. ``start`` gives the values of structural
    parameters that size arrays.
    """
    version = 2 if md.fmiVersion == "2.0" else 3
    starts = dict(start or {})
    md_vars = {v.name: v for v in md.modelVariables}
    for key, value in starts.items():      # scalars (structural parameters) before they size
        v = md_vars.get(key)
        if v is not None and not v.dimensions:
            coerce_start(v, Element(key, v.valueReference, access_type(v.type, version), (),
                                    v.type), value, path)
    variables: dict[str, Element] = {}
    skipped: list[str] = []
    scalars = []                 # (causality, element, variable)
    params = []
    for v in md.modelVariables:
        shape = _shape(v, md_vars, starts, path)
        el = Element(v.name, v.valueReference, access_type(v.type, version), shape, v.type)
        variables[v.name] = el
        if v.causality not in ("input", "output", "parameter"):
            continue
        kind = kind_of(v.type)
        if kind is None or 0 in shape or (v.causality == "parameter" and shape):
            skipped.append(v.name)
            continue
        if v.causality == "parameter":
            params.append((Param(v.name, _scalar_start(v, v.start), _unit(v),
                                 v.description or ""), el))
        else:
            scalars.append((v.causality, el, v))
    ports: dict[str, list[PortSpec]] = {"input": [], "output": []}
    taken: set[str] = set()

    def add(caus, elements, shape, pname, v, kind):
        if pname in taken:
            raise FmuError(f"FMU '{path}': two variables map to the port name '{pname}'; "
                           "open it with vectors=False", path=path)
        taken.add(pname)
        default = None
        if caus == "input":
            st = [_start_values(md_vars[e.name], e.count) for e in elements]
            if all(s is not None for s in st):
                flat = [x for s in st for x in (s if isinstance(s, list) else [s])]
                default = flat[0] if shape == () else np.array(flat).reshape(shape)
        ports[caus].append(PortSpec(Port(pname, shape, _unit(v), v.description or "", kind,
                                         default=default), tuple(elements)))

    groups: dict[tuple, list] = {}
    for caus, el, v in scalars:
        m = _ARRAY.match(v.name) if (vectors and not el.shape) else None
        key = (caus, el.access, m.group(1)) if m else (caus, el.access, v.name, "own")
        groups.setdefault(key, []).append((int(m.group(2)) if m else None, el, v))
    for key, items in groups.items():
        caus, _, base = key[:3]
        kind = kind_of(items[0][2].type)
        if len(key) == 4:        # a scalar or an FMI 3 array of its own
            _, el, v = items[0]
            add(caus, [el], el.shape, _portname(v.name), v, kind)
            continue
        idx = [i for i, _, _ in items]
        units = {_unit(v) for _, _, v in items}
        if len(units) == 1 and sorted(idx) in (list(range(len(idx))),
                                               list(range(1, len(idx) + 1))):
            items = sorted(items, key=lambda it: it[0])
            add(caus, [el for _, el, _ in items], (len(items),), _portname(base), items[0][2],
                kind)
        else:                    # not a clean array: keep the elements as scalars
            for _, el, v in items:
                add(caus, [el], (), _portname(v.name), v, kind)
    inputs, outputs = tuple(ports["input"]), tuple(ports["output"])
    owner = {e.name: s.port.name for s in inputs for e in s.elements}
    declared = {u.variable.name: u for u in md.outputs}
    feedthrough, undeclared = {}, set()
    for spec in outputs:
        deps: set[str] = set()
        for e in spec.elements:
            unk = declared.get(e.name)
            if unk is None or unk.dependencies is None:
                deps |= set(owner.values())        # not declared: assume direct
                undeclared.add(spec.port.name)
            else:
                deps |= {owner[d.name] for d in unk.dependencies if d.name in owner}
        feedthrough[spec.port.name] = tuple(sorted(deps))
    return Interface(version, inputs, outputs, tuple(params), feedthrough, variables, skipped,
                     frozenset(undeclared))


# ------------------------------------------------------------ start values
def declared_range(md_var) -> tuple[float, float]:
    """The ``min`` and ``max`` a variable declares (its own, else its declared
    type's), -inf and inf where none is given."""
    def bound(attr, default):
        for src in (md_var, getattr(md_var, "declaredType", None)):
            v = getattr(src, attr, None) if src is not None else None
            if v not in (None, ""):
                try:
                    return float(v)
                except (TypeError, ValueError):
                    return default
        return default
    return bound("min", -np.inf), bound("max", np.inf)


def check_range(md_var, values, path: str, what: str) -> None:
    """Refuse values outside the variable's declared min/max, naming it."""
    lo, hi = declared_range(md_var)
    if lo == -np.inf and hi == np.inf:
        return
    arr = np.asarray(values, dtype=float)
    bad = (arr < lo) | (arr > hi)
    if bad.any():
        v = arr.ravel()[int(np.argmax(bad.ravel()))]
        raise FmuError(f"FMU '{path}': {what} {v:g} for '{md_var.name}' is outside its declared "
                       f"range [{lo:g}, {hi:g}] (modelDescription.xml min/max)", path=path)


def coerce_start(md_var, el: Element, value, path: str):
    """Check a start value against its variable's type and return it as
    the value to set: a flat list of ``el.count`` numbers, a str or bytes."""
    name = el.name
    t = md_var.type

    def bad(what):
        return FmuError(f"FMU '{path}': start value {value!r} for '{name}' ({t}) {what}",
                        path=path)

    if t == "String":
        if not isinstance(value, str):
            raise bad("is not a string")
        if "\x00" in value:
            raise bad("holds a NUL character, which would end the string in C: remove it")
        return value
    if t == "Binary":
        if isinstance(value, (bytes, bytearray)):
            return bytes(value)
        if isinstance(value, str):
            try:
                return bytes.fromhex(value)
            except ValueError:
                raise bad("is not hexadecimal bytes (write it as 'a1b2...')") from None
        raise bad("is not bytes")
    if t == "Clock":
        raise bad("cannot be given: clocks are not supported")
    items = list(np.ravel(value)) if isinstance(value, (list, tuple, np.ndarray)) else [value]
    if len(items) != el.count:
        raise bad(f"has {len(items)} values where the variable holds {el.count}")
    out = []
    for x in items:
        x = x.item() if isinstance(x, np.generic) else x
        if t == "Boolean":
            if not isinstance(x, bool):
                raise bad("is not a boolean: give true or false")
            out.append(x)
            continue
        if isinstance(x, bool):
            raise bad("is a boolean where a number is expected")
        if t == "Enumeration" and isinstance(x, str):
            items_ = {it.name: int(it.value) for it in
                      (getattr(md_var.declaredType, "items", None) or [])}
            if x not in items_:
                raise bad(f"is not an item of the enumeration ({', '.join(items_) or 'none'})")
            x = items_[x]
        if not isinstance(x, (int, float)):
            raise bad("is not a number")
        if t in FLOAT_TYPES:
            if not np.isfinite(x):
                raise bad("is not finite")
            out.append(float(x))
            continue
        if isinstance(x, float) and not float(x).is_integer():
            raise bad("is not a whole number")
        x = int(x)
        lo, hi = INT_RANGES.get(t, INT_RANGES["Int32" if el.access == "Integer" else "Int64"])
        if not lo <= x <= hi:
            raise bad(f"is outside the range of its type, {lo} to {hi}")
        if t == "Enumeration":
            values = [int(it.value) for it in (getattr(md_var.declaredType, "items", None) or [])]
            if values and x not in values:
                raise bad(f"is not one of the enumeration's values {values}")
        out.append(x)
    if t != "Enumeration":
        check_range(md_var, out, path, "start value")
    return out
