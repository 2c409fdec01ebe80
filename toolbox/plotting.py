"""Figures for files, with no global state: matplotlib's object API
(``matplotlib.figure.Figure``), so that writing a study's plots neither
switches the user's backend nor closes the user's figures (a notebook
keeps its own), and works on a machine without a display."""
from __future__ import annotations

from pathlib import Path

__all__ = ["figure", "subplots", "save"]


def figure(**kw):
    """A figure not registered with pyplot (``Figure(**kw)``)."""
    from matplotlib.figure import Figure

    return Figure(**kw)


def subplots(*args, figsize=None, **kw):
    """``(fig, axes)`` as ``pyplot.subplots``, without pyplot."""
    fig = figure(figsize=figsize)
    return fig, fig.subplots(*args, **kw)


def save(fig, path, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` through a temporary file in the same folder
    (an existing plot is replaced whole or not at all)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp" + path.suffix)
    fig.savefig(tmp, dpi=dpi)
    tmp.replace(path)
    return path
