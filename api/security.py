"""Access control and request-size limits, as one ASGI middleware in front of every route.

- With ``GELSWEEP_API_TOKEN`` set, every write (any method but GET/HEAD/OPTIONS: submit,
  cancel, the pages' forms) needs ``Authorization: Bearer <token>``; reads need it too with
  ``GELSWEEP_READ_REQUIRES_TOKEN=true``. ``GET /health`` stays open (liveness probes).
  The comparison is constant-time (``hmac.compare_digest``). Refusals are 401 with
  ``WWW-Authenticate: Bearer`` and a JSON ``detail`` saying what was wrong.
- A request body over ``GELSWEEP_MAX_BODY_BYTES`` is refused with 413, from its
  Content-Length before it is read, or while it is read (chunked uploads): the route never
  sees it.
"""

from __future__ import annotations

import hmac
import json
from collections.abc import Sequence

from .settings import Settings

READ_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
OPEN_PATHS = frozenset({"/health"})


def configured_token(settings: Settings) -> str | None:
    """The API token, or None when access control is off (unset or empty)."""
    t = settings.api_token.get_secret_value() if settings.api_token is not None else ""
    return t or None


def bearer_token(headers: list[tuple[bytes, bytes]]) -> bytes | None:
    """The raw token of an ``Authorization: Bearer`` header; b"" for another scheme; None without the header."""
    for k, v in headers:
        if k.lower() == b"authorization":
            scheme, _, value = v.strip().partition(b" ")
            return value.strip() if scheme.lower() == b"bearer" else b""
    return None


async def _send_json(send, status: int, detail: str, extra: Sequence[tuple[bytes, bytes]] = ()) -> None:
    body = json.dumps({"detail": detail}).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()), *extra],
        }
    )
    await send({"type": "http.response.body", "body": body})


class AccessControl:
    def __init__(self, app, settings: Settings, methods=None):
        self.app = app
        self.methods = methods  # scope → the methods its path serves; others go on to the router's 405/404
        self.token = configured_token(settings)
        self.token_bytes = self.token.encode() if self.token else b""
        self.reads_closed = settings.read_requires_token
        self.max_body = settings.max_body_bytes

    def _refusal(self, scope) -> str | None:
        """Why this request may not proceed (401), or None."""
        if self.token is None:
            return None
        method = scope.get("method", "GET").upper()
        if method in READ_METHODS and (not self.reads_closed or scope.get("path") in OPEN_PATHS):
            return None
        if self.methods is not None and method not in self.methods(scope):
            return None  # nothing is served there for this method: the answer is a 405 (or 404), token or not
        given = bearer_token(scope.get("headers", []))
        what = "writes" if method not in READ_METHODS else "this server's reads"
        if given is None:
            return f"{what} need an API token: send 'Authorization: Bearer <token>' (GELSWEEP_API_TOKEN)"
        if given == b"":
            return "the Authorization header must be 'Bearer <token>'"
        if not hmac.compare_digest(given, self.token_bytes):  # constant-time (for equal lengths)
            return "invalid API token"
        return None

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        why = self._refusal(scope)
        if why is not None:
            return await _send_json(send, 401, why, [(b"www-authenticate", b'Bearer realm="gelsweep"')])
        too_big = f"request body over {self.max_body} bytes (GELSWEEP_MAX_BODY_BYTES)"
        for k, v in scope.get("headers", []):
            if k.lower() == b"content-length":
                try:
                    declared = int(v)
                except ValueError:
                    return await _send_json(send, 400, "invalid Content-Length")
                if declared > self.max_body:
                    return await _send_json(send, 413, too_big)
        # read the body here (bounded), then replay it to the app
        chunks, size = [], 0
        if scope.get("method", "GET").upper() not in ("GET", "HEAD"):
            while True:
                message = await receive()
                if message["type"] != "http.request":  # client went away
                    return
                chunk = message.get("body", b"")
                size += len(chunk)
                if size > self.max_body:
                    return await _send_json(send, 413, too_big)
                chunks.append(chunk)
                if not message.get("more_body", False):
                    break
        body, replayed = b"".join(chunks), False

        async def replay():
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)
