"""Diagrams: blocks and the connections between their ports.

Connections are written with port paths, ``"ctrl.u" -> "plant.u"``:
``diagram.connect("ctrl.u", "plant.u")``. ``build()`` checks the wiring and
returns a :class:`System`: the leaf blocks of every nested diagram, flattened,
in an order along their direct-feedthrough edges.
"""
from __future__ import annotations

from typing import Any

from toolbox.core.block import Block
from toolbox.core.ports import Port, units_compatible
from toolbox.errors import AlgebraicLoopError, ConfigurationError, UnitError, WiringError

__all__ = ["Diagram", "System"]


def _split(path: str) -> tuple[str, str]:
    if not isinstance(path, str) or "." not in path:
        raise WiringError(f"{path!r} is not a port path: write 'block.port'")
    block, _, port = path.rpartition(".")
    return block, port


class Diagram(Block):
    """Blocks wired together; itself a block, so diagrams nest.

    Examples
    --------
    A constant speed into an integrator: the position grows as ``2 t``.

    >>> from toolbox.core import Diagram, Master
    >>> from toolbox.core.library import Constant, Integrator
    >>> d = Diagram("ramp")
    >>> speed, pos = d.add(Constant("v", 2.0, unit="m/s"), Integrator("x", unit="m", in_unit="m/s"))
    >>> d.connect("v.y", "x.u")
    >>> res = Master(d, step=0.1).run(1.0)
    >>> round(float(res["x.y"][-1]), 12)   # ten steps of 0.2 m
    2.0

    A diagram's own inputs and outputs are declared with :meth:`expose_input`
    and :meth:`expose_output`; a diagram run by the master directly has none,
    or only inputs with a default.
    """

    def __init__(self, name: str = "diagram"):
        self.blocks: dict[str, Block] = {}
        self._wires: dict[str, str] = {}          # destination path -> source path
        self._in_map: dict[str, list[str]] = {}   # exposed input -> inner paths
        self._out_map: dict[str, str] = {}        # exposed output -> inner path
        self.inputs = ()
        self.outputs = ()
        super().__init__(name)
        self._system: System | None = None

    # --------------------------------------------------------------- building
    def add(self, *blocks: Block):
        """Add blocks; returns the block (or a tuple of them)."""
        for b in blocks:
            if not isinstance(b, Block):
                raise WiringError(f"diagram '{self.name}': {b!r} is not a Block")
            if b.name in self.blocks:
                raise WiringError(f"diagram '{self.name}' already has a block named "
                                  f"'{b.name}': give each block a unique name")
            self.blocks[b.name] = b
        self._system = None
        return blocks[0] if len(blocks) == 1 else blocks

    def _port(self, path: str, want: str) -> tuple[Block, Port]:
        bname, pname = _split(path)
        if bname not in self.blocks:
            raise WiringError(f"diagram '{self.name}': no block '{bname}' (in '{path}'); "
                              f"blocks: {', '.join(self.blocks) or '(none)'}")
        blk = self.blocks[bname]
        return blk, (blk.input(pname) if want == "input" else blk.output_port(pname))

    def connect(self, source: str, *destinations: str) -> None:
        """Connect output ``source`` (``"block.port"``) to one or more inputs."""
        if not destinations:
            raise WiringError(f"connect('{source}'): name at least one destination input")
        self._port(source, "output")
        for dst in destinations:
            self._port(dst, "input")
            if dst in self._wires:
                raise WiringError(f"input '{dst}' is fed twice: by '{self._wires[dst]}' and "
                                  f"by '{source}'; an input takes exactly one connection")
            if any(dst in targets for targets in self._in_map.values()):
                raise WiringError(f"input '{dst}' is already fed by an exposed input of "
                                  f"diagram '{self.name}'")
            self._wires[dst] = source
        self._system = None

    def expose_input(self, name: str, *targets: str, default: Any = None) -> None:
        """Make ``name`` an input of this diagram that feeds the inner inputs
        ``targets``; its shape and unit are those of the first target."""
        if not targets:
            raise WiringError(f"expose_input('{name}'): name the inner inputs it feeds")
        first = None
        for dst in targets:
            _, port = self._port(dst, "input")
            if dst in self._wires:
                raise WiringError(f"input '{dst}' is fed twice: by '{self._wires[dst]}' and "
                                  f"by the exposed input '{name}'")
            first = first or port
        self._in_map[name] = list(targets)
        self.inputs = self.inputs + (Port(name, first.shape, first.unit, first.doc, first.kind,
                                          default if default is not None else first.default),)
        self._system = None

    def expose_output(self, name: str, source: str) -> None:
        """Make ``name`` an output of this diagram, the value of inner ``source``."""
        _, port = self._port(source, "output")
        self._out_map[name] = source
        self.outputs = self.outputs + (Port(name, port.shape, port.unit, port.doc, port.kind,
                                            labels=port.labels),)
        self._system = None

    def connections(self) -> dict[str, str]:
        """``{destination input path: source output path}`` of the wires
        between this diagram's blocks (a copy)."""
        return dict(self._wires)

    def exposed(self) -> tuple[dict[str, list[str]], dict[str, str]]:
        """``(inputs, outputs)``: each exposed input with the inner inputs it
        feeds, each exposed output with the inner output it shows (copies)."""
        return ({k: list(v) for k, v in self._in_map.items()}, dict(self._out_map))

    # ------------------------------------------------------------- flattening
    def _flatten(self, prefix: str = ""):
        """Leaf blocks by qualified name, wires between leaf ports, and the map
        of this diagram's exposed ports to leaf ports."""
        leaves: dict[str, Block] = {}
        in_res: dict[str, list[str]] = {}   # local input path -> leaf input paths
        out_res: dict[str, str] = {}        # local output path -> leaf output path
        wires: dict[str, str] = {}
        for bname, blk in self.blocks.items():
            q = prefix + bname
            if isinstance(blk, Diagram):
                sub_leaves, sub_wires, sub_in, sub_out = blk._flatten(q + ".")
                leaves.update(sub_leaves)
                wires.update(sub_wires)
                for n, targets in sub_in.items():
                    in_res[f"{bname}.{n}"] = targets
                for n, src in sub_out.items():
                    out_res[f"{bname}.{n}"] = src
            else:
                leaves[q] = blk
                for p in blk.inputs:
                    in_res[f"{bname}.{p.name}"] = [f"{q}.{p.name}"]
                for p in blk.outputs:
                    out_res[f"{bname}.{p.name}"] = f"{q}.{p.name}"
        for dst, src in self._wires.items():
            for leaf_dst in in_res[dst]:
                wires[leaf_dst] = out_res[src]
        exposed_in = {n: [t for tgt in targets for t in in_res[tgt]]
                      for n, targets in self._in_map.items()}
        exposed_out = {n: out_res[src] for n, src in self._out_map.items()}
        return leaves, wires, exposed_in, exposed_out

    def build(self, algebraic: bool = False) -> System:
        """Check the wiring and return the flat, ordered :class:`System`;
        ``algebraic``: keep its algebraic loops (each one a run of
        consecutive events, :attr:`System.loops`, for the master to iterate)
        instead of refusing them.

        Raises
        ------
        WiringError
            An input fed by nothing and without a default.
        UnitError
            Two connected ports with incompatible units.
        AlgebraicLoopError
            A cycle of direct-feedthrough connections; the message names the
            blocks and ports along it.
        """
        leaves, wires, exposed_in, exposed_out = self._flatten()
        defaults = {p.name: p.default for p in self.inputs}
        return System(self.name, leaves, wires, exposed_in, exposed_out, defaults,
                      algebraic=algebraic)

    # ------------------------------------------- a diagram used as a block
    @property
    def feedthrough(self):  # computed from the inner paths
        if not self.blocks:
            return {}
        sys_ = self._system or self.build()
        return sys_.exposed_feedthrough()

    @feedthrough.setter
    def feedthrough(self, value):  # Block.__init__ assigns nothing; keep it read-only
        if value is not None:
            raise ConfigurationError("a diagram's feedthrough is computed from its blocks")

    def _start(self, t0: float) -> None:
        from toolbox.core import schedule

        self._system = self.build()
        for blk in self._system.blocks.values():
            if blk.sample_period is not None:
                raise ConfigurationError(
                    f"diagram '{self.name}' run as a block cannot schedule the sampled block "
                    f"'{blk.name}': run the diagram through a Master, which flattens it")
            blk.start(t0)
        # the inner blocks step the master's schedule (every block at every
        # step); the exposed inputs are the slots of the inputs they feed
        self._schedule = schedule.build(self._system, dict.fromkeys(self._system.blocks, 1),
                                        1.0, t0)

    def _output(self, t, u):
        s, sch = self._system, self._schedule
        vals = sch.values
        for name, targets in s.exposed_in.items():
            for tgt in targets:
                vals[sch.unwired[tgt]] = u[name]
        for e in sch.evaluations:
            y = e.fn(t, {n: vals[i] for n, i in e.inputs})
            for n, i in e.outputs:
                vals[i] = y[n]
        return {n: vals[sch.index[src]] for n, src in s.exposed_out.items()}

    def _advance(self, t, dt, u):
        self._output(t, u)  # the inputs of every inner block at t, in order
        vals = self._schedule.values
        for a in self._schedule.advances:
            a.block._advance(t, dt, {n: vals[i] for n, i in a.inputs})

    def _stop(self) -> None:
        if self._system is not None:
            for blk in self._system.blocks.values():
                blk.stop()


def _condensed_order(nodes, edges, key):
    """The evaluation nodes in an order along the edges where each strongly
    connected set (an algebraic loop) is one run of consecutive nodes
    (Tarjan's components, then Kahn's algorithm on them with the least key
    first; a component's nodes in key order). Returns the order and the
    components of more than one node."""
    index, low, stack, on, comps = {}, {}, [], set(), []
    counter = [0]

    def strong(v):                      # iterative Tarjan
        work = [(v, iter(edges[v]))]
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        while work:
            n, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(edges[w])))
                    break
                if w in on:
                    low[n] = min(low[n], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[n])
                if low[n] == index[n]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == n:
                            break
                    comps.append(sorted(comp, key=key.get))

    for n in nodes:
        if n not in index:
            strong(n)
    comp_of = {n: c for c, members in enumerate(comps) for n in members}
    succ = {c: set() for c in range(len(comps))}
    indeg = dict.fromkeys(range(len(comps)), 0)
    for a in nodes:
        for b in edges[a]:
            ca, cb = comp_of[a], comp_of[b]
            if ca != cb and cb not in succ[ca]:
                succ[ca].add(cb)
                indeg[cb] += 1
    ckey = {c: key[m[0]] for c, m in enumerate(comps)}
    ready = sorted((c for c in indeg if indeg[c] == 0), key=ckey.get)
    order = []
    while ready:
        c = ready.pop(0)
        order.extend(comps[c])
        for d in succ[c]:
            indeg[d] -= 1
            if indeg[d] == 0:
                ready.append(d)
        ready.sort(key=ckey.get)
    return order, [m for m in comps if len(m) > 1 or m[0] in edges[m[0]]]


class System:
    """A checked, flattened diagram: leaf blocks in execution order.

    Attributes
    ----------
    blocks : dict of str to Block
        Leaf blocks by qualified name (``"sub.plant"``), in an order where
        every block comes after the sources of its feedthrough inputs.
    wires : dict of str to str
        Leaf input path to the leaf output path that feeds it.
    loops : list of list of int
        The algebraic loops kept (``algebraic=True``): the indices in
        :attr:`events` of each loop's evaluations, consecutive.
    """

    def __init__(self, name, leaves, wires, exposed_in, exposed_out, exposed_defaults=None,
                 *, algebraic: bool = False):
        self.name = name
        self.algebraic = algebraic
        self.loops: list[list[int]] = []
        self.exposed_defaults = dict(exposed_defaults or {})
        self.wires = wires
        self.exposed_in = exposed_in
        self.exposed_out = exposed_out
        fed_by_exposed = {t for targets in exposed_in.values() for t in targets}
        self._check(leaves, fed_by_exposed)
        self.blocks = {q: leaves[q] for q in self._order(leaves)}

    @staticmethod
    def _port(leaves, path, kind):
        q, pname = path.rsplit(".", 1)
        blk = leaves[q]
        return blk.input(pname) if kind == "input" else blk.output_port(pname)

    def _check(self, leaves, fed_by_exposed):
        for q, blk in leaves.items():
            for p in blk.inputs:
                path = f"{q}.{p.name}"
                if path in fed_by_exposed or path in self.wires:
                    continue
                if p.default is None:
                    raise WiringError(
                        f"input '{path}' is not connected and has no default: connect an "
                        f"output to it, e.g. diagram.connect('<block>.<output>', '{path}')")
        for dst, src in self.wires.items():
            pd, ps = self._port(leaves, dst, "input"), self._port(leaves, src, "output")
            if pd.shape != ps.shape:
                raise WiringError(f"shape mismatch: '{src}' has shape {ps.shape} but '{dst}' "
                                  f"expects {pd.shape}")
            if not units_compatible(ps.unit, pd.unit):
                raise UnitError(f"unit mismatch: '{src}' is in [{ps.unit}] but '{dst}' expects "
                                f"[{pd.unit}]; convert with a Gain block or fix the unit of "
                                "one of the ports")
            if ps.kind == "float" and pd.kind != "float":
                raise WiringError(f"type mismatch: '{src}' is a {ps.kind} signal but '{dst}' "
                                  f"takes {pd.kind}")

    def _order(self, leaves):
        """Order the output evaluations along feedthrough.

        Each block is one or two evaluation nodes: ``(q, "free")`` gives the
        outputs that depend on no input (so it needs no input), ``(q, "all")``
        gives every output and needs the inputs that feed through. A block
        with both kinds of outputs is evaluated twice only when a loop through
        it needs its free outputs first (a plant whose thrust output follows
        its thrust input, inside a control loop). Kahn's algorithm keeps the
        order in which blocks were added where there is a choice. Returns the
        event list and the block order (for advancing).
        """
        names = list(leaves)
        pos = {q: i for i, q in enumerate(names)}
        free, needs = {}, {}
        for q, blk in leaves.items():
            free[q] = {o.name for o in blk.outputs if not blk.depends_on(o.name)}
            needs[q] = set().union(*(blk.depends_on(o.name) for o in blk.outputs)) \
                if blk.outputs else set()
        nodes = []
        for q, blk in leaves.items():
            if free[q]:
                nodes.append((q, "free"))
            if len(free[q]) < len(blk.outputs) or not blk.outputs:
                nodes.append((q, "all"))
        node_set = set(nodes)

        def provider(path):
            q, o = path.rsplit(".", 1)
            return (q, "free") if o in free[q] else (q, "all")

        edges: dict[tuple, dict[tuple, tuple[str, str]]] = {n: {} for n in nodes}
        indeg = {n: 0 for n in nodes}
        for dst, src in self.wires.items():
            qd, pd = dst.rsplit(".", 1)
            if pd not in needs[qd] or (qd, "all") not in node_set:
                continue
            a, b = provider(src), (qd, "all")
            if b not in edges[a]:
                edges[a][b] = (src, dst)
                indeg[b] += 1
        key = {n: (pos[n[0]], 0 if n[1] == "free" else 1) for n in nodes}
        ready = sorted((n for n in nodes if indeg[n] == 0), key=key.get)
        order = []
        while ready:
            n = ready.pop(0)
            order.append(n)
            for nxt in edges[n]:
                indeg[nxt] -= 1
                if indeg[nxt] == 0:
                    ready.append(nxt)
            ready.sort(key=key.get)
        cycles: list = []
        if len(order) < len(nodes):
            if not self.algebraic:
                raise self._loop_error(leaves, nodes, edges, set(nodes) - set(order))
            order, cycles = _condensed_order(nodes, edges, key)
        # drop a "free" node when nothing reads its outputs before the "all" one
        where = {n: i for i, n in enumerate(order)}
        events = []
        for n in order:
            q, kind = n
            if kind == "free" and (q, "all") in node_set:
                early = [b for b in edges[n] if where[b] < where[(q, "all")]]
                if not early:
                    continue
            events.append(n)
        self.events = events
        at = {n: i for i, n in enumerate(events)}
        self.loops = [sorted(at[n] for n in c) for c in cycles]
        seen, block_order = set(), []
        for q, _ in events:
            if q not in seen:
                seen.add(q)
                block_order.append(q)
        return block_order

    @staticmethod
    def _loop_error(leaves, nodes, edges, remaining):
        # walk forward inside the remaining nodes until one repeats
        start = next(n for n in nodes if n in remaining)
        path, seen = [start], {start: 0}
        while True:
            nxt = next(b for b in edges[path[-1]] if b in remaining)
            if nxt in seen:
                cyc = path[seen[nxt]:] + [nxt]
                break
            seen[nxt] = len(path)
            path.append(nxt)
        links = [edges[a][b] for a, b in zip(cyc, cyc[1:])]
        ports = [p for link in links for p in link]
        blocks = list(dict.fromkeys(n[0] for n in cyc))
        text = " -> ".join(f"{s} -> {d}" for s, d in links)
        # where each block's dependency on the loop comes from (an FMU's model
        # description, or what it leaves out)
        why = []
        for i, (_src, dst) in enumerate(links):
            nxt_src = links[(i + 1) % len(links)][0]
            q, out = nxt_src.rsplit(".", 1)
            origin = leaves[q]._feedthrough_origin(out, dst.rsplit(".", 1)[1])
            if origin:
                why.append(origin)
        return AlgebraicLoopError(
            f"algebraic loop through blocks {', '.join(blocks)}: {text}; every block on it "
            "feeds its input straight through to its output"
            + ("".join(f"; {w}" for w in dict.fromkeys(why)))
            + ". Break the loop with a block without direct feedthrough (a delay, or a "
            "state-space block with D = 0), or have the master solve it at every step "
            "(Master(..., algebraic=\"newton\"), or algebraic = \"newton\" under [solver] "
            "in a loop file)", cycle=ports)

    def final_at_last_event(self) -> set[str]:
        """The blocks whose every connected input holds this step's value by
        the block's last evaluation in :attr:`events`: the inputs that
        evaluation gets are the ones to advance the block with."""
        written, last = {}, {}
        for e, (q, kind) in enumerate(self.events):
            last[q] = e
            blk = self.blocks[q]
            for o in blk.outputs:
                if kind == "all" or not blk.depends_on(o.name):
                    written.setdefault(f"{q}.{o.name}", e)
        return {q for q, blk in self.blocks.items()
                if all(written.get(self.wires[f"{q}.{p.name}"], -1) < last.get(q, -1)
                       for p in blk.inputs if f"{q}.{p.name}" in self.wires)}

    def exposed_defaults_by_input(self) -> dict:
        """The default value of each leaf input fed by an exposed input."""
        return {t: self.exposed_defaults[n] for n, targets in self.exposed_in.items()
                for t in targets}

    def exposed_feedthrough(self) -> dict[str, set[str]]:
        """Which exposed inputs each exposed output depends on directly."""
        # reachability along feedthrough: leaf output path -> exposed inputs
        deps: dict[str, set[str]] = {}
        source_of = {t: n for n, targets in self.exposed_in.items() for t in targets}
        for q, blk in self.blocks.items():
            for o in blk.outputs:
                acc: set[str] = set()
                for i in blk.depends_on(o.name):
                    path = f"{q}.{i}"
                    if path in source_of:
                        acc.add(source_of[path])
                    elif path in self.wires:
                        acc |= deps.get(self.wires[path], set())
                deps[f"{q}.{o.name}"] = acc
        return {n: deps[src] for n, src in self.exposed_out.items()}

    def signals(self) -> dict[str, Port]:
        """Every leaf output by path, with its port."""
        return {f"{q}.{p.name}": p for q, b in self.blocks.items() for p in b.outputs}

    def __repr__(self):
        return f"<System '{self.name}': {', '.join(self.blocks)}>"
