"""The block: the unit of composition of the co-simulation master.

One macro step behaves like FMI co-simulation: ``output(t, u)`` gives the
outputs at ``t`` from the state at ``t`` (and from ``u(t)`` where the block has
direct feedthrough); ``advance(t, dt, u)`` then moves the state to ``t + dt``
with the inputs held at ``u``.

The public methods check names, shapes and values and raise clear errors; the
private ``_start``, ``_output``, ``_advance`` and ``_stop`` do the work and are
what a subclass implements (the master calls them directly, after checking the
wiring once).
"""
from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np

from toolbox.core.ports import Param, Port
from toolbox.errors import ConfigurationError, NonFiniteSignalError, ParameterError, PortError

__all__ = ["Block"]


def _describe(ports: Iterable[Port]) -> str:
    items = [f"{p.name}{list(p.shape) if p.shape else ''}" + (f" [{p.unit}]" if p.unit else "")
             for p in ports]
    return ", ".join(items) if items else "(none)"


class Block:
    """Base class of every block.

    Subclasses declare ``inputs``, ``outputs`` and ``params`` (tuples of
    :class:`Port` and :class:`Param`, as class attributes or set on the
    instance before calling ``Block.__init__``), optionally ``feedthrough``
    and ``sample_period``, and implement ``_output`` and, when they have
    state, ``_start`` and ``_advance``.

    Parameters
    ----------
    name : str
        The block's name in a diagram (no dots).
    params : mapping, optional
        Parameter values by name; an unknown name is a
        :class:`~toolbox.errors.ParameterError`.
    sample_period : float, optional
        For a discrete block: its period in s, a whole multiple of the
        master's step. ``None`` runs it at every step.

    Attributes
    ----------
    feedthrough : None or mapping of str to iterable of str
        Which inputs each output depends on directly (at the same instant).
        ``None``, the safe default, means every output depends on every input.
    """

    inputs: tuple[Port, ...] = ()
    outputs: tuple[Port, ...] = ()
    params: tuple[Param, ...] = ()
    feedthrough: Mapping[str, Iterable[str]] | None = None
    sample_period: float | None = None

    def __init__(self, name: str, params: Mapping[str, Any] | None = None, *,
                 sample_period: float | None = None):
        if not isinstance(name, str) or not name or "." in name:
            raise ConfigurationError(
                f"block name {name!r} is not allowed: use a non-empty string without dots")
        self.name = name
        self.inputs = tuple(self.inputs)
        self.outputs = tuple(self.outputs)
        self.params = tuple(self.params)
        for kind, ports in (("input", self.inputs), ("output", self.outputs)):
            names = [p.name for p in ports]
            counts = Counter(names)            # linear: 100,000 ports in well under a second
            dup = {n for n, c in counts.items() if c > 1}
            if dup:
                raise ConfigurationError(f"block '{name}' declares the {kind} "
                                         f"{sorted(dup)} more than once")
        self.p: dict[str, Any] = {prm.name: prm.default for prm in self.params}
        for key, value in (params or {}).items():
            self.set_param(key, value)
        if sample_period is not None:
            self.sample_period = sample_period
        if self.sample_period is not None:
            sp = float(self.sample_period)
            if not (math.isfinite(sp) and sp > 0):
                raise ConfigurationError(f"block '{name}': sample_period {self.sample_period!r} "
                                         "must be a positive number of seconds")
            self.sample_period = sp
        ft = self.feedthrough
        if ft is not None:
            ins, outs = {p.name for p in self.inputs}, {p.name for p in self.outputs}
            for o, deps in ft.items():
                if o not in outs:
                    raise ConfigurationError(f"block '{name}': feedthrough names an unknown "
                                             f"output '{o}'; outputs: {_describe(self.outputs)}")
                bad = set(deps) - ins
                if bad:
                    raise ConfigurationError(f"block '{name}': feedthrough of '{o}' names "
                                             f"unknown inputs {sorted(bad)}")

    # ------------------------------------------------------------------ ports
    def input(self, name: str) -> Port:
        """The input port called ``name``, or a PortError listing the inputs."""
        for p in self.inputs:
            if p.name == name:
                return p
        raise PortError(f"block '{self.name}' has no input '{name}'; its inputs are: "
                        f"{_describe(self.inputs)}")

    def output_port(self, name: str) -> Port:
        """The output port called ``name``, or a PortError listing the outputs."""
        for p in self.outputs:
            if p.name == name:
                return p
        raise PortError(f"block '{self.name}' has no output '{name}'; its outputs are: "
                        f"{_describe(self.outputs)}")

    def depends_on(self, output: str) -> frozenset[str]:
        """The inputs that output ``output`` depends on directly."""
        if self.feedthrough is None:
            return frozenset(p.name for p in self.inputs)
        return frozenset(self.feedthrough.get(output, ()))

    @property
    def has_feedthrough(self) -> bool:
        """True when some output depends directly on some input."""
        return any(self.depends_on(p.name) for p in self.outputs)

    # ------------------------------------------------------------- parameters
    def set_param(self, name: str, value: Any) -> None:
        """Set parameter ``name``; an unknown name is a ParameterError."""
        if name not in self.p:
            known = ", ".join(f"{p.name}" + (f" [{p.unit}]" if p.unit else "")
                              for p in self.params) or "(none)"
            raise ParameterError(f"block '{self.name}' has no parameter '{name}'; "
                                 f"its parameters are: {known}")
        self.p[name] = value
        self._param_changed(name)

    def _param_changed(self, name: str) -> None:
        """Hook for subclasses that derive something from a parameter."""

    def _feedthrough_origin(self, output: str, input: str) -> str:
        """Where the direct dependency of ``output`` on ``input`` is stated,
        for the algebraic-loop error (an FMU names its model description);
        empty for a block whose code states it."""
        return ""

    def _directional_ready(self) -> bool:
        """Whether the block gives the derivatives of its outputs by its
        inputs (``_directional``), for Newton on an algebraic loop
        (:mod:`toolbox.core.algebraic`); an FMU that provides directional
        derivatives does, the default does not."""
        return False

    def _inputs_held(self, values: Mapping[str, Any]) -> None:
        """Hook called by the master before ``_start``: ``values`` are the
        inputs no wire feeds, by name, with the constant value they keep for
        the whole run. A block may skip setting them (an FMU keeps its own
        start value); the default does nothing."""

    # --------------------------------------------------------------- checking
    def _check_inputs(self, u: Mapping[str, Any]) -> dict[str, Any]:
        known = {p.name for p in self.inputs}
        extra = set(u) - known
        if extra:
            raise PortError(f"block '{self.name}' has no input '{sorted(extra)[0]}'; its "
                            f"inputs are: {_describe(self.inputs)}")
        out = {}
        for p in self.inputs:
            if p.name in u:
                value = u[p.name]
            elif p.default is not None:
                value = p.default
            else:
                raise PortError(f"block '{self.name}': input '{p.name}' was not given and "
                                "has no default")
            try:
                v = p.coerce(value)
            except (ValueError, TypeError) as exc:
                raise PortError(f"block '{self.name}': input '{p.name}': {exc}") from None
            if p.kind == "float" and not np.all(np.isfinite(v)):
                raise NonFiniteSignalError(
                    f"block '{self.name}': input '{p.name}' is not finite ({v}); "
                    "find where the NaN or inf comes from upstream", block=self.name,
                    port=p.name)
            out[p.name] = v
        return out

    def _check_outputs(self, y: Mapping[str, Any], t: float) -> dict[str, Any]:
        if not isinstance(y, Mapping):
            raise PortError(f"block '{self.name}': _output must return a dict of outputs, "
                            f"got {type(y).__name__}")
        out = {}
        for p in self.outputs:
            if p.name not in y:
                raise PortError(f"block '{self.name}' did not produce output '{p.name}'")
            try:
                v = p.coerce(y[p.name])
            except (ValueError, TypeError) as exc:
                raise PortError(f"block '{self.name}': output '{p.name}': {exc}") from None
            if p.kind == "float" and not np.all(np.isfinite(v)):
                raise NonFiniteSignalError(
                    f"block '{self.name}' produced a non-finite value on output '{p.name}' "
                    f"at t = {t:g} s: check its inputs, parameters and step",
                    block=self.name, port=p.name, time=t)
            out[p.name] = v
        return out

    # ------------------------------------------------------------- lifecycle
    def start(self, t0: float = 0.0) -> None:
        """Prepare a run that starts at ``t0`` (s); resets any state."""
        self._start(float(t0))

    def output(self, t: float, u: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The outputs at ``t`` (s) given the inputs ``u`` at ``t``."""
        return self._check_outputs(self._output(float(t), self._check_inputs(u or {})), t)

    def advance(self, t: float, dt: float, u: Mapping[str, Any] | None = None) -> None:
        """Move the state from ``t`` to ``t + dt`` (s) with ``u`` held."""
        if not (math.isfinite(dt) and dt > 0):
            raise ConfigurationError(f"block '{self.name}': step dt = {dt!r} must be positive")
        self._advance(float(t), float(dt), self._check_inputs(u or {}))

    def stop(self) -> None:
        """End the run and release resources (files, FMU instances)."""
        self._stop()

    # --------------------------------------------------- to override in blocks
    def _start(self, t0: float) -> None:
        pass

    def _output(self, t: float, u: dict[str, Any]) -> dict[str, Any]:
        raise NotImplementedError(f"{type(self).__name__} does not implement _output")

    def _advance(self, t: float, dt: float, u: dict[str, Any]) -> None:
        pass

    def _output_free(self, t: float, u: dict[str, Any]) -> dict[str, Any]:
        """The outputs that depend on no input (their feedthrough is empty);
        the master calls it when it needs them before the block's inputs are
        known. ``u`` may be stale. By default: ``_output``."""
        return self._output(t, u)

    def _stop(self) -> None:
        pass

    # ------------------------------------------- optional hooks of the executors
    # The master runs a diagram with the first executor that takes it (see
    # ``Master.run``): the fused loop, the compiled loop, or Python. A block
    # takes part in the first two through these hooks; the defaults opt out.

    #: ``None``, or a method ``_fusion() -> Piece`` that describes the block
    #: symbolically (:class:`toolbox.core.fusion.Piece`: its state, parameters
    #: and CasADi functions of output and advance). A diagram fuses into one
    #: compiled super-step only when every block has it; a block whose
    #: settings forbid it sets it to ``None`` on the instance.
    _fusion: Callable[[], Any] | None = None

    def _native_ready(self) -> bool:
        """Whether the compiled executor (:mod:`toolbox.core.compiled`) can
        call this block's own C functions in its loop, with no Python per
        step. Only an in-process FMU does; the default does not."""
        return False

    def _native_calls(self, what: str) -> list:
        """The C calls of ``what`` (``"free"``, ``"all"``, ``"advance"``) for
        the compiled executor, asked only of a block whose
        :meth:`_native_ready` is true (see :meth:`toolbox.fmi.FmuBlock._native_calls`)."""
        raise NotImplementedError(f"{type(self).__name__} has no native calls")

    def _native_resume(self, t: float, inputs_set: bool, last_advance: float) -> None:
        """Where the compiled executor hands the run back to Python at ``t``:
        the block's own bookkeeping as the Python loop would have left it."""

    def _native_status(self, call: str, status: int, t: float, dt: float,
                       detail: dict | None = None) -> None:
        """What the compiled executor stopped on (``status`` of ``call`` in the
        step from ``t`` over ``dt``), raised as the Python loop would raise it."""

    def __repr__(self) -> str:
        return (f"<{type(self).__name__} '{self.name}': inputs {_describe(self.inputs)}; "
                f"outputs {_describe(self.outputs)}>")
