"""The request guard: bearer-token authentication and the body size limit, as ASGI middleware
(so an unauthenticated or oversized request is refused before its body is read).

Public without a token: ``/healthz``, and the files that carry no data and are the same for
everyone: the web page (``/``, ``/static/*``) and the API description (``/docs``,
``/openapi.json``). Everything else, every ``/v1/`` endpoint and any unknown path, needs
``Authorization: Bearer <token>``, compared in constant time (``hmac.compare_digest``).
"""

from __future__ import annotations

import hmac
import json
from pathlib import Path
from typing import TYPE_CHECKING

from planner.errors import InputError

if TYPE_CHECKING:  # the ASGI types FastAPI and its middleware are written against
    from starlette.types import ASGIApp, Message, Receive, Scope, Send

__all__ = ["Guard", "read_token_file"]

PUBLIC_PATHS = frozenset({"/healthz", "/", "/docs", "/docs/oauth2-redirect", "/openapi.json"})
PUBLIC_PREFIXES = ("/static/",)


def read_token_file(path: Path) -> str:
    """The token in ``path`` (surrounding whitespace removed).

    Raises:
        InputError: unreadable, empty, or shorter than 16 characters.
    """
    try:
        token = Path(path).read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"--token-file {path}: cannot read it ({type(exc).__name__})") from None
    if len(token) < 16:
        raise InputError(
            f"--token-file {path}: the token must be at least 16 characters",
            'make one with: python -c "import secrets; print(secrets.token_urlsafe(32))" > F',
        )
    return token


async def _answer(
    send: Send, status: int, message: str, headers: list[tuple[bytes, bytes]]
) -> None:
    body = json.dumps({"error": message, "status": status}).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                *headers,
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


class Guard:
    """Refuses requests without the token (401) and bodies over ``max_body_bytes`` (413)."""

    def __init__(self, app: ASGIApp, token: str | None, max_body_bytes: int) -> None:
        self.app = app
        self._expected = None if token is None else f"Bearer {token}".encode()
        self.max_body_bytes = max_body_bytes

    def _authorised(self, scope: Scope) -> bool:
        if self._expected is None:
            return True
        path = str(scope.get("path", ""))
        if path in PUBLIC_PATHS or path.startswith(PUBLIC_PREFIXES):
            return True
        given = b""
        for k, v in scope.get("headers", []):
            if k == b"authorization":
                given = bytes(v)
                break
        return hmac.compare_digest(given, self._expected)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        if not self._authorised(scope):
            await _answer(
                send,
                401,
                "missing or wrong bearer token: send 'Authorization: Bearer <token>' (the "
                "content of the server's --token-file)",
                [(b"www-authenticate", b'Bearer realm="planner"')],
            )
            return
        limit = self.max_body_bytes
        too_big = (
            f"request body larger than the server's limit of {limit} bytes "
            f"({limit / 1e6:g} MB): put large files (a DEM) in the data root and give their paths"
        )
        for k, v in scope.get("headers", []):
            if k == b"content-length":
                try:
                    declared = int(v)
                except ValueError:
                    await _answer(send, 400, "malformed Content-Length", [])
                    return
                if declared > limit:
                    await _answer(send, 413, too_big, [(b"connection", b"close")])
                    return
        if scope.get("method") not in ("POST", "PUT", "PATCH"):
            await self.app(scope, receive, send)
            return
        # read the whole body (it is bounded) so a chunked one is measured too
        chunks: list[bytes] = []
        size = 0
        while True:
            msg = await receive()
            if msg["type"] == "http.disconnect":
                return
            chunk = msg.get("body", b"")
            size += len(chunk)
            if size > limit:
                await _answer(send, 413, too_big, [(b"connection", b"close")])
                return
            chunks.append(chunk)
            if not msg.get("more_body", False):
                break
        body = b"".join(chunks)
        sent = False

        async def replay() -> Message:
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)
