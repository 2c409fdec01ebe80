"""toolbox: co-simulation toolbox for designing and comparing controllers of a
VTOL quad-rotor, built on FMI.

The core (ports, blocks, diagrams, the fixed-step master and results) lives in
:mod:`toolbox.core`; FMU import in :mod:`toolbox.fmi`.
"""
from toolbox.core import (
    Block,
    Diagram,
    Master,
    Param,
    Port,
    Result,
)

__all__ = ["Block", "Diagram", "Master", "Param", "Port", "Result"]
__version__ = "0.1.0"
