"""Figures that say what they show (issue 39): each figure kind's titles,
legend entries and markers read back from matplotlib's artists against
what the data hold -- a wait in a title only where the flight waited, the
predicted collision where the planner predicted it, one velocity scale for
the stop-and-go and the sphere flights."""
import numpy as np
import pytest

from toolbox.resources import studies_dir

SCEN = studies_dir() / "scenarios"


@pytest.fixture
def captured(monkeypatch):
    """Every figure the navigation modules save, by file name."""
    import toolbox.navigation.mission as mission
    import toolbox.navigation.study as study

    figs = {}
    for mod in (mission, study):
        real = mod.save

        def keep(fig, path, real=real):
            figs[path.name] = fig
            return real(fig, path)
        monkeypatch.setattr(mod, "save", keep)
    return figs


def _legend(ax) -> list:
    leg = ax.get_legend()
    return [t.get_text() for t in leg.get_texts()] if leg else []


@pytest.mark.slow
def test_mission_figures_name_their_mode_mark_start_and_goal_and_share_a_scale(captured,
                                                                               tmp_path):
    from toolbox.navigation.mission import run_mission

    limits = {}
    for mode, words in (("spheres", "acceptance spheres"), ("stop", "stop-and-go")):
        s = run_mission(SCEN / "fig4_11.toml", mode=mode, stop_time=20.0, jit=False,
                        out=tmp_path / mode)
        ax3 = captured["mission_3d.png"].axes[0]
        title = ax3.get_title()
        assert words in title and "(" + ", ".join(f"{v:g}" for v in s.start_m) + ")" in title
        assert {"start", "goal"} <= set(_legend(ax3))
        pos_ax, vel_ax = captured["mission_time.png"].axes
        assert pos_ax.get_title().endswith("no wait") and not s.waits
        limits[mode] = vel_ax.get_ylim()
    assert limits["spheres"] == limits["stop"]


@pytest.mark.slow
def test_a_traffic_figure_says_wait_only_where_the_flight_waited(captured, tmp_path):
    from toolbox.navigation.mission import run_mission

    for mode in ("spheres", "cruise"):
        s = run_mission(SCEN / "fig4_18.toml", mode=mode, jit=False, out=tmp_path / mode)
        title = captured["mission_traffic.png"].axes[0].get_title()
        assert ("waits (shaded)" in title) == bool(s.waits), (mode, title)
        shaded = [p for p in captured["mission_traffic.png"].axes[0].patches]
        assert len(shaded) == len(s.waits)


def test_the_predicted_collision_is_drawn_where_the_planner_predicts_it(captured, tmp_path):
    """Fig. 2.17: the cross at the obstacle's centre at contact (Sec. 2.7.3's
    predicted position of a collision, near the published (42, 52)), not at
    the vehicle's point; the title counts the plan's waits."""
    from toolbox.navigation.study import plan_scenario

    s = plan_scenario(SCEN / "fig2_17.toml", tmp_path / "p")
    (c,) = s["paths"][0]["conflicts"]
    fig = captured["views.png"]
    xy = fig.axes[0]
    cross = [ln for ln in xy.lines if ln.get_marker() == "x"]
    assert len(cross) == 1
    np.testing.assert_allclose([cross[0].get_xdata()[0], cross[0].get_ydata()[0]],
                               c["obstacle_point"][:2], atol=1e-12)
    assert np.hypot(c["obstacle_point"][0] - 42, c["obstacle_point"][1] - 52) < 1.5
    assert "this plan: 0 waits" in fig._suptitle.get_text()


@pytest.mark.slow
def test_fig_2_11_names_the_kept_path_and_both_lengths(captured, tmp_path):
    from toolbox.navigation.study import plan_scenario

    s = plan_scenario(SCEN / "fig2_11.toml", tmp_path / "p")
    (p,) = s["paths"]
    (lengths,) = p["candidate_lengths_m"].values()
    kept = next(iter(p["choice"].values()))
    other = next(n for n in lengths if n != kept)
    labels = _legend(captured["paths.png"].axes[0])
    assert f"path 0: {kept}, {p['path_length_m']:.2f} m" in labels
    assert f"path 0: {other}, {lengths[other]:.2f} m (not kept)" in labels


def test_a_capsules_drawn_surface_holds_its_end_caps():
    """Fig. 2.13's cover: every point drawn is on the capsule's surface, and
    the drawing reaches the caps' poles, a radius beyond each end."""
    from toolbox.navigation.clearance import body_distances
    from toolbox.navigation.geometry import Capsule

    c = Capsule((0.0, 0.0, 5.0), (10.0, 0.0, 5.0), 2.0)
    X, Y, Z = c.surface()
    pts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    np.testing.assert_allclose(body_distances(c, pts), 0.0, atol=1e-12)
    assert pts[:, 0].min() == pytest.approx(-2.0) and pts[:, 0].max() == pytest.approx(12.0)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["fig2_2b", "fig2_4", "fig2_5"])
def test_the_method_figures_axis_labels_do_not_overlap(name, monkeypatch, tmp_path):
    """The 3D panel's z label and the top view's y label, by their bounding
    boxes once drawn."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    import toolbox.navigation.figures as F
    from toolbox.navigation.scenario import load_scenario

    got = {}
    real = F.save
    monkeypatch.setattr(F, "save", lambda fig, path: (got.setdefault("fig", fig),
                                                      real(fig, path))[1])
    F.methods_figure(load_scenario(name), tmp_path / "m.png")
    fig = got["fig"]
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    r = canvas.get_renderer()
    ax3, top, prof = fig.axes[:3]
    labels = [ax3.zaxis.label, top.yaxis.label, top.xaxis.label, prof.yaxis.label]
    boxes = [lab.get_window_extent(r) for lab in labels]
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            assert not boxes[i].overlaps(boxes[j]), (labels[i].get_text(),
                                                     labels[j].get_text())


@pytest.mark.compile
@pytest.mark.slow
def test_the_enlarged_views_show_where_the_spheres_cut_a_corner(tmp_path):
    """Figs. 4.12 and 4.16 side by side: by default the stretch is centred on
    the waypoint the sphere flight passes farthest from, so the sphere
    panel's largest closest approach is the flight's largest miss (of the
    waypoints it passed: within twice the sphere radius)."""
    from toolbox.core import Result
    from toolbox.navigation.figures import enlarged_views
    from toolbox.navigation.mission import run_mission

    for mode in ("stop", "spheres"):            # whole flights: every waypoint passed
        r = run_mission(SCEN / "fig4_11.toml", mode=mode, stop_time=1500.0, jit=False,
                        out=tmp_path / mode)
        assert r.reached
    s = enlarged_views({"stop": (tmp_path / "stop", None),
                        "spheres": (tmp_path / "spheres", 3.0)}, tmp_path / "e.png", count=5)
    wp = np.loadtxt(tmp_path / "spheres" / "waypoints.csv", delimiter=",", skiprows=1,
                    ndmin=2)[:, -3:]
    pos = Result.load(tmp_path / "spheres" / "trajectory.csv")["plant.pos"]
    reached = [w for w in wp[1:-1] if np.linalg.norm(pos - w, axis=1).min() < 2 * 3.0]
    worst = max(np.linalg.norm(pos - w, axis=1).min() for w in reached)
    assert max(s["spheres"]["closest_approach_m"]) == pytest.approx(worst, abs=1e-12)
