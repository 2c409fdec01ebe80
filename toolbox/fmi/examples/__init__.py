"""Small FMUs of our own C source, for tests, benchmarks and the demo.

``build_example(name, out_dir, fmi_version=2)`` compiles one of them with the
toolbox's FMI wrapper:

- ``lag``: first-order lag ``T dy/dt = k u - y`` (input u, output y).
- ``gain``: ``y = k u``, direct feedthrough.
- ``msd``: mass-spring-damper ``m x'' + c x' + k x = F`` (RK4 sub-steps).
- ``vdp``: Van der Pol oscillator, no inputs (RK4 sub-steps).
- ``counter``: integer and boolean ports.
- ``faulty``: ``y = t``; doStep fails at ``fail_time`` with ``fail_status``.
"""
from __future__ import annotations

from pathlib import Path

from toolbox.fmi.build import FmuSpec, Variable, build_fmu

__all__ = ["EXAMPLES", "example_spec", "build_example"]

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
                   stop_time=stop, step_size=step)


def build_example(name: str, out_dir, fmi_version: int = 2) -> Path:
    """Build example ``name`` into ``out_dir/<name>_fmi<version>.fmu``."""
    return build_fmu(example_spec(name), Path(out_dir) / f"{name}_fmi{fmi_version}.fmu",
                     fmi_version=fmi_version)
