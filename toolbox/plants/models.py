"""Plant models by name: what the generic studies need to know about one.

:data:`MODELS` holds one :class:`ModelKind` per built-in model (the
quad-rotor of chapter 3, the DC motor): how to build it, its parameter
files, its operating point, its ports and the variants and controllers made
for it. Generic code (studies, loop files, margins) asks the registry and
never imports a model's module; a user's own model needs no entry at all: a
loop file names it as ``model = "package.module:function"``.
"""
from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from toolbox.errors import ToolboxError

__all__ = ["ModelKind", "Variant", "MODELS", "register_model", "model_kind"]


@dataclass(frozen=True)
class Variant:
    """A robustness variant of a plant: what it changes, as data.

    Attributes
    ----------
    name, doc : str
    scale : tuple of (parameter, factor)
        Parameters multiplied by a factor (``("m", 1.3)``).
    derived : callable or None
        ``derived(p) -> {parameter: value}`` from the nominal values ``p``
        (the quad-rotor's thrust limit as a multiple of hover).
    force : callable, array or None
        ``force(t)`` into the model's disturbance input, written with CasADi
        functions so that it also takes a symbol (the loop then fuses); or a
        constant force (a Monte Carlo flight's steady wind).
    noise : tuple of (output, standard deviation)
        Gaussian noise on measured outputs, seeded.
    """

    name: str
    doc: str
    scale: tuple = ()
    derived: Callable | None = None
    force: Callable | Sequence[float] | None = None
    noise: tuple = ()

    def plant_params(self, p: Mapping) -> dict:
        """The parameters this variant changes, from the nominal ``p``."""
        out = {k: f * p[k] for k, f in self.scale}
        if self.derived is not None:
            out.update(self.derived(p))
        return out


@dataclass(frozen=True)
class ModelKind:
    """One built-in plant model.

    Attributes
    ----------
    name, doc : str
    build : callable
        ``build(parameters=None, parameter_set="", **options) -> CasadiModel``;
        ``parameters`` override values by name, ``parameter_set`` names a
        file of ``models/<folder>/``.
    folder : str
        Its parameter files' folder under ``models/``.
    default_set : str
        The parameter file used when none is named.
    load_set : callable
        ``load_set(name) -> {parameter: value}``: a parameter file's values.
    inputs : tuple of str
        The actuated inputs its controllers drive.
    measured : tuple of str
        The outputs its controllers read (controller inputs of the same name).
    references : mapping
        ``{controlled output: (controller input, element or None)}``: where a
        reference for that output goes in its controllers.
    trim : callable or None
        ``trim(model) -> (x0, u0)``: the operating point its linear designs
        and margins use.
    mixer : array or None
        ``v = mixer @ u``: the virtual commands of the actuated inputs (the
        quad-rotor's u1..u4 of Eq. 3.10 from F1..F4).
    disturbance : str or None
        The input a variant's ``force`` feeds (built with ``disturbance=True``).
    variants : mapping
        Its robustness variants by name.
    controllers : str
        ``"package.module:NAME"`` of the registry of its own controllers.
    figures : callable or None
        ``figures(result, nominal, step) -> dict``: figures of a run beyond the
        step metrics (effort, tilt, saturation), units in the names.
    """

    name: str
    doc: str
    build: Callable
    folder: str
    default_set: str
    load_set: Callable
    inputs: tuple
    measured: tuple
    references: Mapping = field(default_factory=dict)
    trim: Callable | None = None
    mixer: object = None
    disturbance: str | None = None
    variants: Mapping = field(default_factory=dict)
    controllers: str = ""
    figures: Callable | None = None

    def nominal(self, parameter_set: str = "") -> dict:
        """The parameter values of ``parameter_set`` (default :attr:`default_set`)."""
        return self.load_set(parameter_set or self.default_set)

    def parameter_file(self, parameter_set: str = "") -> Path:
        from toolbox.resources import models_dir

        return models_dir() / self.folder / f"{parameter_set or self.default_set}.toml"

    def controller_kinds(self) -> dict:
        """Its own controllers by name (``{}`` when it has none)."""
        if not self.controllers:
            return {}
        mod, _, attr = self.controllers.partition(":")
        return getattr(importlib.import_module(mod), attr)

    def variant(self, name: str) -> Variant:
        if name not in self.variants:
            raise ToolboxError(f"unknown variant '{name}' of model '{self.name}': use one of "
                               + (", ".join(self.variants) or "(none)"))
        return self.variants[name]


#: the built-in models by name
MODELS: dict[str, ModelKind] = {}


def register_model(kind: ModelKind) -> ModelKind:
    """Add (or replace) a model in :data:`MODELS`."""
    MODELS[kind.name] = kind
    return kind


def model_kind(name: str) -> ModelKind:
    """The registered model ``name``; an unknown name is an error listing them."""
    import toolbox.plants  # noqa: F401  (registers the built-in models)

    if name not in MODELS:
        raise ToolboxError(f"unknown model '{name}': use one of {', '.join(MODELS)}, or name "
                           "your own in a loop file (model = \"package.module:function\")")
    return MODELS[name]
