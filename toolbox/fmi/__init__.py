"""FMI: FMUs as blocks (import through FMPy) and building FMUs from C code."""
from toolbox.fmi.archive import extract_fmu
from toolbox.fmi.block import FmuBlock
from toolbox.fmi.build import FmuSpec, Variable, build_fmu

__all__ = ["FmuBlock", "FmuSpec", "Variable", "build_fmu", "extract_fmu"]
