"""Fixtures every test folder shares."""
import os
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

    before = runtime.compiler_runs
    yield
    if runtime.compiler_runs != before:
        with open(record, "a") as f:
            f.write(item.nodeid + "\n")
