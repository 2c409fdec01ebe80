"""Fixtures every test folder shares."""
import tempfile

import pytest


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
