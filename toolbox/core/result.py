"""The record of a run: time-first arrays, an exit status, save and load.

``result.signals["plant.pos"]`` has shape ``(N, *port_shape)``, time first and
never squeezed (a scalar signal is ``(N,)``). Files are written atomically:
to a temporary file beside the target, then renamed over it, so a failed
write never leaves a half-written file.
"""
from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from toolbox.errors import ToolboxError
from toolbox.files import _file_mode, atomic_write  # noqa: F401  (atomic_write: its old home)

__all__ = ["Result", "atomic_write", "run_result", "nonfinite_error"]

_FORMAT = "toolbox-result-1"


def sidecar(path) -> Path:
    """The metadata file of a result CSV: ``NAME.csv.json`` beside it."""
    path = Path(path)
    return path.with_name(path.name + ".json")


def _columns(name: str, shape: tuple) -> list[str]:
    if not shape:
        return [name]
    return [name + "".join(f"[{i}]" for i in idx) for idx in np.ndindex(*shape)]


class Result:
    """Signals recorded by the master.

    Parameters
    ----------
    time : array_like, shape (N,)
        Communication points in s.
    signals : mapping of str to array
        Each of shape ``(N, *shape)``.
    status : {"finished", "stopped", "error"}
        ``"stopped"`` when a ``stop_when`` predicate ended the run early.
    reason : str
        Why the run ended, in words.
    units : mapping of str to str, optional
    meta : mapping, optional
        JSON-serialisable facts about the run (step, method, ...).
    labels : mapping of str to tuple of str, optional
        Element names of vector signals (the ports' labels): ``res["plant.pos"]``
        is the (N, 3) array, ``res["plant.pos.z"]`` (or ``res["plant.pos[2]"]``)
        one element, and the CSV columns are ``plant.pos.x``...
    """

    def __init__(self, time, signals: Mapping[str, Any], status: str = "finished",
                 reason: str = "", units: Mapping[str, str] | None = None,
                 meta: Mapping[str, Any] | None = None,
                 labels: Mapping[str, tuple] | None = None):
        self.time = np.asarray(time, dtype=float)
        n = self.time.shape[0]
        self.signals: dict[str, np.ndarray] = {}
        for k, v in signals.items():
            arr = np.asarray(v)
            if arr.ndim == 0 or arr.shape[0] != n:
                raise ToolboxError(f"signal '{k}' has {arr.shape[:1]} samples, time has {n}")
            self.signals[k] = arr
        self.status = status
        self.reason = reason
        self.units = dict(units or {})
        self.meta = dict(meta or {})
        self.labels = {k: tuple(v) for k, v in (labels or {}).items()
                       if k in self.signals and v}
        for k, v in self.labels.items():
            if self.signals[k].shape[1:] != (len(v),):
                raise ToolboxError(f"signal '{k}' has shape {self.signals[k].shape[1:]}, but "
                                   f"{len(v)} element labels")

    def __getitem__(self, name: str) -> np.ndarray:
        """A signal (``"plant.pos"``, shape (N, 3)) or one element of it
        (``"plant.pos.z"`` by label, ``"plant.pos[2]"`` by index; shape (N,))."""
        if name in self.signals:
            return self.signals[name]
        base, index = self._element(name)
        if base is None:
            raise KeyError(f"no signal '{name}' in the result; recorded: "
                           f"{', '.join(self.signals) or '(none)'}")
        return self.signals[base][:, index]

    def _element(self, name: str):
        if name.endswith("]") and "[" in name:
            base, _, idx = name[:-1].rpartition("[")
            v = self.signals.get(base)
            if v is not None and idx.isdigit() and v.ndim == 2 and int(idx) < v.shape[1]:
                return base, int(idx)
            return None, None
        base, _, label = name.rpartition(".")
        if label in self.labels.get(base, ()):
            return base, self.labels[base].index(label)
        return None, None

    def columns(self, name: str) -> list[str]:
        """The CSV columns of signal ``name``: ``plant.pos.x``... by label,
        ``u[0]``... by index."""
        if name in self.labels:
            return [f"{name}.{s}" for s in self.labels[name]]
        return _columns(name, self.signals[name].shape[1:])

    def figure(self, names=None, *, fig=None, sharex: bool = True):
        """One subplot per signal (all of them by default), the elements of a
        vector by their labels; a :class:`matplotlib.figure.Figure` that no
        pyplot state holds."""
        from matplotlib.figure import Figure

        names = list(names) if names is not None else list(self.signals)
        for n in names:
            self[n]
        if fig is None:
            fig = Figure(figsize=(8, 1.8 * max(1, len(names)) + 0.6))
        axes = fig.subplots(max(1, len(names)), 1, sharex=sharex, squeeze=False)[:, 0]
        for ax, n in zip(axes, names):
            v = self.signals[n].reshape(len(self), -1)
            lines = ax.plot(self.time, v)
            if v.shape[1] > 1:
                for i, line in enumerate(lines):
                    line.set_label(self.labels[n][i] if n in self.labels else f"[{i}]")
                ax.legend(fontsize=6, loc="upper right", ncol=min(4, v.shape[1]))
            unit = self.units.get(n, "")
            ax.set_ylabel(f"{n}" + (f" [{unit}]" if unit else ""), fontsize=8)
            ax.grid(True, alpha=0.3)
        axes[-1].set_xlabel("time [s]")
        fig.tight_layout(rect=(0, 0, 1, 0.97))
        return fig

    def to_pandas(self):
        """A :class:`pandas.DataFrame` indexed by ``time`` (s), one column per
        scalar element, named as the CSV's (``plant.pos.x``, ``u[0]``); the
        units in ``df.attrs["units"]``, status and reason beside them.
        Needs pandas (``pip install 'toolbox[frames]'``)."""
        try:
            import pandas as pd
        except ImportError:
            raise ToolboxError("Result.to_pandas needs pandas: pip install pandas (or the "
                               "toolbox's 'frames' extra)") from None
        cols, data = [], []
        for k, v in self.signals.items():
            cols += self.columns(k)
            data.append(v.reshape(len(self), -1))
        df = pd.DataFrame(np.hstack(data) if data else np.zeros((len(self), 0)),
                          index=pd.Index(self.time, name="time"), columns=cols)
        df.attrs.update(units={c: self.units.get(k, "") for k in self.signals
                               for c in self.columns(k)},
                        status=self.status, reason=self.reason)
        return df

    def to_xarray(self):
        """An :class:`xarray.Dataset`: one variable per signal over ``time``
        (s), a vector's elements along a dimension named after the signal
        (``plant.pos_element``, coordinates its labels where it has them);
        units as each variable's ``units`` attribute. Needs xarray."""
        try:
            import xarray as xr
        except ImportError:
            raise ToolboxError("Result.to_xarray needs xarray: pip install xarray (or the "
                               "toolbox's 'frames' extra)") from None
        data, coords = {}, {"time": ("time", self.time, {"units": "s"})}
        for k, v in self.signals.items():
            dims = ["time"] + [f"{k}_element" if i == 0 else f"{k}_element{i}"
                               for i in range(v.ndim - 1)]
            if k in self.labels and v.ndim == 2:
                coords[dims[1]] = list(self.labels[k])
            data[k] = (dims, v, {"units": self.units.get(k, "")})
        return xr.Dataset(data, coords=coords,
                          attrs={"status": self.status, "reason": self.reason})

    def _repr_png_(self):
        """Jupyter shows a result as its plot (the first eight signals)."""
        import io

        if not len(self) or not self.signals:
            return None
        buf = io.BytesIO()
        self.figure(list(self.signals)[:8]).savefig(buf, format="png", dpi=80)
        return buf.getvalue()

    def __len__(self) -> int:
        return self.time.shape[0]

    def __repr__(self) -> str:
        span = f"{self.time[0]:g}..{self.time[-1]:g} s" if len(self) else "empty"
        return f"<Result {self.status}: {len(self)} samples, {span}, {len(self.signals)} signals>"

    # ------------------------------------------------------------- saving
    def _header(self) -> dict:
        return {"format": _FORMAT, "status": self.status, "reason": self.reason,
                "shapes": {k: list(v.shape[1:]) for k, v in self.signals.items()},
                "dtypes": {k: v.dtype.str for k, v in self.signals.items()},
                "units": self.units, "meta": self.meta, "labels": self.labels}

    def to_csv(self, *, header: bool = False) -> str:
        """The result as CSV text, the format FMPy (``fmpy.util.read_csv``),
        pandas and a spreadsheet read: a ``time`` column and one column per
        scalar element, by label (``plant.pos.x``) where the signal has
        labels, else by index (``pos[0]``, ``R[0][1]``...). ``header=True``
        puts the metadata first as a ``# {json}`` line (the toolbox's older
        CSV form, which :meth:`load` still reads)."""
        buf = io.StringIO()
        if header:
            buf.write("# " + json.dumps(self._header()) + "\n")
        w = csv.writer(buf, lineterminator="\n")
        cols = ["time"]
        blocks = [self.time.reshape(-1, 1)]
        for k, v in self.signals.items():
            cols += self.columns(k)
            blocks.append(v.reshape(len(self), -1).astype(float))
        w.writerow(cols)
        data = np.hstack(blocks) if blocks else np.zeros((0, 1))
        for row in data:
            w.writerow([repr(float(x)) for x in row])
        return buf.getvalue()

    def save(self, path: str | os.PathLike, *, header: bool = True) -> Path:
        """Save as ``.csv``, ``.npz`` or ``.mat`` (chosen by the suffix),
        atomically. A CSV is plain (any tool reads it: :meth:`to_csv`); its
        metadata (status, units, shapes, labels, meta) go beside it as
        ``NAME.csv.json``, which :meth:`load` reads back (``header=False``:
        no metadata file). A ``.mat`` file (MATLAB 5, :func:`scipy.io.savemat`) holds
        ``time`` and one variable per signal, its name made a MATLAB
        identifier (``plant.pos`` -> ``plant_pos``), and ``names``, the
        signals' own names in the same order."""
        path = Path(path)
        if path.suffix == ".mat":
            return atomic_write(path, self._mat())
        if path.suffix == ".csv":
            if header:
                atomic_write(sidecar(path), json.dumps(self._header(), indent=1) + "\n")
            return atomic_write(path, self.to_csv())
        if path.suffix == ".npz":
            buf = io.BytesIO()
            arrays = {f"s:{k}": v for k, v in self.signals.items()}
            np.savez_compressed(buf, time=self.time,
                                header=np.array(json.dumps(self._header())), **arrays)
            return atomic_write(path, buf.getvalue())
        raise ToolboxError(f"cannot save a result as '{path.name}': use a .csv, .npz or .mat "
                           "file")

    def _mat(self) -> bytes:
        import re

        from scipy.io import savemat

        data, names = {"time": np.asarray(self.time, float)}, []
        for k, v in self.signals.items():
            key = re.sub(r"\W", "_", k)
            key = key if re.match(r"[A-Za-z]", key) else "s_" + key
            while key in data:
                key += "_"
            data[key[:63]] = np.asarray(v, float if v.dtype.kind in "fb" else v.dtype)
            names.append(k)
        data["names"] = np.array(names, dtype=object)
        buf = io.BytesIO()
        savemat(buf, data, do_compression=True)
        return buf.getvalue()

    @classmethod
    def load(cls, path: str | os.PathLike) -> Result:
        """Load a result saved by :meth:`save` (no pickle involved)."""
        path = Path(path)
        if not path.is_file():
            raise ToolboxError(f"no result file at '{path}'")
        if path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as z:
                head = json.loads(str(z["header"]))
                signals = {k[2:]: z[k] for k in z.files if k.startswith("s:")}
                time = z["time"]
        elif path.suffix == ".csv":
            with open(path, newline="") as fh:
                first = fh.readline()
                if first.startswith("# "):           # the older form: metadata inline
                    head = json.loads(first[2:])
                    rows = list(csv.reader(fh))
                else:
                    meta = sidecar(path)
                    if not meta.is_file():
                        raise ToolboxError(f"'{path}' is not a toolbox result: its metadata "
                                           f"file '{meta.name}' is missing (any CSV tool "
                                           "reads the data itself)")
                    head = json.loads(meta.read_text())
                    rows = [next(csv.reader([first]))] + list(csv.reader(fh))
            data = np.array(rows[1:], dtype=float).reshape(len(rows) - 1, len(rows[0]))
            time, col, signals = data[:, 0], 1, {}
            for k, shape in head["shapes"].items():
                size = int(np.prod(shape)) if shape else 1
                arr = data[:, col:col + size].reshape((len(time), *shape))
                signals[k] = arr.astype(np.dtype(head["dtypes"][k]))
                col += size
        else:
            raise ToolboxError(f"cannot load '{path.name}': use a .csv or .npz file")
        if head.get("format") != _FORMAT:
            raise ToolboxError(f"'{path}' has format {head.get('format')!r}, not {_FORMAT}")
        return cls(time, signals, head["status"], head["reason"], head["units"], head["meta"],
                   head.get("labels"))


def run_result(time, signals: Mapping[str, np.ndarray], status: str, reason: str, ports,
               meta: Mapping[str, Any]) -> Result:
    """The :class:`Result` of a run, as every executor of the master makes
    it: ``signals`` by path, their units and element labels from ``ports``
    (path -> :class:`~toolbox.core.ports.Port`)."""
    return Result(time, dict(signals), status, reason,
                  units={r: ports[r].unit for r in signals if ports[r].unit},
                  meta=dict(meta),
                  labels={r: ports[r].labels for r in signals if ports[r].labels})


def nonfinite_error(path: str, t: float, result=None, every: int | None = None, cause=None):
    """The error of a run stopped by a NaN or inf on output ``path``
    (``block.port``) at ``t`` (s), or, for a signal checked once every
    ``every`` steps (not recorded), by ``t``; ``result(status, reason)``
    makes its partial result."""
    from toolbox.errors import NonFiniteSignalError

    q, port = path.rsplit(".", 1)
    when = f"at t = {t:g} s" if every is None else \
        f"by t = {t:g} s (it is not recorded, so it is checked every {every} steps)"
    msg = (f"block '{q}' produced a non-finite value (NaN or inf) on output '{port}' {when}; "
           "the run stopped there. Check the block's inputs, parameters and step; "
           "error.result holds the run up to the last good step")
    err = NonFiniteSignalError(msg, block=q, port=port, time=t)
    if result is not None:
        err.result = result("error", msg)
    if cause is not None:
        err.__cause__ = cause
    return err
