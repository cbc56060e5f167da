"""Cells on several threads of one process (a multi-threaded Dask worker): what the process
shares between them stays as one cell alone would have it (issue 22)."""

from __future__ import annotations

import threading

import pytest

from testbench.campaign.cells import numeric_threads


def _pool_threads() -> set[int]:
    from threadpoolctl import threadpool_info

    return {int(p["num_threads"]) for p in threadpool_info()}


def test_the_numeric_limit_holds_until_the_last_block_on_any_thread_ends():
    """Block A (another thread) starts first and ends first, while block B still runs: B keeps
    one numeric thread (before, A's end gave the process its own count back under B)."""
    own = _pool_threads()
    if own in (set(), {1}):
        pytest.skip(f"the numeric libraries of this process run {own or 'no'} thread pools: nothing to limit")
    a_inside, b_inside, a_done = threading.Event(), threading.Event(), threading.Event()

    def block_a() -> None:
        with numeric_threads(1):
            a_inside.set()
            b_inside.wait(10)
        a_done.set()

    a = threading.Thread(target=block_a)
    a.start()
    assert a_inside.wait(10)
    with numeric_threads(1) as inside:
        assert set(inside.values()) == {1}
        b_inside.set()
        assert a_done.wait(10)
        assert _pool_threads() == {1}, "block A's end lifted the limit under block B"
    a.join()
    assert _pool_threads() == own  # the last block's end gives the process its count back


def test_a_block_asking_for_another_limit_than_the_running_one_is_refused():
    with numeric_threads(1):
        with pytest.raises(ValueError, match=r"numeric_threads\(2\) inside numeric_threads\(1\)"):
            with numeric_threads(2):
                pass
    with numeric_threads(2):  # none running: any limit
        pass
