"""The closed loop: one wiring of a plant and a controller for every study.

:func:`closed_loop` puts a plant block and a controller block into one
diagram, feeds the controller's measurement inputs from the plant's outputs
and the plant's actuated inputs from the controller's commands, and the
remaining inputs (references, disturbances) from source blocks. Studies,
missions, loop files and the SSP export all build their loops with it, so
a loop is wired the same way wherever it runs.
"""
from __future__ import annotations

from collections.abc import Mapping

from toolbox.core.block import Block
from toolbox.core.diagram import Diagram

__all__ = ["closed_loop"]


def _source(src) -> str:
    """``"block.port"`` of a source given as a block (its only output), a
    ``(block, port)`` pair or a ``"block.port"`` path."""
    if isinstance(src, str):
        return src
    if isinstance(src, tuple):
        return f"{src[0].name}.{src[1]}"
    if len(src.outputs) != 1:
        raise ValueError(f"block '{src.name}' has {len(src.outputs)} outputs: give "
                         "(block, port) for the one that feeds the loop")
    return f"{src.name}.{src.outputs[0].name}"


def closed_loop(name: str, plant: Block, controller: Block, *,
                measure: Mapping[str, str], actuate: Mapping[str, str],
                inputs: Mapping[str, object] | None = None,
                sensors: Mapping[str, Block] | None = None,
                blocks=()) -> Diagram:
    """The diagram ``name`` of ``plant`` under ``controller``.

    Parameters
    ----------
    measure : mapping
        ``{controller input: plant output}``: what the controller measures
        (ports or elements, ``"pos"`` or ``"pos[0]"``).
    actuate : mapping
        ``{plant input: controller output}``: what the controller drives.
    inputs : mapping, optional
        ``{"ctrl.ref" or "plant.F_ext" style path: source}``: the other
        inputs of the loop (a reference, a disturbance), each fed by a source
        block (its only output), a ``(block, port)`` pair, or the path of an
        output of one of ``blocks``. Source blocks are added to the diagram.
    sensors : mapping, optional
        ``{controller input: block}``: a block with one input and one output
        put between the plant's output and the controller (noise, a filter).
    blocks : iterable of Block
        Further blocks (the caller wires what ``inputs`` does not).
    """
    d = Diagram(name)
    sources = [s if isinstance(s, Block) else s[0] for s in (inputs or {}).values()
               if not isinstance(s, str)]
    seen = set()
    for blk in (*sources, *blocks, controller, plant, *(sensors or {}).values()):
        if id(blk) not in seen:
            seen.add(id(blk))
            d.add(blk)
    for dst, src in (inputs or {}).items():
        d.connect(_source(src), dst)
    for port, out in actuate.items():
        d.connect(f"{controller.name}.{out}", f"{plant.name}.{port}")
    for port, out in measure.items():
        sensor = (sensors or {}).get(port)
        if sensor is None:
            d.connect(f"{plant.name}.{out}", f"{controller.name}.{port}")
        else:
            d.connect(f"{plant.name}.{out}", f"{sensor.name}.{sensor.inputs[0].name}")
            d.connect(f"{sensor.name}.{sensor.outputs[0].name}", f"{controller.name}.{port}")
    return d
