"""Controller kinds of loop files, by name: the registry :data:`KINDS`.

A loop file's ``[controllers.NAME]`` table says ``kind = "..."``; the kind
is one module of this package holding everything about it: its keys (a
schema checked with the file's own errors), its checks, the builder of its
discrete CasADi model (inputs ``ref`` and the measured outputs ``y0``..,
outputs ``u0``.. per actuated input), the keys a tuner may move, and its
small-signal model for the margins. ``pid``, ``lqr``, ``fuzzy`` (the
dissertation's module) and ``fis`` (any fuzzy system in a file) are the
built-in kinds; :func:`register_kind` adds one, which loop files, studies,
tuning and the controller export then take. A kind sees the loop as a
duck-typed object (``path``, ``inputs``, ``outputs``, ``size``, ``step``,
``limit(name)``, ``linearization(parameters)``): it never imports
:mod:`toolbox.loops`.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from toolbox import config
from toolbox.errors import ToolboxError

__all__ = ["LoopKind", "KINDS", "register_kind", "kinds_for", "loop_controller_kind"]


@dataclass(frozen=True)
class LoopKind:
    """One kind of loop-file controller.

    Attributes
    ----------
    name, doc : str
    fields : mapping of key -> :mod:`toolbox.config` node
        Its keys beyond ``kind`` and ``period`` (defaults: ``config.OMIT``
        for a key that stays out of the table when not given).
    check : callable
        ``check(loop, key, table)``: the checks the schema cannot make
        (a key needed by another, one number per output), raising
        :class:`~toolbox.config.ConfigError`; it may normalise the table.
    build : callable
        ``build(loop, name, table, y0, parameters, small_signal) -> CasadiModel``.
    tunable : tuple of str
        The keys whose positive numbers a tuner may move (by factors).
    shifts : callable or None
        ``shifts(loop, table) -> [(key, index, value, scale)]``: numbers of
        the sub-table ``table[kind's shift key]`` a tuner moves by steps of
        ``scale`` (a fuzzy system's term parameters), written back under
        the table's ``terms``.
    measured : callable or None
        ``measured(loop, table) -> [output names]`` it reads (default: the
        controlled outputs).
    square : bool
        It pairs each controlled output with one actuated input.
    how : str
        How its small-signal model is made (the margins table says it).
    notes : callable or None
        ``notes(loop, table, y0) -> [text]``: what the margins must say
        about its small-signal model at the operating point ``y0``.
    anti_windup : str
        How its integral action keeps from winding up at an input limit
        (``docs/architecture.md`` lists every kind's).
    plant_free : bool
        Its model depends on the plant's parameters only through ``y0``
        and the command at rest (``loop.bias``): a Monte Carlo whose
        samples leave both as they are flies one controller on every
        sample (a fused batch) instead of building one per sample.
    """

    name: str
    doc: str
    fields: Mapping[str, config.Node]
    check: Callable
    build: Callable
    tunable: tuple = ()
    shifts: Callable | None = None
    measured: Callable | None = None
    square: bool = True
    how: str = "the controller's own linearisation"
    notes: Callable | None = None
    extra_files: Callable | None = field(default=None)
    plant_free: bool = False
    anti_windup: str = ""

    def schema(self) -> config.Table:
        return config.Table({"period": config.Number("s", gt=0, max=10.0, default=None,
                                                     doc="sample period"), **self.fields})

    def reads(self, loop, table) -> list:
        return list(self.measured(loop, table)) if self.measured else list(loop.outputs)


#: the controller kinds of loop files, by name
KINDS: dict[str, LoopKind] = {}


def register_kind(kind: LoopKind) -> LoopKind:
    """Add (or replace) a controller kind."""
    KINDS[kind.name] = kind
    return kind


def kinds_for(model=None) -> Mapping:
    """The controller kinds a plant takes, by name: a built-in model's own
    (:meth:`toolbox.plants.models.ModelKind.controller_kinds`: they drive
    its vector ports) where it has them, the generic kinds of :data:`KINDS`
    (scalar outputs) for every other plant. So a name means one controller
    on a given plant: ``pid`` is the quad-rotor's cascade on the quad-rotor,
    the single-loop PID of :mod:`toolbox.control.kinds.pid` elsewhere."""
    own = model.controller_kinds() if model is not None else {}
    return own or KINDS


def loop_controller_kind(name: str) -> LoopKind:
    if name not in KINDS:
        raise ToolboxError(f"unknown controller kind '{name}': use one of {', '.join(KINDS)}")
    return KINDS[name]


# the kinds register themselves, in this order
from toolbox.control.kinds import pid, lqr, fuzzy, fis  # noqa: E402,I001,F401
