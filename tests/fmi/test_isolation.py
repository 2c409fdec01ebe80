"""Isolated FMUs: a crash, an abort, an exit or an endless loop inside doStep
becomes an FmuError with the partial result, never the end of the process;
the extracted folder goes on every path; results equal the in-process block."""
import glob
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.fmi.conftest import run_fmu
from toolbox.core import Diagram, Master
from toolbox.core.library import Constant
from toolbox.errors import ConfigurationError, FmuError
from toolbox.fmi import FmuBlock
from toolbox.fmi.isolated import IsolatedFmuBlock

CRASHES = [(1, "crashed", "was killed by signal SIGSEGV"),
           (2, "crashed", "was killed by signal SIGABRT"),
           (3, "crashed", "exited with status 3"),
           (4, "timeout", "did not return from fmi2DoStep within the timeout of 10 s")]


def test_fmu_block_makes_an_fmu_block_in_process_or_isolated(standalone):
    """FmuBlock(path) is an InProcessFmuBlock and FmuBlock(path, isolate=True)
    an IsolatedFmuBlock: both are FmuBlocks (the constructor keeps its
    word), and they give the same outputs of the same FMU."""
    from toolbox.fmi import InProcessFmuBlock

    path = standalone["feedthrough", 2]
    here, there = FmuBlock(path, "a"), FmuBlock(path, "b", isolate=True)
    try:
        assert type(here) is InProcessFmuBlock and type(there) is IsolatedFmuBlock
        assert isinstance(here, FmuBlock) and isinstance(there, FmuBlock)
        assert [p.name for p in here.outputs] == [p.name for p in there.outputs]
    finally:
        here.close()
        there.close()
    with pytest.raises(ConfigurationError, match="IsolatedFmuBlock"):
        InProcessFmuBlock(path, isolate=True)


@pytest.mark.slow
@pytest.mark.parametrize("mode,status,words", CRASHES, ids=["segfault", "abort", "exit", "hang"])
def test_a_crash_in_do_step_is_an_error_with_the_partial_result(fmus, mode, status, words):
    blk = FmuBlock(fmus["crash", 2], "c", {"mode": mode, "crash_time": 0.5}, isolate=True,
                   timeout=10.0)       # a loaded machine's step is far below it
    assert isinstance(blk, IsolatedFmuBlock)
    folder, pid = blk.extracted_to, blk.worker_pid
    d = Diagram()
    d.add(blk)
    t0 = time.perf_counter()
    with pytest.raises(FmuError) as info:
        Master(d, 0.1).run(1.0)
    took = time.perf_counter() - t0
    err = info.value
    assert err.status == status and err.call == "fmi2DoStep" and words in str(err)
    assert "crash_fmi2.fmu" in str(err) and "t = 0.5 s" in str(err)
    if mode == 4:               # it waited for the timeout, and not much longer
        assert 10.0 <= took < 40.0
    # (a crash is reported as soon as the pipe closes: status "crashed", not "timeout")
    np.testing.assert_allclose(err.result.time, np.arange(6) * 0.1)
    np.testing.assert_allclose(err.result["c.y"], np.arange(6) * 0.1)
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)                                          # the worker is gone
    # the block starts a new worker for the next run
    blk.set_param("mode", 0)
    assert len(Master(d, 0.1).run(1.0)) == 11
    blk.close()
    assert not folder.exists()


@pytest.mark.slow
@pytest.mark.parametrize("name,iface,h,stop", [("bouncing_ball", "me", 0.01, 3.0),
                                               ("stair", "cs", 0.1, 10.0),
                                               ("vanderpol", "cs", 0.01, 2.0)])
def test_isolated_results_equal_in_process(standalone, version, name, iface, h, stop):
    path = standalone[name, version]
    a = run_fmu(path, h, stop, interface=iface)
    b = run_fmu(path, h, stop, interface=iface, isolate=True)
    assert a.status == b.status and a.reason == b.reason
    for k in a.signals:
        np.testing.assert_array_equal(a[k], b[k])


@pytest.mark.slow
def test_feedthrough_and_values_through_the_worker(standalone):
    blk = FmuBlock(standalone["feedthrough", 3], "f", isolate=True,
                   start={"String_input": "über", "Binary_input": b"\x07"})
    d = Diagram()
    d.add(blk, Constant("a", -3), Constant("b", 2.5))
    d.connect("a.y", "f.Int64_input")
    d.connect("b.y", "f.Float32_input")
    res = Master(d, 0.1).run(0.3)
    assert np.all(res["f.Int64_output"] == -3) and np.all(res["f.Float32_output"] == 2.5)
    assert blk.get("String_output") == "über" and blk.get("Binary_output") == b"\x07"
    blk.close()


@pytest.mark.slow
def test_an_fmu_error_in_the_worker_keeps_its_message(fmus):
    blk = FmuBlock(fmus["faulty", 3], "f", {"fail_time": 0.3, "fail_status": 3}, isolate=True)
    d = Diagram()
    d.add(blk)
    with pytest.raises(FmuError, match="fmi3DoStep returned error.*injected failure") as info:
        Master(d, 0.1).run(1.0)
    assert len(info.value.result) == 4
    blk.close()


def _cli(args, **kw):
    return subprocess.Popen([sys.executable, "-m", "toolbox.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
                            **kw)


def _ours(folder, before):
    return set(glob.glob(os.path.join(folder, "toolbox-fmu-*"))) - before


@pytest.mark.slow
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)],
                         ids=["ctrl-c", "sigterm"])
def test_a_hanging_run_stops_at_once_on_a_signal_and_leaves_nothing(fmus, sig, code,
                                                                    own_tmpdir):
    before = set(glob.glob(os.path.join(own_tmpdir, "toolbox-fmu-*")))
    p = _cli(["fmu", "simulate", str(fmus["crash", 2]), "--start", "mode=4", "--isolate"])
    from tests.processes import children_cpu, wait_until

    wait_until(lambda: children_cpu(p.pid) >= 0.3, 60, "the worker spins in the endless doStep")
    t0 = time.perf_counter()
    p.send_signal(sig)
    out, err = p.communicate(timeout=60)
    assert time.perf_counter() - t0 < 30.0    # at once, not after the endless doStep
    assert p.returncode == code and "Traceback" not in err
    assert not _ours(own_tmpdir, before)


@pytest.mark.slow
def test_the_cli_reports_a_crash_in_one_line_and_keeps_the_samples(fmus, tmp_path):
    out = tmp_path / "c.csv"
    p = _cli(["fmu", "simulate", str(fmus["crash", 3]), "--start", "mode=1", "--isolate",
              "--out", str(out)])
    _, err = p.communicate(timeout=60)
    assert p.returncode == 2
    lines = err.strip().splitlines()
    assert lines[-1].startswith("toolbox: error: FMU") and "SIGSEGV" in lines[-1]
    assert "Traceback" not in err
    assert out.read_text().splitlines()[-1] == "0.5,0.5"


def test_without_isolation_a_timeout_is_refused(fmus):
    with pytest.raises(ConfigurationError, match="timeout= needs isolate=True"):
        FmuBlock(fmus["lag", 2], timeout=10.0)


@pytest.mark.slow
def test_the_pipe_only_protocol_gives_the_same_results(standalone, fmus, monkeypatch):
    """Where stores may be reordered (not x86) both sides wait on the pipe
    alone; the results and the crash reports are the same."""
    from toolbox.fmi import isolated

    monkeypatch.setattr(isolated, "SPIN", 0)
    monkeypatch.setenv("TOOLBOX_ISOLATED_SPIN", "0")
    path = standalone["bouncing_ball", 3]
    a = run_fmu(path, 0.01, 1.0, interface="me")
    b = run_fmu(path, 0.01, 1.0, interface="me", isolate=True)
    np.testing.assert_array_equal(a["fmu.h"], b["fmu.h"])
    blk = FmuBlock(fmus["crash", 3], "c", {"mode": 2, "crash_time": 0.2}, isolate=True)
    d = Diagram()
    d.add(blk)
    with pytest.raises(FmuError, match="SIGABRT"):
        Master(d, 0.1).run(1.0)
    blk.close()


def test_an_isolated_fmu_made_on_a_thread_outlives_that_thread(standalone):
    """prctl(2) ties the parent-death signal to the spawning thread, so a block
    made on a worker thread asks for none; it runs after that thread ended."""
    import threading

    from tests.processes import wait_until

    made = {}
    threads = len(os.listdir("/proc/self/task"))
    th = threading.Thread(target=lambda: made.update(
        blk=FmuBlock(standalone["vanderpol", 2], "v", isolate=True)))
    th.start()
    th.join()
    # the known point: the thread is gone from the kernel too (a parent-death
    # signal tied to it would have been sent by now)
    wait_until(lambda: len(os.listdir("/proc/self/task")) <= threads, 10, "the thread ended")
    blk = made["blk"]
    d = Diagram()
    d.add(blk)
    res = Master(d, 0.01).run(1.0)
    assert len(res) == 101
    blk.close()
