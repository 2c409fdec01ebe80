"""One configuration layer for every TOML file the toolbox reads.

Vehicles, gain files, LQR weights, scenarios, missions, tuning objectives
and requirement files are all read by :func:`load`: the file is decoded
(UTF-8) and parsed (TOML), then checked against a schema made of the few
node types below. Every value is checked for its type, sign, finiteness
and bounds; booleans are never taken as numbers, nor a fraction as a whole
number; unknown keys are refused. Every error is a :class:`ConfigError`
that names the file, the key, what was expected and what was given::

    models/quadrotor/x.toml: params.m.value: expected a number > 0 (kg); given true

A dataclass whose fields are made with :func:`setting` is a schema too
(:func:`schema_of`), and :func:`build` makes the dataclass from a checked
table, so design targets and weights are declared once, with their units.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from toolbox.errors import ToolboxError

__all__ = ["ConfigError", "REQUIRED", "OMIT", "Number", "Text", "Flag", "Value", "Raw", "Vector", "ListOf",
           "Table", "Tagged", "read_toml", "load", "check", "setting", "schema_of", "build", "units_of",
           "show"]


class _Required:
    def __repr__(self):
        return "REQUIRED"


#: the default of a key that must be given
REQUIRED: Any = _Required()
#: the default of a key that stays out of the checked table when not given
OMIT: Any = type("_Omit", (), {"__repr__": lambda self: "OMIT"})()


class ConfigError(ToolboxError, ValueError):
    """A configuration file (or value) that cannot be used.

    Attributes
    ----------
    file : str
        The file, or where the value came from (``--radius``).
    key : str
        The dotted key (``obstacles[0].radius``); "" for the whole file.
    expected, given : str or None
        What the key needs, and what the file has.
    problem : str or None
        What is wrong, when it is not a value against its expectation (an
        unknown key, a file that is not UTF-8).
    line : int or None
        The line, for decoding and syntax errors.
    """

    def __init__(self, file, key: str, expected: str | None = None, given: str | None = None,
                 *, problem: str | None = None, line: int | None = None):
        self.file, self.key, self.expected, self.given, self.line = \
            str(file), key, expected, given, line
        self.problem = problem
        where = f"{file}" + (f", line {line}" if line is not None else "") + \
            (f": {key}" if key else "")
        text = f"{where}: {problem if problem is not None else 'expected ' + str(expected)}"
        super().__init__(text + (f"; given {given}" if given is not None else ""))


_ESCAPES = {"\\": "\\\\", '"': '\\"', "\b": "\\b", "\t": "\\t", "\n": "\\n",
            "\f": "\\f", "\r": "\\r"}


def show(v) -> str:
    """A value as the TOML file writes it (``true``, ``"abc"``, ``[1, 2]``,
    ``a table``)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):           # TOML's escapes: a control character never reaches a terminal
        return '"' + "".join(_ESCAPES.get(ch) or (f"\\u{ord(ch):04x}" if ord(ch) < 0x20
                                                   or 0x7f <= ord(ch) < 0xa0 else ch)
                             for ch in v) + '"'
    if isinstance(v, dict):
        return "a table" if v else "an empty table"
    if isinstance(v, (list, tuple)):
        text = "[" + ", ".join(show(x) for x in v) + "]"
        return text if len(text) <= 60 else text[:56] + " ...]"
    return repr(v)


def _join(key: str, sub: str | int) -> str:
    if isinstance(sub, int):
        return f"{key}[{sub}]"
    return f"{key}.{sub}" if key else sub


# ---------------------------------------------------------------- the nodes
class Node:
    """A schema node: ``check(value, file, key)`` returns the value checked
    (and converted: numbers to float, vectors to tuples)."""

    default: Any = REQUIRED
    doc: str = ""

    def expected(self) -> str:                 # pragma: no cover - every node has one
        raise NotImplementedError

    def check(self, v, file, key):             # pragma: no cover
        raise NotImplementedError

    def fail(self, file, key, v):
        raise ConfigError(file, key, self.expected() + (f" ({self.doc})" if self.doc else ""),
                          show(v))


class Number(Node):
    """A finite number (never a boolean), with its unit and bounds:
    ``gt`` / ``lt`` strict, ``min`` / ``max`` inclusive; ``integer`` takes
    whole numbers only (``0.7`` is refused, not rounded)."""

    def __init__(self, unit: str = "", *, default=REQUIRED, gt=None, min=None, lt=None,
                 max=None, integer: bool = False, nonzero: bool = False, doc: str = ""):
        self.unit, self.default, self.doc = unit, default, doc
        self.gt, self.min, self.lt, self.max = gt, min, lt, max
        self.integer, self.nonzero = integer, nonzero

    def expected(self) -> str:
        parts = []
        if self.gt is not None:
            parts.append(f"> {self.gt:g}")
        if self.min is not None:
            parts.append(f">= {self.min:g}")
        if self.lt is not None:
            parts.append(f"< {self.lt:g}")
        if self.max is not None:
            parts.append(f"<= {self.max:g}")
        if self.nonzero:
            parts.append("not 0")
        what = "a whole number" if self.integer else "a finite number"
        unit = f" [{self.unit}]" if self.unit and self.unit != "1" else ""
        return f"{what}{' ' + ' and '.join(parts) if parts else ''}{unit}"

    def check(self, v, file, key):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(file, key, v)
        if self.integer and not isinstance(v, int):
            self.fail(file, key, v)
        if not math.isfinite(v) or (self.gt is not None and not v > self.gt) or \
                (self.min is not None and not v >= self.min) or \
                (self.lt is not None and not v < self.lt) or \
                (self.max is not None and not v <= self.max) or (self.nonzero and v == 0):
            self.fail(file, key, v)
        return int(v) if self.integer else float(v)


class Text(Node):
    """A string, one of ``choices`` when given."""

    def __init__(self, choices=None, *, default=REQUIRED, nonempty: bool = False,
                 doc: str = ""):
        self.choices = tuple(choices) if choices is not None else None
        self.default, self.nonempty, self.doc = default, nonempty, doc

    def expected(self) -> str:
        if self.choices:
            return "one of " + ", ".join(show(c) for c in self.choices)
        return "a non-empty string" if self.nonempty else "a string"

    def check(self, v, file, key):
        if not isinstance(v, str) or (self.choices and v not in self.choices) or \
                (self.nonempty and not v.strip()):
            self.fail(file, key, v)
        return v


class Flag(Node):
    """``true`` or ``false`` (never a number)."""

    def __init__(self, *, default=REQUIRED, doc: str = ""):
        self.default, self.doc = default, doc

    def expected(self) -> str:
        return "true or false"

    def check(self, v, file, key):
        if not isinstance(v, bool):
            self.fail(file, key, v)
        return v


class Value(Node):
    """One value of any scalar kind (number, boolean or string): a start
    value of an FMU variable, whose type the FMU knows."""

    def __init__(self, *, default=REQUIRED, doc: str = ""):
        self.default, self.doc = default, doc

    def expected(self) -> str:
        return "a number, true/false or a string"

    def check(self, v, file, key):
        if isinstance(v, (dict, list)) or (isinstance(v, float) and not math.isfinite(v)):
            self.fail(file, key, v)
        return v


class Raw(Node):
    """Any value, for the caller to check (a table whose schema depends on
    its own keys)."""

    def __init__(self, what: str = "a value", *, default=REQUIRED, doc: str = ""):
        self.what, self.default, self.doc = what, default, doc

    def expected(self) -> str:
        return self.what

    def check(self, v, file, key):
        return v


class Vector(Node):
    """``n`` numbers in a list (each checked as ``item``); a tuple of floats."""

    def __init__(self, n: int, unit: str = "", *, default=REQUIRED, item: Number | None = None,
                 doc: str = ""):
        self.n, self.item = n, item or Number(unit)
        self.default, self.doc = default, doc

    def expected(self) -> str:
        unit = f" [{self.item.unit}]" if self.item.unit else ""
        bounds = self.item.expected().removeprefix("a finite number").removesuffix(unit)
        return f"a list of {self.n} finite numbers{bounds}{unit}"

    def check(self, v, file, key):
        if not isinstance(v, list) or len(v) != self.n:
            self.fail(file, key, v)
        try:
            return tuple(self.item.check(x, file, _join(key, i)) for i, x in enumerate(v))
        except ConfigError:
            self.fail(file, key, v)


class ListOf(Node):
    """A list of ``item`` (``[[name]]`` tables, or values), at least
    ``min_len`` long."""

    def __init__(self, item: Node, *, min_len: int = 0, default=REQUIRED, doc: str = ""):
        self.item, self.min_len, self.default, self.doc = item, min_len, default, doc

    def expected(self) -> str:
        if isinstance(self.item, (Table, Tagged)):
            what = "tables"
        elif isinstance(self.item, Vector):
            what = "lists" + self.item.expected().removeprefix("a list")
        else:
            what = f"values ({self.item.expected()})"
        least = f"at least {self.min_len} " if self.min_len else ""
        return f"a list of {least}{what}"

    def check(self, v, file, key):
        if not isinstance(v, list) or len(v) < self.min_len:
            self.fail(file, key, v)
        return [self.item.check(x, file, _join(key, i)) for i, x in enumerate(v)]


class Table(Node):
    """A table with the keys ``fields`` (a key whose node has no default is
    required); other keys are refused, or checked as ``rest`` when given
    (a table of named entries, ``[modules.<name>]``). Returns a dict with
    every field present (defaults filled in; a default of None stays)."""

    def __init__(self, fields: Mapping[str, Node] | None = None, *, rest: Node | None = None,
                 default=REQUIRED, doc: str = ""):
        self.fields = dict(fields or {})
        self.rest, self.default, self.doc = rest, default, doc

    def expected(self) -> str:
        return "a table"

    def check(self, v, file, key):
        if not isinstance(v, dict):
            self.fail(file, key, v)
        out = {}
        for k, x in v.items():
            node = self.fields.get(k, self.rest)
            if node is None:
                allowed = ", ".join(self.fields) or "(none)"
                raise ConfigError(file, _join(key, k),
                                  problem=f"unknown key; the keys here are: {allowed}")
            out[k] = node.check(x, file, _join(key, k))
        for k, node in self.fields.items():
            if k in out or node.default is OMIT:
                continue
            if node.default is REQUIRED:
                raise ConfigError(file, _join(key, k), f"{node.expected()}"
                                  + (f" ({node.doc})" if node.doc else ""), "nothing (missing)")
            # a callable default (dict, list) is an empty table or list, checked so
            # that its own defaults are filled in
            out[k] = node.check(node.default(), file, _join(key, k)) if callable(node.default) \
                else node.default
        return out


class Tagged(Node):
    """A table whose ``tag`` key (``type = "sphere"``) picks its schema."""

    def __init__(self, tag: str, variants: Mapping[str, Table], *, doc: str = ""):
        self.tag, self.variants, self.doc = tag, dict(variants), doc

    def expected(self) -> str:
        return f"a table with {self.tag} = " + " | ".join(show(k) for k in self.variants)

    def check(self, v, file, key):
        if not isinstance(v, dict):
            self.fail(file, key, v)
        kind = v.get(self.tag)
        if kind not in self.variants:
            raise ConfigError(file, _join(key, self.tag),
                              "one of " + ", ".join(show(k) for k in self.variants),
                              "nothing (missing)" if kind is None else show(kind))
        schema = self.variants[kind]
        rest = {k: x for k, x in v.items() if k != self.tag}
        return {self.tag: kind, **schema.check(rest, file, key)}


# ---------------------------------------------------------------- reading
#: a configuration file larger than this is refused (bytes)
MAX_BYTES = 16 * 1024 * 1024


def read_toml(path, what: str = "configuration") -> dict:
    """The table of a TOML file; a missing file, a folder, bytes that are
    not UTF-8 or a syntax error are a :class:`ConfigError` with the file
    (and the line)."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(path, "", problem=f"give a {what} file (.toml), not a folder")
    from toolbox.errors import ConfigurationError
    from toolbox.files import read_bounded

    if not path.exists():
        raise ConfigError(path, "", problem=f"not found: no {what} file there")
    try:
        raw = read_bounded(path, f"{what} file", MAX_BYTES)
    except ConfigurationError as exc:       # a device, a FIFO, a file too large, unreadable
        raise ConfigError(path, "", problem=str(exc).split("' ", 1)[-1]) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        at = raw[:exc.start].count(b"\n") + 1
        raise ConfigError(path, "", problem=f"not UTF-8 text (byte 0x{raw[exc.start]:02x}); "
                          "save the file as UTF-8", line=at) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        line = None
        if "(at line " in msg:
            msg, _, pos = msg.partition(" (at line ")
            line = int(pos.split(",")[0])
        elif "(at end of document)" in msg:
            msg = msg.replace(" (at end of document)", "")
            line = text.count("\n") + 1
        raise ConfigError(path, "", problem=f"not valid TOML: {msg}", line=line) from None


def load(path, schema: Node, what: str = "configuration") -> dict:
    """Read a TOML file and check it against ``schema``: the one way the
    toolbox reads its configuration files."""
    return schema.check(read_toml(path, what), str(path), "")


def check(value, schema: Node, source: str, key: str = ""):
    """Check a value that did not come from a file (a command-line option,
    a keyword argument) against a schema; ``source`` names where it came
    from in the error."""
    return schema.check(value, source, key)


# --------------------------------------------------------------- dataclasses
def setting(default, unit: str = "", doc: str = "", **bounds):
    """A dataclass field that is also a schema :class:`Number`:
    ``omega_p: float = setting(0.5, "rad/s", "position loops", gt=0)``."""
    return dataclasses.field(default=default, metadata={"unit": unit, "doc": doc,
                                                        "bounds": bounds})


def schema_of(cls, *, partial: bool = False, extra: Mapping[str, Node] | None = None,
              table_default=dict) -> Table:
    """The :class:`Table` of a dataclass made with :func:`setting` fields
    (numbers; ``bool`` and ``str`` fields too, a ``str`` field's metadata may
    give ``choices``); a key left out takes the field's default, or stays
    out of the table with ``partial`` (for settings layered over others).
    The table itself may be left out (``table_default=dict``: all defaults)."""
    fields: dict[str, Node] = {}
    for f in dataclasses.fields(cls):
        meta = f.metadata
        default = OMIT if partial else f.default
        if f.type in ("bool", bool):
            fields[f.name] = Flag(default=default, doc=meta.get("doc", ""))
            continue
        if f.type in ("str", str):
            fields[f.name] = Text(meta.get("choices"), default=default, doc=meta.get("doc", ""))
            continue
        fields[f.name] = Number(meta.get("unit", ""), default=default, doc=meta.get("doc", ""),
                                   integer=f.type in ("int", int), **meta.get("bounds", {}))
    fields.update(extra or {})
    return Table(fields, default=table_default)


def build(cls, table: Mapping):
    """The dataclass ``cls`` from a checked table (keys that are not fields
    of ``cls`` are left out)."""
    names = {f.name for f in dataclasses.fields(cls)}
    return cls(**{k: v for k, v in table.items() if k in names})


def units_of(cls) -> dict:
    """``{field: unit}`` of a dataclass made with :func:`setting`."""
    return {f.name: f.metadata.get("unit", "") for f in dataclasses.fields(cls)}


def fmu_solver_fields() -> dict:
    """The keys of how an FMU runs, shared by loop files' ``[plant]`` and
    requirement files' ``[test.solver]`` (:class:`~toolbox.fmi.FmuBlock`'s
    arguments of those names)."""
    return {
        "interface": Text(("cs", "me"), default=None),
        "solver": Text(("euler", "rk4", "cvode"), default="euler"),
        "substeps": Number(integer=True, min=1, max=1_000_000, default=1),
        "rtol": Number(gt=0, default=None, doc="cvode: relative tolerance"),
        "atol": Number(gt=0, default=None, doc="cvode: absolute tolerance"),
        "max_step": Number("s", gt=0, default=None, doc="cvode: the longest step"),
    }
