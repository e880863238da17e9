"""ASGI middleware: request ids with one JSON log line per request, and the request-body size limit."""

from __future__ import annotations

import json
import logging
import time
import uuid

log = logging.getLogger("irmkg.access")
QUIET_PATHS = frozenset({"/metrics"})  # scraped every few seconds: its latency is in the metrics, not the log


class RequestContext:
    """Gives each request an id (`X-Request-ID`, taken from the caller if it sent one) and logs it as JSON."""

    def __init__(self, app) -> None:
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        headers = dict(scope.get("headers") or [])
        rid = headers.get(b"x-request-id", b"").decode("latin-1")[:64] or uuid.uuid4().hex
        scope.setdefault("state", {})["request_id"] = rid
        start = time.perf_counter()
        status = [500]

        async def send_with_id(message):
            if message["type"] == "http.response.start":
                status[0] = message["status"]
                message.setdefault("headers", []).append((b"x-request-id", rid.encode()))
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        finally:
            if scope["path"] not in QUIET_PATHS:
                log.info(json.dumps({"request_id": rid, "method": scope["method"], "path": scope["path"],
                                     "status": status[0], "ms": round((time.perf_counter() - start) * 1000, 2)}))


async def send_problem(send, scope, status: int, code: str, detail: str, errors: list[str] | None = None) -> None:
    """Answer with a problem+json body from ASGI middleware (outside FastAPI's exception handlers)."""
    body = json.dumps({"type": "about:blank", "title": code.replace("_", " "), "status": status, "code": code,
                       "detail": detail, "errors": errors or [], "request_id": scope.get("state", {}).get("request_id")}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/problem+json"), (b"content-length", str(len(body)).encode())]})
    await send({"type": "http.response.body", "body": body})


class BodyLimit:
    """Answers 413 (problem+json) to bodies over `max_bytes`, by Content-Length or while streaming."""

    def __init__(self, app, max_bytes: int) -> None:
        self.app, self.max_bytes = app, max_bytes

    async def _reject(self, send, scope) -> None:
        await send_problem(send, scope, 413, "payload_too_large", f"the request body is over the {self.max_bytes} byte limit")

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        length = dict(scope.get("headers") or []).get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.max_bytes:
            return await self._reject(send, scope)
        seen = [0]
        too_big = [False]

        async def limited_receive():
            message = await receive()
            if message["type"] == "http.request":
                seen[0] += len(message.get("body", b""))
                if seen[0] > self.max_bytes:
                    too_big[0] = True
                    raise _TooLarge
            return message

        started = [False]

        async def tracking_send(message):
            if message["type"] == "http.response.start":
                started[0] = True
            await send(message)

        try:
            await self.app(scope, limited_receive, tracking_send)
        except _TooLarge:
            if not started[0]:
                await self._reject(send, scope)


class _TooLarge(Exception):
    pass
