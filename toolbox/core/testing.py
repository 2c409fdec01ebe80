"""A one-block harness: run a block on a sequence of inputs, no diagram."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from toolbox.core.block import Block
from toolbox.core.result import Result

__all__ = ["run_block"]


def run_block(block: Block, inputs: Mapping[str, Any] | None = None, *, dt: float,
              n: int | None = None, t0: float = 0.0) -> Result:
    """Run ``block`` alone for ``n`` steps of ``dt`` (s).

    ``inputs[name]`` is a sequence of values (its first axis is time) or a
    constant; outputs are recorded at each of the ``n`` instants
    ``t0 + k dt`` before advancing, through the block's public, checking
    methods.
    """
    inputs = dict(inputs or {})
    seqs = {}
    for name, v in inputs.items():
        port = block.input(name)
        arr = np.asarray(v)
        if arr.ndim > len(port.shape):
            seqs[name] = arr
    if n is None:
        lengths = {len(a) for a in seqs.values()}
        if len(lengths) != 1:
            raise ValueError("run_block: give n, or input sequences of one common length")
        n = lengths.pop()
    block.start(t0)
    rows: dict[str, list] = {p.name: [] for p in block.outputs}
    try:
        for k in range(n):
            t = t0 + k * dt
            u = {name: (seqs[name][k] if name in seqs else v) for name, v in inputs.items()}
            y = block.output(t, u)
            for name, v in y.items():
                rows[name].append(v)
            block.advance(t, dt, u)
    finally:
        block.stop()
    return Result(t0 + np.arange(n) * dt, {k: np.asarray(v) for k, v in rows.items()})
