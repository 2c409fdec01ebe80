"""Build FMI 2.0 and FMI 3.0 FMUs from C model code.

A model is C code written against ``c/tb_model.h`` (the ``model_*``
functions of the toolbox's one FMI wrapper family, ``c/tb_fmi2.c`` and
``c/tb_fmi3.c``) plus a list of :class:`Variable`. This module writes the
model description, generates ``model_config.h`` (the struct ``Model`` with
the arrays ``r``, ``i``, ``b`` and the index macros ``V_<name>``) and
``model_vars.c`` (the variable table, start values, token), compiles the
wrapper with the model using the system C compiler, and zips the FMU
atomically, with ``sources/`` included. The built FMU needs no Python to run.

Value references: 0 is ``time``, then the reals, the integers and the
booleans in the order of the variables (``TB_VR_R(V_x)`` is the value
reference of real ``x``).

The FMI headers come from FMPy (``fmpy/c-code``); stubs for the FMI functions
the wrapper does not support are generated from those headers, so that every
symbol an importer looks up exists and returns an error when called.
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import math
import os
import re
import shutil
import uuid
import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

from toolbox.core.ports import parse_unit
from toolbox.errors import FmuError
from toolbox.files import atomic_write
from toolbox.runtime import run_compiler, temp_dir

__all__ = ["Variable", "FmuSpec", "build_fmu", "package_fmu", "wrapper_files", "find_compiler",
           "fmi_headers"]

_C_DIR = Path(__file__).with_name("c")
_PART = r"[A-Za-z_][A-Za-z0-9_]*(\[[0-9]+\])*"
_NAME = re.compile(rf"^{_PART}(\.{_PART})*$")   # FMI structured names: a.b[2].c
_CAUSALITIES = ("parameter", "input", "output", "local")
_SI_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class Variable:
    """One scalar variable of an FMU.

    Parameters
    ----------
    name : str
        An identifier, optionally with indices (``pos[0]``).
    kind : {"float", "int", "bool"}
    causality : {"parameter", "input", "output", "local"}
    start : float, int or bool
        Required for parameters and inputs; for locals it is the initial value.
    unit : str
        SI unit (written into ``UnitDefinitions``).
    variability : str, optional
        Defaults: parameters ``"tunable"``, float signals ``"continuous"``,
        int and bool signals ``"discrete"``.
    depends_on : sequence of str, optional
        For an output: the inputs it depends on directly. ``None`` means every
        input; ``()`` means none (no direct feedthrough).
    """

    name: str
    kind: str = "float"
    causality: str = "local"
    start: float | int | bool | None = None
    unit: str = ""
    description: str = ""
    variability: str | None = None
    depends_on: Sequence[str] | None = None
    derivative_of: str | None = None       # model exchange: the state this is the derivative of

    @property
    def var(self) -> str:
        if self.variability:
            return self.variability
        if self.causality == "parameter":
            return "tunable"
        return "continuous" if self.kind == "float" else "discrete"


@dataclass
class FmuSpec:
    """What to build: the model's identity, variables and C code."""

    model_identifier: str
    variables: list[Variable]
    model_c: str
    description: str = ""
    extra_sources: dict[str, str] = field(default_factory=dict)
    start_time: float = 0.0
    stop_time: float = 1.0
    step_size: float = 1e-3
    work_size: int = 0
    generation_tool: str = "toolbox"
    cflags: tuple[str, ...] = ("-O2",)
    #: model exchange beside co-simulation: the model's C defines
    #: ``model_nx``, ``model_get_x``, ``model_set_x`` and
    #: ``model_derivatives`` (the variables with ``derivative_of`` are the
    #: derivatives in the model description)
    model_exchange: bool = False
    #: the communication step may vary (a sampled model: only whole multiples
    #: of its period, so it says it cannot)
    variable_step: bool = True
    #: FMI 2 co-simulation: the model takes first derivatives of its real
    #: inputs (fmi2SetRealInputDerivatives; tb_input_derivative in its C)
    interpolates_inputs: bool = False
    #: co-simulation provides directional derivatives (the model's C
    #: defines model_directional)
    directional: bool = False


def fmi_headers() -> Path:
    """The folder of FMI C headers shipped with FMPy."""
    import fmpy

    path = Path(fmpy.__file__).with_name("c-code")
    if not (path / "fmi2Functions.h").is_file():
        raise FmuError(f"FMPy's FMI headers are missing from '{path}': reinstall fmpy")
    return path


@contextlib.contextmanager
def _build_dir():
    """A folder ``toolbox-build-<pid>-*`` for one build, removed after it (and
    by the next command's sweep when this process is killed)."""
    folder = temp_dir("build")
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def find_compiler(cc: str | None = None) -> str:
    """The C compiler to use: ``cc``, else ``$CC``, else ``gcc``."""
    name = cc or os.environ.get("CC") or "gcc"
    exe = shutil.which(name)
    if exe is None:
        raise FmuError(f"no C compiler '{name}' on this machine: building an FMU compiles C code; "
                       "install gcc (for example 'apt-get install gcc') or set CC to a compiler")
    return exe


def _check(spec: FmuSpec) -> None:
    if not re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", spec.model_identifier or ""):
        raise FmuError(f"model identifier {spec.model_identifier!r} must be a C identifier")
    seen = set()
    macros = set()
    for v in spec.variables:
        plain = v.name[4:-1] if v.derivative_of and v.name.startswith("der(") and \
            v.name.endswith(")") else v.name
        if not plain or not _NAME.match(plain):
            raise FmuError(f"variable name {v.name!r} is not allowed: use identifiers with "
                           "optional [index] suffixes, joined by dots")
        if v.name in seen:
            raise FmuError(f"variable '{v.name}' is declared twice: names must be unique")
        seen.add(v.name)
        m = _macro(v.name)
        if m in macros:
            raise FmuError(f"variable '{v.name}' clashes with another after C name mangling")
        macros.add(m)
        if v.kind not in ("float", "int", "bool"):
            raise FmuError(f"variable '{v.name}': kind {v.kind!r} is not float, int or bool")
        if v.causality not in _CAUSALITIES:
            raise FmuError(f"variable '{v.name}': causality {v.causality!r} is not one of "
                           f"{_CAUSALITIES}")
        if v.causality in ("parameter", "input") and v.start is None:
            raise FmuError(f"{v.causality} '{v.name}' needs a start value")
        if v.start is not None and v.kind == "float" and not math.isfinite(float(v.start)):
            raise FmuError(f"variable '{v.name}': start value {v.start!r} is not finite; "
                           "give a finite number")
        if v.depends_on is not None:
            inputs = {w.name for w in spec.variables if w.causality == "input"}
            bad = set(v.depends_on) - inputs
            if bad:
                raise FmuError(f"output '{v.name}' depends on {sorted(bad)}, which are not inputs")
    if not (spec.step_size > 0 and spec.stop_time > spec.start_time):
        raise FmuError("the default experiment needs step_size > 0 and stop_time > start_time")


def _macro(name: str) -> str:
    return "V_" + re.sub(r"[^A-Za-z0-9_]", "_", name)


def _ordered(spec: FmuSpec) -> list[Variable]:
    """The independent variable ``time`` (value reference 0), then the reals,
    the integers and the booleans: the value-reference order."""
    time = Variable("time", "float", "independent", None, "s", "simulation time")
    return ([time] + [v for v in spec.variables if v.kind == "float"]
            + [v for v in spec.variables if v.kind == "int"]
            + [v for v in spec.variables if v.kind == "bool"])


def _c_list(values: Iterable, fmt) -> str:
    items = [fmt(v) for v in values]
    return "{" + (", ".join(items) if items else "0") + "}"


def _groups(ordered: list[Variable]):
    return ([v for v in ordered if v.kind == "float" and v.causality != "independent"],
            [v for v in ordered if v.kind == "int"], [v for v in ordered if v.kind == "bool"])


def _config_h(spec: FmuSpec, ordered: list[Variable]) -> str:
    """``model_config.h``: the struct ``Model`` and the index macros."""
    reals, ints, bools = _groups(ordered)
    lines = ["/* generated by toolbox.fmi.build: do not edit */",
             "#ifndef TB_MODEL_CONFIG_H", "#define TB_MODEL_CONFIG_H",
             '#include "tb_model.h"',
             f"#define NR {len(reals)}", f"#define NI {len(ints)}", f"#define NB {len(bools)}",
             f"#define NWORK {spec.work_size}",
             "/* the model's variables: reals, integers, booleans, and scratch space */",
             "typedef struct {", "    double r[NR > 0 ? NR : 1];",
             "    int32_t i[NI > 0 ? NI : 1];", "    bool b[NB > 0 ? NB : 1];",
             "    double work[NWORK > 0 ? NWORK : 1];", "} Model;",
             "#define M ((Model *)in->m)",
             "/* value references: 0 is time, then reals, integers, booleans */",
             "#define TB_VR_R(k) ((unsigned)(1 + (k)))",
             "#define TB_VR_I(k) ((unsigned)(1 + NR + (k)))",
             "#define TB_VR_B(k) ((unsigned)(1 + NR + NI + (k)))"]
    for group in (reals, ints, bools):
        lines += [f"#define {_macro(v.name)} {k}" for k, v in enumerate(group)]
    lines += ["#endif", ""]
    return "\n".join(lines)


def _settable(v: Variable) -> str:
    """When ``v`` may be set (tb_model.h's SET_*)."""
    if v.causality == "input":
        return "SET_ANY" if v.kind == "float" else "SET_DISCRETE"
    if v.causality == "parameter":
        return "SET_ANY" if v.var == "tunable" else "SET_INIT"
    if v.causality == "local" and v.start is not None:
        return "SET_INIT"
    return "SET_NO"


def _vars_c(spec: FmuSpec, ordered: list[Variable], token: str) -> str:
    """``model_vars.c``: the variable table, the start values, the token and
    the interfaces, for the wrapper."""
    reals, ints, bools = _groups(ordered)
    vr = {v.name: k for k, v in enumerate(ordered)}
    rows = []
    for arr, ctype, tb, group in (("r", "double", "T_F64", reals), ("i", "int32_t", "T_I32", ints),
                                  ("b", "bool", "T_BOOL", bools)):
        rows += [f"    {{{vr[v.name]}, {tb}, offsetof(Model, {arr}) + {k} * sizeof({ctype}), 1, -1, "
                 f"{_settable(v)}}},  /* {v.name} */" for k, v in enumerate(group)]
    interfaces = "TB_CS | TB_ME" if spec.model_exchange else "TB_CS"
    return "\n".join([
        "/* generated by toolbox.fmi.build: do not edit */",
        "#include <string.h>", '#include "model_config.h"', "",
        "const TbVar TB_VARS[] = {", *rows, "};",
        "const size_t TB_NVARS = sizeof(TB_VARS) / sizeof(TB_VARS[0]);",
        "const size_t TB_MODEL_SIZE = sizeof(Model);",
        f'const char *TB_TOKEN = "{token}";',
        f"const double TB_CS_STEP = {float(spec.step_size)!r};",
        "static const double START_R[NR > 0 ? NR : 1] = "
        + _c_list(reals, lambda v: repr(float(v.start or 0.0))) + ";",
        "static const int32_t START_I[NI > 0 ? NI : 1] = "
        + _c_list(ints, lambda v: str(int(v.start or 0))) + ";",
        "static const bool START_B[NB > 0 ? NB : 1] = "
        + _c_list(bools, lambda v: "1" if v.start else "0") + ";",
        "void model_start(void *m) {",
        "    Model *s = (Model *)m;",
        "    memcpy(s->r, START_R, sizeof START_R);",
        "    memcpy(s->i, START_I, sizeof START_I);",
        "    memcpy(s->b, START_B, sizeof START_B);",
        "}",
        f"int model_interfaces(void) {{ return {interfaces}; }}", ""])


def _stubs(version: int, implemented: str) -> str:
    """C definitions, returning an error, of every FMI function the wrapper
    does not define, generated from FMPy's function-type header."""
    text = (fmi_headers() / f"fmi{version}FunctionTypes.h").read_text()
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    have = set(re.findall(rf"\b(fmi{version}\w+)\b", implemented))
    out = [f'#include "fmi{version}Functions.h"', ""]
    for ret, name, args in re.findall(
            rf"typedef\s+([\w\s\*]+?)\s*(fmi{version}\w+)TYPE\s*\(([^;]*?)\)\s*;", text, re.S):
        if name in have:
            continue
        ret = " ".join(ret.split())
        parts, names = [], []
        for k, a in enumerate(" ".join(args.split()).split(",")):
            a = a.strip()
            if not a or a == "void":
                continue
            words = [w for w in re.sub(r"\[\]", "", a).replace("*", " ").split()
                     if w != "const"]
            if len(words) == 1:          # an unnamed parameter: name it
                a = a.replace("[]", f" arg{k}[]") if "[]" in a else f"{a} arg{k}"
                words.append(f"arg{k}")
            parts.append(a)
            names.append(words[-1])
        args = ", ".join(parts) or "void"
        body = "".join(f"(void){n}; " for n in names)
        if ret.endswith("Status"):
            body += f"return fmi{version}Error;"
        elif ret == "void":
            body += "return;"
        else:
            body += "return 0;"
        out.append(f"{ret} {name}({args}) {{ {body} }}")
    return "\n".join(out) + "\n"


def _unit_defs(ordered: list[Variable]) -> str:
    units = sorted({v.unit for v in ordered if v.unit})
    if not units:
        return ""
    rows = ["  <UnitDefinitions>"]
    for u in units:
        parsed = parse_unit(u)
        if parsed is None:
            rows.append(f"    <Unit name={quoteattr(u)}/>")
            continue
        scale, dims = parsed
        attrs = " ".join(f'{k}="{dims[k]}"' for k in _SI_BASE if dims.get(k))
        if scale != 1.0:
            attrs += f' factor="{scale!r}"'
        rows.append(f"    <Unit name={quoteattr(u)}><BaseUnit {attrs}/></Unit>")
    rows.append("  </UnitDefinitions>")
    return "\n".join(rows) + "\n"


def _fmt_start(v: Variable) -> str:
    if v.kind == "bool":
        return "true" if v.start else "false"
    if v.kind == "int":
        return str(int(v.start))
    return repr(float(v.start))


def _flag(on: bool) -> str:
    return "true" if on else "false"


def _generation_time() -> str:
    """When the FMU was generated (UTC, ISO 8601), for the model
    description: ``SOURCE_DATE_EPOCH`` when set (reproducible builds), else
    now. The GUID does not depend on it."""
    import datetime as dt
    import os

    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    t = dt.datetime.fromtimestamp(int(epoch), dt.UTC) if epoch and epoch.isdigit() \
        else dt.datetime.now(dt.UTC)
    return t.strftime("%Y-%m-%dT%H:%M:%SZ")


def _model_description(spec: FmuSpec, ordered: list[Variable], token: str, version: int,
                       sources: list[str]) -> str:
    vr = {v.name: k for k, v in enumerate(ordered)}
    inputs = [v.name for v in ordered if v.causality == "input"]
    outputs = [v for v in ordered if v.causality == "output"]
    head = ['<?xml version="1.0" encoding="UTF-8"?>']
    desc = quoteattr(spec.description)
    when = f'generationDateAndTime="{_generation_time()}"'
    if version == 2:
        head.append(
            f'<fmiModelDescription fmiVersion="2.0" modelName="{spec.model_identifier}" '
            f'guid="{token}" description={desc} generationTool="{spec.generation_tool}" '
            f'{when} variableNamingConvention="structured" numberOfEventIndicators="0">')
        files = "".join(f'<File name="{s}"/>' for s in sources if s.endswith(".c"))
        if spec.model_exchange:
            head.append(
                f'  <ModelExchange modelIdentifier="{spec.model_identifier}" '
                'completedIntegratorStepNotNeeded="true" '
                'canGetAndSetFMUstate="true" canSerializeFMUstate="true" '
                'canNotUseMemoryManagementFunctions="true" '
                'providesDirectionalDerivative="true">'
                f'<SourceFiles>{files}</SourceFiles></ModelExchange>')
        head.append(
            f'  <CoSimulation modelIdentifier="{spec.model_identifier}" '
            f'canHandleVariableCommunicationStepSize="{_flag(spec.variable_step)}" '
            + ('canInterpolateInputs="true" ' if spec.interpolates_inputs else '')
            + ('providesDirectionalDerivative="true" ' if spec.directional else '')
            + 'canGetAndSetFMUstate="true" '
            'canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true">'
            f'<SourceFiles>{files}</SourceFiles></CoSimulation>')
    else:
        head.append(
            f'<fmiModelDescription fmiVersion="3.0" modelName="{spec.model_identifier}" '
            f'instantiationToken="{token}" description={desc} '
            f'generationTool="{spec.generation_tool}" {when} '
            'variableNamingConvention="structured">')
        if spec.model_exchange:
            head.append(
                f'  <ModelExchange modelIdentifier="{spec.model_identifier}" '
                'canGetAndSetFMUState="true" canSerializeFMUState="true" '
                'needsCompletedIntegratorStep="false" providesDirectionalDerivatives="true"/>')
        head.append(
            f'  <CoSimulation modelIdentifier="{spec.model_identifier}" '
            f'canHandleVariableCommunicationStepSize="{_flag(spec.variable_step)}" '
            + ('providesDirectionalDerivatives="true" ' if spec.directional else '')
            + 'canGetAndSetFMUState="true" '
            'canSerializeFMUState="true" hasEventMode="false"/>')
    body = [_unit_defs(ordered).rstrip("\n")] if _unit_defs(ordered) else []
    body.append(f'  <DefaultExperiment startTime="{spec.start_time!r}" '
                f'stopTime="{spec.stop_time!r}" stepSize="{spec.step_size!r}"/>')
    body.append("  <ModelVariables>")
    scalars = [v for v in ordered if not (version == 2 and v.causality == "independent")]
    index2 = {v.name: k + 1 for k, v in enumerate(scalars)}
    for v in scalars:
        attrs = [f"name={quoteattr(v.name)}", f'valueReference="{vr[v.name]}"']
        if v.description:
            attrs.append(f"description={quoteattr(v.description)}")
        attrs.append(f'causality="{v.causality}"')
        attrs.append(f'variability="{v.var}"' if v.causality != "independent"
                     else 'variability="continuous"')
        has_start = v.start is not None and v.causality != "output"
        if v.causality == "output" or (v.causality == "local" and v.start is None):
            attrs.append('initial="calculated"')
        elif v.causality == "local":
            attrs.append('initial="exact"')
        unit = f" unit={quoteattr(v.unit)}" if v.unit and v.kind == "float" else ""
        start = f' start="{_fmt_start(v)}"' if has_start else ""
        if version == 2:
            tag = {"float": "Real", "int": "Integer", "bool": "Boolean"}[v.kind]
            der = f' derivative="{index2[v.derivative_of]}"' if v.derivative_of else ""
            body.append(f"    <ScalarVariable {' '.join(attrs)}><{tag}{unit}{start}{der}/>"
                        "</ScalarVariable>")
        else:
            tag = {"float": "Float64", "int": "Int32", "bool": "Boolean"}[v.kind]
            der = f' derivative="{vr[v.derivative_of]}"' if v.derivative_of else ""
            body.append(f"    <{tag} {' '.join(attrs)}{unit}{start}{der}/>")
    body.append("  </ModelVariables>")
    body.append("  <ModelStructure>")

    def deps(o: Variable) -> list[str]:
        return inputs if o.depends_on is None else list(o.depends_on)

    if version == 2:
        ders = [v for v in scalars if v.derivative_of] if spec.model_exchange else []
        if outputs:
            body.append("    <Outputs>")
            for o in outputs:
                d = " ".join(str(index2[n]) for n in deps(o))
                kinds = " ".join("dependent" for _ in deps(o))
                body.append(f'      <Unknown index="{index2[o.name]}" dependencies="{d}"'
                            + (f' dependenciesKind="{kinds}"' if kinds else "") + "/>")
            body.append("    </Outputs>")
        if ders:                 # each derivative may depend on every state and input
            body.append("    <Derivatives>")
            body += [f'      <Unknown index="{index2[v.name]}"/>' for v in ders]
            body.append("    </Derivatives>")
        if outputs or ders:
            body.append("    <InitialUnknowns>")
            for o in sorted([*outputs, *ders], key=lambda v: index2[v.name]):
                d = (f' dependencies="{" ".join(str(index2[n]) for n in deps(o))}"'
                     if o.causality == "output" else "")
                body.append(f'      <Unknown index="{index2[o.name]}"{d}/>')
            body.append("    </InitialUnknowns>")
    else:
        ders = [v for v in ordered if v.derivative_of] if spec.model_exchange else []
        for o in outputs:
            d = " ".join(str(vr[n]) for n in deps(o))
            kinds = " ".join("dependent" for _ in deps(o))
            body.append(f'    <Output valueReference="{vr[o.name]}" dependencies="{d}"'
                        + (f' dependenciesKind="{kinds}"' if kinds else "") + "/>")
        body += [f'    <ContinuousStateDerivative valueReference="{vr[v.name]}"/>' for v in ders]
        for o in outputs:
            d = " ".join(str(vr[n]) for n in deps(o))
            body.append(f'    <InitialUnknown valueReference="{vr[o.name]}" dependencies="{d}"/>')
        body += [f'    <InitialUnknown valueReference="{vr[v.name]}"/>' for v in ders]
    body.append("  </ModelStructure>")
    return "\n".join(head + body + ["</fmiModelDescription>", ""])


def _build_description(spec: FmuSpec, sources: list[str]) -> str:
    files = "\n".join(f'      <SourceFile name="{s}"/>' for s in sources if s.endswith(".c"))
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiBuildDescription fmiVersion="3.0">\n'
            f'  <BuildConfiguration modelIdentifier="{spec.model_identifier}">\n'
            f'    <SourceFileSet language="C99">\n{files}\n    </SourceFileSet>\n'
            '    <Library name="m"/>\n  </BuildConfiguration>\n</fmiBuildDescription>\n')


def _platform(version: int) -> str:
    import fmpy

    return fmpy.platform if version == 2 else fmpy.platform_tuple


def build_fmu(spec: FmuSpec, path: str | os.PathLike, *, fmi_version: int = 2,
              cc: str | None = None) -> Path:
    """Build a co-simulation FMU and write it to ``path`` (atomically).

    Raises
    ------
    FmuError
        Duplicate or malformed variables, non-finite start values, no C
        compiler, or C code that does not compile (with the compiler's output).
    """
    if fmi_version not in (2, 3):
        raise FmuError(f"FMI version {fmi_version!r} is not supported: use 2 or 3")
    _check(spec)
    compiler = find_compiler(cc)
    path = Path(path)
    ordered = _ordered(spec)
    files = wrapper_files(fmi_version)
    digest = hashlib.sha256()
    for part in (spec.model_identifier, spec.model_c, repr(spec.variables), str(fmi_version),
                 *files.values(), *spec.extra_sources.values(), "me" * spec.model_exchange,
                 repr(spec.step_size)):
        digest.update(part.encode())
    token = "{" + str(uuid.UUID(digest.hexdigest()[:32])) + "}"
    files.update({
        "model_config.h": _config_h(spec, ordered),
        "model_vars.c": _vars_c(spec, ordered, token),
        "model.c": spec.model_c,
        **spec.extra_sources,
    })
    return package_fmu(spec.model_identifier, files, fmi_version, path, compiler=compiler,
                       cflags=spec.cflags,
                       description=lambda sources: _model_description(
                           spec, ordered, token, fmi_version, sources),
                       build_description=(lambda sources: _build_description(spec, sources))
                       if fmi_version == 3 else None)


def wrapper_files(fmi_version: int) -> dict[str, str]:
    """The source files of the toolbox's FMI wrapper for ``fmi_version``,
    by name in the FMU's ``sources/``: ``tb_model.h``, the wrapper
    ``tb_fmi<version>.c`` and the shared part it includes (named ``.inc``,
    so that it is not compiled on its own)."""
    wrapper = f"tb_fmi{fmi_version}.c"
    return {"tb_model.h": (_C_DIR / "tb_model.h").read_text(),
            "tb_common.c.inc": (_C_DIR / "tb_common.c").read_text(),
            wrapper: (_C_DIR / wrapper).read_text().replace('#include "tb_common.c"',
                                                            '#include "tb_common.c.inc"')}


def package_fmu(identifier: str, files: dict[str, str], fmi_version: int, path,
                *, compiler: str, cflags=("-O2",), description, build_description=None,
                resources: dict[str, bytes] | None = None) -> Path:
    """Compile the C files of ``files`` (with FMPy's FMI headers, and stubs
    for every FMI function they leave out) into
    ``binaries/<platform>/<identifier>.so`` and zip the FMU atomically, with
    ``sources/`` and ``resources/``. ``description(sources)`` returns
    modelDescription.xml."""
    path = Path(path)
    files = dict(files)
    implemented = "\n".join(t for n, t in files.items() if n.endswith((".c", ".inc")))
    files[f"fmi{fmi_version}_stubs.c"] = _stubs(fmi_version, implemented)
    for h in fmi_headers().glob(f"fmi{fmi_version}*.h"):
        files[h.name] = h.read_text()
    sources = sorted(files)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _build_dir() as tmp:
        root = Path(tmp) / "fmu"
        src = root / "sources"
        src.mkdir(parents=True)
        for name, text in files.items():
            (src / name).write_text(text)
        bindir = root / "binaries" / _platform(fmi_version)
        bindir.mkdir(parents=True)
        lib = bindir / f"{identifier}.so"
        c_files = [str(src / n) for n in sources if n.endswith(".c")]
        cmd = [compiler, "-shared", "-fPIC", "-std=c99", "-D_POSIX_C_SOURCE=200809L",
               *cflags, "-Wall", "-Werror=implicit-function-declaration", f"-I{src}", "-o",
               str(lib), *c_files, "-lm"]
        proc = run_compiler(cmd, tmp=tmp)
        if proc.returncode != 0:
            raise FmuError(f"compiling FMU '{identifier}' failed:\n{proc.stderr.strip()}",
                           path=str(path))
        (root / "modelDescription.xml").write_text(description(sources))
        for name, data in (resources or {}).items():
            (root / "resources").mkdir(exist_ok=True)
            (root / "resources" / name).write_bytes(data)
        if build_description is not None:
            (src / "buildDescription.xml").write_text(build_description(sources))
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
            for f in sorted(root.rglob("*")):
                if f.is_file():
                    zf.write(f, f.relative_to(root).as_posix())
        atomic_write(path, buf.getvalue())
    return path
