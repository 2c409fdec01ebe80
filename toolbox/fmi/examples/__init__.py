"""Small FMUs of our own C source, for tests, benchmarks and the demo.

Every one is built on the toolbox's one FMI wrapper family
(``toolbox/fmi/c``: ``tb_model.h``, ``tb_fmi2.c``, ``tb_fmi3.c``), as the
exported models are. ``build_example(name, out_dir, fmi_version=2)``
compiles one of those whose variables are listed here (the builder
generates their table; co-simulation by their own step):

- ``lag``: first-order lag ``T dy/dt = k u - y`` (input u, output y).
- ``gain``: ``y = k u``, direct feedthrough.
- ``msd``: mass-spring-damper ``m x'' + c x' + k x = F`` (RK4 sub-steps).
- ``vdp``: Van der Pol oscillator, no inputs (RK4 sub-steps).
- ``counter``: integer and boolean ports.
- ``faulty``: ``y = t``; doStep fails at ``fail_time`` with ``fail_status``.
- ``crash``: ``y = t``; from ``crash_time`` on, doStep crashes the process as
  ``mode`` says (1 segfault, 2 abort, 3 exit(3), 4 an endless loop; 5 slow,
  20 ms per step, and 6 an endless loop, each said once on stderr).

``build_standalone(name, out_dir, fmi_version)`` builds the standalone FMUs of
``standalone/``: hand-written variable tables and model descriptions, as FMUs
of other tools come, with both interfaces (model exchange, and co-simulation
by the wrapper's internal Euler solver with events):

- ``bouncing_ball``: state events (impacts) and a clock-like time event.
- ``vanderpol``: smooth; a step event (completedIntegratorStep) at each sign
  change of x0.
- ``stair``: time events every second; asks to terminate at t = 9 s.
- ``feedthrough``: every FMI type echoed from input to output (FMI 2: Real,
  Integer, Boolean, String, Enumeration).
- ``statespace`` (FMI 3 only): arrays sized by the structural parameter n.
- ``resource``: reads its output (42) from ``resources/y.txt`` at
  initialisation, as FMUs load their tables.
- ``me_faulty``: ``x' = -x``, one state event; from ``fail_time`` on the get
  of its states, derivatives or event indicators fails (``fail_call`` 1, 2,
  3), or its indicator is NaN (4), as faulty FMUs of other tools do.
"""
from __future__ import annotations

from pathlib import Path

from toolbox.fmi.build import FmuSpec, Variable, build_fmu, find_compiler, package_fmu, wrapper_files

__all__ = ["EXAMPLES", "STANDALONE", "example_spec", "build_example", "build_standalone"]

_HERE = Path(__file__).parent
P, I, O, L = "parameter", "input", "output", "local"

EXAMPLES: dict[str, tuple[str, list[Variable], float, float]] = {
    "lag": ("first-order lag T dy/dt = k u - y", [
        Variable("u", causality=I, start=0.0, unit="", description="input"),
        Variable("y", causality=O, unit="", description="output", depends_on=()),
        Variable("T", causality=P, start=1.0, unit="s", description="time constant"),
        Variable("k", causality=P, start=1.0, description="static gain"),
        Variable("y0", causality=P, start=0.0, variability="fixed", description="initial output"),
    ], 10.0, 0.01),
    "gain": ("static gain y = k u", [
        Variable("u", causality=I, start=0.0),
        Variable("y", causality=O, depends_on=("u",)),
        Variable("k", causality=P, start=1.0),
    ], 1.0, 0.01),
    "sum2": ("weighted sum y = u1 + c u2", [
        Variable("u1", causality=I, start=0.0),
        Variable("u2", causality=I, start=0.0),
        Variable("y", causality=O, depends_on=("u1", "u2")),
        Variable("c", causality=P, start=-1.0),
    ], 1.0, 0.01),
    "ramp_lag": ("first-order lag T dy/dt = k u - y interpolating its input", [
        Variable("u", causality=I, start=0.0, description="input (interpolated with its "
                 "derivative)"),
        Variable("y", causality=O, depends_on=()),
        Variable("T", causality=P, start=1.0, unit="s"),
        Variable("k", causality=P, start=1.0),
    ], 10.0, 0.01),
    "msd": ("mass-spring-damper m x'' + c x' + k x = F", [
        Variable("F", causality=I, start=0.0, unit="N", description="applied force"),
        Variable("x", causality=O, unit="m", description="position", depends_on=()),
        Variable("v", causality=O, unit="m/s", description="velocity", depends_on=()),
        Variable("m", causality=P, start=1.0, unit="kg", description="mass"),
        Variable("c", causality=P, start=0.4, unit="N.s/m", description="damping"),
        Variable("k", causality=P, start=4.0, unit="N/m", description="stiffness"),
        Variable("x0", causality=P, start=1.0, unit="m", variability="fixed"),
        Variable("v0", causality=P, start=0.0, unit="m/s", variability="fixed"),
        Variable("n_sub", kind="int", causality=P, start=10, variability="fixed",
                 description="RK4 sub-steps per communication step"),
    ], 10.0, 0.01),
    "vdp": ("Van der Pol oscillator", [
        Variable("x0", causality=O, start=2.0, depends_on=()),
        Variable("x1", causality=O, start=0.0, depends_on=()),
        Variable("mu", causality=P, start=1.0),
        Variable("n_sub", kind="int", causality=P, start=1, variability="fixed"),
    ], 20.0, 0.01),
    "counter": ("integer and boolean ports", [
        Variable("enable", kind="bool", causality=I, start=True),
        Variable("count", kind="int", causality=O, depends_on=()),
        Variable("parity", kind="bool", causality=O, depends_on=()),
        Variable("level", causality=O, depends_on=()),
        Variable("increment", kind="int", causality=P, start=1),
    ], 1.0, 0.1),
    "crash": ("crashes the process on purpose", [
        Variable("y", causality=O, unit="s", depends_on=()),
        Variable("crash_time", causality=P, start=0.5, unit="s"),
        Variable("mode", kind="int", causality=P, start=1,
                 description="1 segfault, 2 abort, 3 exit(3), 4 endless loop, 5 20 ms per "
                 "step, 6 endless loop said on stderr"),
    ], 1.0, 0.1),
    "faulty": ("fails on purpose", [
        Variable("y", causality=O, unit="s", depends_on=()),
        Variable("fail_time", causality=P, start=0.5, unit="s"),
        Variable("fail_status", kind="int", causality=P, start=3),
    ], 1.0, 0.1),
}


def example_spec(name: str) -> FmuSpec:
    """The :class:`FmuSpec` of example ``name``."""
    if name not in EXAMPLES:
        raise KeyError(f"no example FMU '{name}'; examples: {', '.join(EXAMPLES)}")
    desc, variables, stop, step = EXAMPLES[name]
    return FmuSpec(name, variables, (_HERE / f"{name}.c").read_text(), description=desc,
                   stop_time=stop, step_size=step, interpolates_inputs=name == "ramp_lag",
                   directional=name in ("gain", "sum2"))


def build_example(name: str, out_dir, fmi_version: int = 2) -> Path:
    """Build example ``name`` into ``out_dir/<name>_fmi<version>.fmu``."""
    return build_fmu(example_spec(name), Path(out_dir) / f"{name}_fmi{fmi_version}.fmu",
                     fmi_version=fmi_version)


_STANDALONE = _HERE / "standalone"
# name -> (model identifier, FMI versions it has)
STANDALONE: dict[str, tuple[str, tuple[int, ...]]] = {
    "bouncing_ball": ("TbBouncingBall", (2, 3)),
    "vanderpol": ("TbVanDerPol", (2, 3)),
    "stair": ("TbStair", (2, 3)),
    "feedthrough": ("TbFeedthrough", (2, 3)),
    "statespace": ("TbStateSpace", (3,)),
    "resource": ("TbResource", (2, 3)),
    "dc_motor": ("DCMotor", (2,)),
    "me_faulty": ("TbMeFaulty", (2, 3)),
    "dahlquist": ("TbDahlquist", (2,)),
    "roberts": ("TbRoberts", (2,)),
}


def build_standalone(name: str, out_dir, fmi_version: int = 2) -> Path:
    """Build standalone FMU ``name`` (model exchange and co-simulation) into
    ``out_dir/<name>_fmi<version>.fmu``."""
    if name not in STANDALONE:
        raise KeyError(f"no standalone FMU '{name}'; they are: {', '.join(STANDALONE)}")
    ident, versions = STANDALONE[name]
    if fmi_version not in versions:
        raise ValueError(f"standalone FMU '{name}' exists for FMI {versions} only")
    files = {**wrapper_files(fmi_version),
             f"{name}.c": (_STANDALONE / f"{name}.c").read_text()}
    xml = (_STANDALONE / f"{name}.fmi{fmi_version}.xml").read_text()
    resources = {f.name[len(name) + 1:]: f.read_bytes()
                 for f in _STANDALONE.glob(f"{name}.*.txt")}
    return package_fmu(ident, files, fmi_version, Path(out_dir) / f"{name}_fmi{fmi_version}.fmu",
                       compiler=find_compiler(), description=lambda sources: xml,
                       resources=resources)


def resolve_example(spec) -> str:
    """The path of ``example:NAME`` or ``example:NAME:VERSION`` (one of
    :data:`EXAMPLES` or :data:`STANDALONE`, FMI version 2 unless the FMU
    exists only as 3), built on first use into a private folder (mode 0700,
    ours: an example FMU somebody else put in a shared folder would run as
    our code); anything else is returned as it is."""
    import os
    import tempfile

    from toolbox.errors import FmuError
    from toolbox.runtime import private_dir, temp_dir

    text = str(spec)
    if not text.startswith("example:"):
        return text
    _, name, *rest = text.split(":")
    if name not in EXAMPLES and name not in STANDALONE:
        raise FmuError(f"no example FMU '{name}': the examples are "
                       + ", ".join([*EXAMPLES, *STANDALONE]), path=text)
    versions = STANDALONE[name][1] if name in STANDALONE else (2, 3)
    try:
        version = int(rest[0]) if rest else (2 if 2 in versions else versions[0])
    except ValueError:
        raise FmuError(f"'{text}': the FMI version after the name is 2 or 3", path=text) \
            from None
    if version not in versions:
        raise FmuError(f"'{text}': example '{name}' exists for FMI "
                       + " and ".join(map(str, versions)), path=text)
    folder = private_dir(Path(tempfile.gettempdir()) / f"toolbox-examples-{os.getuid()}")
    if folder is None:
        folder = temp_dir("examples")
    # one build per version of the sources: a changed example is rebuilt
    folder = folder / _sources_digest()
    folder.mkdir(mode=0o700, exist_ok=True)
    target = folder / f"{name}_fmi{version}.fmu"
    if target.is_file():
        return str(target)
    build = build_standalone if name in STANDALONE else build_example
    return str(build(name, folder, version))


def _sources_digest() -> str:
    """A short digest of every source the example FMUs are built from (their
    C, XML and resources, the wrappers, the builder)."""
    import hashlib

    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for f in sorted([*here.rglob("*.c"), *here.rglob("*.h"), *here.rglob("*.xml"),
                     *here.rglob("*.txt"), *(here.parent / "c").glob("*"),
                     here.parent / "build.py", Path(__file__)]):
        if f.is_file():
            digest.update(f.name.encode() + b"\0" + f.read_bytes())
    return digest.hexdigest()[:12]
