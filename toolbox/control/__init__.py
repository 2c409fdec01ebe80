"""Controllers of the quad-rotor, by name.

Every controller has the ports of :mod:`toolbox.control.common`, so a study
or a mission swaps one for another by name. :data:`CONTROLLERS` is the
registry: ``fuzzy`` and ``fuzzy_i`` (chapter 4, without and with integral
action), ``pid`` and ``lqr`` (designed on the CasADi linearisation).
:func:`make_controller` builds one (or wraps a controller FMU);
:func:`register_controller` adds a kind, which the command line then
offers too.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

from toolbox.errors import ToolboxError

__all__ = ["ControllerKind", "CONTROLLERS", "register_controller", "make_controller",
           "controller_kind"]


@dataclass(frozen=True)
class ControllerKind:
    """One kind of controller.

    Attributes
    ----------
    name, doc : str
    folder : str
        Where its gain files live under ``models/`` (``fuzzy``, ``control``).
    default_gains : str
        The gain file used when none is given.
    anti_windup : str
        How its integral action keeps from winding up at the rotors' limits
        (``docs/architecture.md`` lists every kind's).
    build : callable
        ``build(name, gains, design, jit) -> Block``.
    design_values : callable
        ``design_values(gains) -> {parameter: value}``: the design
        parameters a ``design`` mapping may set, with the file's values.
    write_gains : callable
        ``write_gains(path, gains, design, header) -> Path``: the gain file
        with ``design`` put in, loadable by name or path.
    small_signal : callable or None
        ``small_signal(gains, design, vehicle) -> CasadiModel``: the discrete
        model its linear analysis uses when that is not the block's own
        model (the fuzzy cascade with each module replaced by its slopes at
        the origin); None: the block's model, linearised.
    """

    name: str
    doc: str
    folder: str
    default_gains: str
    anti_windup: str
    build: Callable
    design_values: Callable
    write_gains: Callable
    small_signal: Callable | None = None

    def gains_path(self, gains: str = "") -> Path:
        """The file of ``gains`` (a name in ``models/<folder>/`` or a path)."""
        from toolbox.resources import models_dir

        g = gains or self.default_gains
        return Path(g) if g.endswith(".toml") else models_dir() / self.folder / f"{g}.toml"


#: the controllers by name
CONTROLLERS: dict[str, ControllerKind] = {}


def register_controller(kind: ControllerKind) -> ControllerKind:
    """Add (or replace) a controller kind in :data:`CONTROLLERS`."""
    CONTROLLERS[kind.name] = kind
    return kind


def controller_kind(name: str) -> ControllerKind:
    """The registered kind ``name``; an unknown name is an error listing them."""
    if name not in CONTROLLERS:
        raise ToolboxError(f"unknown controller '{name}': use one of {', '.join(CONTROLLERS)} "
                           "or the path of a controller FMU")
    return CONTROLLERS[name]


def make_controller(kind: str, name: str = "ctrl", *, jit: bool = False, gains: str = "",
                    design: Mapping | tuple = ()):
    """A controller block by name (a key of :data:`CONTROLLERS`), or a
    controller FMU (a path ending in ``.fmu``) with the controllers' ports
    (inputs ``ref``, ``pos``, ``vel``, ``att`` and optionally ``yaw_ref`` and
    ``rates``; output ``F``), sampled at its default experiment's step size.

    ``gains`` names the gain file (in ``models/fuzzy/`` for the fuzzy
    controllers, ``models/control/`` for PID and LQR, or a path); ``design``
    (a mapping or ``(name, value)`` pairs) overrides design parameters of
    that file: the PID targets, the LQR weights, the fuzzy modules' gains
    per group (``vel_xy.S_e``...) or design targets (``ti_vel``)."""
    design = dict(design)
    if str(kind).endswith(".fmu"):
        if gains or design:
            raise ToolboxError(f"controller FMU '{kind}' takes no gain file or design "
                               "parameters: set its parameters in the FMU")
        return _controller_fmu(kind, name)
    k = controller_kind(kind)
    return k.build(name, gains or k.default_gains, design, jit)


def _controller_fmu(path: str, name: str):
    from toolbox.fmi import FmuBlock

    blk = FmuBlock(path, name)
    de = blk.model_description.defaultExperiment
    period = float(de.stepSize) if de is not None and de.stepSize is not None else None
    blk.close()
    blk = FmuBlock(path, name, sample_period=period)
    ins, outs = {p.name for p in blk.inputs}, {p.name for p in blk.outputs}
    missing = sorted(({"ref", "pos", "vel", "att"} - ins) | ({"F"} - outs))
    if missing:
        blk.close()
        raise ToolboxError(f"controller FMU '{path}' lacks the port(s) {', '.join(missing)}: a "
                           "controller FMU needs inputs ref, pos, vel, att (3 each; yaw_ref and "
                           "rates optional) and output F (4 rotor thrusts, N)")
    return blk


# ------------------------------------------------------- the four kinds
def _linear(kind: str):
    """PID and LQR: a dataclass of design values in ``[kind]`` of a file."""
    def module():
        if kind == "pid":
            from toolbox.control import pid as m
            return m.PidTargets, m.load_pid_targets, m.PidController
        from toolbox.control import lqr as m
        return m.LqrWeights, m.load_lqr_weights, m.LqrController

    def with_design(gains, design):
        from dataclasses import replace

        from toolbox import config

        cls, load, _ = module()
        schema = config.schema_of(cls, partial=True)
        values = config.check(dict(design), schema, f"{kind} design parameters")
        return replace(load(gains), **values)

    def build(name, gains, design, jit):
        return module()[2](name, with_design(gains, design), jit=jit)

    def design_values(gains):
        from dataclasses import asdict

        return asdict(module()[1](gains))

    def write_gains(path, gains, design, header):
        from toolbox import config
        from toolbox.control.common import write_section

        values = with_design(gains, design)
        return write_section(path, kind, values, config.units_of(type(values)), header)

    return build, design_values, write_gains


def _fuzzy(integral: bool):
    def build(name, gains, design, jit):
        from toolbox.control.fuzzy_controller import FuzzyController, FuzzyIController

        return (FuzzyIController if integral else FuzzyController)(name, gains, jit=jit,
                                                                   design=design)

    def design_values(gains):
        from dataclasses import asdict

        from toolbox.control.fuzzy_controller import GROUPS, load_gains

        g, t = load_gains(gains)
        out = {}
        for group, modules in GROUPS.items():
            for q in ("S_e", "S_de", "G"):
                vals = {g[m][q] for m in modules}
                if len(vals) == 1:        # a group whose modules differ cannot be set as one
                    out[f"{group}.{q}"] = float(vals.pop())
        return {**out, **asdict(t)}

    def write_gains(path, gains, design, header):
        from toolbox.control.fuzzy_controller import apply_design, load_gains, write_gains

        g, t = apply_design(*load_gains(gains), design)
        return write_gains(path, "os4", t, g, header)

    def small_signal(gains, design, vehicle):
        from toolbox.control.fuzzy_controller import apply_design, controller_model, load_gains

        g, t = apply_design(*load_gains(gains), dict(design))
        return controller_model(g, t, vehicle, integral=integral, small_signal=True)

    return build, design_values, write_gains, small_signal


register_controller(ControllerKind(
    "fuzzy", "nine-module Mamdani fuzzy cascade (chapter 4)", "fuzzy", "seed",
    "no integral", *_fuzzy(False)))
register_controller(ControllerKind(
    "fuzzy_i", "the fuzzy cascade with integral action in its velocity loops", "fuzzy", "seed",
    "the integral clamped to the module's output range and frozen while the velocity module "
    "is at its limit", *_fuzzy(True)))
register_controller(ControllerKind(
    "pid", "cascaded PID by pole placement on the hover linearisation", "control", "pid",
    "back-calculation: the integrators are driven back by (limited - unlimited) / Tt",
    *_linear("pid")))
register_controller(ControllerKind(
    "lqr", "LQR with position integral on the hover linearisation (python-control)", "control",
    "lqr", "the integral clamped to `integral_limit`; the position error limited (a reference "
    "governor)", *_linear("lqr")))
