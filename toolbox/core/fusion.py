"""Loop fusion: a diagram whose blocks are all CasADi-expressible runs as
one compiled function instead of block by block in Python.

A block takes part when it describes itself symbolically
(``block._fusion()`` returns a :class:`Piece`): the CasADi block (plants
and controllers), ``Constant``, ``Source(..., symbolic=True)`` and
``GaussianNoise`` (its seeded draws become a precomputed input, so runs
stay reproducible). :func:`fuse` builds, from the built
:class:`~toolbox.core.diagram.System`, one *super-step*: the ``M`` master
steps of the longest sample period, unrolled, with the master's semantics
(outputs in the system's event order, Gauss-Seidel; a block with a sample
period evaluated and advanced every ``m`` steps, its outputs held between;
every recorded output kept at every step). CasADi's ``mapaccum`` chains
super-steps into a chunk; the chunk is generated as C, compiled with the
system gcc and cached on disk by the hash of its source
(:func:`compiled`), so a second run (or another process) pays no compile
time. The result equals the block-by-block run to rounding (tested to
1e-12).

:meth:`FusedLoop.run` gives the same :class:`~toolbox.core.result.Result` as
``Master.run``; :meth:`FusedLoop.batch` runs many parameter sets, initial
states and noise seeds at once (CasADi ``map`` over threads).
:class:`~toolbox.core.master.Master` uses fusion by itself when it can
(``Master(..., fuse=False)`` or ``TOOLBOX_FUSE=0`` opts out).
"""
from __future__ import annotations

import functools
import hashlib
import inspect
import os
import shutil
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from toolbox.core import schedule
from toolbox.errors import ConfigurationError
from toolbox.runtime import checkpoint, private_dir, run_compiler, say_once, sweep_stale, temp_dir

__all__ = ["Piece", "FusedLoop", "fuse", "can_fuse", "compiled", "cache_dir"]

#: super-steps per call of the compiled chunk
CHUNK = 100


@dataclass
class Piece:
    """A block as fusion sees it.

    ``output(x, u, p, t, w) -> {port: MX column}`` and
    ``advance(x, u, p, t, w, dt) -> MX`` (None: no state) in CasADi
    symbols; ``u`` maps input names to columns, ``w`` is the block's
    exogenous values at this step (``nw`` of them, from
    ``exogenous(n_steps, ratio, seed)``: an array ``(nw, n_steps)``).
    ``x0`` and ``p`` are the start state and the parameter values (a batch
    may vary both); ``p_names`` names the parameters ``p`` holds."""

    x0: np.ndarray
    p: np.ndarray
    output: Callable
    advance: Callable | None = None
    nw: int = 0
    exogenous: Callable | None = None
    p_names: tuple = ()
    seed: int | None = None
    current: Callable | None = None      # () -> (x0, p): the block's values now
    both: Callable | None = None         # (x, u, p, t, w, dt) -> (outputs, x_next) at once
    set_state: Callable | None = None    # (x) -> None: the block takes the state a fused
                                         # run ended with
    constant: bool = False               # outputs from its parameters only: no state, no
                                         # input, no time (it may join a group of any rate)
    key: Callable | None = None          # () -> str: what its functions compute, x0, p and
                                         # w aside (equal keys, equal graphs); None: unknown


def _candidates() -> list[Path]:
    root = os.environ.get("TOOLBOX_CACHE")
    first = Path(root) if root else Path.home() / ".cache" / "toolbox" / "fusion"
    return [first, Path(tempfile.gettempdir()) / f"toolbox-fusion-{os.getuid()}"]


_FRESH: list = []           # this process's private fallback, once made


def cache_dir(write: bool = False) -> Path:
    """Where compiled loops are kept: ``$TOOLBOX_CACHE`` or
    ``~/.cache/toolbox/fusion``, else ``$TMPDIR/toolbox-fusion-<uid>``.

    A folder is used only when it is private: created with mode 0700, or
    already there as a real folder owned by this user and writable by no
    one else (:func:`toolbox.runtime.private_dir`); a cache somebody else
    could put a library in is never read. When neither is, a fresh private
    folder of this process (said once on stderr). With ``write=True`` the
    folder must also be writable (a read-only warm cache is read, and new
    builds go to the next candidate)."""
    asked = os.environ.get("TOOLBOX_CACHE")
    for k, folder in enumerate(_candidates()):
        p = private_dir(folder)
        if p is not None and (not write or os.access(p, os.W_OK)):
            if k and asked:                # the folder the user named is not used: say why
                say_once(f"TOOLBOX_CACHE={asked} is not used: it is not a private folder of "
                         "yours (missing and not creatable, a link, another user's, or "
                         f"writable by others){' or not writable' if write else ''}; the "
                         f"compile cache is {p}")
            return p
    if not _FRESH:
        _FRESH.append(temp_dir("fusion"))
        say_once(f"no private compile cache could be used ({', '.join(map(str, _candidates()))}"
                 f" are missing, not yours or writable by others): compiling into "
                 f"{_FRESH[0]} for this run")
    return _FRESH[0]


class NotYet(Exception):
    """Raised by :func:`compiled` under ``when="auto"``: the code is neither
    cached nor asked for before on this machine; the caller runs without it."""


_SEEN: set = set()          # keys asked for once in this process (when="auto")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _names(lib: Path, index: Path) -> list | None:
    """The function names of a cached library, or None when the entry is
    missing or damaged: its index (``{"sha256": ..., "functions": [...]}``,
    written after the library) must parse and the library's content hash
    match it before it is loaded at all, so a truncated, zeroed or replaced
    library is rebuilt rather than mapped (a truncated one gives SIGBUS)."""
    import json

    try:
        entry = json.loads(index.read_text())
        names, digest = entry["functions"], entry["sha256"]
        if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
            return None
        if _sha256(lib) != digest:
            return None
        return names
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _load(lib: Path, index: Path) -> list | None:
    """The CasADi functions of a cached library (:func:`_names`), or None."""
    names = _names(lib, index)
    if names is None:
        return None
    try:
        return [ca.external(n, str(lib)) for n in names]
    except RuntimeError:
        return None


def library(key: str, source: Callable[[], tuple[str, list]], name: str,
            when: str = "always") -> tuple[Path, list]:
    """``(path, names)`` of a shared library built from the C text that
    ``source()`` returns with the names of its entry points, compiled with
    gcc (-O2) once per machine and cached under the hash of ``key`` (see
    :func:`compiled`: the same checks, the same ``when``). Needs gcc
    (:class:`ConfigurationError` without it)."""
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise ConfigurationError(f"building '{name}' needs a C compiler (gcc): install it")
    digest = hashlib.sha256(f"{ca.__version__}\n{key}".encode()).hexdigest()[:24]
    stem = f"{name}_{digest}"
    for folder in dict.fromkeys([cache_dir(), cache_dir(write=True)]):
        if (folder / f"{stem}.so").is_file():
            names = _names(folder / f"{stem}.so", folder / f"{stem}.index")
            if names is not None:
                return folder / f"{stem}.so", names
    folder = cache_dir(write=True)
    lib, index = folder / f"{stem}.so", folder / f"{stem}.index"
    seen = folder / f"{stem}.seen"
    if when == "auto" and digest not in _SEEN and not seen.is_file():
        _SEEN.add(digest)                 # compile when it comes back (in any process)
        try:
            seen.touch()
        except OSError:                   # a read-only cache: this process remembers
            pass
        raise NotYet(name)
    src, names = source()
    checkpoint()
    build = temp_dir("build", folder)       # swept with the other folders of dead processes
    try:
        c_file = build / f"{name}.c"
        c_file.write_text(src)
        out = build / lib.name
        p = run_compiler([cc, "-O2", "-shared", "-fPIC", "-o", str(out), str(c_file), "-lm"],
                         tmp=build)
        if p.returncode != 0:
            raise ConfigurationError(f"compiling '{name}' failed ({cc}): "
                                     f"{p.stderr.strip()[-500:]}")
        import json

        entry = json.dumps({"sha256": _sha256(out), "functions": list(names)})
        (build / index.name).write_text(entry)
        os.replace(out, lib)            # atomic: a concurrent build wins or loses whole
        os.replace(build / index.name, index)     # a reader sees no index or all of it
    finally:
        shutil.rmtree(build, ignore_errors=True)
    sweep_stale(folder)
    return lib, list(names)


def compiled(key: str, make: Callable[[], Sequence[ca.Function]], name: str = "fused",
             when: str = "always", with_path: bool = False):
    """The functions ``make()`` returns, generated as one C file, compiled
    with gcc (-O2) and loaded back (``casadi.external``), in their order.
    They are cached on disk under the hash of ``key`` (a text that fixes
    them, such as the serialised expression), so a second run in any
    process skips both ``make()`` and the compiler. Without gcc, the
    functions themselves (CasADi's virtual machine).

    Each library is loaded only after its content hash matches the one
    recorded when it was built; a damaged entry is rebuilt. The compiler
    runs in a process group that dies with the toolbox
    (:func:`toolbox.runtime.run_compiler`), its temporary files in the
    cache.

    ``when="auto"`` compiles only what is cached already or was asked for
    before on this machine (a marker file in the cache; :class:`NotYet`
    otherwise): a loop run once does not pay the compiler (about 1-3 s) for
    a run that takes less; one run again (a sweep, a tuner, a rerun of the
    command) does, once per machine. ``with_path``: ``(functions, the
    library's path or None)``."""
    if shutil.which("gcc") is None and shutil.which("cc") is None:
        return (list(make()), None) if with_path else list(make())
    made: list = []

    def source():
        made.extend(make())
        checkpoint()
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for f in made:
            cg.add(f)
        return cg.dump(), [f.name() for f in made]

    lib, names = library(key, source, name, when)
    found = _load(lib, lib.with_suffix(".index"))
    if found is None:                   # replaced meanwhile by another process's build
        found = [ca.external(n, str(lib)) for n in names]
    return (found, lib) if with_path else found


def can_fuse(system) -> bool:
    """Whether every block of ``system`` describes itself symbolically and
    every port is a scalar or a vector of floats, integers or booleans (held
    as floats inside the fused loop, given back in their own type)."""
    for blk in system.blocks.values():
        if getattr(blk, "_fusion", None) is None:
            return False
        for p in (*blk.inputs, *blk.outputs):
            if len(p.shape) > 1 or p.kind not in ("float", "int", "bool"):
                return False
    return True


def _col(v, size):
    """A value as a CasADi column of ``size``."""
    if isinstance(v, (ca.MX, ca.SX, ca.DM)):
        out = ca.reshape(v, size, 1)
    else:
        out = ca.DM(np.asarray(v, float).reshape(size, 1))
    checkpoint()              # CasADi's wrappers may have dropped a Ctrl-C
    return out


@dataclass
class _Layout:
    names: list                      # blocks, in system order
    pieces: dict
    x_slices: dict
    p_slices: dict
    w_slices: dict
    ratios: dict
    nx: int
    np_: int
    nw: int
    slots: list                      # every output path, in a fixed order
    sizes: dict
    shapes: dict = field(default_factory=dict)
    out_slots: list = field(default_factory=list)    # the ones the function returns


def _slices(sizes: Mapping[str, int]) -> tuple[dict, int]:
    """Consecutive slices of a stacked vector, by block, and its length."""
    out, n = {}, 0
    for q, size in sizes.items():
        out[q] = slice(n, n + size)
        n += size
    return out, n


def _layout(system, ratios, record=None) -> _Layout:
    pieces = {q: blk._fusion() for q, blk in system.blocks.items()}
    xs, nx = _slices({q: len(pc.x0) for q, pc in pieces.items()})
    ps, np_ = _slices({q: len(pc.p) for q, pc in pieces.items()})
    ws, nw = _slices({q: pc.nw for q, pc in pieces.items()})
    slots, sizes, shapes = [], {}, {}
    for q, blk in system.blocks.items():
        for o in blk.outputs:
            path = f"{q}.{o.name}"
            slots.append(path)
            sizes[path] = o.size
            shapes[path] = o.shape
    if record is not None:
        bad = [r for r in record if r not in sizes]
        if bad:
            raise ConfigurationError(f"fused loop: no signal '{bad[0]}'; signals: "
                                     f"{', '.join(slots)}")
    out = [s for s in slots if record is None or s in set(record)]
    return _Layout(list(system.blocks), pieces, xs, ps, ws, dict(ratios), nx, np_, nw, slots,
                   sizes, shapes, out)


class _Caller:
    """A Function evaluated straight into numpy arrays (``Function.buffer``:
    no DM conversion of large outputs). Arrays are (rows, columns) as
    CasADi's; the buffers hold them column-major, so the numpy side keeps
    them transposed."""

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self.buf, self.trigger = fn.buffer()
        self.ins = [np.zeros(fn.size_in(i)[::-1]) for i in range(fn.n_in())]
        self.outs = [np.zeros(fn.size_out(i)[::-1]) for i in range(fn.n_out())]
        for i, a in enumerate(self.ins):
            self.buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self.outs):
            self.buf.set_res(i, memoryview(a))
        # columns (the per-step calls) are written and read as flat views
        self.in_flat = [a[0] if a.shape[0] == 1 else None for a in self.ins]
        self.out_flat = [a[0] if a.shape[0] == 1 else None for a in self.outs]

    def __call__(self, *args):
        for dst, a in zip(self.ins, args):
            dst[...] = np.asarray(a, float).reshape(dst.shape[::-1]).T
        self.trigger()
        return [o.T for o in self.outs]

    def columns(self, *args):
        """As calling it, for column inputs and outputs: the outputs as flat
        views of the buffers (valid until the next call)."""
        for flat, a in zip(self.in_flat, args):
            flat[...] = a
        self.trigger()
        return self.out_flat


def _eval_events(system, events, pieces, x, p, t, read, vals, final, dt, w=None) -> dict:
    """Evaluate ``events`` (the schedule's :class:`~toolbox.core.schedule.Evaluation`
    records, in order) in CasADi symbols, as the master does: each block's
    inputs from ``read(q, port)``, the outputs an evaluation produces put in
    ``vals``. A block of ``final`` (its inputs final at its last
    evaluation: the schedule's ``Advance.final``) gets, at its last event
    here, outputs and next state from one function (``Piece.both``):
    ``{block: next state}`` is returned."""
    last = {e.name: i for i, e in enumerate(events)}
    nxt = {}
    for i, e in enumerate(events):
        q = e.name
        blk, pc = system.blocks[q], pieces[q]
        u = {port.name: read(q, port) for port in blk.inputs}
        wq = w(q) if w is not None else ca.MX(0, 1)
        if q in final and pc.both is not None and i == last[q]:
            y, nxt[q] = pc.both(x[q], u, p[q], t, wq, dt(q))
        else:
            y = pc.output(x[q], u, p[q], t, wq)
        for name, _ in e.outputs:
            vals[f"{q}.{name}"] = _col(y[name], blk.output_port(name).size)
    return nxt


def _default(system, exposed, q, port):
    """The value of an input that no wire feeds."""
    path = f"{q}.{port.name}"
    return _col(exposed[path] if path in exposed else port.default, port.size)


def _superstep(system, lay: _Layout, h: float, M: int, states: bool = False) -> ca.Function:
    """One super-step of ``M`` master steps of the system's
    :class:`~toolbox.core.schedule.Schedule`, unrolled:
    ``(x, p, t, w) -> (x_next, y)`` with ``y`` the outputs at each of the
    ``M`` steps (one column each); with ``states`` also ``xs``, the state at
    the start of each step (where a run that stops there leaves it)."""
    sch = schedule.build(system, lay.ratios, h)
    X = ca.MX.sym("x", lay.nx)
    P = ca.MX.sym("p", lay.np_)
    T = ca.MX.sym("t", 1, M)        # the time of each step, as the master computes it
    W = ca.MX.sym("w", lay.nw, M)
    x = {q: X[lay.x_slices[q]] for q in lay.names}
    p = {q: P[lay.p_slices[q]] for q in lay.names}
    exposed = system.exposed_defaults_by_input()
    final = {a.name for a in sch.advances if a.final}
    held: dict = {}                 # every output, as of its block's last sample
    cols, starts = [], []
    for i in range(M):
        starts.append(ca.vertcat(*[x[q] for q in lay.names]) if lay.nx else ca.MX(0, 1))
        vals: dict = {}
        for q in lay.names:         # held since their last sample
            if not sch.active(i, lay.ratios[q]):
                for o in system.blocks[q].outputs:
                    vals[f"{q}.{o.name}"] = held[f"{q}.{o.name}"]

        def read(q, port, evaluating=True):
            """An input now; while outputs are evaluated, an input whose source
            comes later in the event order is one they do not depend on (the
            system's order says so): zeros stand in."""
            path = f"{q}.{port.name}"
            if path not in system.wires:
                return _default(system, exposed, q, port)
            src = system.wires[path]
            return vals[src] if src in vals or not evaluating else ca.MX.zeros(port.size, 1)

        events = [e for e in sch.evaluations if sch.active(i, e.ratio)]
        nxt = _eval_events(system, events, lay.pieces, x, p, T[0, i], read, vals, final,
                           lambda q: sch.dt(lay.ratios[q]), lambda q: W[lay.w_slices[q], i])
        held.update(vals)
        cols.append(ca.vertcat(*[vals[s] for s in lay.out_slots]))
        for a in sch.advances:
            if not sch.active(i, a.ratio):
                continue
            q, pc = a.name, lay.pieces[a.name]
            if q in nxt:
                x[q] = nxt[q]
            elif pc.advance is not None:
                u = {port.name: read(q, port, False) for port in system.blocks[q].inputs}
                x[q] = pc.advance(x[q], u, p[q], T[0, i], W[lay.w_slices[q], i], sch.dt(a.ratio))
    x_next = ca.vertcat(*[x[q] for q in lay.names]) if lay.nx else ca.MX(0, 1)
    outs, names = [x_next, ca.horzcat(*cols)], ["x_next", "y"]
    if states:
        outs.append(ca.horzcat(*starts))
        names.append("xs")
    return ca.Function("superstep", [X, P, T, W], outs, ["x", "p", "t", "w"], names)


@functools.cache
def _source_digest(path: str) -> str:
    """The content hash of a module's source file (a change of the code that
    builds a graph is a change of the graph)."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return "unreadable " + path


def _content_key(system, lay: _Layout, h: float, M: int, states: bool) -> str | None:
    """A text that fixes the fused functions without building them: what
    every piece computes (its :attr:`Piece.key`; None when one has none),
    the wiring, the defaults of the inputs no wire feeds (constants of the
    graph), the schedule's events and advances in order, the step, the
    ratios, the signals returned, and the source of the modules that build
    the graph (this one, the schedule's, each block's)."""
    parts = [ca.__version__, str(CHUNK), str(states), repr(float(h)), str(M),
             repr(lay.out_slots)]
    mods = {inspect.getfile(schedule), __file__}
    exposed = system.exposed_defaults_by_input()
    for q in lay.names:
        pc, blk = lay.pieces[q], system.blocks[q]
        if pc.key is None:
            return None
        mods.add(inspect.getfile(type(blk)))
        ports = [(p.name, p.size, p.kind, system.wires.get(f"{q}.{p.name}"),
                  None if f"{q}.{p.name}" in system.wires else
                  np.asarray(_default(system, exposed, q, p)).tolist()) for p in blk.inputs]
        parts += [q, type(blk).__qualname__, str(lay.ratios[q]), repr(ports),
                  repr([(p.name, p.size, p.kind) for p in blk.outputs]),
                  repr((len(pc.x0), len(pc.p), pc.nw)), pc.key()]
    sch = schedule.build(system, lay.ratios, h)
    parts.append(repr([(e.name, e.ratio, e.kind, [(getattr(a, "name", a), b) for a, b in
                                                  e.inputs]) for e in sch.evaluations]))
    parts.append(repr([(a.name, a.ratio, a.final) for a in sch.advances]))
    parts += [_source_digest(m) for m in sorted(mods)]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:32]


def _by_content(content: str) -> list | None:
    """The fused functions built before for ``content`` (:func:`_content_key`),
    loaded from the library its note in the cache names; None when there is
    no note, or the library is gone or damaged (it is then built again)."""
    import json

    for folder in dict.fromkeys([cache_dir(), cache_dir(write=True)]):
        note = folder / f"content_{content}.json"
        try:
            lib = folder / json.loads(note.read_text())["library"]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if lib.parent != folder or not lib.is_file():
            continue
        found = _load(lib, lib.with_suffix(".index"))
        if found is not None:
            return found
    return None


def _remember(content: str, lib: Path) -> None:
    """Note in the cache which library holds the functions of ``content``
    (written whole or not at all)."""
    import json

    folder = cache_dir(write=True)
    if lib.parent != folder:
        return
    tmp = folder / f".content_{content}.{os.getpid()}"
    try:
        tmp.write_text(json.dumps({"library": lib.name}))
        os.replace(tmp, folder / f"content_{content}.json")
    except OSError:
        tmp.unlink(missing_ok=True)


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
        again (:func:`_content_key`)."""
        tag = "_x" if states else ""
        names = (f"chunk{tag}", f"one{tag}")
        content = _content_key(self.system, self.lay, self.h, self.M, states)
        if content is not None:
            found = _by_content(content)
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
            _remember(content, lib)
        return dict(zip(names, fns))

    @classmethod
    def of(cls, diagram, step: float, record: Sequence[str] | None = None) -> FusedLoop:
        """The fused loop of a diagram (or built system) at master step
        ``step`` (s); an error names the block that cannot fuse."""
        from toolbox.core.master import Master

        m = Master(diagram, step, fuse=False)
        for q, blk in m.system.blocks.items():
            if getattr(blk, "_fusion", None) is None:
                raise ConfigurationError(f"block '{q}' ({type(blk).__name__}) cannot be fused: "
                                         "only CasADi blocks, Constant, Source(symbolic=True) "
                                         "and GaussianNoise can")
        return cls(m.system, step, m._ratios, record)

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
    under ``when="auto"`` (see :func:`compiled`)."""
    if not can_fuse(system):
        return None
    try:
        return FusedLoop(system, step, ratios, when=when, states=states)
    except NotYet:
        return NotYet


# ------------------------------------------------- part of a diagram fused
class FusedGroup:
    """The CasADi blocks of one rate in a diagram that also has blocks that
    cannot fuse (Python blocks, FMUs): the master keeps the others and runs
    these through compiled functions, one per run of consecutive group
    events in the system's order (a *segment*: their outputs at once) and
    one for their advance. The master's slots, names and semantics stay;
    only the calls change (:meth:`toolbox.core.master.Master._plan`)."""

    def __init__(self, system, members: Sequence[str], ratio: int, step: float,
                 when: str = "always"):
        self.system, self.members, self.ratio, self.h = system, list(members), int(ratio), step
        self.name = "+".join(self.members)
        self.pieces = {q: system.blocks[q]._fusion() for q in self.members}
        xs, nx = _slices({q: len(self.pieces[q].x0) for q in self.members})
        ps, np_ = _slices({q: len(self.pieces[q].p) for q in self.members})
        self.x_slices, self.p_slices, self.nx, self.np_ = xs, ps, nx, np_
        mine = set(self.members)
        sch = schedule.build(system, {q: self.ratio for q in system.blocks}, step)
        self.segments = []                # runs of consecutive group events
        run: list = []
        for ev in sch.evaluations:
            if ev.name in mine:
                run.append(ev)
            elif run:
                self.segments.append(run)
                run = []
        if run:
            self.segments.append(run)
        X, P, T = ca.MX.sym("x", nx), ca.MX.sym("p", np_), ca.MX.sym("t")
        x = {q: X[xs[q]] for q in self.members}
        p = {q: P[ps[q]] for q in self.members}
        exposed = system.exposed_defaults_by_input()
        # a member whose inputs are final at its last event gets its next state
        # from that evaluation (Piece.both): its segment returns it
        final = {a.name for a in sch.advances
                 if a.final and a.name in mine and self.pieces[a.name].both is not None}
        self.dt = self.ratio * step
        fns, specs = [], []

        def reader(vals, syms):
            """Inputs from this group's values, or from the master's slots
            (a symbol per slot read: the function's inputs)."""
            def read(q, port):
                path = f"{q}.{port.name}"
                if path not in system.wires:
                    return _default(system, exposed, q, port)
                src = system.wires[path]
                if src in vals:
                    return vals[src]
                if src not in syms:
                    syms[src] = ca.MX.sym(src.replace(".", "_"), port.size)
                return syms[src]
            return read

        self.early = []                  # per segment: members whose next state it returns
        later = [set(e.name for e in seg) for seg in self.segments]
        for k, seg in enumerate(self.segments):
            vals, syms = {}, {}
            ends_here = {q for q in final if not any(q in s_ for s_ in later[k + 1:])}
            nxt = _eval_events(system, seg, self.pieces, x, p, T, reader(vals, syms), vals,
                               ends_here, lambda q: self.dt)
            outs = list(dict.fromkeys(f"{e.name}.{name}" for e in seg for name, _ in e.outputs))
            early = [q for q in self.members if q in nxt]
            fns.append(ca.Function(f"segment{k}", [X, P, T, *syms.values()],
                                   [vals[o] for o in outs]
                                   + [ca.vertcat(*[nxt[q] for q in early]) if early
                                      else ca.MX(0, 1)]))
            specs.append((list(syms), outs))
            self.early.append(early)
        self.late = [q for q in self.members
                     if self.pieces[q].advance is not None and q not in final]
        syms = {}
        read = reader({}, syms)
        nxt = [self.pieces[q].advance(x[q], {port.name: read(q, port)
                                             for port in system.blocks[q].inputs},
                                      p[q], T, ca.MX(0, 1), self.dt) for q in self.late]
        fns.append(ca.Function("advance", [X, P, T, *syms.values()],
                               [ca.vertcat(*nxt) if nxt else ca.MX(0, 1)]))
        self.advance_inputs = list(syms)
        self._reader, self._final, self._x, self._p, self._T = reader, final, x, p, T
        self._X, self._P = X, P
        key = "\n".join(f.serialize() for f in fns)
        compiled_fns, self.library = compiled(key, lambda: fns, "group", when, with_path=True)
        self.callers = [_Caller(f) for f in compiled_fns]
        self.specs = specs
        self.shapes = {f"{q}.{o.name}": o.shape for q in self.members
                       for o in system.blocks[q].outputs}
        self.x = np.zeros(nx)
        self.p = np.zeros(np_)
        self.x_next = np.zeros(nx)       # the next state, as the segments return it

    def build_inner(self, R: int) -> None:
        """``R - 1`` steps in one compiled call, for the steps at which no
        other block of the diagram is evaluated: the group's inputs from
        outside are held, its outputs go to the master's slots row by row
        (:meth:`inner`)."""
        system, x, p, T = self.system, dict(self._x), self._p, self._T
        vals, syms = {}, {}
        read = self._reader(vals, syms)
        events = [ev for seg in self.segments for ev in seg]
        nxt = _eval_events(system, events, self.pieces, x, p, T, read, vals, self._final,
                           lambda q: self.dt)
        for q in self.late:
            u = {port.name: read(q, port) for port in system.blocks[q].inputs}
            nxt[q] = self.pieces[q].advance(x[q], u, p[q], T, ca.MX(0, 1), self.dt)
        order = [f"{q}.{o.name}" for q in self.members for o in system.blocks[q].outputs]
        xn = ca.vertcat(*[nxt.get(q, x[q]) for q in self.members])
        step = ca.Function("inner_step", [self._X, self._P, T, *syms.values()],
                           [xn, ca.vertcat(*[vals[o] for o in order])])

        def make():
            acc = step.mapaccum(R - 1)
            sym = [ca.MX.sym("x", self.nx), ca.MX.sym("p", self.np_), ca.MX.sym("t", 1, R - 1),
                   *[ca.MX.sym(f"u{i}", step.size_in(3 + i)) for i in range(len(syms))]]
            return [ca.Function("inner", sym, acc(*sym))]

        (fn,) = compiled(f"inner {R}\n{step.serialize()}", make, "group")
        self._inner = _Caller(fn)
        self.inner_inputs = list(syms)
        self.inner_outputs, r = [], 0
        for o in order:
            n = int(np.prod(self.shapes[o])) if self.shapes[o] else 1
            self.inner_outputs.append((o, r, r + n, not self.shapes[o]))
            r += n
        self.R = R

    def inner(self, t0: float, k: int, u: list):
        """``(states after each step, outputs at each step)`` of the ``R - 1``
        inner steps from step ``k`` (times ``t0 + k h``, as the master's)."""
        times = t0 + np.arange(k, k + self.R - 1) * self.h
        xs, ys = self._inner(self.x, self.p, times.reshape(1, -1), *u)
        return xs, ys

    # the group as the master sees it (a block without ports of its own)
    outputs: tuple = ()
    inputs: tuple = ()

    def _inputs_held(self, values) -> None:
        """The master's hook (:meth:`toolbox.core.Block._inputs_held`): the
        group has no ports of its own."""

    def _start(self, t0):
        for q in self.members:
            pc = self.pieces[q]
            x0, p = pc.current() if pc.current is not None else (pc.x0, pc.p)
            self.x[self.x_slices[q]] = np.asarray(x0, float).ravel()
            self.x_next[self.x_slices[q]] = self.x[self.x_slices[q]]
            self.p[self.p_slices[q]] = np.asarray(p, float).ravel()

    def segment(self, k: int):
        """``fn(t, u) -> {output path: value}`` of segment ``k``, for the
        master's evaluation plan; ``u`` maps the input paths to values."""
        caller, (ins, outs) = self.callers[k], self.specs[k]
        scalar = [not self.shapes[o] for o in outs]
        call, x, p, x_next = caller.columns, self.x, self.p, self.x_next
        early = [self.x_slices[q] for q in self.early[k]]

        def fn(t, u):
            res = call(x, p, t, *[u[i] for i in ins])
            a = 0
            for sl in early:
                n = sl.stop - sl.start
                x_next[sl] = res[-1][a:a + n]
                a += n
            return {o: (float(r[0]) if s else r.copy()) for o, r, s in zip(outs, res, scalar)}
        return fn

    def _advance(self, t, dt, u):
        if self.late:
            (xn,) = self.callers[-1].columns(self.x, self.p, t,
                                              *[u[i] for i in self.advance_inputs])
            a = 0
            for q in self.late:
                sl = self.x_slices[q]
                n = sl.stop - sl.start
                self.x_next[sl] = xn[a:a + n]
                a += n
        self.x[:] = self.x_next

    def _stop(self):
        for q in self.members:
            if self.pieces[q].set_state is not None:
                self.pieces[q].set_state(self.x[self.x_slices[q]].copy())


def group(system, ratios: Mapping[str, int], step: float, when: str = "always"):
    """The largest set of fusable blocks of one rate (none with exogenous
    inputs) of a diagram that does not fuse whole, with its constants (a
    ``Constant`` joins a group of any rate: evaluated at the group's samples,
    its value holds between them); at least two blocks."""
    by_rate: dict = {}
    constants = []
    for q, blk in system.blocks.items():
        if getattr(blk, "_fusion", None) is None:
            continue
        if any(len(p.shape) > 1 or p.kind != "float" for p in (*blk.inputs, *blk.outputs)):
            continue
        piece = blk._fusion()
        if piece.nw:                  # exogenous draws (noise): whole loops only
            continue
        if piece.constant:
            constants.append(q)
            continue
        by_rate.setdefault(ratios[q], []).append(q)
    if not by_rate:
        return None
    ratio, members = max(by_rate.items(), key=lambda kv: len(kv[1]))
    chosen = set(members) | set(constants)
    members = [q for q in system.blocks if q in chosen]          # in the system's order
    if len(members) < 2:
        return None
    try:
        return FusedGroup(system, members, ratio, step, when)
    except NotYet:
        return NotYet
