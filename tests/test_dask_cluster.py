"""Results identical whatever the executor: in this process, local worker processes, and a Dask
scheduler with workers in separate processes started from the command line, as users run them.

The cause of the difference once measured between a local run and a real Dask cluster (4e-4
relative in a cffsir MSE): OpenBLAS ran with one thread per core in local processes and with one
thread in Dask workers (their nanny sets ``OPENBLAS_NUM_THREADS=1``), and a multithreaded BLAS
splits its reductions differently. Every cell now runs with one BLAS/OpenMP thread
(``testbench.campaign.cells.numeric_threads``), recorded in its status.json.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest
from tiny_campaign import TINY_CELLS, write_tiny_campaign

from testbench.campaign import load_config, run_campaign
from testbench.campaign.cells import numeric_threads

ROOT = Path(__file__).resolve().parents[1]


def test_a_cell_runs_with_one_numeric_thread_and_the_process_keeps_its_own():
    from threadpoolctl import threadpool_info, threadpool_limits

    with threadpool_limits(limits=2):  # as a local process on a 2-core machine has
        with numeric_threads(1) as inside:
            assert inside and set(inside.values()) == {1}
            assert {p["num_threads"] for p in threadpool_info()} == {1}
        assert {p["num_threads"] for p in threadpool_info()} == {2}  # restored


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def dask_cli_cluster(tmp_path):
    """``dask scheduler`` and two ``dask worker`` processes (default threads: one per core), as a
    user starts them; their address; every process is stopped afterwards."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            env=env,
            cwd=tmp_path,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        time.sleep(2)
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [sys.executable, "-m", "dask", "worker", address, "--no-dashboard"],
                    env=env,
                    cwd=tmp_path,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
            assert {w["nthreads"] for w in client.scheduler_info()["workers"].values()} == {os.cpu_count()}
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.mark.slow
def test_a_dask_cluster_in_separate_processes_equals_this_process(tmp_path, dask_cli_cluster):
    cfg = load_config(write_tiny_campaign(tmp_path))
    inline = run_campaign(cfg, reports_dir=tmp_path / "inline", jobs=1, progress=False)
    dask = run_campaign(cfg, reports_dir=tmp_path / "dask", scheduler=dask_cli_cluster, progress=False)
    assert json.loads((dask / "metadata.json").read_text())["executor"]["kind"] == "dask"
    for cell in TINY_CELLS:
        for run in (inline, dask):
            st = json.loads((run / "cells" / cell / "status.json").read_text())
            assert st["state"] == "done" and set(st["numeric_threads"].values()) == {1}, (run, cell)
        pd.testing.assert_frame_equal(
            pd.read_parquet(inline / "cells" / cell / "traces.parquet"),
            pd.read_parquet(dask / "cells" / cell / "traces.parquet"),
            check_exact=True,
        )
    pd.testing.assert_frame_equal(
        pd.read_parquet(inline / "metrics.parquet"), pd.read_parquet(dask / "metrics.parquet"), check_exact=True
    )
    assert (inline / "metrics.csv").read_bytes() == (dask / "metrics.csv").read_bytes()


_TWO_CELLS = threading.Barrier(2)


def _cell_meeting_another(k: int) -> int:
    """A task that finishes only when a second one runs at the same time (in this process)."""
    _TWO_CELLS.wait(timeout=20)
    return threading.get_ident()


def test_a_multi_threaded_dask_worker_runs_two_cells_at_once():
    """Cells are safe on threads of one process (issue 22: tests/test_plant_threads.py,
    tests/test_cells_on_threads.py), so a worker with two threads runs two at once (with the
    per-process cell lock of before, the second waited for the first and the meeting timed
    out)."""
    from distributed import LocalCluster

    from testbench.campaign.executors import DaskExecutor

    _TWO_CELLS.reset()
    with LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None, protocol="tcp", host="127.0.0.1"
    ) as cluster:
        executor = DaskExecutor(cluster.scheduler_address)
        try:
            futures = [executor.submit(_cell_meeting_another, k) for k in range(2)]
            threads = [f.result(timeout=60) for f in futures]
        finally:
            executor.shutdown()
    assert len(set(threads)) == 2
