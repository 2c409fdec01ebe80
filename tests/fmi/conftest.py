"""FMUs for the tests, built once per session from our own C sources with
gcc against the FMI headers that FMPy ships."""
import pytest

from toolbox.fmi.examples import EXAMPLES, build_example


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """fmus[(name, version)] -> path of the built FMU."""
    out = tmp_path_factory.mktemp("fmus")
    return {(n, v): build_example(n, out, v) for n in EXAMPLES for v in (2, 3)}


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def version(request):
    return request.param
