"""Plants of the quad-rotor, by name: ``native`` (the CasADi model as a
block) and ``fmu`` (the same model exported here as an FMI 2.0
co-simulation FMU and run through FMPy), or the path of a plant FMU built
elsewhere. Studies and missions take their plant from here."""
from __future__ import annotations

import shutil
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from toolbox.errors import ToolboxError

__all__ = ["PlantKind", "PLANTS", "register_plant", "make_plant"]

#: the ports a plant needs to be flown by the controllers
PLANT_INPUTS, PLANT_OUTPUTS = {"F"}, {"pos", "vel", "att", "rates"}


@dataclass(frozen=True)
class PlantKind:
    """One kind of plant: ``build(model, name, substeps, step, x0, jit) -> Block``
    (``x0`` a mapping of state names to start values)."""

    name: str
    doc: str
    build: Callable


#: the plants by name
PLANTS: dict[str, PlantKind] = {}


def register_plant(kind: PlantKind) -> PlantKind:
    """Add (or replace) a plant kind in :data:`PLANTS`."""
    PLANTS[kind.name] = kind
    return kind


def make_plant(kind: str, model, name: str = "plant", *, substeps: int = 10,
               step: float = 1e-3, x0: Mapping | None = None, params: Mapping | None = None,
               jit: bool = False):
    """The plant block ``kind`` (a key of :data:`PLANTS` or the path of a
    plant FMU) for the CasADi ``model``: ``substeps`` RK4 steps per master
    ``step`` (s), start values ``x0`` (state names, e.g. ``{"x": 1.0}``) and
    parameter values ``params`` set on the block (a plant FMU must have
    them)."""
    x0, params = dict(x0 or {}), dict(params or {})
    if str(kind).endswith(".fmu"):
        from toolbox.fmi import FmuBlock

        blk = FmuBlock(kind, name, start={f"state.{k}": v for k, v in x0.items()})
        missing = sorted((PLANT_INPUTS - {p.name for p in blk.inputs}) |
                         (PLANT_OUTPUTS - {p.name for p in blk.outputs}))
        lacking = sorted(set(params) - set(blk.p))
        if missing or lacking:
            blk.close()
            raise ToolboxError(f"plant FMU '{kind}' lacks " + (
                f"the port(s) {', '.join(missing)}" if missing else
                f"the parameter(s) {', '.join(lacking)}"))
    else:
        if kind not in PLANTS:
            raise ToolboxError(f"unknown plant '{kind}': use one of {', '.join(PLANTS)} or the "
                               "path of a plant FMU")
        blk = PLANTS[kind].build(model, name, substeps, step, x0, jit)
    for k, v in params.items():
        blk.set_param(k, v)
    return blk


def _native(model, name, substeps, step, x0, jit):
    from toolbox.core.casadi_model import CasadiBlock

    return CasadiBlock(model, name, substeps=substeps, x0=x0 or None, jit=jit)


def _fmu(model, name, substeps, step, x0, jit):
    from toolbox.fmi import FmuBlock
    from toolbox.fmi.export import export_fmu
    from toolbox.runtime import temp_dir

    folder = temp_dir("plant")
    try:
        path = export_fmu(model, folder / f"{model.name}.fmu", 2, substeps=substeps,
                          step_size=step)
        return FmuBlock(path, name, start={f"state.{k}": v for k, v in x0.items()})
    finally:
        shutil.rmtree(folder, ignore_errors=True)      # the block has its own copy


register_plant(PlantKind("native", "the CasADi model as a block (RK4)", _native))
register_plant(PlantKind("fmu", "the CasADi model exported as an FMI 2.0 co-simulation FMU",
                         _fmu))
