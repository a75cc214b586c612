"""Tests of the opt-in step reports, rmr_sklearn.progress."""

import io

import numpy as np

from rmr_sklearn import BaggedRMR, RMRegressor, TiledRMR, progress


def _data(n=600):
    rng = np.random.RandomState(0)
    X = rng.uniform(size=(n, 2))
    return X, np.sin(4 * X[:, 0]) + X[:, 1]


def _steps(lines):
    return [line.split("] ", 1)[1] for line in lines]


def test_a_default_fit_reports_each_step_in_order():
    X, y = _data(200)  # small: the default search's cost is not what is tested
    lines = []
    with progress(lines.append, prefix="test: "):
        RMRegressor(n_components=20, random_state=0).fit(X, y)
    assert all(line.startswith("test: [") for line in lines)
    # On 200 rows the scale search scores the fit's own problem, and chooses
    # its penalty too.
    assert _steps(lines) == [
        "choosing the weight scale",
        "summing the statistics of 200 rows",
        "solving",
        "done",
    ]
    lines = []
    with progress(lines.append):
        RMRegressor(n_components=20, weight_scale=2.0, random_state=0).fit(X, y)
    assert _steps(lines)[-2:] == ["choosing the penalty and solving", "done"]


def test_a_tiled_fit_says_which_search_and_which_tiles():
    X, y = _data(2000)
    tiled = TiledRMR(RMRegressor(n_components=40), tile_size=0.5, random_state=0)
    lines = []
    with progress(lines.append):
        tiled.fit(X[:1000], y[:1000])
    assert _steps(lines) == [
        "choosing the weight scale on the fullest tiles (1 of 3)",
        "choosing the weight scale on the fullest tiles (2 of 3)",
        "choosing the weight scale on the fullest tiles (3 of 3)",
        "fitting 4 tiles",
        "done",
    ]
    lines = []
    with progress(lines.append):
        tiled.partial_fit(X[1000:], y[1000:])
    # The scale is fixed by the first batch; its tiles are full and continue.
    # The tiles' own fits report nothing: they are the one step.
    assert _steps(lines) == ["adding the batch to 4 tiles", "done"]


def test_nothing_is_reported_outside_the_context(capsys):
    X, y = _data()
    model = RMRegressor(n_components=40, weight_scale=2.0, alpha=0.1).fit(X, y)
    model.predict(X, return_std=True)
    assert capsys.readouterr() == ("", "")


def test_lines_go_to_a_file_as_they_happen_std_included():
    X, y = _data()
    model = RMRegressor(n_components=40, weight_scale=2.0, alpha=0.1).fit(X, y)
    out = io.StringIO()
    with progress(out):
        model.predict(X[:100], return_std=True)
    assert _steps(out.getvalue().splitlines()) == [
        "predictive standard deviations at 100 points",
        "done",
    ]


def test_meta_estimators_report_the_steps_of_their_own_thread():
    X, y = _data()
    lines = []
    with progress(lines.append):
        BaggedRMR(
            RMRegressor(n_components=30, weight_scale=2.0, alpha=0.1),
            n_estimators=2,
            combine="pooled",
            n_jobs=1,
        ).fit(X, y)
    steps = _steps(lines)
    assert steps[-1] == "done" and "solving" in steps
