"""The README and its guides say what is true: every ```python block of the
README and of the guides (``docs/guide``, in the order the docs list them)
runs as written, in one fresh empty folder (the FMUs they use are the
toolbox's examples, by name; the SSP archive they build themselves); the
README's commands are the command line's; its tour is the tree."""
from __future__ import annotations

import re
import shlex
import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def _pages() -> list[Path]:
    """The README, then the guides in the docs' table of contents."""
    index = (ROOT / "docs" / "index.md").read_text()
    return [README, *(ROOT / "docs" / f"{name}.md" for name in re.findall(r"^(guide/[\w-]+)$", index, re.M))]


def _blocks():
    return [(page, code) for page in _pages()
            for code in re.findall(r"^```python\n(.*?)^```", page.read_text(), flags=re.S | re.M)]


@pytest.fixture
def files(tmp_path):
    """A fresh, empty folder: the examples build or name (example:NAME)
    everything they use."""
    return tmp_path


@pytest.mark.compile
def test_the_readme_python_examples_run_as_written(files, monkeypatch):
    """Each block on its own (a fresh namespace: a reader copies one), in one
    folder (a block may read a file an earlier one wrote)."""
    blocks = _blocks()
    assert len(blocks) >= 9
    monkeypatch.chdir(files)
    ns: dict = {}
    for k, (page, code) in enumerate(blocks):
        own: dict = {}
        exec(compile(code, f"{page.relative_to(ROOT)} python block {k + 1}", "exec"), own)
        for name, fn in list(own.items()):       # the pytest example defines tests
            if name.startswith("test_") and callable(fn):
                fn()
                del own[name]
        ns.update(own)
    # what the comments of the examples say
    assert ns["res"].time[-1] == pytest.approx(5.0)              # the SSP's default experiment
    assert (files / "msd.csv").is_file() and (files / "mine.ssp").is_file()
    assert ns["arr"].output_port("y").shape == (5,)
    assert ns["ft"].get("String_output") == "hello"
    # the published 82.43 m within 0.5 % (82.78 m since the path keeps the whole margin)
    assert ns["path"].choice and ns["path"].length == pytest.approx(82.43, rel=0.005)
    assert np.allclose(ns["u0"], 0.65 * 9.81 / 4)
    z = ns["out"]["plant.pos"][:, -1, 2]
    assert ns["out"]["plant.pos"].shape == (3, 1001, 3) and z[0] > z[1] > z[2]
    for name in ("ball", "arr", "ft"):
        ns[name].close()


def test_every_guide_is_in_the_docs_and_every_readme_link_resolves():
    guides = {p.name for p in _pages()[1:]}
    assert guides == {p.name for p in (ROOT / "docs" / "guide").glob("*.md")}
    links = re.findall(r"\]\(([^)#]+)\)", README.read_text())
    assert len(links) >= 10
    assert [x for x in links if not (ROOT / x).is_file()] == []


def _readme_commands() -> list[list[str]]:
    return [shlex.split(c) for c in re.findall(r"`(toolbox [^`]+)`", README.read_text())]


def test_the_readme_commands_are_the_command_lines():
    """Each example command parses as the command line reads it, and every
    file it reads is in the repository (an FMU: one ``make fmus`` builds)."""
    from toolbox.cli import _parser

    commands = _readme_commands()
    assert len(commands) >= 8
    parser = _parser()
    for argv in commands:
        parser.parse_args(argv[1:])                 # SystemExit(2) on an unknown option
        for word in argv[1:]:
            if "/" in word and not word.startswith("out/") and not word.startswith("fmus/"):
                assert (ROOT / word).is_file(), f"{' '.join(argv)}: {word} is not in the repository"


def _tour() -> list[str]:
    """The paths of the README's tour: a line's first word, indented two
    spaces per level under the folder above it."""
    block = README.read_text().split("## A tour", 1)[1].split("```")[1]
    paths, parents = [], []
    for line in block.splitlines():
        indent = len(line) - len(line.lstrip())
        if not line.strip() or indent % 2 or indent > 2 * len(parents):
            continue                                 # a description's next line
        name = line.split()[0]
        parents = parents[:indent // 2]
        paths.append("".join(parents) + name)
        if name.endswith("/"):
            parents.append(name)
    return paths


def test_the_readme_tour_matches_the_tree():
    """The tour names every top-level entry of the repository, every module
    and package of ``toolbox/`` and every module of ``toolbox/core/``, and
    nothing that is not there."""
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()
    if not files:
        pytest.skip("not a git checkout")
    tour = set(_tour())
    top = {f.split("/")[0] + ("/" if "/" in f else "") for f in files}
    pkg = {"toolbox/" + f.split("/")[1] + ("/" if f.count("/") > 1 else "")
           for f in files if f.startswith("toolbox/") and not f.startswith("toolbox/_")
           and not f.endswith("__init__.py")}
    core = {"toolbox/core/" + f.split("/")[2] + ("/" if f.count("/") > 2 else "")
            for f in files if f.startswith("toolbox/core/") and not f.endswith("__init__.py")}
    wanted = (top - {".gitignore"}) | pkg | core
    assert sorted(wanted - tour) == []
    assert sorted(p for p in tour if not (ROOT / p).exists()) == []
