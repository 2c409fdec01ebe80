"""The co-simulation core: ports, blocks, diagrams, the master, results."""
from toolbox.core.block import Block
from toolbox.core.diagram import Diagram, System
from toolbox.core.master import Master
from toolbox.core.ports import Param, Port, parse_unit, units_compatible
from toolbox.core.result import Result
from toolbox.core.testing import run_block
from toolbox.core.wiring import closed_loop
from toolbox.files import atomic_write

__all__ = ["Block", "Diagram", "System", "Master", "Param", "Port", "Result", "atomic_write",
           "parse_unit", "units_compatible", "run_block", "closed_loop"]
