"""One FMU run as a result, the way ``fmpy.simulate_fmu`` gives one: the
FMU through the master, with start values, constant or tabulated inputs,
and the outputs recorded on a grid. ``toolbox fmu simulate`` is this
function and a CSV."""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from toolbox.errors import ToolboxError

__all__ = ["simulate_fmu", "input_table"]


def input_table(blk, path):
    """An :class:`~toolbox.core.table.InputTable` feeding the FMU block's
    inputs from a CSV file: columns named after ports, FMI variables or port
    elements ``u[0]``; values checked against the variables' types and
    ranges."""
    from toolbox.core.table import InputTable, read_table
    from toolbox.fmi.description import check_range

    t, cols = read_table(path)
    ports = {p.name: p for p in blk.inputs}
    by_var = {e.name: s.port.name for s in blk._iface.inputs for e in s.elements
              if s.port.shape == ()}
    signals, seen = {}, {}
    for col, values in cols.items():
        name = by_var.get(col, col)
        base, _, idx = name.partition("[")
        if name in ports and ports[name].shape == ():
            signals[name] = values
            continue
        if base in ports and idx.endswith("]") and idx[:-1].isdigit():
            seen.setdefault(base, {})[int(idx[:-1])] = values
            continue
        if name in ports:          # a vector port: one column per element
            n = ports[name].size
            raise ToolboxError(f"--input {path}: input '{name}' is a vector of {n} elements; "
                               f"give it as the columns {name}[0] to {name}[{n - 1}], not one "
                               f"column '{col}'")
        listed = [p if ports[p].shape == () else f"{p}[0]..{p}[{ports[p].size - 1}]"
                  for p in ports]
        raise ToolboxError(f"--input {path}: column '{col}' is not an input of the FMU; "
                           f"inputs: {', '.join(listed) or '(none)'}")
    for base, parts in seen.items():
        n = ports[base].size
        if sorted(parts) != list(range(n)):
            raise ToolboxError(f"--input {path}: input '{base}' has {n} elements; give the "
                               f"columns {base}[0] to {base}[{n - 1}]")
        signals[base] = np.stack([parts[i] for i in range(n)], axis=1).reshape(
            (len(t), *ports[base].shape))
    md_vars = {v.name: v for v in blk.model_description.modelVariables}
    for name, values in signals.items():
        spec = next(s for s in blk._iface.inputs if s.port.name == name)
        if ports[name].kind != "float":
            frac = np.asarray(values, float) % 1
            if np.any(frac != 0):
                row = int(np.argmax(np.ravel(frac != 0)))
                raise ToolboxError(f"--input {path}: input '{name}' is of type "
                                   f"{md_vars[spec.elements[0].name].type} and takes whole "
                                   f"numbers; the column holds {float(np.ravel(values)[row])!r}")
        for e in spec.elements:
            check_range(md_vars[e.name], values, path, f"--input value of input '{name}':")
    discrete = [s.port.name for s in blk._iface.inputs if s.port.name in signals and any(
        md_vars[e.name].variability != "continuous" for e in s.elements)]
    return InputTable("input", t, signals, kinds={k: ports[k].kind for k in signals},
                      discrete=discrete, units={k: ports[k].unit for k in signals})


def _plain(res):
    """The result with the block's prefix ``fmu.`` taken off the names."""
    from toolbox.core import Result

    def own(d):
        return {k.split(".", 1)[1]: v for k, v in d.items() if k.startswith("fmu.")}

    return Result(res.time, own(res.signals), res.status, res.reason, own(res.units),
                  meta=dict(res.meta), labels=own(res.labels))


def simulate_fmu(path, *, stop: float | None = None, step: float | None = None,
                 start: Mapping[str, Any] | None = None, interface: str | None = None,
                 solver: str = "euler", substeps: int = 1, input=None,
                 output_variables: Sequence[str] | None = None,
                 output_interval: float | None = None, isolate: bool = False,
                 timeout: float | None = None, progress: bool = False,
                 rtol: float | None = None, atol: float | None = None,
                 max_step: float | None = None, log_categories=None,
                 recording: str = "toolbox", input_derivatives: bool = False):
    """Run the FMU at ``path`` and return its :class:`~toolbox.core.Result`
    (signals named by output).

    ``start``: values by name: parameters and start values are set, numeric
    inputs held constant (string and binary inputs set once). ``input``: a
    CSV of input signals (:func:`input_table`). ``stop``, ``step``: s, from
    the default experiment (else 1 s and 500 steps). ``interface``, ``solver``,
    ``substeps``: as :class:`~toolbox.fmi.FmuBlock` (``cvode`` for stiff model
    exchange). ``output_variables``: the outputs to record (default all);
    ``output_interval``: s between recorded points, a whole multiple of the
    step. ``isolate``: the FMU in a worker process (a crash is an error),
    ``timeout`` the longest an FMI call may take there. ``rtol``, ``atol``,
    ``max_step``: CVode's tolerances and longest step (s), as
    :class:`~toolbox.fmi.FmuBlock` (the longest step by default a fiftieth of
    the run, as FMPy's); ``log_categories``: the FMU's log
    categories to switch on and print (or "all"). ``recording``: ``"fmpy"``
    records a co-simulation FMU's outputs as FMPy does, before the inputs of
    their time are set (:class:`~toolbox.fmi.FmuBlock`);
    ``input_derivatives``: the inputs' slopes given to an FMU that
    interpolates its inputs (FMPy's ``set_input_derivatives``).

    ``result.meta["final_values"]`` holds the final values of outputs that
    are not numbers (strings, binaries). An error mid-run raises with the
    partial result as ``error.result`` (names without the prefix).
    """
    from toolbox.core import Diagram, Master, Result
    from toolbox.core.master import check_memory, run_steps
    from toolbox.fmi import FmuBlock
    from toolbox.fmi.block import open_fmu

    starts = dict(start or {})
    _, md, _, _ = open_fmu(str(path), interface)
    ports = {v.name for v in md.modelVariables if v.causality == "input"}
    params = {v.name for v in md.modelVariables if v.causality == "parameter"}
    known = {v.name for v in md.modelVariables}
    for k in starts:
        if k not in known:
            raise ToolboxError(f"--start {k}: the FMU has no parameter or input of that name; "
                               f"parameters: {', '.join(sorted(params)) or '(none)'}; inputs: "
                               f"{', '.join(sorted(ports)) or '(none)'}")
    de = md.defaultExperiment
    t0 = float(de.startTime) if de is not None and de.startTime is not None else 0.0
    stop = stop if stop is not None else (
        float(de.stopTime) if de is not None and de.stopTime is not None else 1.0)
    step = step if step is not None else (
        float(de.stepSize) if de is not None and de.stepSize is not None else
        (stop - t0) / 500)
    if solver == "cvode" and max_step is None and math.isfinite(stop) and stop > t0:
        max_step = (stop - t0) / 50          # FMPy's longest CVode step: a fiftieth of the run
    kw = dict(interface=interface, solver=solver, substeps=substeps, rtol=rtol, atol=atol,
              max_step=max_step, log_categories=log_categories, recording=recording,
              input_derivatives=input_derivatives)
    if isolate:
        kw.update(isolate=True, timeout=timeout)
    elif timeout is not None:
        raise ToolboxError("--timeout needs --isolate: a call inside this process cannot be "
                           "interrupted")
    plain = {k: v for k, v in starts.items() if k not in params and k not in ports}
    # numeric inputs become constant signals; everything else is a start value
    blk = FmuBlock(str(path), "fmu", start=plain, **kw)
    try:
        inputs = {k: v for k, v in starts.items() if k in ports}
        skipped = set(blk.skipped)
        extra = {k: v for k, v in starts.items() if k in skipped and k not in plain}
        if extra:      # string and binary inputs and parameters are start values too
            blk.close()
            blk = FmuBlock(str(path), "fmu", start={**plain, **extra}, **kw)
            inputs = {k: v for k, v in inputs.items() if k not in skipped}
        for k, v in starts.items():
            if k in params and k not in skipped:
                blk.set_param(k, v)
        names = {p.name for p in blk.inputs}
        d = Diagram("simulate")
        d.add(blk)
        table = input_table(blk, input) if input else None
        if table is not None:
            d.add(table)
            for p in table.outputs:
                d.connect(f"input.{p.name}", f"fmu.{p.name}")
        for k, v in inputs.items():
            pname = k.replace(".", "_")
            if pname not in names:
                raise ToolboxError(f"--start {k}: the FMU has no scalar input of that name; "
                                   f"inputs: {', '.join(names) or '(none)'}")
            if table is not None and pname in table.values:
                raise ToolboxError(f"--start {k}: the input is also a column of --input")
            port = blk.input(pname)
            if port.shape != ():
                raise ToolboxError(f"--start {k}: input '{pname}' has shape {port.shape}; "
                                   "give it through --input columns")
            value = blk.check_value(blk._iface.inputs[[s.port.name for s in
                                                       blk._iface.inputs].index(pname)]
                                    .elements[0].name, v)
            # no wire: the value is set once, before initialisation, as FMPy sets it
            d.expose_input(f"in_{pname}", f"fmu.{pname}", default=port.coerce(value))
        steps = run_steps(t0, stop, step, (substeps or 1) if blk.interface == "me" else 1,
                          names=("--stop", "--step", "--substeps"))
        outs = [p.name for p in blk.outputs]
        if output_variables is not None:
            wanted = [v.strip() for v in output_variables if v.strip()]
            unknown = [v for v in wanted if v.replace(".", "_") not in outs]
            if not wanted or unknown:
                raise ToolboxError(f"--output-variables {','.join(output_variables)!r}: "
                                   + (f"'{unknown[0]}' is not an output of the FMU; "
                                      if unknown else "name at least one output; ")
                                   + f"outputs: {', '.join(outs) or '(none)'}")
            outs = [v.replace(".", "_") for v in wanted]
        every = 1
        if output_interval is not None:
            ratio = output_interval / step
            if not (math.isfinite(ratio) and ratio >= 1 - 1e-9
                    and abs(ratio - round(ratio)) <= 1e-9 * ratio):
                raise ToolboxError(f"--output-interval {output_interval!r} s: give a "
                                   f"whole multiple of the step {step:g} s")
            every = int(round(ratio))
        check_memory(steps // every, sum(blk.output_port(o).size for o in outs))
        try:
            res = Master(d, step, t0=t0).run(stop, progress=progress,
                                             record=[f"fmu.{o}" for o in outs])
        except ToolboxError as exc:
            if exc.result is not None:
                exc.result = _plain(exc.result)
            raise
        if every > 1:           # the communication points on the output grid
            keep = np.arange(0, len(res), every)
            res = Result(res.time[keep], {k: v[keep] for k, v in res.signals.items()},
                         res.status, res.reason, res.units, res.meta, res.labels)
        out = _plain(res)
        others = [v.name for v in blk.model_description.modelVariables
                  if v.causality == "output" and v.name in skipped]
        if others and res.status != "error":
            out.meta["final_values"] = {k: blk.get(k) for k in others}
        return out
    finally:
        blk.close()
