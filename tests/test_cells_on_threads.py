"""Cells on several threads of one process (a multi-threaded Dask worker): what the process
shares between them stays as one cell alone would have it (issue 22)."""

from __future__ import annotations

import threading

import pytest

from testbench.campaign.cells import numeric_threads


def _pool_threads() -> set[int]:
    from threadpoolctl import threadpool_info

    return {int(p["num_threads"]) for p in threadpool_info()}


class _RecordingLimits:
    """Stands in for ``threadpoolctl.threadpool_limits``: records when a limit is set and lifted."""

    events: list[tuple[str, int]] = []

    def __init__(self, limits: int) -> None:
        self.limits = limits
        self.events.append(("set", limits))

    def restore_original_limits(self) -> None:
        self.events.append(("lifted", self.limits))


def test_the_first_block_sets_the_limit_and_the_last_lifts_it(monkeypatch):
    """The bookkeeping alone, whatever the numeric libraries do with a limit set off the main
    thread: A (another thread) starts first and ends first while B runs; the limit is set once,
    at A's start, and lifted once, at B's end (before, A's end lifted it under B)."""
    import threadpoolctl

    _RecordingLimits.events = []
    monkeypatch.setattr(threadpoolctl, "threadpool_limits", _RecordingLimits)
    a_inside, b_inside, a_done = threading.Event(), threading.Event(), threading.Event()

    def block_a() -> None:
        try:
            with numeric_threads(1):
                a_inside.set()
                b_inside.wait(10)
        finally:
            a_done.set()

    a = threading.Thread(target=block_a)
    a.start()
    try:
        assert a_inside.wait(10)
        with numeric_threads(1):
            b_inside.set()
            assert a_done.wait(10)
            assert _RecordingLimits.events == [("set", 1)], "block A's end lifted the limit under block B"
    finally:
        b_inside.set()
        a.join()
    assert _RecordingLimits.events == [("set", 1), ("lifted", 1)]


def _limit_set_off_the_main_thread_applies() -> bool:
    """Whether a limit set on another thread shows in the pools (OpenBLAS 0.3.30/0.3.31 here:
    not once scipy's and numpy's copies are both loaded; a Dask nanny sets
    OPENBLAS_NUM_THREADS=1 for its workers instead)."""
    from threadpoolctl import threadpool_limits

    seen: list[set[int]] = []

    def probe() -> None:
        limiter = threadpool_limits(limits=1)
        seen.append(_pool_threads())
        limiter.restore_original_limits()

    t = threading.Thread(target=probe)
    t.start()
    t.join()
    return seen == [{1}]


def test_the_numeric_limit_holds_until_the_last_block_on_any_thread_ends():
    """Block A (another thread) starts first and ends first, while block B still runs: B keeps
    one numeric thread (before, A's end gave the process its own count back under B)."""
    own = _pool_threads()
    if own in (set(), {1}):
        pytest.skip(f"the numeric libraries of this process run {own or 'no'} thread pools: nothing to limit")
    if not _limit_set_off_the_main_thread_applies():
        pytest.skip("a limit set off the main thread does not apply to these numeric libraries")
    a_inside, b_inside, a_done = threading.Event(), threading.Event(), threading.Event()

    def block_a() -> None:
        with numeric_threads(1):
            a_inside.set()
            b_inside.wait(10)
        a_done.set()

    a = threading.Thread(target=block_a)
    a.start()
    try:
        assert a_inside.wait(10)
        with numeric_threads(1) as inside:
            assert set(inside.values()) == {1}
            b_inside.set()
            assert a_done.wait(10)
            assert _pool_threads() == {1}, "block A's end lifted the limit under block B"
    finally:
        b_inside.set()
        a.join()
    assert _pool_threads() == own  # the last block's end gives the process its count back


def test_a_block_asking_for_another_limit_than_the_running_one_is_refused():
    with numeric_threads(1):
        with pytest.raises(ValueError, match=r"numeric_threads\(2\) inside numeric_threads\(1\)"):
            with numeric_threads(2):
                pass
    with numeric_threads(2):  # none running: any limit
        pass
