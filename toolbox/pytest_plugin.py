"""pytest collects requirement files: each ``[[test]]`` of a ``*.toml``
file with ``[[test]]`` tables becomes a test item.

Registered as a pytest plugin (the ``pytest11`` entry point ``toolbox``),
so ``pytest studies/specs`` runs the spec files beside a team's own tests:
``-k`` selects tests by name, ``--junitxml`` writes them with pytest's own
report, and a failing item names every violated requirement with its
measured value and limit (:meth:`toolbox.testing.Verdict.describe`), without
the toolbox's internals in a traceback. A file that is not a requirement
file (no ``[[test]]``) is left alone; a malformed one fails at collection
with its one-line error.
"""
from __future__ import annotations

import re

import pytest

_HAS_TESTS = re.compile(rb"^\s*\[\[\s*test\s*\]\]", re.MULTILINE)


def pytest_collect_file(file_path, parent):
    """A ``.toml`` file with ``[[test]]`` tables, found in its bytes: a
    requirement file that is not UTF-8 is collected, and fails with its
    one-line error, rather than left out as if it held no test."""
    if file_path.suffix == ".toml":
        try:
            raw = file_path.read_bytes()
        except OSError:
            return None
        if _HAS_TESTS.search(raw):
            return SpecFile.from_parent(parent, path=file_path)
    return None


class SpecError(Exception):
    """A requirement file that cannot be read, or a test that failed."""


class SpecFile(pytest.File):
    def collect(self):
        from toolbox.errors import ToolboxError
        from toolbox.testing import load_spec

        try:
            specs = load_spec(self.path)
        except ToolboxError as exc:
            raise self.CollectError(str(exc)) from None
        for spec in specs:
            yield SpecItem.from_parent(self, name=spec.name, spec=spec)


def pytest_sessionstart(session):
    """What killed runs left (their FMUs' extraction folders), removed."""
    from toolbox.runtime import sweep_stale

    sweep_stale()


def _sigterm(signum, frame):
    raise KeyboardInterrupt("SIGTERM")


class SpecItem(pytest.Item):
    def __init__(self, *, spec, **kw):
        super().__init__(**kw)
        self.spec = spec
        for key, limit in spec.require.items():
            self.user_properties.append((f"{key}.limit", limit))

    def runtest(self):
        import signal
        import threading

        # SIGTERM during a requirement test ends the session as Ctrl-C does
        # (its FMUs closed, their folders removed), not killed where it stands
        main = threading.current_thread() is threading.main_thread()
        old = signal.getsignal(signal.SIGTERM) if main else None
        if main and old is signal.SIG_DFL:
            signal.signal(signal.SIGTERM, _sigterm)
        try:
            self._run()
        finally:
            if main and old is signal.SIG_DFL:
                signal.signal(signal.SIGTERM, old)

    def _run(self):
        from toolbox.testing.specs import _run_one, passed

        r = _run_one(self.spec)
        for v in r["verdicts"]:
            self.user_properties.append((v.requirement, v.measured))
        resp = r["response"]
        for w in (resp.warnings if resp is not None else ()):
            self.user_properties.append(("warning", w))
        if not passed(r):
            lines = [f"requirement test '{self.spec.name}' of {self.path.name} failed:"]
            if r["error"]:
                lines.append(f"  {r['error']}")
            lines += [f"  {v.describe()}" for v in r["verdicts"] if not v.passed]
            raise SpecError("\n".join(lines))

    def repr_failure(self, excinfo):
        if isinstance(excinfo.value, SpecError):
            return str(excinfo.value)
        return super().repr_failure(excinfo)

    def reportinfo(self):
        return self.path, 0, f"requirement test: {self.spec.name}"
