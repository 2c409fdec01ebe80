"""Sphinx configuration of the toolbox's reference (``make docs``).

The build runs with warnings as errors. Intersphinx links to numpy,
python-control and FMPy; where their sites cannot be reached (this machine
and CI reach PyPI only), the inventories written by ``inventories.py`` from
the installed packages stand in, with the same addresses.
"""
from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))           # inventories.py

import inventories  # noqa: E402

project = "toolbox"
author = "the toolbox developers"
extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.intersphinx",
    "sphinx.ext.doctest",
    "numpydoc",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "_inventories"]
html_theme = "alabaster"

autodoc_member_order = "bysource"
autodoc_typehints = "none"           # the signatures as written; types live in the docstrings
autodoc_inherit_docstrings = False   # a subclass of pytest.Item does not document pytest
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
myst_heading_anchors = 3

intersphinx_timeout = 5
intersphinx_mapping = inventories.mapping(HERE / "_inventories")

# types in the Parameters and Returns sections link to their documentation
numpydoc_xref_param_type = True
numpydoc_xref_aliases = {
    # numpydoc's defaults for these use the Python and numpy glossaries,
    # which offline inventories cannot hold: plain names instead
    **{name: name for name in ("bool", "iterable", "sequence", "generator", "scalar", "array_like")},
    "boolean": "bool",
    "array-like": "array_like",
    "ndarray": "numpy.ndarray",
    "StateSpace": "control.StateSpace",
    "TransferFunction": "control.TransferFunction",
    "Block": "toolbox.core.block.Block",
    "Master": "toolbox.core.master.Master",
    "Diagram": "toolbox.core.diagram.Diagram",
    "Result": "toolbox.core.result.Result",
    "FmuBlock": "toolbox.fmi.block.FmuBlock",
}
numpydoc_xref_ignore = {"optional", "or", "of", "default", "None", "True", "False", "mapping",
                        "iterable", "sequence", "callable", "str", "int", "float", "bool", "dict",
                        "list", "tuple", "to", "shape", "array", "each", "a", "the", "with", "per"}
