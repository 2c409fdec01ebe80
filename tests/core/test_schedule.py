"""The master's schedule (toolbox.core.schedule): its records for a
multi-rate diagram against expectations written out by hand, and the run
they give."""
import numpy as np
import pytest

from toolbox.core import Diagram, Master
from toolbox.core.library import Gain, Step, UnitDelay

H = 0.1


def diagram():
    d = Diagram("multirate")
    d.add(Step("s", 0.25, 0.0, 1.0), UnitDelay("d2", sample_period=2 * H),
          UnitDelay("d3", sample_period=3 * H), Gain("g", 2.0))
    d.connect("s.y", "d2.u")
    d.connect("d2.y", "d3.u")
    d.connect("d3.y", "g.u")
    return d


def test_the_schedule_of_a_multirate_diagram():
    sc = Master(diagram(), H, t0=1.0)._plan()
    # what is evaluated at each step: the step source and the delays give
    # outputs that depend on no input ("free"), the gain feeds through; the
    # delays only at their samples, every 2nd and every 3rd step
    want = {0: ["s (free)", "d2 (free)", "d3 (free)", "g"], 1: ["s (free)", "g"],
            2: ["s (free)", "d2 (free)", "g"], 3: ["s (free)", "d3 (free)", "g"],
            4: ["s (free)", "d2 (free)", "g"], 5: ["s (free)", "g"],
            6: ["s (free)", "d2 (free)", "d3 (free)", "g"]}
    for k, names in want.items():
        assert sc.evaluated(k) == names, k
        assert sc.advanced(k) == [n.split()[0] for n in names], k
    assert [(e.name, e.ratio) for e in sc.evaluations] == [("s", 1), ("d2", 2), ("d3", 3),
                                                            ("g", 1)]
    # the wiring as slots: each block reads the one before it
    slot = sc.index
    assert dict(sc.evaluations[2].inputs) == {"u": slot["d2.y"]}
    assert dict(sc.evaluations[3].outputs) == {"y": slot["g.y"]}
    assert sc.t(3) == 1.0 + 3 * H and sc.dt(3) == pytest.approx(0.3)
    assert [a.final for a in sc.advances] == [True, True, True, True]


@pytest.mark.parametrize("fuse", [False, True])
def test_the_run_holds_each_block_between_its_samples(fuse):
    """The step at 0.25 s reaches d2 at its sample k = 4 (out at k = 6),
    d3 at its sample k = 6 (out at k = 9), the gain doubles it."""
    r = Master(diagram(), H, fuse=fuse).run(1.2)
    k = np.arange(len(r))
    np.testing.assert_array_equal(r["s.y"], (k >= 3).astype(float))
    np.testing.assert_array_equal(r["d2.y"], (k >= 6).astype(float))
    np.testing.assert_array_equal(r["d3.y"], (k >= 9).astype(float))
    np.testing.assert_array_equal(r["g.y"], 2.0 * (k >= 9))


def test_a_diagram_run_as_a_block_steps_the_same_schedule():
    """A feedback loop with a block evaluated twice per step ("free" then
    "all"), run as one block (``run_block``): its outputs are the master's
    on the flat diagram, x_k = (1 - 2 h)^k and the echo this step's
    control."""
    from tests.core.test_diagram import PartialPlant
    from toolbox.core import run_block, schedule

    def loop():
        d = Diagram("loop")
        d.add(PartialPlant("plant"), Gain("ctrl", -2.0))
        d.connect("plant.x", "ctrl.u")
        d.connect("ctrl.y", "plant.u")
        d.expose_output("x", "plant.x")
        d.expose_output("echo", "plant.echo")
        return d

    sc = schedule.build(loop().build(), {"plant": 1, "ctrl": 1}, H)
    assert sc.evaluated(0) == ["plant (free)", "ctrl", "plant"]
    inner = run_block(loop(), dt=H, n=11)
    flat = Master(loop(), H).run(1.0)
    np.testing.assert_array_equal(inner["x"], flat["plant.x"])
    np.testing.assert_array_equal(inner["echo"], flat["plant.echo"])
    np.testing.assert_allclose(inner["x"], (1 - 2 * H) ** np.arange(11), rtol=1e-12)
