import argparse
import errno
import os
import pickle
import re
import shutil
import subprocess
import sys
from argparse import _SubParsersAction

import numpy as np
import pytest

from rmr_sklearn import RMRegressor, RMRegressorCV, __version__
from rmr_sklearn._cli import _commands, _output, _parser, demo, main
from rmr_sklearn.io import load_model, read_points, save_model

# Small and quick: the weight scale given, the penalty chosen.
FAST = ["--n-components", "120", "--weight-scale", "4", "--n-jobs", "2"]


def _terrain(n=2000, seed=0, offset=(0.0, 0.0)):
    rng = np.random.RandomState(seed)
    xy = rng.uniform(0, 1000, size=(n, 2))
    z = 100 + 20 * np.sin(xy[:, 0] / 150) + 10 * np.cos(xy[:, 1] / 90)
    return xy + offset, z


def _write_xyz(path, n=2000, seed=0):
    xy, z = _terrain(n, seed)
    np.savetxt(path, np.column_stack([xy, z]))
    return path


def _write_las(path, points, epsg=None):
    laspy = pytest.importorskip("laspy")
    from laspy.vlrs.known import GeoKeyDirectoryVlr, GeoKeyEntryStruct

    las = laspy.create(point_format=6, file_version="1.4")
    las.header.offsets = [500000.0, 4100000.0, 0.0]
    las.header.scales = [0.001] * 3
    las.x, las.y, las.z = points.T
    if epsg is not None:
        keys = GeoKeyDirectoryVlr()
        keys.geo_keys = [
            GeoKeyEntryStruct(1024, 0, 1, 1),
            GeoKeyEntryStruct(3072, 0, 1, epsg),
        ]
        keys.geo_keys_header.number_of_keys = 2
        las.header.vlrs.append(keys)
    las.write(path)
    return path


def _run(capsys, *argv):
    """``main(argv)``'s status, stdout and stderr."""
    status = main([str(arg) for arg in argv])
    out, err = capsys.readouterr()
    return status, out, err


def _rmr(*argv):
    """The installed ``rmr`` command, run in a new process (this one's
    environment, so its PYTHONPATH too)."""
    rmr = shutil.which("rmr", path=os.path.dirname(sys.executable))
    if rmr is None:
        pytest.skip("no rmr command installed beside this Python")
    return subprocess.run(
        [rmr, *map(str, argv)], capture_output=True, text=True, timeout=300
    )


def _assert_user_error(capsys, argv, *words):
    status, out, err = _run(capsys, *argv)
    assert status == 2, (out, err)
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("rmr") and ": error: " in lines[0]
    assert "Traceback" not in err
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """A point file and the models the command fitted on it."""
    pytest.importorskip("skops")
    folder = tmp_path_factory.mktemp("fitted")
    points = _write_xyz(folder / "cloud.xyz")
    models = {}
    for name, extra in [("full.skops", ["--keep-stats"]), ("compact.pkl", [])]:
        models[name] = folder / name
        assert main(["fit", str(points), "-o", str(models[name]), *FAST, *extra]) == 0
    return points, models


# -- the commands, end to end -------------------------------------------------


def test_fit_prints_a_summary_and_saves_a_compact_model(tmp_path, capsys):
    pytest.importorskip("skops")
    points = _write_xyz(tmp_path / "cloud.xyz")
    status, out, err = _run(capsys, "fit", points, "-o", tmp_path / "m.skops", *FAST)
    assert status == 0
    assert all(line.startswith("rmr fit: [") for line in err.splitlines()), err
    for word in ("points:", "2000", "fit time:", "alpha=", "weight_scale=", "KiB"):
        assert word in out
    assert "compact (--keep-stats" in out
    model = load_model(tmp_path / "m.skops")
    assert isinstance(model, RMRegressor)
    assert not hasattr(model, "stats_")
    assert model.point_cloud_["n_points"] == 2000
    assert 5 < model.point_cloud_["spacing"] < 20  # 2000 points in 1000 x 1000
    xy, z = _terrain()
    assert model.score(xy, z) > 0.999


def test_info(fitted, capsys):
    _, models = fitted
    status, out, _ = _run(capsys, "info", models["full.skops"])
    assert status == 0
    for word in (
        "RMRegressor",
        "n_components:        120",
        "activation:          sin",
        "weight_distribution: uniform",
        "alpha_:",
        "weight_scale_:       4",
        "domain_:",
        "training points:     2000 from",
        "statistics:          kept",
        "std:                 the posterior's, not calibrated",
        "skops",
        "KiB",
    ):
        assert word in out, word
    status, out, _ = _run(capsys, "info", models["compact.pkl"], "--allow-pickle")
    assert status == 0
    assert "compact" in out and "pickle" in out and "2000 from" in out


@pytest.mark.parametrize(
    "model, weight_scale",
    [
        (
            RMRegressor(n_components=(20, 40), weight_scale=(1.0, 4.0), alpha=1.0),
            "(1, 4)",
        ),
        (RMRegressorCV(n_components=[(20, 40)], alphas=[1.0], cv=3), "("),
    ],
    ids=["RMRegressor", "RMRegressorCV"],
)
def test_info_on_a_multi_scale_model(tmp_path, capsys, model, weight_scale):
    pytest.importorskip("skops")
    model.fit(*_terrain(300))
    save_model(model, tmp_path / "m.skops")
    status, out, err = _run(capsys, "info", tmp_path / "m.skops")
    assert status == 0, err
    assert "n_components:        60 in blocks (20, 40)" in out
    assert f"weight_scale_:       {weight_scale}" in out
    assert "alpha_:              1\n" in out


@pytest.mark.parametrize("suffix", [".xyz", ".csv", ".npy"])
def test_predict_writes_predictions_and_std(fitted, tmp_path, capsys, suffix):
    points, models = fitted
    out_path = tmp_path / f"pred{suffix}"
    status, out, _ = _run(
        capsys, "predict", models["full.skops"], points, "-o", out_path, "--std"
    )
    assert status == 0 and "RMSE:" in out
    # It says what the std is: without --calibrate, blind in holes.
    assert "std:          the posterior's, not calibrated" in out
    model = load_model(models["full.skops"])
    cloud = read_points(points)
    mean, std = model.predict(cloud.X, return_std=True)
    if suffix == ".npy":
        table = np.load(out_path)
    else:
        assert out_path.read_text().startswith("# x")
        table = np.loadtxt(out_path, delimiter="," if suffix == ".csv" else None)
        # The table is a point file itself: x, y and z_pred.
        np.testing.assert_allclose(read_points(out_path).z, mean, rtol=1e-9)
    assert table.shape == (2000, 4)
    np.testing.assert_allclose(table[:, :2], cloud.X, rtol=1e-11)
    np.testing.assert_allclose(table[:, 2], mean, rtol=1e-9)
    np.testing.assert_allclose(table[:, 3], std, rtol=1e-9)


def test_predict_without_std_from_a_compact_model(fitted, tmp_path, capsys):
    points, models = fitted
    status, _, _ = _run(
        capsys,
        "predict",
        models["compact.pkl"],
        points,
        "-o",
        tmp_path / "p.txt",
        "--allow-pickle",
    )
    assert status == 0
    assert np.loadtxt(tmp_path / "p.txt").shape == (2000, 3)


@pytest.mark.parametrize("layout", ["two columns", "header x y", "some z missing"])
def test_predict_at_points_without_z(fitted, tmp_path, capsys, layout):
    # The points to predict at have no elevation: predict there, and give
    # the RMSE only where the file has a z.
    points, models = fitted
    xy, z = _terrain(40, seed=3)
    query = tmp_path / ("q.csv" if layout == "header x y" else "q.xyz")
    if layout == "two columns":
        np.savetxt(query, xy)
    elif layout == "header x y":
        np.savetxt(query, xy, delimiter=",", header="x,y", comments="")
    else:
        z[::2] = np.nan
        np.savetxt(query, np.column_stack([xy, z]))
    out_path = tmp_path / "p.xyz"
    status, out, err = _run(
        capsys, "predict", models["full.skops"], query, "-o", out_path
    )
    assert status == 0, err
    expected = load_model(models["full.skops"]).predict(xy)
    np.testing.assert_allclose(np.loadtxt(out_path)[:, 2], expected, rtol=1e-9)
    if layout == "some z missing":
        assert "at the 20 points that have one" in out
    else:
        assert "RMSE:         none: the file has no z to compare with" in out
    status, _, err = _run(
        capsys,
        "predict",
        models["full.skops"],
        query,
        "-o",
        out_path,
        "--force",
        "--columns",
        "0",
        "1",
    )
    assert status == 0, err
    # One column, or four, is not x and y (and z): the reader says so.
    for columns in (["0"], ["0", "1", "2", "3"]):
        argv = ["predict", models["full.skops"], query, "-o", out_path, "--force"]
        _assert_user_error(
            capsys, [*argv, "--columns", *columns], "--columns must give 2 or 3"
        )
    # A fit needs the z.
    status, _, err = _run(capsys, "fit", query, "-o", tmp_path / "m.skops", *FAST)
    if layout != "some z missing":
        assert status == 2 and "need" in err


def test_grid_to_every_format(fitted, tmp_path, capsys):
    tifffile = pytest.importorskip("tifffile")
    pytest.importorskip("matplotlib")
    _, models = fitted
    model = load_model(models["full.skops"])
    common = ["--spacing", 25, "--region", 0, 1000, 0, 500, "--mask-distance", "none"]
    xs, ys = np.arange(0, 1001, 25.0), np.arange(0, 501, 25.0)
    expected, expected_std = model.predict_grid(xs, ys, return_std=True)

    status, out, _ = _run(
        capsys, "grid", models["full.skops"], *common, "--std", "-o", tmp_path / "g.npy"
    )
    assert status == 0 and "21 rows (y) x 41 columns (x) of cells" in out
    np.testing.assert_allclose(np.load(tmp_path / "g.npy"), expected, rtol=1e-12)
    np.testing.assert_allclose(
        np.load(tmp_path / "g_std.npy"), expected_std, rtol=1e-10
    )

    assert main(["grid", str(models["full.skops"]), "--spacing", "25", "-q", "-o",
                 str(tmp_path / "g.asc")]) == 0  # fmt: skip
    header = (tmp_path / "g.asc").read_text().splitlines()[:5]
    assert header[0].startswith("ncols") and header[4] == "cellsize 25.0"

    status, _, _ = _run(
        capsys,
        "grid",
        models["compact.pkl"],
        *common,
        "-o",
        tmp_path / "g.tif",
        "--allow-pickle",
    )
    assert status == 0
    north_up = tifffile.imread(tmp_path / "g.tif")
    np.testing.assert_allclose(north_up, expected[::-1], rtol=1e-12)

    status, _, _ = _run(
        capsys, "grid", models["full.skops"], *common, "-o", tmp_path / "g.png"
    )
    assert status == 0
    assert (tmp_path / "g.png").read_bytes()[:4] == b"\x89PNG"


def test_grid_mask_distance(fitted, tmp_path, capsys):
    _, models = fitted
    # Half of this region lies beyond the training points (x > 1000).
    argv = ["grid", models["full.skops"], "--spacing", 20, "-o", tmp_path / "g.npy"]
    status, out, _ = _run(
        capsys, *argv, "--region", 500, 1500, 0, 1000, "--mask-distance", 50
    )
    assert status == 0 and "masked:" in out
    grid = np.load(tmp_path / "g.npy")
    xs = np.arange(500, 1501, 20.0)
    assert np.isnan(grid[:, xs > 1100]).all()
    assert np.isfinite(grid[:, xs < 990]).all()


def test_grid_calibrated_std_and_interval_bounds(fitted, tmp_path, capsys):
    points, models = fitted
    model = tmp_path / "calibrated.skops"
    status, out, _ = _run(capsys, "fit", points, "-o", model, *FAST, "--calibrate")
    # It keeps the statistics, and says so (it once said "compact").
    assert status == 0 and "with its statistics" in out and "compact" not in out
    argv = ["grid", model, "--spacing", 50, "-o", tmp_path / "g.npy"]
    status, out, _ = _run(capsys, *argv, "--std", "--interval", 0.9)
    assert status == 0 and "g_lower.npy" in out and "g_upper.npy" in out
    assert "std:          calibrated out of sample" in out
    status, out, _ = _run(capsys, "info", model)
    assert "std:                 calibrated out of sample" in out
    grid, std = np.load(tmp_path / "g.npy"), np.load(tmp_path / "g_std.npy")
    lower, upper = np.load(tmp_path / "g_lower.npy"), np.load(tmp_path / "g_upper.npy")
    assert np.all(lower < grid) and np.all(grid < upper)
    assert std.shape == grid.shape and np.all(std > 0)
    corners = load_model(model).predict_interval(load_model(model).domain_.T)
    assert np.all(corners[0] < corners[1])
    # Without --calibrate there are no intervals to write, compact or not:
    # the message names --calibrate, not the statistics.
    for name, extra in (("full.skops", []), ("compact.pkl", ["--allow-pickle"])):
        argv = ["grid", models[name], "--spacing", 50, "-o", tmp_path / "h.npy", *extra]
        _assert_user_error(capsys, [*argv, "--interval", 0.9], "rmr fit --calibrate")
    _assert_user_error(capsys, [*argv, "--interval", 1.5], "between 0 and 1")
    # A compact model calibrated after compact() (on the distance alone)
    # gives both.
    xy, z = _terrain()
    compact = load_model(models["full.skops"]).compact().calibrate(xy, z)
    save_model(compact, tmp_path / "small.skops")
    argv = ["grid", tmp_path / "small.skops", "--spacing", 50, "-o", tmp_path / "s.npy"]
    status, _, err = _run(capsys, *argv, "--std", "--interval", 0.9)
    assert status == 0, err


def test_grid_std_in_pieces_says_its_cost_and_equals_predict(
    fitted, tmp_path, capsys, monkeypatch
):
    # Pieces of at least _STD_PIECE_CELLS cells: here 100, for several.
    from rmr_sklearn._cli import _grid

    _, models = fitted
    monkeypatch.setattr(_grid, "_STD_PIECE_CELLS", 100)
    argv = ["grid", models["full.skops"], "--spacing", 40, "-o", tmp_path / "g.npy"]
    status, _, err = _run(capsys, *argv, "--std", "--mask-distance", "none")
    assert status == 0, err
    model = load_model(models["full.skops"])
    (x0, x1), (y0, y1) = model.domain_
    xs = x0 + 40.0 * np.arange(int((x1 - x0) // 40) + 1)
    ys = y0 + 40.0 * np.arange(int((y1 - y0) // 40) + 1)
    cells = xs.size * ys.size
    assert re.search(rf"--std at {cells:,} cells: about \d+ s \(n_cells", err), err
    points = np.column_stack([np.tile(xs, ys.size), np.repeat(ys, xs.size)])
    expected = model.predict(points, return_std=True)[1]
    std = np.load(tmp_path / "g_std.npy")
    np.testing.assert_allclose(std.ravel(), expected, rtol=1e-9)


def test_a_grid_outside_the_domain_warns_on_one_line(fitted, tmp_path, capsys):
    _, models = fitted
    status, _, err = _run(
        capsys,
        "grid",
        models["compact.pkl"],
        "--allow-pickle",
        "--spacing",
        100,
        "--region",
        500,
        3000,
        500,
        3000,
        "--mask-distance",
        "none",
        "-o",
        tmp_path / "g.npy",
    )
    assert status == 0
    (line,) = err.splitlines()
    assert line.startswith("rmr: warning: ") and "outside the training domain" in line
    assert "--mask-distance" in line and "predict_grid" not in line
    # rmr predict has no mask: it says what the values there are.
    far = tmp_path / "far.xyz"
    np.savetxt(far, [[5000.0, 5000.0], [500.0, 500.0]])
    status, _, err = _run(
        capsys,
        "predict",
        models["compact.pkl"],
        far,
        "-o",
        tmp_path / "p.xyz",
        "--allow-pickle",
    )
    (line,) = err.splitlines()
    assert status == 0 and line.startswith("rmr: warning: 1 of 2 points lie outside")
    assert "predictions are guesses" in line and "--mask-distance" not in line


def test_las_crs_reaches_the_geotiff(tmp_path, capsys):
    pytest.importorskip("skops")
    tifffile = pytest.importorskip("tifffile")
    xy, z = _terrain(offset=(500000.0, 4100000.0))
    las = _write_las(tmp_path / "tile.las", np.column_stack([xy, z]), epsg=32617)
    model_path = tmp_path / "m.skops"
    assert main(["fit", str(las), "-o", str(model_path), *FAST, "-q"]) == 0
    status, out, _ = _run(capsys, "info", model_path)
    assert "EPSG:32617" in out
    status, out, _ = _run(
        capsys, "grid", model_path, "--spacing", 50, "-o", tmp_path / "g.tif"
    )
    assert status == 0 and "EPSG:32617" in out
    with tifffile.TiffFile(tmp_path / "g.tif") as tif:
        keys = tif.pages[0].tags["GeoKeyDirectoryTag"].value
    assert 3072 in keys[4::4] and 32617 in keys[7::4]


def test_a_csv_with_a_header_works(tmp_path, capsys):
    xy, z = _terrain()
    path = tmp_path / "survey.csv"
    np.savetxt(
        path,
        np.column_stack([z, xy]),
        delimiter=",",
        header="Elevation (m),Easting,Northing",
        comments="",
    )
    status, out, _ = _run(capsys, "fit", path, "-o", tmp_path / "m.pkl", *FAST)
    assert status == 0 and "2000 from" in out
    assert load_model(tmp_path / "m.pkl").score(xy, z) > 0.999


def test_columns_option(tmp_path, capsys):
    xy, z = _terrain()
    path = tmp_path / "survey.txt"
    np.savetxt(path, np.column_stack([np.arange(len(z)), z, xy]))
    argv = ["fit", path, "-o", tmp_path / "m.pkl", *FAST, "--columns", 2, 3, 1]
    status, _, _ = _run(capsys, *argv)
    assert status == 0
    assert load_model(tmp_path / "m.pkl").score(xy, z) > 0.999


def test_nan_rows_are_refused_then_dropped_with_drop_nan(tmp_path, capsys):
    path = _write_xyz(tmp_path / "cloud.xyz")
    with open(path, "a") as f:
        f.write("1.0 2.0 nan\n")
    argv = ["fit", path, "-o", tmp_path / "m.pkl", *FAST]
    line = _assert_user_error(capsys, argv, "NaN", "--drop-nan")
    assert "drop_nan" not in line
    status, out, _ = _run(capsys, *argv, "--drop-nan")
    assert status == 0 and "1 with NaN dropped" in out


def test_progress_bar_on_a_terminal(tmp_path, capsys, monkeypatch):
    pytest.importorskip("tqdm")
    path = _write_xyz(tmp_path / "cloud.xyz")
    monkeypatch.setattr(_output, "stderr_is_terminal", lambda: True)
    monkeypatch.setattr(_output, "PROGRESS_DELAY", 0)
    argv = ["fit", path, "-o", tmp_path / "m.pkl", *FAST, "--algorithm", "direct"]
    status, _, err = _run(capsys, *argv)
    assert status == 0 and "fit:" in err and "/2.00k" in err
    status, out, err = _run(capsys, *argv, "--quiet", "--force")
    assert status == 0 and out == err == ""


# -- persistence --------------------------------------------------------------


def test_skops_and_pickle_round_trips_predict_the_same(tmp_path):
    pytest.importorskip("skops")
    xy, z = _terrain(1500)
    model = RMRegressor(n_components=80, weight_scale=4.0, random_state=0)
    model.fit(xy.astype(np.float32), z)
    mean, std = model.predict(xy, return_std=True)
    grid = model.predict_grid(np.arange(0, 1000, 50.0), np.arange(0, 500, 50.0))
    for name in ("m.skops", "m.pkl", "m.PICKLE"):
        save_model(model, tmp_path / name)
        loaded = load_model(tmp_path / name)
        np.testing.assert_array_equal(loaded.predict(xy), mean)
        np.testing.assert_array_equal(loaded.predict(xy, return_std=True)[1], std)
        np.testing.assert_array_equal(
            loaded.predict_grid(np.arange(0, 1000, 50.0), np.arange(0, 500, 50.0)),
            grid,
        )
        loaded.partial_fit(xy[:100], z[:100])  # the statistics continue
    save_model(model.compact(), tmp_path / "c.skops")
    np.testing.assert_array_equal(load_model(tmp_path / "c.skops").predict(xy), mean)


def test_the_command_saves_the_same_model_in_both_formats(fitted, tmp_path, capsys):
    points, models = fitted
    assert main(["fit", str(points), "-o", str(tmp_path / "m.pkl"), *FAST]) == 0
    xy, _ = _terrain()
    np.testing.assert_array_equal(
        load_model(tmp_path / "m.pkl").predict(xy),
        load_model(models["full.skops"]).predict(xy),
    )


def test_load_model_refuses_types_it_does_not_trust(tmp_path):
    sio = pytest.importorskip("skops.io")
    model = RMRegressor(n_components=10, weight_scale=2.0, alpha=1.0)
    model.fit(*_terrain(200))
    model.point_cloud_ = {"path": os.system}  # a function skops does not trust
    path = tmp_path / "m.skops"
    sio.dump(model, path)
    with pytest.raises(ValueError, match=r"does not trust: (posix|nt)\.system"):
        load_model(path)


def test_load_model_errors(tmp_path):
    pytest.importorskip("skops")
    with pytest.raises(FileNotFoundError, match="No model file"):
        load_model(tmp_path / "none.skops")
    with pytest.raises(ValueError, match="Unknown model file extension '.joblib'"):
        load_model(tmp_path / "m.joblib")
    with pytest.raises(ValueError, match="Unknown model file extension"):
        save_model(RMRegressor(), tmp_path / "m.txt")
    (tmp_path / "text.skops").write_text("not a model\n")
    with pytest.raises(ValueError, match="is not a skops model file"):
        load_model(tmp_path / "text.skops")
    (tmp_path / "text.pkl").write_text("not a model\n")
    with pytest.raises(ValueError, match="is not a readable pickle"):
        load_model(tmp_path / "text.pkl")
    save_model({"a": 1}, tmp_path / "dict.skops")
    with pytest.raises(ValueError, match="holds a dict, not a model"):
        load_model(tmp_path / "dict.skops")


# -- outputs: never an input, never replaced without --force --------------------


def test_an_output_that_is_an_input_is_refused(fitted, tmp_path, capsys):
    points, models = fitted
    model = models["full.skops"]
    survey = tmp_path / "survey.xyz"
    survey.write_bytes(points.read_bytes())
    # The reported bug, through the installed command: predictions over the
    # survey's own z values.
    result = _rmr("predict", model, survey, "-o", survey)
    assert result.returncode == 2, result.stderr
    (line,) = result.stderr.splitlines()
    assert "is the input" in line and "choose another output" in line
    links = {}
    for name, target in [("survey.npy", survey), ("model.npy", model),
                         ("model.pkl", survey), ("g_std.npy", model)]:  # fmt: skip
        links[name] = tmp_path / name
        links[name].symlink_to(target)
    for argv in (
        ["predict", model, survey, "-o", survey, "--force"],
        ["predict", model, survey, "-o", tmp_path / "." / "survey.xyz"],
        ["predict", model, survey, "-o", links["survey.npy"], "--force"],
        ["predict", model, survey, "-o", links["model.npy"], "--force"],
        ["fit", survey, "-o", links["model.pkl"], "--force"],
        ["grid", model, "--spacing", 100, "-o", links["model.npy"], "--force"],
        ["grid", model, "--spacing", 100, "--std", "-o", tmp_path / "g.npy"],
    ):
        line = _assert_user_error(capsys, argv, "is the input")
    assert "g_std.npy" in line
    assert survey.read_bytes() == points.read_bytes()
    assert load_model(model).n_features_in_ == 2
    assert not (tmp_path / "g.npy").exists()


def test_an_existing_output_is_replaced_only_with_force(fitted, tmp_path, capsys):
    points, models = fitted
    model = models["full.skops"]
    table = tmp_path / "p.csv"
    table.write_text("keep me\n")
    result = _rmr("predict", model, points, "-o", table)
    assert result.returncode == 2, result.stderr
    (line,) = result.stderr.splitlines()
    assert "p.csv' exists; pass --force to replace it" in line
    assert table.read_text() == "keep me\n"
    status, _, err = _run(capsys, "predict", model, points, "-o", table, "--force")
    assert status == 0, err
    assert table.read_text().startswith("# x,y,z_pred")

    saved = tmp_path / "m.skops"
    saved.write_text("keep me\n")
    fit = ["fit", points, "-o", saved, *FAST, "-q"]
    _assert_user_error(capsys, fit, "m.skops' exists", "--force")
    assert saved.read_text() == "keep me\n"
    assert _run(capsys, *fit, "--force")[0] == 0
    assert load_model(saved).n_features_in_ == 2

    # rmr grid --std writes OUT_std beside OUT: it asks before replacing either.
    (tmp_path / "g_std.npy").write_text("keep me\n")
    grid = ["grid", model, "--spacing", 100, "--std", "-o", tmp_path / "g.npy"]
    _assert_user_error(capsys, grid, "g_std.npy' exists", "--force")
    assert not (tmp_path / "g.npy").exists()
    assert (tmp_path / "g_std.npy").read_text() == "keep me\n"
    assert _run(capsys, *grid, "--force")[0] == 0
    assert np.load(tmp_path / "g_std.npy").shape == np.load(tmp_path / "g.npy").shape


def test_a_failed_write_keeps_the_file_it_was_to_replace(
    fitted, tmp_path, capsys, monkeypatch
):
    points, models = fitted
    table = tmp_path / "p.xyz"
    table.write_text("keep me\n")

    def full_disk(file, *args, **kwargs):
        file.write("half")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savetxt", full_disk)
    argv = ["predict", models["full.skops"], points, "-o", table, "--force"]
    # It names the file it could not write.
    _assert_user_error(capsys, argv, "No space left on device", "p.xyz")
    assert table.read_text() == "keep me\n"
    assert os.listdir(tmp_path) == ["p.xyz"]


def test_a_folder_that_takes_no_file_is_refused_before_the_fit(
    tmp_path, capsys, monkeypatch
):
    # A read-only folder (root writes anywhere, so its refusal is played):
    # found before the fit, not after it.
    from rmr_sklearn._cli import _steps

    points = _write_xyz(tmp_path / "cloud.xyz", n=200)

    def read_only(*args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system")

    def no_fit(*args, **kwargs):
        raise AssertionError("the fit ran")

    monkeypatch.setattr(_steps.tempfile, "mkstemp", read_only)
    monkeypatch.setattr(RMRegressor, "fit", no_fit)
    argv = ["fit", points, "-o", tmp_path / "m.skops", *FAST]
    _assert_user_error(capsys, argv, "takes no new file", "Read-only file system")


# -- pickles --------------------------------------------------------------------


class _Payload:
    """What an attacker's pickle does when it is loaded: here, create a file."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def test_a_pickle_is_loaded_only_with_allow_pickle(fitted, tmp_path, capsys):
    points, models = fitted
    compact = models["compact.pkl"]
    for argv in (
        ["info", compact],
        ["predict", compact, points, "-o", tmp_path / "p.xyz"],
        ["grid", compact, "--spacing", 50, "-o", tmp_path / "g.npy"],
    ):
        _assert_user_error(
            capsys, argv, "is a pickle", "runs code", "--allow-pickle", ".skops"
        )
        status, _, err = _run(capsys, *argv, "--allow-pickle")
        assert status == 0, err


def test_a_malicious_pickle_does_not_run_without_allow_pickle(tmp_path, capsys):
    ran = tmp_path / "the_payload_ran"
    evil = tmp_path / "someone_else.pkl"
    evil.write_bytes(pickle.dumps(_Payload(ran)))
    points = _write_xyz(tmp_path / "cloud.xyz", n=20)
    result = _rmr("info", evil)
    assert result.returncode == 2, result.stderr
    (line,) = result.stderr.splitlines()
    assert "runs code from the file" in line and "--allow-pickle" in line
    for argv in (
        ["predict", evil, points, "-o", tmp_path / "p.xyz"],
        ["grid", evil, "--spacing", 10, "-o", tmp_path / "g.npy"],
    ):
        _assert_user_error(capsys, argv, "--allow-pickle")
    assert not ran.exists()
    # The flag is what kept it from running.
    _assert_user_error(capsys, ["info", evil, "--allow-pickle"], "TextIOWrapper")
    assert ran.exists()


def test_help_of_the_commands_that_load_a_model_warns_about_pickles(capsys):
    for command in ("predict", "grid", "info"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert "--allow-pickle" in text and "runs code from the file" in text
        assert ".skops files, skops' safe format, load without it" in text


# -- user errors: one line on stderr, status 2 ----------------------------------


def test_user_errors_about_point_files(tmp_path, capsys):
    laspy = pytest.importorskip("laspy")
    model = tmp_path / "m.pkl"
    _assert_user_error(
        capsys, ["fit", tmp_path / "none.xyz", "-o", model], "No point file", "none"
    )
    (tmp_path / "folder.xyz").mkdir()
    _assert_user_error(capsys, ["fit", tmp_path / "folder.xyz", "-o", model], "folder")
    (tmp_path / "binary.xyz").write_bytes(b"\x00\x01\x02 1 2\n")
    _assert_user_error(
        capsys, ["fit", tmp_path / "binary.xyz", "-o", model], "binary data"
    )
    (tmp_path / "two.csv").write_text("1,2\n3,4\n5,6\n")
    _assert_user_error(
        capsys, ["fit", tmp_path / "two.csv", "-o", model], "2 column(s)", "three"
    )
    (tmp_path / "text.xyz").write_text("1 2 3\n4 5 six\n")
    _assert_user_error(
        capsys, ["fit", tmp_path / "text.xyz", "-o", model], "'six'", "not a number"
    )
    empty = laspy.create(point_format=6, file_version="1.4")
    empty.write(tmp_path / "empty.las")
    _assert_user_error(
        capsys, ["fit", tmp_path / "empty.las", "-o", model], "has no points"
    )
    (tmp_path / "cloud.las").write_text("1 2 3\n")
    _assert_user_error(
        capsys, ["fit", tmp_path / "cloud.las", "-o", model], "not a readable LAS"
    )
    (tmp_path / "cloud.dat").write_text("1 2 3\n")
    _assert_user_error(
        capsys, ["fit", tmp_path / "cloud.dat", "-o", model], "extension '.dat'"
    )
    xyz = _write_xyz(tmp_path / "cloud.xyz", n=50)
    _assert_user_error(capsys, ["fit", xyz, "-o", model, "--columns", 0, 1, 7], "7")
    _assert_user_error(
        capsys,
        ["fit", tmp_path / "empty.las", "-o", model, "--columns", 0, 1, 2],
        "--columns applies to text point files",
    )
    assert not model.exists()


def test_user_errors_about_options(tmp_path, capsys):
    xyz = _write_xyz(tmp_path / "cloud.xyz", n=50)
    model = tmp_path / "m.pkl"
    _assert_user_error(
        capsys, ["fit", xyz, "-o", tmp_path / "m.txt"], "'.txt'", ".skops"
    )
    _assert_user_error(
        capsys, ["fit", xyz, "-o", tmp_path / "none" / "m.pkl"], "no folder"
    )
    _assert_user_error(capsys, ["fit", xyz], "required", "--output")
    _assert_user_error(capsys, ["fit", xyz, "-o", model, "--bogus"], "--bogus")
    _assert_user_error(
        capsys, ["fit", xyz, "-o", model, "--n-components", 0], "--n-components"
    )
    _assert_user_error(capsys, ["fit", xyz, "-o", model, "--n-jobs", 0], "--n-jobs")
    # Statistics larger than the memory: refused before the fit, on one line.
    _assert_user_error(
        capsys,
        ["fit", xyz, "-o", model, "--n-components", 10**6],
        "needs about",
        "Use a smaller --n-components",
    )
    one = tmp_path / "one.xyz"
    one.write_text("1 2 3\n")
    _assert_user_error(capsys, ["fit", one, "-o", model], "one.xyz has 1 point")
    # Too few points for a spatial search: the fixes the command has.
    _assert_user_error(
        capsys,
        ["fit", xyz, "-o", model, "--fill-holes"],
        "interior blocks",
        "use a smaller --block-size, or more points.",
    )
    # Options the model would ignore.
    for options, words in [
        (["--tiled", "--fill-holes"], "choose one"),
        (["--tile-size", 100], "--tile-size sets the tiles of a --tiled model"),
        (["--block-size", 100], "--block-size sets the spatial blocks"),
    ]:
        _assert_user_error(capsys, ["fit", xyz, "-o", model, *options], words)
    _assert_user_error(capsys, ["demo", "--global", "--tile-size", 5], "--tile-size")
    _assert_user_error(capsys, ["fit", xyz, "-o", model, "--seed", -1], "--seed")
    _assert_user_error(
        capsys, ["fit", xyz, "-o", model, "--weight-scale", -1], "--weight-scale"
    )
    _assert_user_error(capsys, ["fit", xyz, "-o", model, "--alpha", "x"], "--alpha")
    _assert_user_error(
        capsys, ["fit", xyz, "-o", model, "--activation", "relu"], "relu"
    )
    _assert_user_error(capsys, ["nonsense"], "invalid choice")
    for size in ("0", "1", "1.5", "-0.2"):
        _assert_user_error(capsys, ["demo", "--test-size", size], "--test-size", size)


def test_user_errors_about_grids(fitted, tmp_path, capsys):
    _, models = fitted
    model = models["full.skops"]
    out = tmp_path / "g.npy"
    for spacing in ("0", "-5", "nan"):
        _assert_user_error(
            capsys, ["grid", model, "--spacing", spacing, "-o", out], "--spacing"
        )
    _assert_user_error(
        capsys,
        ["grid", model, "--spacing", 10, "--region", 100, 100, 0, 10, "-o", out],
        "XMIN must be less than XMAX",
    )
    _assert_user_error(
        capsys,
        ["grid", model, "--spacing", 10, "--region", 0, 100, 50, 10, "-o", out],
        "YMIN must be less than YMAX",
    )
    _assert_user_error(
        capsys,
        ["grid", model, "--spacing", 10, "--region", 0, 100, 0, 5, "-o", out],
        "no grid of cells along y",
    )
    _assert_user_error(
        capsys,
        ["grid", model, "--spacing", 1e-3, "-o", out],
        "more than 100,000,000 cells",
    )
    _assert_user_error(
        capsys,
        ["grid", model, "--spacing", 10, "--mask-distance", 0, "-o", out],
        "--mask-distance",
    )
    _assert_user_error(
        capsys, ["grid", model, "--spacing", 10, "-o", "g.jpg"], "'.jpg'"
    )
    _assert_user_error(
        capsys,
        [
            "grid",
            model,
            "--spacing",
            10,
            "--region",
            5e3,
            6e3,
            5e3,
            6e3,
            "--mask-distance",
            10,
            "-o",
            tmp_path / "g.png",
        ],  # fmt: skip
        "entirely outside",
    )
    assert not out.exists()


def test_a_compact_model_asked_for_std(fitted, tmp_path, capsys):
    points, models = fitted
    compact = models["compact.pkl"]
    for argv in (
        ["grid", compact, "--spacing", 10, "--std", "-o", tmp_path / "g.npy"],
        ["predict", compact, points, "--std", "-o", tmp_path / "p.xyz"],
    ):
        _assert_user_error(
            capsys, [*argv, "--allow-pickle"], "compact model", "--std", "--keep-stats"
        )


def test_user_errors_about_model_files(fitted, tmp_path, capsys):
    points, _ = fitted
    (tmp_path / "text.skops").write_text("hello\n")
    _assert_user_error(capsys, ["info", tmp_path / "text.skops"], "not a skops model")
    (tmp_path / "text.pkl").write_text("hello\n")
    info = ["info", "--allow-pickle"]
    _assert_user_error(capsys, [*info, tmp_path / "text.pkl"], "not a readable pickle")
    with open(tmp_path / "dict.pkl", "wb") as f:
        pickle.dump({"coef_": 1}, f)
    _assert_user_error(capsys, [*info, tmp_path / "dict.pkl"], "holds a dict")
    from sklearn.linear_model import Ridge

    save_model(Ridge(), tmp_path / "ridge.pkl")
    _assert_user_error(
        capsys, [*info, tmp_path / "ridge.pkl"], "holds a Ridge", "rmr_sklearn"
    )
    save_model(RMRegressor(), tmp_path / "unfitted.pkl")
    _assert_user_error(capsys, [*info, tmp_path / "unfitted.pkl"], "unfitted")
    _assert_user_error(capsys, ["info", tmp_path / "none.skops"], "No model file")
    _assert_user_error(capsys, ["info", points], "'.xyz'", "a model file")
    _assert_user_error(
        capsys, ["predict", tmp_path / "text.pkl", points, "-o", tmp_path / "p.las"],
        "'.las'",
    )  # fmt: skip


def test_a_bug_keeps_its_traceback(monkeypatch):
    # A ValueError raised by numpy, not by our code: not a user error.
    commands = _commands.COMMANDS
    monkeypatch.setitem(commands, "info", lambda args: np.zeros(2) + np.zeros(3))
    with pytest.raises(ValueError, match="broadcast"):
        main(["info", "m.skops"])
    monkeypatch.setitem(commands, "info", lambda args: {}["key"])
    with pytest.raises(KeyError):
        main(["info", "m.skops"])

    def broken_import(args):
        from rmr_sklearn import no_such_name  # noqa: F401

    monkeypatch.setitem(commands, "info", broken_import)
    with pytest.raises(ImportError, match="no_such_name"):
        main(["info", "m.skops"])


def test_a_reader_that_leaves_ends_the_command_quietly(capsys, monkeypatch):
    # rmr info MODEL | head -2: as a command that SIGPIPE stops, no message.
    from rmr_sklearn import _cli

    def closed(args):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(_cli, "_run", closed)
    status, out, err = _run(capsys, "info", "model.skops")
    assert status == 141 and err == ""


def test_a_missing_optional_package_is_a_user_error(tmp_path, capsys, monkeypatch):
    xy, z = _terrain(50, offset=(500000.0, 4100000.0))
    las = _write_las(tmp_path / "tile.las", np.column_stack([xy, z]))
    monkeypatch.setitem(sys.modules, "laspy", None)
    _assert_user_error(
        capsys, ["fit", las, "-o", tmp_path / "m.pkl"], "needs laspy", "pip install"
    )


# -- help, version, demo ------------------------------------------------------


def test_help_shows_every_option_with_its_default(capsys):
    parser = _parser.parser()
    (commands,) = [a for a in parser._actions if isinstance(a, _SubParsersAction)]
    formatter = _parser.Formatter("rmr")
    for name, sub in commands.choices.items():
        with pytest.raises(SystemExit) as exit:
            main([name, "--help"])
        assert exit.value.code == 0
        text = capsys.readouterr().out
        for action in sub._actions:
            if action.dest == "help" or action.help == argparse.SUPPRESS:
                continue  # (a hidden alias kept for old scripts: --compact)
            assert action.help, (name, action.dest)
            if action.option_strings:
                shown = formatter._get_help_string(action)
                assert "(default: " in shown or "(required)" in shown, shown
                assert action.option_strings[-1] in text


def test_version(capsys):
    with pytest.raises(SystemExit) as exit:
        main(["--version"])
    assert exit.value.code == 0
    assert capsys.readouterr().out.strip() == f"rmr {__version__}"


def test_python_m_rmr_sklearn_version():
    result = subprocess.run(
        [sys.executable, "-m", "rmr_sklearn", "--version"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == f"rmr {__version__}"


@pytest.mark.parametrize("option", ["--version", "--help"])
def test_version_and_help_import_neither_numpy_nor_scikit_learn(option):
    code = (
        "import sys\nfrom rmr_sklearn._cli import main\ntry:\n"
        f"    main([{option!r}])\nexcept SystemExit:\n    pass\n"
        "print(*sorted(sys.modules), file=sys.stderr)"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    imported = {name.split(".")[0] for name in result.stderr.split()}
    assert not imported & {"numpy", "scipy", "sklearn", "pandas"}


def test_demo_on_a_point_file(tmp_path, capsys):
    path = _write_xyz(tmp_path / "cloud.xyz", n=3000)
    results = demo(
        ["demo", "--data", str(path), "--n-components", "300", "--weight-scale", "6"]
    )
    out = capsys.readouterr().out
    assert "test R^2" in out and "KiB pickled" in out
    assert results["r2"] > 0.99
    assert results["model_bytes"] < results["cloud_bytes"]


def test_demo_on_the_embedded_dem(capsys):
    pytest.importorskip("matplotlib")
    results = demo(["--n-components", "200", "--weight-scale", "8", "--float32"])
    assert "jacksboro DEM" in capsys.readouterr().out
    assert results["r2"] > 0.7


def test_options_without_a_command_run_the_demo(tmp_path, capsys):
    path = _write_xyz(tmp_path / "cloud.xyz", n=200)
    status, out, _ = _run(capsys, "--data", path, "--n-components", 20)
    assert status == 0 and "test R^2" in out


def test_a_skops_model_without_skops_is_refused_before_the_fit(
    tmp_path, capsys, monkeypatch
):
    fitted = []
    monkeypatch.setattr(_commands, "find_spec", lambda name: None)
    monkeypatch.setattr(
        RMRegressor, "fit", lambda self, *args: fitted.append(1) or self
    )
    points = tmp_path / "points.xyz"
    np.savetxt(points, np.random.RandomState(0).uniform(size=(50, 3)))
    _assert_user_error(
        capsys, ["fit", points, "-o", tmp_path / "m.skops"], "rmr_sklearn[cli]", ".pkl"
    )
    assert not fitted


# -- tiled models -----------------------------------------------------------------


def test_fit_tiled_info_and_grid_with_std(tmp_path, capsys):
    points = _write_xyz(tmp_path / "cloud.xyz", n=4000)
    model_path = tmp_path / "tiled.skops"
    status, out, _ = _run(
        capsys,
        "fit",
        points,
        "-o",
        model_path,
        "--tiled",
        "--tile-size",
        "500",
        "--n-components",
        100,
        "--keep-stats",
        "-q",
    )
    assert status == 0
    model = load_model(model_path)
    assert type(model).__name__ == "TiledRMR" and model.n_tiles_ > 1
    status, out, _ = _run(capsys, "info", model_path)
    assert status == 0 and "TiledRMR" in out and "tiles of" in out
    assert f"{model.n_coefficients_} coefficients" in out
    fill = model.hole_fill_
    assert f"hole fill:       biharmonic, {fill.values.shape[0]} x " in out
    status, out, _ = _run(
        capsys,
        "grid",
        model_path,
        "--spacing",
        50,
        "--std",
        "-o",
        tmp_path / "g.npy",
    )
    assert status == 0, out
    grid, std = np.load(tmp_path / "g.npy"), np.load(tmp_path / "g_std.npy")
    assert grid.shape == std.shape and np.nanmin(std) > 0


def test_a_tiled_model_of_few_points_is_the_coarse_models(tmp_path, capsys):
    # No tile holds points enough for a model of its own: the summary and
    # info give the coarse model's choices (info failed, the scale was blank).
    points = _write_xyz(tmp_path / "few.xyz", n=20)
    model_path = tmp_path / "few.skops"
    status, out, err = _run(capsys, "fit", points, "-o", model_path, "--tiled")
    assert status == 0, err
    model = load_model(model_path)
    assert model.n_tiles_ == 0
    scale = f"{model.coarse_.weight_scale_:.4g}"
    assert f"weight_scale {scale} (the coarse model's)" in out
    status, out, err = _run(capsys, "info", model_path)
    assert status == 0, err
    assert f"weight_scale_:   {scale}" in out
    assert "in the coarse model, which every tile uses" in out


def test_demo_fits_a_tiled_model_and_prints_linear_griddata(tmp_path, capsys):
    path = _write_xyz(tmp_path / "cloud.xyz", n=3000)
    results = demo(["demo", "--data", str(path), "--tile-size", "500"])
    out = capsys.readouterr().out
    assert "TiledRMR" in out and "linear griddata" in out
    assert np.isfinite(results["linear_rmse"]) and results["r2"] > 0.99
    single = demo(["demo", "--data", str(path), "--global", "--n-components", "300"])
    out = capsys.readouterr().out
    assert "RMRegressor(n_components=300" in out
    assert single["r2"] > 0.99
    # The model's file against the points', whichever is larger.
    smaller = single["cloud_bytes"] / single["model_bytes"]
    assert smaller > 1 and f"({smaller:.3g} times smaller)" in out
    few = _write_xyz(tmp_path / "few.xyz", n=40)
    tiny = demo(["demo", "--data", str(few), "--global", "--n-components", "100"])
    larger = tiny["model_bytes"] / tiny["cloud_bytes"]
    out = capsys.readouterr().out
    assert larger > 1 and f"({larger:.3g} times larger: few points for a model)" in out
