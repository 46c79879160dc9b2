"""The HTTP server's configuration: uvicorn with a deadline on request headers and a keep-alive limit.

uvicorn closes an idle keep-alive connection after ``timeout_keep_alive`` but has no limit on
how long a client may take to send a request's headers: a socket that sent half its headers
stayed open for good (100 such sockets were all still open after 70 s, a slow-loris attack's
way of holding every connection). :class:`HeaderDeadline` is uvicorn's h11 protocol with a
deadline per request, counted from the connection (or, on keep-alive, from the next request's
first byte) to its last header line; past it the connection is closed. The deadline is not
extended by data that trickles in, so one byte every few seconds does not keep it open.
"""

from __future__ import annotations

import asyncio

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol


class HeaderDeadline(H11Protocol):
    header_timeout_s: float = 10.0

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        self._header_timer: asyncio.TimerHandle | None = None
        super().connection_made(transport)
        self._watch_headers()

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        self._watch_headers()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        # an idle keep-alive connection is the keep-alive timer's; a pipelined request already
        # buffered is watched again here
        if self.conn.trailing_data[0]:
            self._watch_headers()

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_header_timer()
        super().connection_lost(exc)

    def _watch_headers(self) -> None:
        """Arm the deadline while a request's headers are incomplete, disarm it once they are in."""
        # h11 leaves the client's state IDLE until a request line and all its headers are parsed
        waiting = self.conn.their_state == h11.IDLE and (self.cycle is None or self.cycle.response_complete)
        if waiting and self._header_timer is None and not self.transport.is_closing():
            self._header_timer = self.loop.call_later(self.header_timeout_s, self._headers_too_slow)
        elif not waiting:
            self._cancel_header_timer()

    def _cancel_header_timer(self) -> None:
        timer = getattr(self, "_header_timer", None)
        if timer is not None:
            timer.cancel()
            self._header_timer = None

    def _headers_too_slow(self) -> None:
        self._header_timer = None
        if not self.transport.is_closing():
            self.logger.info("closed a connection whose request headers took over %g s", self.header_timeout_s)
            self.transport.close()


def protocol(header_timeout_s: float) -> type[HeaderDeadline]:
    """The protocol class with this header deadline [s] (uvicorn instantiates it per connection)."""
    return type("HeaderDeadline", (HeaderDeadline,), {"header_timeout_s": float(header_timeout_s)})


def config(app, settings, host: str, port: int, **more):
    """The uvicorn Config of ``gelsweep serve``: the header deadline and keep-alive limit of ``settings``."""
    import uvicorn

    return uvicorn.Config(
        app,
        host=host,
        port=port,
        http=protocol(settings.header_timeout_s),
        timeout_keep_alive=settings.keep_alive_s,
        **more,
    )
