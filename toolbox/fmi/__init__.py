"""FMI: FMUs as blocks (FMI 2.0 and 3.0, co-simulation and model exchange,
in process or isolated in a worker) and building FMUs from C code."""
from toolbox.fmi.archive import extract_fmu
from toolbox.fmi.block import FmuBlock, InProcessFmuBlock
from toolbox.fmi.build import FmuSpec, Variable, build_fmu
from toolbox.fmi.description import interface, read_description
from toolbox.fmi.isolated import IsolatedFmuBlock

__all__ = ["FmuBlock", "InProcessFmuBlock", "IsolatedFmuBlock", "FmuSpec", "Variable",
           "build_fmu", "extract_fmu", "interface", "read_description"]
