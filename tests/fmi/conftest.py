"""FMUs for the tests, built once per session from our own C sources with
gcc against the FMI headers that FMPy ships."""
import pytest

from toolbox.fmi.examples import EXAMPLES


@pytest.fixture(scope="session")
def fmus(example_fmu):
    """fmus[(name, version)] -> path of the built FMU."""
    return {(n, v): example_fmu(n, v) for n in EXAMPLES for v in (2, 3)}


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def version(request):
    return request.param


@pytest.fixture(scope="session")
def standalone(example_fmu):
    """standalone[(name, version)] -> path: FMUs with hand-written model
    descriptions, model exchange and co-simulation."""
    from toolbox.fmi.examples import STANDALONE

    return {(n, v): example_fmu(n, v) for n, (_, vs) in STANDALONE.items() for v in vs}


def run_fmu(path, h, stop, **kw):
    """Our result of one FMU alone in a master."""
    from toolbox.core import Diagram, Master
    from toolbox.fmi import FmuBlock

    blk = FmuBlock(path, "fmu", **kw)
    try:
        d = Diagram("one")
        d.add(blk)
        return Master(d, h).run(stop)
    finally:
        blk.close()


def fmpy_rows_at(ref, times):
    """FMPy's rows at our communication points: at an event FMPy records the
    values before and after it; the last row of a time is the one after."""
    import numpy as np

    idx = []
    for t in times:
        hit = np.flatnonzero(np.isclose(ref["time"], t, rtol=1e-12, atol=1e-12))
        assert hit.size, f"FMPy has no row at t = {t}"
        idx.append(hit[-1])
    return ref[np.array(idx)]
