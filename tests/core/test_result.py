"""Results: time-first shapes, CSV and npz round trips, atomic writes."""
import os

import numpy as np
import pytest

from toolbox.core import Diagram, Master, Result
from toolbox.core.library import Constant, Source
from toolbox.core.result import atomic_write
from toolbox.errors import ToolboxError


def _result():
    d = Diagram()
    d.add(Source("s", lambda t: t * t, unit="m"),
          Source("v", lambda t: np.array([t, 2 * t, 3 * t]), shape=(3,), unit="m/s"),
          Constant("m", np.eye(2)))
    return Master(d, 0.1).run(1.0)


def test_signals_are_time_first_and_never_squeezed():
    res = _result()
    assert res["s.y"].shape == (11,)
    assert res["v.y"].shape == (11, 3)
    assert res["m.y"].shape == (11, 2, 2)
    assert res.units["v.y"] == "m/s"


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_save_and_load_round_trip(tmp_path, suffix):
    res = _result()
    path = res.save(tmp_path / f"run{suffix}")
    back = Result.load(path)
    assert back.status == res.status and back.reason == res.reason
    np.testing.assert_array_equal(back.time, res.time)
    for k in res.signals:
        assert back[k].shape == res[k].shape
        np.testing.assert_array_equal(back[k], res[k])
    assert back.units == res.units


def test_csv_has_a_time_column_and_one_column_per_element(tmp_path):
    path = _result().save(tmp_path / "r.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert header[:2] == ["time", "s.y"]
    assert "v.y[2]" in header and "m.y[1][1]" in header


def test_a_saved_csv_is_plain_for_fmpy_with_its_metadata_beside_it(tmp_path):
    """FMPy's read_csv and numpy's genfromtxt read the saved CSV as it is
    (no comment line); the metadata sit in NAME.csv.json, and the result
    loads back whole from the pair; the older inline form still loads."""
    import json

    from fmpy.util import read_csv

    res = _result()
    path = res.save(tmp_path / "r.csv")
    table = read_csv(str(path))
    np.testing.assert_array_equal(table["time"], res.time)
    np.testing.assert_array_equal(table["s.y"], res["s.y"])
    assert json.loads((tmp_path / "r.csv.json").read_text())["units"] == res.units
    back = Result.load(path)
    np.testing.assert_array_equal(back["m.y"], res["m.y"])
    assert back.units == res.units and back.status == res.status
    old = tmp_path / "old.csv"
    old.write_text(res.to_csv(header=True))
    np.testing.assert_array_equal(Result.load(old)["v.y"], res["v.y"])
    (tmp_path / "r.csv.json").unlink()
    with pytest.raises(ToolboxError, match="its metadata file 'r.csv.json' is missing"):
        Result.load(path)


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_results_keep_the_element_names_of_the_model(tmp_path, suffix):
    """The quad-rotor model names its outputs' elements (x, y, z; phi, theta,
    psi): the port carries them, the result gives one element by name or by
    index, the CSV columns are named after them, and a saved result keeps
    them."""
    from toolbox.plants import CasadiBlock, build_model

    plant = CasadiBlock(build_model(), "plant", x0={"pos": [1.0, 2.0, 3.0]})
    assert plant.output_port("pos").labels == ("x", "y", "z")
    assert plant.output_port("att").labels == ("phi", "theta", "psi")
    assert plant.output_port("pos").element("z") == 2 == plant.output_port("pos").element("[2]")
    d = Diagram()
    d.add(Constant("F", np.full(4, 1.6), unit="N"), plant)
    d.connect("F.y", "plant.F")
    res = Master(d, 0.01).run(0.5)
    assert res["plant.pos"].shape == (51, 3)
    np.testing.assert_array_equal(res["plant.pos.z"], res["plant.pos"][:, 2])
    np.testing.assert_array_equal(res["plant.pos[0]"], res["plant.pos"][:, 0])
    assert res["plant.pos.y"][0] == 2.0 and res["plant.att.psi"].shape == (51,)
    with pytest.raises(KeyError, match="no signal 'plant.pos.w'"):
        res["plant.pos.w"]
    header = res.to_csv().splitlines()[0].split(",")
    assert header[header.index("plant.pos.x"):][:3] == ["plant.pos.x", "plant.pos.y",
                                                        "plant.pos.z"]
    assert "F.y[3]" in header and "plant.thrust.thrust4" in header
    back = Result.load(res.save(tmp_path / f"r{suffix}"))
    np.testing.assert_array_equal(back["plant.pos.z"], res["plant.pos.z"])


def test_element_labels_must_fit_the_port():
    from toolbox.core.ports import Port
    from toolbox.errors import ConfigurationError, PortError

    with pytest.raises(ConfigurationError, match="labels .* must be 3 distinct names"):
        Port("pos", (3,), labels=("x", "y"))
    with pytest.raises(ConfigurationError, match="must be 3 distinct names"):
        Port("pos", (3,), labels=("x", "x", "z"))
    with pytest.raises(PortError, match="port 'pos' has no element 'w'; elements: x, y, z"):
        Port("pos", (3,), labels=("x", "y", "z")).element("w")
    with pytest.raises(PortError, match=r"elements: \[0\] to \[1\]"):
        Port("u", (2,)).element("5")


def test_failed_write_leaves_neither_file_nor_temporary(tmp_path, monkeypatch):
    target = tmp_path / "out.csv"

    def broken(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(OSError):
        atomic_write(target, "data")
    assert list(tmp_path.iterdir()) == []


def test_unsupported_suffix_and_foreign_file(tmp_path):
    with pytest.raises(ToolboxError, match="use a .csv, .npz or .mat"):
        _result().save(tmp_path / "r.txt")
    (tmp_path / "x.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ToolboxError, match="not a toolbox result"):
        Result.load(tmp_path / "x.csv")


def test_plot_has_one_axis_per_signal():
    from toolbox.report import plot_result

    fig = plot_result(_result(), ["s.y", "v.y"])
    assert len(fig.axes) == 2
    assert fig.axes[0].get_ylabel() == "s.y [m]"


def test_atomic_writes_get_the_mode_of_an_ordinary_write(tmp_path):
    import os

    from toolbox.core.result import atomic_write

    mask = os.umask(0o022)
    try:
        new = atomic_write(tmp_path / "new.txt", "a")
        assert new.stat().st_mode & 0o777 == 0o644              # 0666 & ~umask, not 0600
        old = tmp_path / "old.txt"
        old.write_text("x")
        old.chmod(0o640)
        atomic_write(old, "y")
        assert old.stat().st_mode & 0o777 == 0o640 and old.read_text() == "y"
    finally:
        os.umask(mask)


@pytest.mark.compile
@pytest.mark.slow
def test_an_interrupted_mission_leaves_the_previous_output_whole(tmp_path, monkeypatch):
    """The outputs are written into a temporary sibling folder put in place
    at the end: a run stopped while writing its plots leaves the previous
    run's folder as it was, and no temporary folder."""
    import toolbox.navigation.mission as mission

    out = tmp_path / "m"
    mission.run_mission("fig4_11", out=out, stop_time=5.0, jit=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert "summary.json" in before and "mission_3d.png" in before

    def stopped(*a, **k):
        raise KeyboardInterrupt

    import toolbox.navigation.study as study
    monkeypatch.setattr(study, "equal_axes", stopped)
    with pytest.raises(KeyboardInterrupt):
        mission.run_mission("fig4_11", out=out, stop_time=6.0, jit=False)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert [p.name for p in tmp_path.iterdir()] == ["m"]


@pytest.mark.slow
def test_a_result_as_a_data_frame_and_a_labelled_array():
    """pandas: time as the index, one column per element named as in the
    CSV; xarray: one variable per signal, elements along their own
    dimension labelled as the ports label them; the values equal."""
    pytest.importorskip("pandas")
    pytest.importorskip("xarray")
    res = Result([0.0, 0.5, 1.0], {"plant.pos": np.arange(9.0).reshape(3, 3),
                                   "u": np.array([1.0, 2.0, 3.0])},
                 units={"plant.pos": "m", "u": "N"}, labels={"plant.pos": ("x", "y", "z")})
    df = res.to_pandas()
    assert list(df.columns) == ["plant.pos.x", "plant.pos.y", "plant.pos.z", "u"]
    np.testing.assert_array_equal(df.index.to_numpy(), res.time)
    np.testing.assert_array_equal(df["plant.pos.z"].to_numpy(), res["plant.pos"][:, 2])
    assert df.attrs["units"]["plant.pos.y"] == "m" and df.attrs["status"] == "finished"
    ds = res.to_xarray()
    np.testing.assert_array_equal(ds["plant.pos"].sel({"plant.pos_element": "y"}).values,
                                  res["plant.pos"][:, 1])
    assert ds["u"].attrs["units"] == "N" and ds["time"].attrs["units"] == "s"
