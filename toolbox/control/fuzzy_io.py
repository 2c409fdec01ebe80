"""The dissertation's module in the files other tools read and write.

A :class:`~toolbox.control.fuzzy.MamdaniModule` travels as any fuzzy system
does (:mod:`toolbox.control.fuzzy.fis`, ``.fll``, ``.fcl``): it is written
as its :func:`~toolbox.control.fuzzy.module_system` (two inputs bounded to
their ranges, min/min/max) and read back through
:func:`~toolbox.control.fuzzy.module_from_system`, so a file that holds a
system of another shape (a Sugeno system, a third input, an OR rule) reads
as a :class:`~toolbox.control.fuzzy.FuzzySystem` and is a clear error only
where a *module* is asked for. This module also holds the nine modules of
the controller in physical units (:func:`controller_modules`).
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from toolbox.control.fuzzy import (
    MF,
    FuzzyError,
    FuzzySystem,
    MamdaniModule,
    RuleBase,
    Variable,
    module_from_system,
    module_system,
)

__all__ = ["to_fis", "from_fis", "to_fcl", "from_fcl", "to_fll", "from_fll", "scaled_module",
           "controller_modules", "FORMATS", "export_module", "import_module"]


def _system(module, name, resolution=None) -> FuzzySystem:
    s = module if isinstance(module, FuzzySystem) else module_system(module, name)
    if resolution is not None:
        for o in s.outputs:
            if o.defuzzifier.integral:
                o.defuzzifier = dataclasses.replace(o.defuzzifier, resolution=int(resolution))
    return s


def _module(system: FuzzySystem, path) -> MamdaniModule:
    try:
        return module_from_system(system)
    except FuzzyError as exc:
        raise FuzzyError(f"'{path}': {exc}") from None


def to_fis(module, path, name: str = "module") -> Path:
    """Write ``module`` (or a FuzzySystem) as a MATLAB FIS file."""
    from toolbox.control.fuzzy.fis import write_fis

    return write_fis(_system(module, name), path, name)


def to_fcl(module, path, name: str = "module") -> Path:
    """Write ``module`` (or a FuzzySystem) as an IEC 61131-7 FCL function block."""
    from toolbox.control.fuzzy.fcl import write_fcl

    return write_fcl(_system(module, name), path, name)


def to_fll(module, path, name: str = "module", resolution: int = 100) -> Path:
    """Write ``module`` (or a FuzzySystem) in the fuzzylite language
    (``resolution``: the sampling of fuzzylite's integral defuzzifiers)."""
    from toolbox.control.fuzzy.fll import write_fll

    return write_fll(_system(module, name, resolution), path, name)


def from_fis(path) -> MamdaniModule:
    from toolbox.control.fuzzy.fis import read_fis

    return _module(read_fis(path), path)


def from_fcl(path) -> MamdaniModule:
    from toolbox.control.fuzzy.fcl import read_fcl

    return _module(read_fcl(path), path)


def from_fll(path) -> MamdaniModule:
    from toolbox.control.fuzzy.fll import read_fll

    return _module(read_fll(path), path)


def scaled_module(module: MamdaniModule, S_e: float, S_de: float, G: float,
                  names=("e", "de", "u")) -> MamdaniModule:
    """``G * module(S_e * e, S_de * de)`` as a module in physical units: the
    universes and sets scaled, the rules kept (positive scalings)."""
    if not (all(math.isfinite(v) and v >= 0 for v in (S_e, S_de)) and math.isfinite(G)
            and G > 0 and S_e + S_de > 0):
        raise FuzzyError(f"scalings {S_e}, {S_de}, {G} must be finite, >= 0 (G > 0)")
    table = module.rules.table

    def scale(var, f, name):
        terms = {t: MF(tuple(np.asarray(mf.xs) * f), mf.ys, mf.left, mf.right)
                 for t, mf in var.terms.items()}
        return Variable(name, (var.lo * f, var.hi * f), terms)

    def unused(var, name, axis):
        """A zero scaling: the input always sits at 0, so only the sets that
        hold 0 fire with their grades there; one set, 1 everywhere, per grade
        (the seed's sets: ZO alone, with grade 1)."""
        at0 = var.grades(0.0)
        if np.count_nonzero(at0) != 1 or at0.max() != 1.0:
            raise FuzzyError(f"a zero scaling of '{var.name}' needs exactly one set at 0")
        k = int(np.argmax(at0))
        return Variable(name, (-1.0, 1.0), {var.names[k]: MF((-1.0, 1.0), (1.0, 1.0))}), k

    e = scale(module.e, 1 / S_e, names[0]) if S_e > 0 else None
    de = scale(module.de, 1 / S_de, names[1]) if S_de > 0 else None
    if e is None:
        e, k = unused(module.e, names[0], 0)
        table = table[k:k + 1, :]
    if de is None:
        de, k = unused(module.de, names[1], 1)
        table = table[:, k:k + 1]
    u = scale(module.out, G, names[2])
    return MamdaniModule(RuleBase(table, e, de, u), defuzz=module.defuzz,
                         default=module.default * G)


def controller_modules(gains: str = "seed") -> dict[str, MamdaniModule]:
    """The nine modules of the fuzzy controller in their physical units
    (``G * seed(S_e e, S_de de)``; position modules in units of the span)."""
    from toolbox.control.fuzzy import seed_module
    from toolbox.control.fuzzy_controller import MODULES, load_gains

    g, _ = load_gains(gains)
    seed = seed_module()
    return {k: scaled_module(seed, g[k]["S_e"], g[k]["S_de"], g[k]["G"],
                             names=(f"e_{k}", f"de_{k}", f"u_{k}")) for k in MODULES}


FORMATS = {"fis": (to_fis, from_fis), "fcl": (to_fcl, from_fcl), "fll": (to_fll, from_fll)}


def export_module(module, path, name: str = "module") -> Path:
    """Write in the format of the file's suffix (.fis, .fcl, .fll)."""
    fmt = Path(path).suffix.lstrip(".").lower()
    if fmt not in FORMATS:
        raise FuzzyError(f"'{path}': the suffix must be .fis, .fcl or .fll")
    return FORMATS[fmt][0](module, path, name)


def import_module(path) -> MamdaniModule:
    """Read a .fis, .fcl or .fll file as a module (two inputs, min/min/max)."""
    fmt = Path(path).suffix.lstrip(".").lower()
    if fmt not in FORMATS:
        raise FuzzyError(f"'{path}': the suffix must be .fis, .fcl or .fll")
    return FORMATS[fmt][1](path)
