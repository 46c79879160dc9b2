"""The server closes a connection whose headers come too slowly, and an idle keep-alive connection.

A real uvicorn on 127.0.0.1 with the configuration of ``gelsweep serve`` (api/server.py) and short
timeouts; every wait is bounded.
"""

from __future__ import annotations

import socket
import threading
import time

import pytest

from gelsweep.api.main import create_app
from gelsweep.api.registry import Registry
from gelsweep.api.server import config

HEADER_S, KEEP_ALIVE_S = 1.0, 2


@pytest.fixture
def server(settings, fake):
    import uvicorn

    s = settings.model_copy(update={"header_timeout_s": HEADER_S, "keep_alive_s": KEEP_ALIVE_S})
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    srv = uvicorn.Server(config(create_app(s, Registry({"fake": fake})), s, "127.0.0.1", port, log_level="error"))
    t = threading.Thread(target=srv.run, daemon=True)
    t.start()
    t0 = time.monotonic()
    while not srv.started:
        assert time.monotonic() - t0 < 30, "uvicorn did not start"
        time.sleep(0.02)
    yield port
    srv.should_exit = True
    t.join(10)


def closed_after(sock: socket.socket, limit_s: float, trickle: bytes = b"") -> float | None:
    """Seconds until the server closes ``sock`` (None if still open after ``limit_s``); sends ``trickle``
    a byte at a time every 0.2 s meanwhile."""
    t0 = time.monotonic()
    sock.settimeout(0.2)
    k = 0
    while time.monotonic() - t0 < limit_s:
        try:
            if sock.recv(4096) == b"":
                return time.monotonic() - t0
        except TimeoutError:
            pass
        except ConnectionResetError:
            return time.monotonic() - t0
        if k < len(trickle):
            try:
                sock.send(trickle[k : k + 1])
            except (BrokenPipeError, ConnectionResetError):
                return time.monotonic() - t0
            k += 1
    return None


def test_a_socket_that_sends_part_of_its_headers_is_closed_within_the_header_timeout(server):
    socks = [socket.create_connection(("127.0.0.1", server), timeout=5) for _ in range(5)]
    try:
        for s in socks:
            s.sendall(b"GET /health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
        for s in socks:
            took = closed_after(s, HEADER_S + 3)
            assert took is not None and took <= HEADER_S + 1, took
    finally:
        for s in socks:
            s.close()


def test_a_trickle_of_header_bytes_does_not_extend_the_deadline(server):
    with socket.create_connection(("127.0.0.1", server), timeout=5) as s:
        took = closed_after(s, HEADER_S + 3, trickle=b"GET /health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: " + b"a" * 40)
        assert took is not None and took <= HEADER_S + 1, took


def test_a_complete_request_is_served_and_an_idle_keep_alive_connection_closed(server):
    with socket.create_connection(("127.0.0.1", server), timeout=5) as s:
        s.sendall(b"GET /health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        s.settimeout(5)
        assert s.recv(4096).startswith(b"HTTP/1.1 200")
        took = closed_after(s, KEEP_ALIVE_S + 3)
        assert took is not None and KEEP_ALIVE_S - 0.5 <= took <= KEEP_ALIVE_S + 1, took
