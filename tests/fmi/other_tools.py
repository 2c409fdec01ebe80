"""FMUs made by other tools, for the tests: PythonFMU builds them from the
Python classes below (``python -m pythonfmu build``), fmu-manipulation-
toolbox makes containers of our example FMUs (``fmucontainer``), and the
``crane-fmu`` wheel ships PythonFMU-made crane FMUs."""
from __future__ import annotations

import importlib.metadata
import subprocess
import sys
import textwrap
from pathlib import Path

FIRST_ORDER = '''
import math
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class FirstOrder(Fmi2Slave):
    """K / (tau s + 1), stepped exactly with its input held over the step:
    at the communication points it is the ZOH discretisation. PythonFMU
    declares no output dependencies, so the toolbox reads y as fed through."""

    author = "toolbox tests"
    description = "first-order lag K / (tau s + 1)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.K, self.tau, self.u, self.y = 2.0, 0.5, 0.0, 0.0
        self.register_variable(Real("K", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("tau", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        a = math.exp(-step_size / self.tau)
        self.y = a * self.y + self.K * (1.0 - a) * self.u
        return True
'''

TYPES = '''
from pythonfmu import (Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real,
                       String)


class Types(Fmi2Slave):
    """Integer, Boolean and String variables; count adds n at every step
    while on, y = gain count, message = greeting and count."""

    author = "toolbox tests"
    description = "Integer, Boolean and String variables"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.greeting, self.gain, self.n, self.on = "hello", 1.5, 0, False
        self.y, self.count, self.message = 0.0, 0, ""
        D = dict(variability=Fmi2Variability.discrete)
        self.register_variable(String("greeting", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.tunable))
        self.register_variable(Real("gain", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Integer("n", causality=Fmi2Causality.input, **D))
        self.register_variable(Boolean("on", causality=Fmi2Causality.input, **D))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Integer("count", causality=Fmi2Causality.output, **D))
        self.register_variable(String("message", causality=Fmi2Causality.output, **D))

    def do_step(self, current_time, step_size):
        self.count += self.n if self.on else 0
        self.y = self.gain * self.count
        self.message = f"{self.greeting} {self.count}"
        return True
'''


def build_pythonfmu(source: str, name: str, out: Path) -> Path:
    """``out/<name>.fmu`` built by PythonFMU from the class ``name`` in ``source``."""
    out.mkdir(parents=True, exist_ok=True)
    script = out / f"{name}.py"
    script.write_text(textwrap.dedent(source))
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d",
                    str(out)], check=True, capture_output=True, timeout=120)
    return out / f"{name}.fmu"


def crane_fmus() -> dict[str, Path]:
    """The FMUs the ``crane-fmu`` wheel installs, by stem."""
    return {Path(str(f)).stem: Path(f.locate()) for f in importlib.metadata.files("crane-fmu")
            if str(f).endswith(".fmu")}


def container(fmus: dict[str, Path], rules: list[str], step: float, out: Path) -> Path:
    """A container FMU of ``fmus`` (name -> path, copied into ``out``) made
    by fmu-manipulation-toolbox's ``fmucontainer`` from CSV ``rules``."""
    import shutil

    out.mkdir(parents=True, exist_ok=True)
    for name, path in fmus.items():
        shutil.copy(path, out / f"{name}.fmu")
    (out / "chain.csv").write_text("rule;from_fmu;from_port;to_fmu;to_port\n"
                                   + "\n".join(rules) + "\n")
    exe = Path(sys.executable).with_name("fmucontainer")
    subprocess.run([str(exe), "-container", f"chain.csv:{step}", "-fmu-directory", str(out)],
                   check=True, capture_output=True, timeout=300, cwd=out)
    return out / "chain.fmu"
