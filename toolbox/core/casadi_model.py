"""Plants written as CasADi expressions.

A :class:`CasadiModel` holds named symbols for the states x, inputs u and
parameters p, the right-hand side ``xdot = f(x, u, p)`` and grouped outputs
``y = h(x, u, p)``, each with units and descriptions. From it come

- :class:`CasadiBlock`: a block advancing the state with a fixed-step RK4
  step built once as a CasADi ``Function`` (``substeps`` RK4 steps per macro
  step), evaluated through preallocated buffers;
- :meth:`CasadiModel.linearize`: the exact Jacobians (``casadi.jacobian``) at
  an operating point, as a python-control ``StateSpace`` with named states,
  inputs and outputs;
- :meth:`CasadiModel.trim`: a steady state (``f = 0``) near a guess, with
  chosen states and inputs held fixed, by CasADi's ``nlpsol`` (IPOPT);
- :func:`toolbox.fmi.export.export_fmu`: C code of the same step and outputs.

Build one with :class:`ModelBuilder`::

    mb = ModelBuilder("tank")
    h = mb.state("h", unit="m", start=1.0)
    q = mb.input("q", unit="m3/s")
    a = mb.param("area", 2.0, unit="m2")
    mb.derivative(h, q / a)
    mb.output("level", h, unit="m")
    model = mb.build()
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from toolbox.core.block import Block
from toolbox.core.ports import Param, Port
from toolbox.errors import ConfigurationError, ToolboxError
from toolbox.runtime import checkpoint

__all__ = ["Group", "ParamSpec", "ModelBuilder", "CasadiModel", "CasadiBlock", "rk4_step"]

_IDENT_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_")


@dataclass
class Group:
    """A named group of scalar variables (a port of the block).

    ``names`` are the scalar names (``pos`` of size 3 has ``pos[0]``...
    unless named, e.g. ``("x", "y", "z")``).
    """

    name: str
    sym: ca.SX
    unit: str = ""
    doc: str = ""
    names: tuple[str, ...] = ()
    start: np.ndarray | None = None
    default: object = None          # inputs: the value when left unconnected

    @property
    def labels(self) -> tuple:
        """The element names of a vector group that was named (``("x", "y",
        "z")``); () for a scalar or for the default ``name[i]`` names."""
        if len(self.names) < 2 or self.names == tuple(f"{self.name}[{i}]"
                                                      for i in range(len(self.names))):
            return ()
        return self.names

    @property
    def size(self) -> int:
        return int(self.sym.numel())

    @property
    def shape(self) -> tuple:
        return () if self.size == 1 else (self.size,)


@dataclass
class ParamSpec:
    """A scalar parameter with its default value, unit, description and source."""

    name: str
    sym: ca.SX
    value: float
    unit: str = ""
    doc: str = ""
    source: str = ""


def _check_name(name: str, what: str) -> None:
    if not isinstance(name, str) or not name or not set(name) <= _IDENT_CHARS or name[0].isdigit():
        raise ConfigurationError(f"{what} name {name!r} must be an identifier (letters, digits, _)")


class ModelBuilder:
    """Collects symbols and expressions, then :meth:`build` checks them."""

    def __init__(self, name: str, description: str = "", *,
                 sample_period: float | None = None):
        """``sample_period`` (s) makes a discrete-time model: its states move
        by :meth:`update` once per period instead of by :meth:`derivative`."""
        _check_name(name, "model")
        self.name, self.description = name, description
        if sample_period is not None and not (math.isfinite(sample_period) and sample_period > 0):
            raise ConfigurationError(f"model '{name}': sample_period {sample_period!r} must be "
                                     "a positive number of seconds")
        self.sample_period = sample_period
        self._states: list[Group] = []
        self._inputs: list[Group] = []
        self._params: list[ParamSpec] = []
        self._outputs: list[tuple[str, ca.SX, str, str, tuple]] = []
        self._deriv: dict[int, ca.SX] = {}
        self._taken: set[str] = set()
        self._taken_out: set[str] = set()

    def _claim(self, name: str, names: Sequence[str], space: str = "variables"):
        """Names are unique among states, inputs and parameters, and among
        outputs (an output may share the name of the state it shows)."""
        taken = self._taken if space == "variables" else self._taken_out
        for n in [name, *names]:
            if n in taken:
                raise ConfigurationError(f"model '{self.name}': the name '{n}' is used twice")
        taken.update([name, *names])

    def _group(self, name, size, unit, doc, names, start=None) -> Group:
        _check_name(name, "variable")
        if names is None:
            names = (name,) if size == 1 else tuple(f"{name}[{i}]" for i in range(size))
        names = tuple(names)
        if len(names) != size:
            raise ConfigurationError(f"'{name}': {len(names)} names for {size} elements")
        for n in names:
            _check_name(n.split("[")[0], "variable")
        self._claim(name, [n for n in names if n != name])
        sym = ca.SX.sym(name, size)
        st = None
        if start is not None:
            st = np.broadcast_to(np.asarray(start, dtype=float), (size,)).copy()
            if not np.all(np.isfinite(st)):
                raise ConfigurationError(f"'{name}': start value {start!r} is not finite")
        return Group(name, sym, unit, doc, names, st)

    def state(self, name: str, size: int = 1, *, unit: str = "", doc: str = "",
              names: Sequence[str] | None = None, start=0.0) -> ca.SX:
        """Declare a state group; returns its symbol."""
        g = self._group(name, size, unit, doc, names, start)
        self._states.append(g)
        return g.sym

    def input(self, name: str, size: int = 1, *, unit: str = "", doc: str = "",
              names: Sequence[str] | None = None, start=0.0, default=None) -> ca.SX:
        """Declare an input group; returns its symbol. ``default`` is its value
        when a diagram leaves it unconnected (None: it must be connected)."""
        g = self._group(name, size, unit, doc, names, start)
        g.default = default
        self._inputs.append(g)
        return g.sym

    def param(self, name: str, value: float, *, unit: str = "", doc: str = "",
              source: str = "") -> ca.SX:
        """Declare a scalar parameter; returns its symbol."""
        _check_name(name, "parameter")
        self._claim(name, [])
        v = float(value)
        if not math.isfinite(v):
            raise ConfigurationError(f"parameter '{name}' = {value!r} is not finite")
        sym = ca.SX.sym(name)
        self._params.append(ParamSpec(name, sym, v, unit, doc, source))
        return sym

    def update(self, state: ca.SX, expr) -> None:
        """Discrete models: ``state`` at the next sample is ``expr``."""
        if self.sample_period is None:
            raise ConfigurationError(f"model '{self.name}' is continuous: give ModelBuilder a "
                                     "sample_period to use update()")
        self._set_rhs(state, expr)

    def derivative(self, state: ca.SX, expr) -> None:
        """Set ``d state / dt = expr`` for a whole state group."""
        if self.sample_period is not None:
            raise ConfigurationError(f"model '{self.name}' is discrete: use update()")
        self._set_rhs(state, expr)

    def _set_rhs(self, state: ca.SX, expr) -> None:
        for k, g in enumerate(self._states):
            if g.sym is state or (g.sym.shape == state.shape and ca.is_equal(g.sym, state)):
                e = ca.SX(ca.vertcat(*[expr])) if not isinstance(expr, ca.SX) else expr
                e = ca.reshape(e, g.size, 1)
                self._deriv[k] = e
                return
        raise ConfigurationError("derivative() takes the symbol returned by state()")

    def output(self, name: str, expr, *, unit: str = "", doc: str = "",
               names: Sequence[str] | None = None) -> None:
        """Declare an output group ``name = expr``."""
        _check_name(name, "output")
        e = ca.SX(expr) if not isinstance(expr, ca.SX) else expr
        e = ca.reshape(e, e.numel(), 1)
        size = int(e.numel())
        if names is None:
            names = (name,) if size == 1 else tuple(f"{name}[{i}]" for i in range(size))
        self._claim(name, [n for n in names if n != name], "outputs")
        self._outputs.append((name, e, unit, doc, tuple(names)))

    def build(self) -> CasadiModel:
        missing = [g.name for k, g in enumerate(self._states) if k not in self._deriv]
        if missing:
            what = "update" if self.sample_period is not None else "derivative"
            raise ConfigurationError(f"model '{self.name}': no {what} for states {missing}")
        outs = [Group(n, e, u, d, names) for n, e, u, d, names in self._outputs]
        f = ca.vertcat(*[self._deriv[k] for k in range(len(self._states))]) if self._states \
            else ca.SX(0, 1)
        return CasadiModel(self.name, self._states, self._inputs, self._params, f, outs,
                           self.description, sample_period=self.sample_period)


class CasadiModel:
    """A plant ``xdot = f(x, u, p)``, ``y = h(x, u, p)`` with named symbols.

    Attributes
    ----------
    states, inputs : list of Group
    params : list of ParamSpec
    outputs : list of Group
        Each output group's ``sym`` is its expression in x, u and p.
    x, u, p : casadi.SX
        The stacked symbols; ``f`` and ``h`` the stacked expressions.
    """

    def __init__(self, name, states, inputs, params, f, outputs, description="", *,
                 sample_period: float | None = None):
        self.name, self.description = name, description
        self.sample_period = sample_period
        self.states, self.inputs, self.params, self.outputs = states, inputs, params, outputs
        self.x = ca.vertcat(*[g.sym for g in states]) if states else ca.SX(0, 1)
        self.u = ca.vertcat(*[g.sym for g in inputs]) if inputs else ca.SX(0, 1)
        self.p = ca.vertcat(*[q.sym for q in params]) if params else ca.SX(0, 1)
        self.f = f
        self.h = ca.vertcat(*[g.sym for g in outputs]) if outputs else ca.SX(0, 1)
        free = ca.symvar(ca.vertcat(self.f, self.h))
        known = {s.name() for s in ca.symvar(ca.vertcat(self.x, self.u, self.p))}
        stray = [s.name() for s in free if s.name() not in known]
        if stray:
            raise ConfigurationError(f"model '{name}': expressions use symbols that are not "
                                     f"states, inputs or parameters: {stray}")
        self.f_fun = ca.Function("f", [self.x, self.u, self.p], [self.f],
                                 ["x", "u", "p"], ["xdot"])
        self.h_fun = ca.Function("h", [self.x, self.u, self.p], [self.h], ["x", "u", "p"], ["y"])
        checkpoint()          # CasADi's wrappers may have dropped a Ctrl-C

    # ----------------------------------------------------------- names
    @property
    def state_names(self) -> list[str]:
        return [n for g in self.states for n in g.names]

    @property
    def input_names(self) -> list[str]:
        return [n for g in self.inputs for n in g.names]

    @property
    def output_names(self) -> list[str]:
        return [n for g in self.outputs for n in g.names]

    @property
    def param_names(self) -> list[str]:
        return [q.name for q in self.params]

    @property
    def discrete(self) -> bool:
        """True for a sampled model: ``f`` is then the next state, not xdot."""
        return self.sample_period is not None

    @property
    def nx(self) -> int:
        return int(self.x.numel())

    @property
    def nu(self) -> int:
        return int(self.u.numel())

    @property
    def ny(self) -> int:
        return int(self.h.numel())

    def x_start(self) -> np.ndarray:
        return np.concatenate([g.start if g.start is not None else np.zeros(g.size)
                               for g in self.states]) if self.states else np.zeros(0)

    def p_values(self, overrides: Mapping[str, float] | None = None) -> np.ndarray:
        """The parameter vector, defaults with ``overrides`` by name."""
        vals = {q.name: q.value for q in self.params}
        for k, v in (overrides or {}).items():
            if k not in vals:
                raise ToolboxError(f"model '{self.name}' has no parameter '{k}'; parameters: "
                                   f"{', '.join(vals)}")
            if not math.isfinite(float(v)):
                raise ToolboxError(f"parameter '{k}' = {v!r} is not finite")
            vals[k] = float(v)
        return np.array([vals[q.name] for q in self.params], dtype=float)

    def _vector(self, value, groups: list[Group], what: str) -> np.ndarray:
        """A full x or u vector from an array or a mapping of group/scalar names."""
        n = sum(g.size for g in groups)
        if value is None:
            return np.zeros(n)
        if not isinstance(value, Mapping):
            arr = np.asarray(value, dtype=float).reshape(-1)
            if arr.size != n:
                raise ToolboxError(f"{what} has {arr.size} elements; the model has {n}")
            return arr
        out = np.concatenate([g.start if (g.start is not None and what == "x") else np.zeros(g.size)
                              for g in groups]) if groups else np.zeros(0)
        index = {}
        k = 0
        for g in groups:
            index[g.name] = slice(k, k + g.size)
            for j, nm in enumerate(g.names):
                index.setdefault(nm, slice(k + j, k + j + 1))
            k += g.size
        for key, v in value.items():
            if key not in index:
                raise ToolboxError(f"{what}: no variable '{key}'; known: {', '.join(index)}")
            out[index[key]] = v
        return out

    # ------------------------------------------------------ analysis
    def linearize(self, x0=None, u0=None, params: Mapping[str, float] | None = None):
        """Exact linearisation at ``(x0, u0)`` as a python-control StateSpace.

        ``x0`` and ``u0`` are arrays or mappings by name (group or scalar);
        the Jacobians come from ``casadi.jacobian``, not finite differences.
        """
        import control

        x0 = self._vector(x0, self.states, "x")
        u0 = self._vector(u0, self.inputs, "u")
        p = self.p_values(params)
        jac = ca.Function("linearization", [self.x, self.u, self.p],
                          [ca.jacobian(self.f, self.x), ca.jacobian(self.f, self.u),
                           ca.jacobian(self.h, self.x), ca.jacobian(self.h, self.u)])
        A, B, C, D = (np.array(m, dtype=float) for m in jac(x0, u0, p))
        kw = {"dt": self.sample_period} if self.discrete else {}
        return control.ss(A, B, C, D, states=self.state_names, inputs=self.input_names,
                          outputs=self.output_names, name=self.name, **kw)

    def linearized(self, x0=None, u0=None, params: Mapping[str, float] | None = None
                   ) -> CasadiModel:
        """A model with the same names and ports whose dynamics and outputs are
        the exact linearisation at ``(x0, u0)``::

            xdot = f0 + A (x - x0) + B (u - u0),   y = h0 + C (x - x0) + D (u - u0)

        (``f0 = f(x0, u0)``, zero at a trim point), so a study can put the
        linear plant where the nonlinear one was."""
        x0 = self._vector(x0, self.states, "x")
        u0 = self._vector(u0, self.inputs, "u")
        ss = self.linearize(x0, u0, params)
        p = self.p_values(params)
        f0 = np.array(self.f_fun(x0, u0, p), dtype=float).ravel()
        h0 = np.array(self.h_fun(x0, u0, p), dtype=float).ravel()
        dx, du = self.x - x0, self.u - u0
        f = ca.DM(f0) + ca.DM(ss.A) @ dx + ca.DM(ss.B) @ du
        h = ca.DM(h0) + ca.DM(ss.C) @ dx + ca.DM(ss.D) @ du
        outs, k = [], 0
        for g in self.outputs:
            outs.append(Group(g.name, h[k:k + g.size], g.unit, g.doc, g.names))
            k += g.size
        return CasadiModel(self.name + "_linear", self.states, self.inputs, self.params, f,
                           outs, f"linearisation of {self.name}",
                           sample_period=self.sample_period)

    def trim(self, x_fixed: Mapping[str, Any] | None = None,
             u_fixed: Mapping[str, Any] | None = None, *, x_guess=None, u_guess=None,
             params: Mapping[str, float] | None = None, u_bounds=None, tol: float = 1e-10):
        """A steady state ``f(x, u) = 0`` nearest the guess.

        Minimises the distance to ``(x_guess, u_guess)`` subject to ``f = 0``,
        with the states and inputs in ``x_fixed``/``u_fixed`` held at their
        values. Returns ``(x, u)``; raises ToolboxError when no steady state
        is found (the residual is reported).
        """
        p = self.p_values(params)
        xg = self._vector(x_guess, self.states, "x") if x_guess is not None else self.x_start()
        ug = self._vector(u_guess, self.inputs, "u") if u_guess is not None else np.zeros(self.nu)
        xf = self._vector(x_fixed or {}, self.states, "x") if x_fixed else None
        uf = self._vector(u_fixed or {}, self.inputs, "u") if u_fixed else None
        fix = np.concatenate([self._mask(x_fixed, self.states), self._mask(u_fixed, self.inputs)])
        zg = np.concatenate([xg, ug])
        fixed_vals = np.concatenate([xf if xf is not None else xg, uf if uf is not None else ug])
        free = np.flatnonzero(~fix)
        zf = ca.SX.sym("z", len(free))
        parts, j = [], 0
        for i in range(self.nx + self.nu):
            if fix[i]:
                parts.append(ca.SX(float(fixed_vals[i])))
            else:
                parts.append(zf[j])
                j += 1
        z = ca.vertcat(*parts)
        f_sub = self.f_fun(z[:self.nx], z[self.nx:], p)
        if self.discrete:           # a fixed point: x_next - x = 0
            f_sub = f_sub - z[:self.nx]
        # equations left after fixing: drop those that are identically zero
        eqs = [f_sub[i] for i in range(self.nx) if not ca.SX(f_sub[i]).is_zero()]
        g = ca.vertcat(*eqs) if eqs else ca.SX(0, 1)
        lbz = -np.inf * np.ones(len(free))
        ubz = np.inf * np.ones(len(free))
        if u_bounds is not None:
            lo = np.broadcast_to(np.asarray(u_bounds[0], float), (self.nu,))
            hi = np.broadcast_to(np.asarray(u_bounds[1], float), (self.nu,))
            for k, i in enumerate(free):
                if i >= self.nx:
                    lbz[k], ubz[k] = lo[i - self.nx], hi[i - self.nx]
        scale = np.maximum(1.0, np.abs(zg[free]))
        obj = ca.sumsqr((zf - zg[free]) / scale)
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.tol": tol * 1e-2}
        if g.numel() <= len(free):
            nlp = {"x": zf, "f": obj, "g": g}
            bounds = {"lbg": 0.0, "ubg": 0.0}
        else:  # more equations than unknowns: least squares, checked below
            nlp = {"x": zf, "f": ca.sumsqr(g)}
            bounds = {}
        solver = ca.nlpsol("trim", "ipopt", nlp, opts)
        sol = solver(x0=zg[free], lbx=lbz, ubx=ubz, **bounds)
        zs = fixed_vals.copy()
        zs[free] = np.array(sol["x"], dtype=float).reshape(-1)
        fx = np.array(self.f_fun(zs[:self.nx], zs[self.nx:], p), dtype=float).ravel()
        if self.discrete:
            fx = fx - zs[:self.nx]
        res = np.abs(fx).max() if self.nx else 0.0
        if not np.isfinite(res) or res > max(tol, 1e-8):
            raise ToolboxError(f"trim of '{self.name}' found no steady state: the largest "
                               f"|xdot| left is {res:.3g}; free more states or inputs, or "
                               "give a better guess")
        return zs[:self.nx], zs[self.nx:]

    def _mask(self, fixed, groups):
        n = sum(g.size for g in groups)
        mask = np.zeros(n, dtype=bool)
        if fixed:
            k = 0
            index = {}
            for g in groups:
                index[g.name] = slice(k, k + g.size)
                for j, nm in enumerate(g.names):
                    index.setdefault(nm, slice(k + j, k + j + 1))
                k += g.size
            for key in fixed:
                mask[index[key]] = True
        return mask

    def output_depends_on_input(self) -> np.ndarray:
        """Boolean (ny, nu): output element i depends directly on input j
        (from the sparsity of the Jacobian of h with respect to u)."""
        if self.nu == 0 or self.ny == 0:
            return np.zeros((self.ny, self.nu), dtype=bool)
        sp = ca.jacobian(self.h, self.u).sparsity()
        out = np.zeros((self.ny, self.nu), dtype=bool)
        for i, j in zip(*sp.get_triplet()):
            out[i, j] = True
        return out

    def __repr__(self):
        return (f"<CasadiModel '{self.name}': {self.nx} states, {self.nu} inputs, "
                f"{len(self.params)} parameters, {self.ny} outputs>")


def rk4_step(model: CasadiModel, substeps: int = 10) -> ca.Function:
    """``step(x, u, p, dt) -> x_next``: ``substeps`` classical RK4 steps of
    ``dt / substeps`` with the input held, as one CasADi Function. For a
    discrete model it is one update (``dt`` is then one sample period)."""
    if int(substeps) < 1:
        raise ConfigurationError(f"substeps = {substeps!r} must be a positive integer")
    dt = ca.SX.sym("dt")
    if model.discrete:
        return ca.Function("step", [model.x, model.u, model.p, dt], [model.f],
                           ["x", "u", "p", "dt"], ["x_next"])
    h = dt / int(substeps)
    x = model.x
    f = model.f_fun
    for _ in range(int(substeps)):
        k1 = f(x, model.u, model.p)
        k2 = f(x + h / 2 * k1, model.u, model.p)
        k3 = f(x + h / 2 * k2, model.u, model.p)
        k4 = f(x + h * k3, model.u, model.p)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        checkpoint()
    return ca.Function("step", [model.x, model.u, model.p, dt], [x], ["x", "u", "p", "dt"],
                       ["x_next"])


def _jit(f: ca.Function) -> ca.Function:
    """``f`` compiled to machine code with the system C compiler, and cached
    on disk by its expression (:func:`toolbox.core.compile_cache.compiled`: the
    compiler runs as a child process, so Ctrl-C reaches it, and once per
    expression on this machine)."""
    import shutil

    from toolbox.core.compile_cache import compiled
    from toolbox.errors import ConfigurationError as _CE

    if shutil.which("gcc") is None and shutil.which("cc") is None:
        raise _CE("jit=True needs a C compiler (gcc): install it or use jit=False")

    def make():
        return [ca.Function(f.name() + "_jit", f.sx_in(), f.call(f.sx_in()), f.name_in(),
                            f.name_out())]

    return compiled(f.serialize(), make, "block")[0]


class CasadiBlock(Block):
    """A :class:`CasadiModel` as a block, advanced by fixed-step RK4.

    Parameters
    ----------
    model : CasadiModel
    name : str
    params : mapping, optional
        Parameter values by name (defaults from the model).
    substeps : int
        RK4 steps per macro step (the step is ``dt / substeps``).
    x0 : array or mapping, optional
        Initial state (by group or scalar name); the model's start values
        by default.
    jit : bool
        Compile the step and output Functions to machine code with CasADi's
        JIT and the system C compiler (about half a second to build; the
        quad-rotor's step then costs 1.3 us instead of 6.5 us).

    The ports are the model's input and output groups; feedthrough comes from
    ``casadi.depends_on(h_group, u_group)``. The state is ``block.x`` (a copy
    is returned by :meth:`state`).
    """

    def __init__(self, model: CasadiModel, name: str | None = None,
                 params: Mapping[str, float] | None = None, *, substeps: int = 10,
                 x0=None, sample_period: float | None = None, jit: bool = False):
        self.model = model
        self.inputs = tuple(Port(g.name, g.shape, g.unit, g.doc, default=g.default,
                                 labels=g.labels) for g in model.inputs)
        self.outputs = tuple(Port(g.name, g.shape, g.unit, g.doc, labels=g.labels)
                             for g in model.outputs)
        self.params = tuple(Param(q.name, q.value, q.unit, q.doc) for q in model.params)
        self.feedthrough = {go.name: tuple(gi.name for gi in model.inputs
                                           if ca.depends_on(go.sym, gi.sym))
                            for go in model.outputs}
        if model.discrete:
            if sample_period is not None and abs(sample_period - model.sample_period) > 1e-12:
                raise ConfigurationError(
                    f"block '{name or model.name}': model '{model.name}' is sampled at "
                    f"{model.sample_period} s, not {sample_period} s")
            sample_period = model.sample_period
        super().__init__(name or model.name, params, sample_period=sample_period)
        self.substeps = int(substeps)
        self._step_fun = self._step_sx = rk4_step(model, self.substeps)
        self._sx_substeps = self.substeps
        h_fun = model.h_fun
        # outputs and next state in one evaluation: the master advances a block
        # with the inputs its outputs were computed from, so _advance then only
        # copies the state computed by _output
        xs, us, ps, dts = self._step_fun.sx_in()
        both = ca.Function("h_step", [xs, us, ps, dts],
                           [h_fun(xs, us, ps), self._step_fun(xs, us, ps, dts)])
        if jit:
            self._step_fun, h_fun, both = _jit(self._step_fun), _jit(h_fun), _jit(both)
        self.x0 = model._vector(x0, model.states, "x") if x0 is not None else model.x_start()
        # preallocated buffers: the Functions write into these arrays
        self.x = self.x0.copy()
        self._x_next = np.zeros(model.nx)
        self._u = np.zeros(model.nu)
        self._y = np.zeros(model.ny)
        self._dt = np.zeros(1)
        self._p = model.p_values({k: v for k, v in self.p.items()})
        self._sbuf, self._step_eval = self._step_fun.buffer()
        for i, arr in enumerate((self.x, self._u, self._p, self._dt)):
            self._sbuf.set_arg(i, memoryview(arr))
        self._sbuf.set_res(0, memoryview(self._x_next))
        self._hbuf, self._h_eval = h_fun.buffer()
        for i, arr in enumerate((self.x, self._u, self._p)):
            self._hbuf.set_arg(i, memoryview(arr))
        self._hbuf.set_res(0, memoryview(self._y))
        self._x_both = np.zeros(model.nx)
        self._bbuf, self._both_eval = both.buffer()
        for i, arr in enumerate((self.x, self._u, self._p, self._dt)):
            self._bbuf.set_arg(i, memoryview(arr))
        self._bbuf.set_res(0, memoryview(self._y))
        self._bbuf.set_res(1, memoryview(self._x_both))
        self._cached_u = None
        k = 0
        self._in_slices = []
        for g in model.inputs:
            self._in_slices.append((g.name, k, k + g.size, g.size == 1))
            k += g.size
        k = 0
        self._out_slices = []
        for g in model.outputs:
            self._out_slices.append((g.name, k, k + g.size, g.size == 1))
            k += g.size
        # the outputs with no feedthrough, as a Function of the state alone
        free = [g for g in model.outputs if not self.feedthrough[g.name]]
        self._free_slices, k = [], 0
        for g in free:
            self._free_slices.append((g.name, k, k + g.size, g.size == 1))
            k += g.size
        self._y_free = np.zeros(k)
        if free:
            f_free = ca.Function("h_free", [model.x, model.p],
                                 [ca.vertcat(*[g.sym for g in free])])
            if jit:
                f_free = _jit(f_free)
            self._fbuf, self._free_eval = f_free.buffer()
            self._fbuf.set_arg(0, memoryview(self.x))
            self._fbuf.set_arg(1, memoryview(self._p))
            self._fbuf.set_res(0, memoryview(self._y_free))
        checkpoint()

    def _fusion(self):
        """This block as loop fusion sees it (:mod:`toolbox.core.fusion`)."""
        from toolbox.core.fusion import Piece

        m = self.model
        # the integrator the block steps with (built again if substeps changed since)
        if self._sx_substeps != self.substeps:
            self._step_sx, self._sx_substeps = rk4_step(m, self.substeps), self.substeps
        h_fun, step = m.h_fun, self._step_sx
        outs = self._out_slices
        made: dict = {}

        def stack(u):
            return ca.vertcat(*[u[g.name] for g in m.inputs]) if m.inputs else ca.MX(0, 1)

        def output(x, u, p, t, w):
            y = h_fun(x, stack(u), p)
            return {name: y[a:b] for name, a, b, _ in outs}

        def advance(x, u, p, t, w, dt):
            return step(x, stack(u), p, dt)

        def both(x, u, p, t, w, dt_):
            if not made:
                # outputs and next state in one function of the model's own expressions:
                # a discrete controller's update shares its outputs' nodes (evaluated once)
                dt = ca.SX.sym("dt")
                x_next = m.f if m.discrete else step(m.x, m.u, m.p, dt)
                made["both"] = ca.Function("both", [m.x, m.u, m.p, dt], [m.h, x_next])
            y, xn = made["both"](x, stack(u), p, dt_)
            return {name: y[a:b] for name, a, b, _ in outs}, xn

        def key():
            # what the functions compute: the model's expressions, the integrator
            return "\n".join(["CasadiBlock", str(self.substeps), str(m.discrete), repr(outs),
                              repr([g.name for g in m.inputs]), m.f_fun.serialize(),
                              m.h_fun.serialize()])

        return Piece(self.x0.copy(), self._p.copy(), output, advance if m.nx else None,
                     p_names=tuple(m.param_names), current=lambda: (self.x0, self._p),
                     both=both if m.nx else None,
                     set_state=self._take_state if m.nx else None, key=key)

    def _take_state(self, x) -> None:
        """The state a fused run ended with (:class:`toolbox.core.fusion.Piece`)."""
        self.x[:] = x

    def _param_changed(self, name: str) -> None:
        if hasattr(self, "_p"):
            self._p[:] = self.model.p_values(self.p)

    def state(self) -> np.ndarray:
        """A copy of the current state vector."""
        return self.x.copy()

    def set_state(self, x) -> None:
        """Set the current state (array or mapping by name)."""
        self.x[:] = self.model._vector(x, self.model.states, "x")

    def _start(self, t0):
        self.x[:] = self.x0
        self._cached_u = None

    def _load_u(self, u):
        uu = self._u
        for name, a, b, scalar in self._in_slices:
            if scalar:
                uu[a] = u[name]
            else:
                uu[a:b] = u[name]

    def _output(self, t, u):
        self._load_u(u)
        if self._dt[0] > 0:            # the step of the last advance: compute both
            self._both_eval()
            self._cached_u = u
        else:
            self._h_eval()
        y = self._y.copy()            # one fresh array; the outputs are views of it
        return {name: (float(y[a]) if scalar else y[a:b])
                for name, a, b, scalar in self._out_slices}

    def _output_free(self, t, u):
        if not self._free_slices:
            return self._output(t, u)
        self._free_eval()
        y = self._y_free.copy()
        return {name: (float(y[a]) if scalar else y[a:b])
                for name, a, b, scalar in self._free_slices}

    def _advance(self, t, dt, u):
        if u is self._cached_u and dt == self._dt[0]:
            self.x[:] = self._x_both
        else:
            self._load_u(u)
            self._dt[0] = dt
            self._step_eval()
            self.x[:] = self._x_next
        self._cached_u = None

    def set_param(self, name, value):
        super().set_param(name, value)
        self._cached_u = None
