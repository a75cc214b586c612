"""What a terrain user meets at the command line (issue 18), end to end
through the installed ``rmr`` command, in new processes: unsupported cells
masked, no pickle run unasked, compact files, short messages, progress lines
and a short CRS."""

import os
import pickle
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

from rmr_sklearn.io import load_model

# Small and quick: the weight scale given, the penalty chosen.
FAST = ["--n-components", "120", "--weight-scale", "4", "--n-jobs", "2"]
HOLE = (350.0, 650.0)  # a square hole in the middle of the 1000 x 1000 survey


def _rmr(*argv, cwd=None):
    """The installed ``rmr`` command in a new process (stderr is a pipe, not
    a terminal)."""
    rmr = shutil.which("rmr", path=os.path.dirname(sys.executable))
    if rmr is None:
        pytest.skip("no rmr command installed beside this Python")
    return subprocess.run(
        [rmr, *map(str, argv)], capture_output=True, text=True, timeout=300, cwd=cwd
    )


def _in_hole(x, y):
    low, high = HOLE
    return (low < x) & (x < high) & (low < y) & (y < high)


def _terrain(n=2500, seed=0):
    rng = np.random.RandomState(seed)
    xy = rng.uniform(0, 1000, size=(n, 2))
    z = 100 + 20 * np.sin(xy[:, 0] / 150) + 10 * np.cos(xy[:, 1] / 90)
    keep = ~_in_hole(xy[:, 0], xy[:, 1])
    return xy[keep], z[keep]


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    """A survey with a hole, and the compact model ``rmr fit`` saved of it."""
    pytest.importorskip("skops")
    folder = tmp_path_factory.mktemp("survey")
    xy, z = _terrain()
    points = folder / "survey.xyz"
    np.savetxt(points, np.column_stack([xy, z]))
    result = _rmr("fit", points, "-o", folder / "m.skops", *FAST)
    assert result.returncode == 0, result.stderr
    return points, folder / "m.skops", result


def _one_error_line(result, *words):
    assert result.returncode == 2, (result.stdout, result.stderr)
    (line,) = result.stderr.splitlines()
    assert ": error: " in line and "Traceback" not in result.stderr
    for word in words:
        assert word in line, line
    return line


# -- unsupported cells are never silent -----------------------------------------


def test_grid_masks_the_hole_by_default_and_says_how(survey, tmp_path):
    _, model, _ = survey
    result = _rmr("grid", model, "--spacing", 10, "-o", tmp_path / "g.npy")
    assert result.returncode == 0, result.stderr
    (masked,) = [line for line in result.stdout.splitlines() if "masked:" in line]
    assert "median spacing" in masked and "--mask-distance" in masked
    grid = np.load(tmp_path / "g.npy")
    (xmin, xmax), (ymin, ymax) = load_model(model).domain_
    xs = xmin + 10 * np.arange(grid.shape[1])
    ys = ymin + 10 * np.arange(grid.shape[0])
    x, y = np.meshgrid(xs, ys)
    deep = _in_hole(x, y) & (np.abs(x - 500) < 100) & (np.abs(y - 500) < 100)
    assert np.isnan(grid[deep]).all()
    among_data = (np.abs(x - 500) > 250) | (np.abs(y - 500) > 250)
    assert np.isnan(grid[among_data]).mean() < 0.01

    off = _rmr(
        "grid",
        model,
        "--spacing",
        10,
        "--mask-distance",
        "none",
        "-o",
        tmp_path / "n.npy",
    )
    assert off.returncode == 0 and "none" in off.stdout
    assert np.isfinite(np.load(tmp_path / "n.npy")).all()


def test_region_entirely_outside_the_data_is_refused(survey, tmp_path):
    _, model, _ = survey
    out = tmp_path / "g.tif"
    result = _rmr(
        "grid", model, "--spacing", 100, "--region", 1e5, 1.1e5, 1e5, 1.1e5, "-o", out
    )
    line = _one_error_line(result, "entirely outside")
    assert len(line) < 300 and not out.exists()


@pytest.mark.slow
def test_fill_holes_fits_the_spatial_search(survey, tmp_path):
    points, _, _ = survey
    path = tmp_path / "fill.skops"
    result = _rmr(
        "fit", points, "-o", path, "--fill-holes", "--n-components", 80,
        "--block-size", 150, "--n-jobs", 2,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "chosen:" in result.stdout and "block_penalty" in result.stdout
    model = load_model(path)
    assert type(model).__name__ == "RMRegressorCV"
    assert model.cv.test_blocks == "interior" and model.cv.spacing == 150
    assert model.mapping_.n_components == (20, 60)
    grid = _rmr("grid", path, "--spacing", 20, "-o", tmp_path / "g.npy")
    assert grid.returncode == 0, grid.stderr


# -- pickles ---------------------------------------------------------------------


class _Payload:
    """Unpickling this creates a file: the code a pickle can run."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def test_a_pickle_is_not_loaded_without_allow_pickle(tmp_path):
    ran = tmp_path / "payload-ran"
    path = tmp_path / "someone_else.pkl"
    path.write_bytes(pickle.dumps(_Payload(ran)))
    line = _one_error_line(_rmr("info", path), "--allow-pickle", "runs code")
    assert len(line) < 300 and not ran.exists()
    assert "runs code" in " ".join(_rmr("info", "--help").stdout.split())
    # With it, the file's code runs: what the option's help warns of.
    _one_error_line(_rmr("info", path, "--allow-pickle"), "not a model")
    assert ran.exists()


# -- compact models, and the cost of --std ----------------------------------------


@pytest.mark.slow
def test_fit_saves_a_compact_model_and_std_needs_keep_stats(survey, tmp_path):
    points, compact, fit = survey
    assert "compact (--keep-stats" in fit.stdout
    assert os.path.getsize(compact) < 100_000  # M=120: not the 115 KiB of stats
    assert "dropped" in _rmr("info", compact).stdout
    refused = _rmr("grid", compact, "--spacing", 20, "--std", "-o", tmp_path / "g.npy")
    _one_error_line(refused, "--keep-stats")

    full = tmp_path / "full.skops"
    assert _rmr("fit", points, "-o", full, *FAST, "--keep-stats", "-q").returncode == 0
    assert os.path.getsize(full) > os.path.getsize(compact)
    result = _rmr("grid", full, "--spacing", 20, "--std", "-o", tmp_path / "g.npy")
    assert result.returncode == 0, result.stderr
    # The cost is said (stderr is not a terminal: no bar): here one piece.
    assert re.search(r"--std at [\d,]+ cells: [\d.e+-]+ s \(n_cells", result.stderr)
    assert "std time:" in result.stdout
    grid, std = np.load(tmp_path / "g.npy"), np.load(tmp_path / "g_std.npy")
    np.testing.assert_array_equal(np.isnan(grid), np.isnan(std))
    assert np.nanmin(std) > 0


# -- progress --------------------------------------------------------------------


@pytest.mark.slow
def test_fit_reports_each_step_when_stderr_is_not_a_terminal(survey, tmp_path):
    points, _, _ = survey
    result = _rmr(
        "fit", points, "-o", tmp_path / "m.skops", "--n-components", 60, "--n-jobs", 2
    )
    assert result.returncode == 0, result.stderr
    steps = [line.split("] ", 1)[1] for line in result.stderr.splitlines()]
    assert steps[0] == "choosing the weight scale"
    assert steps[1].startswith("summing the statistics of 2,")
    # The penalty is chosen with the scale (small data), or after the pass.
    assert steps[-2] in ("solving", "choosing the penalty and solving")
    assert steps[-1] == "done"
    quiet = _rmr("fit", points, "-o", tmp_path / "m.skops", *FAST, "-q", "--force")
    assert quiet.returncode == 0 and quiet.stdout == quiet.stderr == ""


# -- the CRS ---------------------------------------------------------------------


@pytest.mark.slow
def test_a_wkt_crs_is_shown_as_its_epsg_code(tmp_path):
    pyproj = pytest.importorskip("pyproj")
    pytest.importorskip("skops")
    xy, z = _terrain(800)
    points = tmp_path / "survey.xyz"
    np.savetxt(points, np.column_stack([xy + [500000.0, 4100000.0], z]))
    wkt = pyproj.CRS.from_epsg(32616).to_wkt()
    (tmp_path / "survey.prj").write_text(wkt)
    fit = _rmr("fit", points, "-o", tmp_path / "m.skops", *FAST)
    assert fit.returncode == 0, fit.stderr
    (line,) = [line for line in fit.stdout.splitlines() if line.startswith("crs:")]
    assert line.split() == ["crs:", "EPSG:32616"]
    info = _rmr("info", tmp_path / "m.skops")
    (line,) = [line for line in info.stdout.splitlines() if line.startswith("crs:")]
    assert line.split() == ["crs:", "EPSG:32616"]
    assert load_model(tmp_path / "m.skops").point_cloud_["crs"] == wkt
