"""Fixtures every test folder shares."""
import os
import sys
import tempfile
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def example_fmu():
    """``example_fmu(name, version=2) -> Path``: one of the toolbox's example
    or standalone FMUs, built by gcc once per machine and version of their
    sources (the private cache of :func:`toolbox.fmi.examples.resolve_example`,
    as the toolbox itself uses them), so the whole run shares one build.
    A test that changes an FMU copies it first."""
    from toolbox.fmi.examples import resolve_example

    return lambda name, version=2: Path(resolve_example(f"example:{name}:{version}"))


@pytest.fixture
def own_tmpdir(tmp_path, monkeypatch):
    """A temporary directory of this test's own, for this process
    (``tempfile``) and the processes it starts (``TMPDIR``): the toolbox's
    ``toolbox-*`` folders a test looks for are its own, never another
    process's in the shared one."""
    d = tmp_path / "tmp"
    d.mkdir()
    monkeypatch.setenv("TMPDIR", str(d))
    monkeypatch.setattr(tempfile, "tempdir", str(d))
    return d


# --------------------------------------------------------------- test tiers
# `make test-fast` leaves out the tests marked `slow` (0.4 s or more on this
# machine, warm caches) and `compile` (they run gcc themselves, whatever the
# caches hold). TOOLBOX_TEST_COMPILES=FILE lists, one node id a line, the
# tests whose own call ran the compiler: run the suite with it and empty
# caches (TOOLBOX_CACHE, TMPDIR) to review the `compile` marks.
@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item):
    record = os.environ.get("TOOLBOX_TEST_COMPILES")
    if not record:
        yield
        return
    from toolbox import runtime

    calls = []
    real = runtime.run_compiler

    def counting(*a, **k):
        calls.append(1)
        return real(*a, **k)

    runtime.run_compiler = counting
    for mod in ("toolbox.core.compile_cache", "toolbox.fmi.build"):
        m = sys.modules.get(mod)
        if m is not None and getattr(m, "run_compiler", None) is real:
            m.run_compiler = counting
    try:
        yield
    finally:
        runtime.run_compiler = real
        for mod in ("toolbox.core.compile_cache", "toolbox.fmi.build"):
            m = sys.modules.get(mod)
            if m is not None and getattr(m, "run_compiler", None) is counting:
                m.run_compiler = real
        if calls:
            with open(record, "a") as f:
                f.write(item.nodeid + "\n")
