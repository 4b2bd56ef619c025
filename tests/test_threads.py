"""Claims about the BLAS thread limit (contractive_mpc.threads). No timing here: benchmarks/bench_threads.py."""

from __future__ import annotations

import threading

import numpy as np
import pytest
import threadpoolctl

from contractive_mpc import threads
from contractive_mpc.errors import InvalidInputError


def _counts() -> dict[str, int]:
    """Thread counts of the libraries that can run threads (the ones the module changes)."""
    return {lib.filepath: lib.get_num_threads() for lib in threads.blas_libraries()
            if getattr(lib, "threading_layer", None) != "disabled"}


@pytest.fixture
def two_threads():
    """Every threaded BLAS at 2 threads (observable even on a one-core machine), restored afterwards."""
    np.ones((2, 2)) @ np.ones((2, 2))  # numpy's BLAS is loaded
    threads.blas_libraries(refresh=True)
    if not _counts():
        pytest.skip("no BLAS library with threads in this process")
    with threadpoolctl.threadpool_limits(2, user_api="blas"):
        assert set(_counts().values()) == {2}
        yield
    threads.restore_blas_threads()


def test_single_blas_thread_limits_every_library_inside_and_restores_after(two_threads):
    with threads.single_blas_thread():
        assert set(_counts().values()) == {1}
    assert set(_counts().values()) == {2}


def test_single_blas_thread_is_reentrant_and_restores_on_an_exception(two_threads):
    with pytest.raises(RuntimeError, match="inside"):
        with threads.single_blas_thread():
            with threads.single_blas_thread():
                assert set(_counts().values()) == {1}
            assert set(_counts().values()) == {1}  # the inner block does not restore
            raise RuntimeError("inside")
    assert set(_counts().values()) == {2}


def test_pin_blas_threads_holds_until_restore_and_blocks_do_nothing_meanwhile(two_threads):
    threads.pin_blas_threads()
    assert set(_counts().values()) == {1}
    with threads.single_blas_thread():
        assert set(_counts().values()) == {1}
    assert set(_counts().values()) == {1}  # the block did not undo the pin
    threads.restore_blas_threads()
    assert set(_counts().values()) == {2}


def test_a_pin_set_inside_a_block_outlives_the_block_and_restores_the_counts_from_before(two_threads):
    with threads.single_blas_thread():
        threads.pin_blas_threads()
    assert set(_counts().values()) == {1}
    threads.restore_blas_threads()
    assert set(_counts().values()) == {2}


def test_a_block_in_another_python_thread_limits_the_shared_pool(two_threads):
    seen = []

    def work():
        with threads.single_blas_thread():
            seen.append(set(_counts().values()))

    t = threading.Thread(target=work)
    t.start()
    t.join()
    assert seen == [{1}]
    assert set(_counts().values()) == {2}


@pytest.mark.parametrize("n", [0, -1, 1.5, "1", True, None])
def test_pin_blas_threads_refuses_a_count_that_is_not_a_positive_integer(n):
    with pytest.raises(InvalidInputError, match="^n: expected an integer >= 1"):
        threads.pin_blas_threads(n)


def test_blas_threads_reports_each_library_by_path():
    counts = threads.blas_threads()
    assert all(isinstance(path, str) and (n is None or n >= 1) for path, n in counts.items())
