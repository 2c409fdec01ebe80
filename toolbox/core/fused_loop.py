"""The fused loop: a whole diagram (every block fusable) as one compiled
function.

:func:`fuse` takes the super-step of :mod:`toolbox.core.fusion`, chains
:data:`~toolbox.core.fusion.CHUNK` of them with CasADi's ``mapaccum`` and
compiles the chunk through the private compile cache
(:mod:`toolbox.core.compile_cache`). :meth:`FusedLoop.run` gives the same
:class:`~toolbox.core.result.Result` as ``Master.run``;
:meth:`FusedLoop.batch` runs many parameter sets, initial states and noise
seeds at once (CasADi ``map`` over threads).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import casadi as ca
import numpy as np

from toolbox.core import schedule
from toolbox.core.compile_cache import NotYet, by_content, compiled, remember
from toolbox.core.fusion import CHUNK, _Caller, _layout, _superstep, can_fuse, content_key
from toolbox.errors import ConfigurationError
from toolbox.runtime import checkpoint

__all__ = ["FusedLoop", "fuse"]


class _Column(Mapping):
    """The signals at one column ``c`` of a fused run's outputs ``y``, as
    the master's ``stop_when`` sees them (scalars as numbers of their
    port's type, vectors as arrays)."""

    def __init__(self, rows: dict, ports: dict):
        self._rows, self._ports = rows, ports
        self.y, self.c = None, 0

    def __getitem__(self, key):
        try:
            r, port = self._rows[key], self._ports[key]
        except KeyError:
            raise KeyError(f"no signal '{key}'; signals: {', '.join(self._rows)}") from None
        v = self.y[r, self.c]
        if not port.shape:
            return {"int": int, "bool": bool}.get(port.kind, float)(v[0])
        return v.reshape(port.shape).astype(port.dtype)

    def __iter__(self):
        return iter(self._rows)

    def __len__(self):
        return len(self._rows)


class FusedLoop:
    """A whole diagram (every block fusable) as one compiled function.

    Parameters
    ----------
    system : System
        Built and checked (``diagram.build()``).
    step : float
        The master step h, in s.
    ratios : mapping of str to int
        Each block's sample period in steps (1 for continuous blocks).
    record : sequence of str, optional
        The signals the compiled function returns (all by default); a
        batch that needs few is faster with few.
    """

    def __init__(self, system, step: float, ratios: Mapping[str, int],
                 record: Sequence[str] | None = None, when: str = "always",
                 states: bool = False):
        self.system, self.h = system, float(step)
        self.M = schedule.superstep(ratios)
        self.lay = _layout(system, ratios, record)
        self._when = when
        self._fns: dict = {}
        self._callers: dict = {}
        self.prepare(states)

    def prepare(self, states: bool = False) -> None:
        """Compile (or load) what a run needs: the chunk and the single
        super-step, with ``states`` their variant for a run with
        ``stop_when`` (the state at every step, to leave the blocks where
        it stops); under ``"auto"`` :class:`NotYet` the first time on this
        machine."""
        if ("chunk_x" if states else "chunk") not in self._fns:
            self._fns.update(self._functions(states))

    def _functions(self, states: bool) -> dict:
        """``{"chunk", "one"}`` (``"chunk_x"``, ``"one_x"`` with ``states``:
        returning the state at every step too): the compiled chunk of
        :data:`CHUNK` super-steps and the single super-step. Where every
        piece says what it computes (:attr:`Piece.key`), the library built
        before for the same content is loaded without building the graph
        again (:func:`toolbox.core.fusion.content_key`)."""
        tag = "_x" if states else ""
        names = (f"chunk{tag}", f"one{tag}")
        content = content_key(self.system, self.lay, self.h, self.M, states, (__file__,))
        if content is not None:
            found = by_content(content)
            if found is not None and len(found) == 2:
                return dict(zip(names, found))
        sup = _superstep(self.system, self.lay, self.h, self.M, states)

        def make():
            lay, out = self.lay, []
            for name, n in ((f"fused_chunk{tag}", CHUNK), (f"fused_one{tag}", 1)):
                acc = sup.mapaccum(n)          # the state after each of n super-steps
                sym = [ca.MX.sym("x", lay.nx), ca.MX.sym("p", lay.np_),
                       ca.MX.sym("t", 1, self.M * n), ca.MX.sym("w", lay.nw, self.M * n)]
                out.append(ca.Function(name, sym, acc(*sym), sup.name_in(), sup.name_out()))
            return out

        key = f"{CHUNK}\n{'states' * states}{sup.serialize()}"
        fns, lib = compiled(key, make, "fused", self._when, with_path=True)
        if content is not None and lib is not None:
            remember(content, lib)
        return dict(zip(names, fns))

    @classmethod
    def of(cls, diagram, step: float, record: Sequence[str] | None = None) -> FusedLoop:
        """The fused loop of a diagram (or built system) at master step
        ``step`` (s); an error names the block that cannot fuse."""
        system, ratios = schedule.runnable(diagram, step)
        for q, blk in system.blocks.items():
            if getattr(blk, "_fusion", None) is None:
                raise ConfigurationError(f"block '{q}' ({type(blk).__name__}) cannot be fused: "
                                         "only CasADi blocks, Constant, Source(symbolic=True) "
                                         "and GaussianNoise can")
        return cls(system, step, ratios, record)

    def _caller(self, which: str, B: int = 1, threads: int = 1) -> _Caller:
        key = (which, B, threads)
        if key not in self._callers:
            self.prepare(which.endswith("_x"))
            fn = self._fns[which]
            self._callers[key] = _Caller(fn.map(B, "thread", threads) if B > 1 else fn)
        return self._callers[key]

    # ------------------------------------------------------------ inputs
    def _refresh(self) -> None:
        """Take the blocks' start states and parameters as they are now (a
        parameter set between runs counts)."""
        for pc in self.lay.pieces.values():
            if pc.current is not None:
                pc.x0, pc.p = (np.asarray(v, float).ravel().copy() for v in pc.current())

    def _start_state(self, x0: Mapping | None = None) -> np.ndarray:
        x = np.concatenate([self.lay.pieces[q].x0 for q in self.lay.names]) if self.lay.nx \
            else np.zeros(0)
        for q, v in (x0 or {}).items():
            x[self.lay.x_slices[q]] = np.asarray(v, float).ravel()
        return x

    def _params(self, p: Mapping | None = None) -> np.ndarray:
        vec = np.concatenate([self.lay.pieces[q].p for q in self.lay.names]) if self.lay.np_ \
            else np.zeros(0)
        for key, v in (p or {}).items():
            q, _, name = key.partition(".")
            pc = self.lay.pieces.get(q)
            if pc is None or (name and name not in pc.p_names):
                raise ConfigurationError(f"fused loop: no parameter '{key}'; parameters: "
                                         + ", ".join(f"{b}.{n}" for b in self.lay.names
                                                     for n in self.lay.pieces[b].p_names))
            sl = self.lay.p_slices[q]
            if name:
                vec[sl.start + pc.p_names.index(name)] = float(v)
            else:
                vec[sl] = np.asarray(v, float).ravel()
        return vec

    def _exogenous(self, n: int, seeds: Mapping | None = None) -> np.ndarray:
        w = np.zeros((self.lay.nw, n))
        for q in self.lay.names:
            pc = self.lay.pieces[q]
            if pc.nw:
                seed = (seeds or {}).get(q, pc.seed)
                w[self.lay.w_slices[q]] = pc.exogenous(n, self.lay.ratios[q], seed)
        return w

    # --------------------------------------------------------------- run
    def _simulate(self, n_steps: int, x: np.ndarray, p: np.ndarray, w: np.ndarray,
                  t0: float, progress=None, stop=None):
        """``(state, outputs, stopped)``: the state after ``n_steps`` (a
        multiple of M) and the outputs at the ``n_steps + 1`` points, columns
        ``(len(x) or batch, ...)``, ``stopped`` None. ``stop(k, y)``, given
        the outputs ``y`` of steps ``k, k + 1, ...``, names the column at
        which the run ends, or None: then the state at that step (before
        its advance), the outputs up to it, and its step."""
        M, h = self.M, self.h
        n_sup = n_steps // M
        tag = "" if stop is None else "_x"
        ys = []
        k = 0
        while k < n_sup:
            use_chunk = n_sup - k >= CHUNK
            count = CHUNK if use_chunk else 1
            fn = self._caller(("chunk" if use_chunk else "one") + tag)
            t = t0 + np.arange(k * M, (k + count) * M) * h      # t0 + k h, as the master
            xn, y, *xs = fn(x, p, t.reshape(1, -1), w[:, k * M:(k + count) * M])
            at = None if stop is None else stop(k * M, y)
            if at is not None:
                ys.append(y[:, :at + 1].copy())
                return xs[0][:, at].copy(), np.hstack(ys), k * M + at
            x = xn[:, -1].copy()              # mapaccum gives the state after every super-step
            ys.append(y.copy())
            k += count
            if progress is not None:
                progress(count * M)
            checkpoint()
        # the last point: the outputs at n_steps (the next super-step's first column)
        _, y, *_ = self._caller("one" + tag)(x, p, (t0 + np.arange(n_steps, n_steps + M) * h)
                                             .reshape(1, -1), w[:, n_steps:n_steps + M])
        ys.append(y[:, :1].copy())
        at = None if stop is None else stop(n_steps, y[:, :1])
        return x, np.hstack(ys), None if at is None else n_steps

    def instructions(self) -> int:
        """The scalar (SX) instructions of one super-step: the arithmetic a
        step costs at least, whatever runs it (the benchmarks' floor)."""
        sup = _superstep(self.system, self.lay, self.h, self.M, False)
        return int(sup.expand().n_instructions())

    def run(self, n_steps: int, *, t0: float = 0.0, record: Sequence[str] | None = None,
            method: str = "gauss-seidel", progress=False, stop_when=None):
        """The :class:`Result` the master gives for the same run
        (``stop_when(t, values)`` as :meth:`toolbox.core.Master.run` takes
        it: called at every step's outputs, in order, after each chunk)."""
        from toolbox.core.result import nonfinite_error, run_result

        recorded = list(record) if record is not None else list(self.lay.out_slots)
        missing = [r for r in recorded if r not in self.lay.out_slots]
        if missing:
            raise ConfigurationError(f"this fused loop does not compute '{missing[0]}': make "
                                     "it with that signal in its record")
        self._refresh()
        x0 = self._start_state()
        p = self._params()
        w = self._exogenous(n_steps + self.M)
        from toolbox.progress import progress_bar

        rows = {}
        k = 0
        for s in self.lay.out_slots:
            rows[s] = slice(k, k + self.lay.sizes[s])
            k += self.lay.sizes[s]
        ports = self.system.signals()
        stop = None
        if stop_when is not None:
            view = _Column(rows, {s: ports[s] for s in rows})
            columns = getattr(stop_when, "columns", None)

            def stop(k0, y):
                """The first column at which ``stop_when`` is True, or the first
                non-finite one (the run's error then), or None."""
                finite = np.isfinite(y).all(axis=0)
                if columns is not None:         # the whole chunk at once
                    n = y.shape[1]
                    hit = columns(t0 + (k0 + np.arange(n)) * self.h,
                                  {s: y[r].T.reshape((n, *ports[s].shape))
                                   for s, r in rows.items()})
                    hit = n if hit is None else int(hit)
                    bad = int(np.argmin(finite)) if not finite.all() else n
                    return None if min(hit, bad) == n else min(hit, bad)
                view.y = y
                for c in range(y.shape[1]):
                    view.c = c
                    if stop_when(t0 + (k0 + c) * self.h, view) or not finite[c]:
                        return c
                return None
        bar = progress_bar(n_steps, progress, "step") if progress else None
        try:
            x, Y, stopped = self._simulate(n_steps, x0, p, w, t0, bar.update if bar else None,
                                           stop)
        finally:
            if bar is not None:
                bar.close()
        time = t0 + np.arange(Y.shape[1]) * self.h
        meta = {"step": self.h, "method": method, "t0": t0, "blocks": list(self.system.blocks),
                "fused": True}

        def result(n, status, reason):
            sig = {r: Y[rows[r], :n].T.reshape((n, *self.lay.shapes[r])) for r in recorded}
            for r in recorded:          # integers and booleans in their own type
                if ports[r].kind != "float":
                    sig[r] = sig[r].astype(ports[r].dtype)
            return run_result(time[:n], sig, status, reason, ports, meta)

        finite = np.isfinite(Y).all(axis=0)
        if not finite.all():           # as the master: stop at the first bad sample
            first = int(np.argmin(finite))
            bad = next(s for s in self.lay.out_slots
                       if not np.isfinite(Y[rows[s], first]).all())
            raise nonfinite_error(bad, t0 + first * self.h,
                                  lambda status, msg: result(first, status, msg))
        for q, pc in self.lay.pieces.items():    # the blocks end where the run ended
            if pc.set_state is not None:
                pc.set_state(np.asarray(x[self.lay.x_slices[q]], float).ravel())
        if stopped is not None:
            return result(stopped + 1, "stopped",
                          f"stop_when returned True at t = {t0 + stopped * self.h:g} s")
        return result(n_steps + 1, "finished", f"reached stop_time {t0 + n_steps * self.h:g} s")

    def batch(self, n_steps: int, *, params: Sequence[Mapping] = (),
              x0: Sequence[Mapping] = (), seeds: Sequence[Mapping] = (), t0: float = 0.0,
              every: int = 1, threads: int = 1) -> tuple[np.ndarray, dict]:
        """Run ``B`` flights at once: flight ``b`` takes ``params[b]``
        (``{"plant.m": 0.8, "wind": [0.5, 0, 0]}``: a block's parameter, or
        a Constant's value), ``x0[b]`` (``{"plant": x}``) and ``seeds[b]``
        (``{"noise_pos": 3}``). Returns the time of the kept samples (every
        ``every``-th step) and ``{signal: array (B, N, *shape)}``; a flight
        that diverges has NaN from there on."""
        B = max(len(params), len(x0), len(seeds), 1)
        self._refresh()

        def pick(seq, b):
            return seq[b] if seq else {}

        X = np.stack([self._start_state(pick(x0, b)) for b in range(B)], axis=1)
        P = np.stack([self._params(pick(params, b)) for b in range(B)], axis=1)
        n_w = n_steps + self.M
        W = np.concatenate([self._exogenous(n_w, pick(seeds, b)) for b in range(B)], axis=1) \
            if self.lay.nw else np.zeros((0, n_w * B))
        M, h = self.M, self.h
        n_sup = n_steps // M
        chunk_b, one_b = self._caller("chunk", B, threads), self._caller("one", B, threads)
        keep = []
        k = 0

        def wcols(a, b_):        # columns [a, b_) of every flight's exogenous block
            if not self.lay.nw:
                return np.zeros((0, (b_ - a) * B))
            return np.hstack([W[:, f * n_w + a:f * n_w + b_] for f in range(B)])

        while k < n_sup:
            count = CHUNK if n_sup - k >= CHUNK else 1
            fn = chunk_b if count == CHUNK else one_b
            t = np.tile(t0 + np.arange(k * M, (k + count) * M) * h, B).reshape(1, -1)
            xn, y = fn(X, P, t, wcols(k * M, (k + count) * M))
            if self.lay.nx:                   # the state after the chunk's last super-step
                X = xn.reshape(self.lay.nx, B, count)[:, :, -1].copy()
            keep.append(y.reshape(-1, B, count * M).copy())
            k += count
        _, y = one_b(X, P, np.tile(t0 + np.arange(n_steps, n_steps + M) * h, B).reshape(1, -1),
                     wcols(n_steps, n_steps + M))
        keep.append(y.reshape(-1, B, M)[:, :, :1].copy())
        Y = np.concatenate(keep, axis=2)[:, :, ::every]        # (rows, B, N)
        time = t0 + np.arange(n_steps + 1)[::every] * h
        out, r = {}, 0
        for s in self.lay.out_slots:
            n = self.lay.sizes[s]
            out[s] = np.moveaxis(Y[r:r + n], 0, -1).reshape(B, Y.shape[2],
                                                            *self.lay.shapes[s])
            r += n
        return time, out


def fuse(system, step: float, ratios: Mapping[str, int], when: str = "always",
         states: bool = False):
    """The fused loop of ``system`` (``states``: prepared for runs with
    ``stop_when``); None when a block cannot take part, :class:`NotYet`
    under ``when="auto"`` (see :func:`toolbox.core.compile_cache.compiled`)."""
    if not can_fuse(system):
        return None
    try:
        return FusedLoop(system, step, ratios, when=when, states=states)
    except NotYet:
        return NotYet
