"""Fault injection, ``--scheduler`` pointing at a peer that is not a Dask scheduler (servers
on 127.0.0.1 only).

An HTTP server (it waits for a request) made the run wait silently for over a minute; a peer
that greets with something else made the client allocate what its first 8 bytes said
("MemoryError: Unable to allocate 3.07 EiB", an internal error, a traceback from
``Client.__del__``). Now either is a user error naming the address, within the greeting time.
"""

from __future__ import annotations

import http.server
import socket
import threading
import time
from collections.abc import Iterator

import pytest

from testbench import cli
from testbench.campaign import executors as executors_mod


@pytest.fixture
def http_server() -> Iterator[str]:
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


def _greeting_server(greeting: bytes) -> tuple[str, socket.socket]:
    """A server on 127.0.0.1 that sends ``greeting`` to each connection, then closes it."""
    sock = socket.create_server(("127.0.0.1", 0))

    def serve() -> None:
        while True:
            try:
                conn, _ = sock.accept()
            except OSError:
                return
            with conn:
                conn.sendall(greeting)
                time.sleep(0.2)

    threading.Thread(target=serve, daemon=True).start()
    return f"tcp://127.0.0.1:{sock.getsockname()[1]}", sock


def _run(address: str, capsys) -> tuple[int, str, float]:
    capsys.readouterr()
    t0 = time.monotonic()
    code = cli.main(["run", "--quick", "--no-progress", "--scheduler", address])
    return code, capsys.readouterr().err, time.monotonic() - t0


def test_an_http_server_is_not_a_scheduler(http_server, monkeypatch, capsys):
    monkeypatch.setattr(executors_mod, "GREETING_TIMEOUT_S", 1.0)
    code, err, took = _run(http_server, capsys)
    assert code == 2 and took < 15, (code, err, took)  # was: silent for over 60 s
    assert err.strip() == (
        f"fxbench run: error: --scheduler {http_server!r} is not a Dask "
        "scheduler (it sent nothing within 1 s; a Dask scheduler greets at "
        "once); expected the address of 'dask scheduler', e.g. "
        "tcp://127.0.0.1:8786"
    )


@pytest.mark.parametrize("greeting", [b"SSH-2.0-OpenSSH_9.2p1\r\n", b"HTTP/1.0 400 Bad request\r\n\r\n"])
def test_a_peer_that_greets_otherwise_is_not_a_scheduler(greeting, capsys):
    address, sock = _greeting_server(greeting)
    try:
        code, err, _ = _run(address, capsys)
    finally:
        sock.close()
    assert code == 2, err  # was: exit 3, MemoryError: Unable to allocate 3.07 EiB
    assert "Traceback" not in err and "MemoryError" not in err and len(err.strip().splitlines()) == 1
    assert err.startswith(
        f"fxbench run: error: --scheduler {address!r} is not a Dask scheduler "
        f"(it answered {greeting[:16]!r}, not Dask's protocol)"
    )


def test_a_peer_that_closes_at_once_is_not_a_scheduler(capsys):
    address, sock = _greeting_server(b"")
    try:
        code, err, _ = _run(address, capsys)
    finally:
        sock.close()
    assert code == 2 and "is not a Dask scheduler (it sent b'' and closed the connection" in err, err


def test_a_real_scheduler_passes_the_probe():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=0, processes=False, dashboard_address=None, protocol="tcp", host="127.0.0.1"
    ) as cluster:
        executors_mod.probe_scheduler(cluster.scheduler_address, timeout=5.0)
