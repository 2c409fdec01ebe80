"""Small general-purpose blocks: sources, gains, sums, delays, integrators.

Each states its units through its ports; pass ``unit=`` to give the signal a
unit.
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from toolbox.core.block import Block
from toolbox.core.ports import Param, Port
from toolbox.errors import ConfigurationError

__all__ = ["Constant", "Source", "Step", "Gain", "Sum", "UnitDelay", "Integrator",
           "FirstOrderLag", "Saturation", "GaussianNoise"]


def _shape_of(value) -> tuple:
    return np.shape(value)


def _kind_of(value) -> str:
    arr = np.asarray(value)
    if arr.dtype == np.bool_:
        return "bool"
    return "int" if np.issubdtype(arr.dtype, np.integer) and arr.ndim == 0 and \
        not isinstance(value, float) and isinstance(value, (int, np.integer)) else "float"


class Constant(Block):
    """Output ``y`` = ``value`` at every instant; a Python bool or int gives
    a bool or int signal (an int signal may feed a float input)."""

    def __init__(self, name: str, value, *, unit: str = ""):
        self.outputs = (Port("y", _shape_of(value), unit, kind=_kind_of(value)),)
        super().__init__(name)
        self.value = self.outputs[0].coerce(value)

    def _output(self, t, u):
        return {"y": self.value}

    def _fusion(self):
        from toolbox.core.fusion import Piece

        value = np.asarray(self.value, float).ravel()
        return Piece(np.zeros(0), value.copy(), lambda x, u, p, t, w: {"y": p},
                     p_names=("value",), current=lambda: (np.zeros(0), self.value),
                     constant=True, key=lambda: f"Constant {value.size}")


class Source(Block):
    """Output ``y = f(t)`` for a Python function of time (s).

    ``symbolic=True`` promises that ``f`` also takes a CasADi symbol for
    ``t`` (written with ``casadi`` functions: ``ca.if_else``, ``ca.cos``),
    so that the block can take part in loop fusion
    (:mod:`toolbox.core.fusion`)."""

    def __init__(self, name: str, f: Callable[[float], object], *, shape=(), unit: str = "",
                 sample_period: float | None = None, symbolic: bool = False):
        if not callable(f):
            raise ConfigurationError(f"Source '{name}': f must be a function of time")
        self.outputs = (Port("y", shape, unit),)
        super().__init__(name, sample_period=sample_period)
        self.f = f
        self.symbolic = bool(symbolic)
        if not self.symbolic:
            self._fusion = None  # type: ignore[method-assign,assignment]  # a Python f: not fusable

    def _output(self, t, u):
        y = self.f(t)
        if self.symbolic:       # a CasADi function of a float gives a DM
            y = np.asarray(y, float).reshape(self.outputs[0].shape)
            return {"y": float(y) if not self.outputs[0].shape else y}
        return {"y": y}

    def _fusion(self):
        from toolbox.core.fusion import Piece

        def key():           # the expression of t, as CasADi writes it
            import casadi as ca

            t = ca.MX.sym("t")
            return "Source " + ca.Function("f", [t], [ca.MX(self.f(t))]).serialize()

        return Piece(np.zeros(0), np.zeros(0), lambda x, u, p, t, w: {"y": self.f(t)},
                     key=key)


class Step(Block):
    """A step from ``initial`` to ``final`` at ``t_step`` (s)."""

    def __init__(self, name: str, t_step: float = 0.0, initial=0.0, final=1.0, *,
                 unit: str = ""):
        self.outputs = (Port("y", _shape_of(final), unit),)
        super().__init__(name)
        self.t_step = float(t_step)
        self.a = self.outputs[0].coerce(initial)
        self.b = self.outputs[0].coerce(final)

    def _output(self, t, u):
        return {"y": self.b if t >= self.t_step else self.a}


class Gain(Block):
    """``y = k u`` (k a scalar or a matrix)."""

    params = (Param("k", 1.0, doc="gain"),)
    feedthrough = {"y": ("u",)}

    def __init__(self, name: str, k=1.0, *, shape=(), in_unit: str = "", out_unit: str = ""):
        k_arr = np.asarray(k, dtype=float)
        in_shape = tuple(shape)
        out_shape = (k_arr.shape[0],) if k_arr.ndim == 2 else in_shape
        if k_arr.ndim == 2:
            in_shape = (k_arr.shape[1],)
        self.inputs = (Port("u", in_shape, in_unit),)
        self.outputs = (Port("y", out_shape, out_unit),)
        super().__init__(name, {"k": k_arr})

    def _output(self, t, u):
        k = self.p["k"]
        y = k @ u["u"] if k.ndim == 2 else k * u["u"]
        return {"y": float(y) if not self.outputs[0].shape else y}


class Sum(Block):
    """``y = sum(sign_i * u_i)`` over inputs ``u0, u1, ...``; ``signs`` like ``"+-"``."""

    def __init__(self, name: str, signs: str = "++", *, shape=(), unit: str = ""):
        if not signs or set(signs) - {"+", "-"}:
            raise ConfigurationError(f"Sum '{name}': signs {signs!r} must be made of + and -")
        self.signs = [1.0 if s == "+" else -1.0 for s in signs]
        self.inputs = tuple(Port(f"u{i}", shape, unit) for i in range(len(signs)))
        self.outputs = (Port("y", shape, unit),)
        self.feedthrough = {"y": tuple(p.name for p in self.inputs)}
        super().__init__(name)

    def _output(self, t, u):
        y = sum(s * u[f"u{i}"] for i, s in enumerate(self.signs))
        return {"y": y}


class UnitDelay(Block):
    """``y(t_k) = u(t_{k-1})``, with ``y(t_0) = initial``: one step of delay,
    no feedthrough (breaks algebraic loops)."""

    feedthrough = {"y": ()}

    def __init__(self, name: str, initial=0.0, *, unit: str = "",
                 sample_period: float | None = None):
        shape = _shape_of(initial)
        self.inputs = (Port("u", shape, unit),)
        self.outputs = (Port("y", shape, unit),)
        super().__init__(name, sample_period=sample_period)
        self.initial = self.outputs[0].coerce(initial)

    def _start(self, t0):
        self.x = self.initial

    def _output(self, t, u):
        return {"y": self.x}

    def _advance(self, t, dt, u):
        self.x = u["u"]


class Integrator(Block):
    """``dy/dt = u``, integrated exactly for the held input: ``y += u dt``."""

    feedthrough = {"y": ()}

    def __init__(self, name: str, initial=0.0, *, unit: str = "", in_unit: str = ""):
        shape = _shape_of(initial)
        self.inputs = (Port("u", shape, in_unit),)
        self.outputs = (Port("y", shape, unit),)
        super().__init__(name)
        self.initial = self.outputs[0].coerce(initial)

    def _start(self, t0):
        self.x = self.initial

    def _output(self, t, u):
        return {"y": self.x}

    def _advance(self, t, dt, u):
        self.x = self.x + u["u"] * dt


class FirstOrderLag(Block):
    """``T dy/dt = k u - y``, advanced exactly for the held input."""

    params = (Param("T", 1.0, "s", "time constant"), Param("k", 1.0, doc="static gain"))
    feedthrough = {"y": ()}

    def __init__(self, name: str, T: float = 1.0, k: float = 1.0, initial: float = 0.0, *,
                 unit: str = "", in_unit: str = ""):
        if not (math.isfinite(T) and T > 0):
            raise ConfigurationError(f"FirstOrderLag '{name}': T = {T!r} s must be positive")
        self.inputs = (Port("u", (), in_unit),)
        self.outputs = (Port("y", (), unit),)
        super().__init__(name, {"T": float(T), "k": float(k)})
        self.initial = float(initial)

    def _start(self, t0):
        self.x = self.initial

    def _output(self, t, u):
        return {"y": self.x}

    def _advance(self, t, dt, u):
        target = self.p["k"] * u["u"]
        self.x = target + (self.x - target) * math.exp(-dt / self.p["T"])


class Saturation(Block):
    """``y = clip(u, lower, upper)``."""

    feedthrough = {"y": ("u",)}

    def __init__(self, name: str, lower, upper, *, shape=(), unit: str = ""):
        self.inputs = (Port("u", shape, unit),)
        self.outputs = (Port("y", shape, unit),)
        super().__init__(name)
        self.lower, self.upper = lower, upper

    def _output(self, t, u):
        y = np.clip(u["u"], self.lower, self.upper)
        return {"y": float(y) if not self.outputs[0].shape else y}


class GaussianNoise(Block):
    """``y = u + n`` with ``n`` Gaussian, of standard deviation ``std`` per
    element, drawn at each sample from a generator seeded with ``seed``
    (reproducible runs)."""

    feedthrough = {"y": ("u",)}

    def __init__(self, name: str, std, *, shape=(), unit: str = "", seed: int = 0,
                 sample_period: float | None = None):
        self.inputs = (Port("u", shape, unit),)
        self.outputs = (Port("y", shape, unit),)
        super().__init__(name, sample_period=sample_period)
        self.std = np.broadcast_to(np.asarray(std, float), shape if shape else ()).copy()
        self.seed = int(seed)

    def _start(self, t0):
        self.rng = np.random.default_rng(self.seed)
        self.n = self.std * self.rng.standard_normal(self.std.shape)

    def _output(self, t, u):
        y = u["u"] + self.n
        return {"y": float(y) if not self.outputs[0].shape else y}

    def _advance(self, t, dt, u):
        self.n = self.std * self.rng.standard_normal(self.std.shape)

    def draws(self, n: int, seed: int | None = None) -> np.ndarray:
        """The first ``n`` noise samples this block adds (seed ``seed``, the
        block's own by default), as it draws them: ``(n, *shape)``."""
        rng = np.random.default_rng(self.seed if seed is None else int(seed))
        return self.std * rng.standard_normal((n, *self.std.shape))

    def _fusion(self):
        from toolbox.core.fusion import Piece

        size = self.outputs[0].size

        def exogenous(n_steps, ratio, seed):
            k = np.arange(n_steps) // ratio          # the sample each step holds
            d = self.draws(int(k[-1]) + 1, seed).reshape(-1, size)
            return d[k].T

        return Piece(np.zeros(0), np.zeros(0), lambda x, u, p, t, w: {"y": u["u"] + w},
                     nw=size, exogenous=exogenous, seed=self.seed,
                     key=lambda: f"GaussianNoise {size}")
