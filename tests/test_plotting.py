"""Writing a study's plots leaves the user's matplotlib alone: the backend
is not switched and the user's open figures are not closed (a notebook
keeps its own), and the plots are still written."""
import matplotlib
import matplotlib.pyplot as plt
import pytest

from toolbox.analysis.margins import margins_study
from toolbox.navigation.mission import run_mission
from toolbox.navigation.study import plan_scenario


@pytest.mark.slow
def test_plots_neither_switch_the_backend_nor_close_the_users_figures(tmp_path):
    old = matplotlib.get_backend()
    plt.switch_backend("svg")                  # the user's own choice
    try:
        mine = plt.figure()
        open_before = plt.get_fignums()
        plan_scenario("fig2_11", tmp_path / "plan")
        margins_study(tmp_path / "margins", ("pid",))
        run_mission("fig4_18", out=tmp_path / "mission", stop_time=3.0, jit=False)
        assert matplotlib.get_backend() == "svg"
        # none of the user's figures closed, none of ours left open in pyplot
        assert plt.fignum_exists(mine.number) and plt.get_fignums() == open_before
        for f in ("plan/paths.png", "plan/views.png", "margins/bode.png",
                  "mission/mission_3d.png", "mission/mission_traffic.png"):
            assert (tmp_path / f).stat().st_size > 1000
        plt.close(mine)
    finally:
        plt.switch_backend(old)
