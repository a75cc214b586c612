"""Tests of the thread and BLAS policy."""

import os
import subprocess
import sys
import threading

import pytest
from joblib import parallel_config
from threadpoolctl import threadpool_info

from rmr_sklearn._parallel import (
    compute_threads,
    map_in_threads,
    single_threaded_blas,
    thread_count,
)


def _blas_threads():
    return [m["num_threads"] for m in threadpool_info() if m["user_api"] == "blas"]


def test_overlapping_limits_from_threads_restore_the_original_settings():
    """A enters, B enters, A leaves, B leaves (A still alive): BLAS is limited
    while either is inside and back to its settings when both are out
    (threadpool_limits used from each thread would leave it at one thread)."""
    outside = _blas_threads()
    a_inside, b_inside, a_left, b_left = (threading.Event() for _ in range(4))
    seen = {}

    def a():
        with single_threaded_blas():
            a_inside.set()
            b_inside.wait(10)
        a_left.set()
        b_left.wait(10)
        seen["a_after_b_left"] = _blas_threads()

    def b():
        a_inside.wait(10)
        with single_threaded_blas():
            b_inside.set()
            a_left.wait(10)
            seen["after_a_left"] = _blas_threads()
        b_left.set()

    threads = [threading.Thread(target=a), threading.Thread(target=b)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(30)
    assert seen["after_a_left"] == [1] * len(outside)
    assert seen["a_after_b_left"] == outside
    assert _blas_threads() == outside


def test_nested_limits_and_errors_restore():
    outside = _blas_threads()
    with pytest.raises(RuntimeError), single_threaded_blas():
        with single_threaded_blas():
            assert _blas_threads() == [1] * len(outside)
        raise RuntimeError
    assert _blas_threads() == outside


def test_thread_count_caps():
    assert thread_count(None, 10) == 1
    assert thread_count(4, 3) == 3
    assert thread_count(4, 0) == 1
    # Memory for two threads' own arrays: two threads, and never fewer than one.
    assert thread_count(4, 10, bytes_per_thread=100, available_bytes=250) == 2
    assert thread_count(4, 10, bytes_per_thread=100, available_bytes=50) == 1


def test_compute_threads_are_blas_threads_or_a_joblib_context_s(monkeypatch):
    monkeypatch.setattr("rmr_sklearn._parallel.blas_threads", lambda: 3)
    assert compute_threads(None) == 3
    assert compute_threads(1) == 1
    assert compute_threads(-1) == -1
    with parallel_config(n_jobs=5):
        assert compute_threads(None) == 5


def test_a_default_pass_and_prediction_run_on_the_blas_threads():
    # The blocks went to one thread whatever the cores, and BLAS threads
    # left the sines to one core (benchmarks/bench_threads.py). The threads
    # asked for are counted: a pool may run both blocks' lists on one thread
    # when the first finishes before the second is handed out.
    script = """
import numpy as np
from threadpoolctl import threadpool_limits
import rmr_sklearn._stats as stats
from rmr_sklearn import RandomMappingFeatures
from rmr_sklearn._mapping import feature_map_of

X = np.random.RandomState(0).uniform(size=(400, 2))
feature_map = feature_map_of(RandomMappingFeatures(20, random_state=0).fit(X))
asked = []
in_threads = stats.map_in_threads
stats.map_in_threads = lambda f, items, n: asked.append(n) or in_threads(f, items, n)

def threads_asked():
    stats.accumulate_stats(X, X[:, :1], feature_map, y_offset=np.zeros(1),
                           s_offset=np.zeros(20), batch_size=50)
    return asked[-1]

assert threads_asked() == 2, threads_asked()
with threadpool_limits(limits=1):
    assert threads_asked() == 1

# Predictions too, with the same values as on one thread.
import rmr_sklearn._engine as engine
from rmr_sklearn import RMRegressor
engine.map_in_threads = lambda f, items, n: asked.append(n) or in_threads(f, items, n)
model = RMRegressor(n_components=20, weight_scale=1.0, alpha=1.0, batch_size=50,
                    algorithm="direct").fit(X, X[:, 0])
by_default = model.predict(X)
assert asked[-1] == 2, asked[-1]
assert (model.set_params(n_jobs=1).predict(X) == by_default).all()
"""
    _in_a_fresh_process(script, blas_threads=2)


@pytest.mark.parametrize("n_threads", [1, 3])
def test_map_in_threads_keeps_order(n_threads):
    assert map_in_threads(lambda x: x * x, range(7), n_threads) == [
        x * x for x in range(7)
    ]


def test_blas_threads_follows_the_limits_in_place():
    # In a fresh process: OpenBLAS may ignore a later change of its threads
    # from another thread than the one that set them (the tests above do).
    script = """
from threadpoolctl import threadpool_limits
from rmr_sklearn._parallel import blas_threads, single_threaded_blas
with threadpool_limits(limits=1, user_api="blas"):
    assert blas_threads() == 1
with threadpool_limits(limits=2, user_api="blas"):
    assert blas_threads() == 2
with single_threaded_blas():
    assert blas_threads() == 1
"""
    _in_a_fresh_process(script)


def _in_a_fresh_process(script, blas_threads=None):
    """Run ``script`` in a new Python, with ``blas_threads`` BLAS threads
    (None: as this process's environment says)."""
    env = dict(os.environ)
    if blas_threads is not None:
        env.update(
            OMP_NUM_THREADS=str(blas_threads), OPENBLAS_NUM_THREADS=str(blas_threads)
        )
    subprocess.run([sys.executable, "-c", script], check=True, env=env)


def test_a_users_later_limits_still_apply():
    # In a fresh process with two BLAS threads: after our limit has come and
    # gone, the user's own threadpool_limits from the main thread take effect
    # (with the control thread kept alive, OpenBLAS ignored them: its count
    # stayed at 2 inside the user's limit of 1).
    script = """
import threadpoolctl
from threadpoolctl import threadpool_limits
from rmr_sklearn._parallel import blas_threads, single_threaded_blas
if blas_threads() < 2:
    raise SystemExit(0)  # one core: nothing to tell apart
with single_threaded_blas():
    assert blas_threads() == 1
assert blas_threads() == 2
with threadpool_limits(limits=1, user_api="blas"):
    assert blas_threads() == 1, threadpoolctl.threadpool_info()
    with single_threaded_blas():
        assert blas_threads() == 1
    assert blas_threads() == 1
assert blas_threads() == 2
"""
    _in_a_fresh_process(script, blas_threads=2)


def test_the_limit_covers_scipys_blas():
    # In a fresh process: the module that limits BLAS is imported first, and
    # the libraries are found before anything else imports scipy.linalg.
    script = """
from threadpoolctl import threadpool_info
from rmr_sklearn._parallel import blas_threads, single_threaded_blas
blas_threads()
with single_threaded_blas():
    counts = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
assert len(counts) >= 2 and counts == [1] * len(counts), threadpool_info()
"""
    _in_a_fresh_process(script, blas_threads=2)
