"""ASGI middleware: request ids with one JSON log line per request, the request-body size limit, the refusal
of NUL characters in API requests, security headers on every response, the limit on failed dashboard
logins per client address, and the answer to a database that cannot be used."""

from __future__ import annotations

import json
import logging
import re
import time
import uuid
from urllib.parse import parse_qsl

from sqlalchemy.exc import OperationalError

from app.db.engine import database_unusable

log = logging.getLogger("irmkg.access")
errors_log = logging.getLogger("irmkg.api")
QUIET_PATHS = frozenset({"/metrics"})  # scraped every few seconds: its latency is in the metrics, not the log
# An idle sim worker asks for a job every second and is told there is none (204): those polls are logged at
# DEBUG, so the request log holds what happened rather than one line per worker per second.
IDLE_POLL = ("/v1/jobs/claim", 204)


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
                level = logging.DEBUG if (scope["path"], status[0]) == IDLE_POLL else logging.INFO
                log.log(level, json.dumps({"request_id": rid, "method": scope["method"], "path": scope["path"],
                                     "status": status[0], "ms": round((time.perf_counter() - start) * 1000, 2)}))


async def send_problem(send, scope, status: int, code: str, detail: str, errors: list[str] | None = None,
                       headers: list[tuple[bytes, bytes]] | None = None) -> None:
    """Answer with a problem+json body from ASGI middleware (outside FastAPI's exception handlers)."""
    body = json.dumps({"type": "about:blank", "title": code.replace("_", " "), "status": status, "code": code,
                       "detail": detail, "errors": errors or [], "request_id": scope.get("state", {}).get("request_id")}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/problem+json"), (b"content-length", str(len(body)).encode()),
                            *(headers or [])]})
    await send({"type": "http.response.body", "body": body})


class DatabaseUnusable:
    """Answers a database error raised anywhere inside it — a route, or the idempotency layer's own reads and
    writes — as a problem, if no answer has begun: 503 with Retry-After when the database's state is the cause
    and passes (its disk is full, it is locked, restarting or unreachable), else 500, logged."""

    def __init__(self, app) -> None:
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        started = [False]

        async def tracked(message):
            if message["type"] == "http.response.start":
                started[0] = True
            await send(message)

        try:
            await self.app(scope, receive, tracked)
        except OperationalError as exc:
            if started[0]:
                raise
            unusable = database_unusable(exc)
            if unusable is None:
                errors_log.exception("database error")
                return await send_problem(send, scope, 500, "internal_error",
                                          "the service failed to answer; the error is logged")
            code, detail, retry_s = unusable
            errors_log.error("%s: %s", code, str(exc.orig).strip()[:300])  # the database's state, not a bug
            await send_problem(send, scope, 503, code, detail, headers=[(b"retry-after", str(retry_s).encode())])


async def read_body(receive) -> bytes:
    """A request's whole body, from its ASGI messages (what arrived before a disconnect)."""
    parts = []
    while True:
        message = await receive()
        if message["type"] != "http.request":
            break
        parts.append(message.get("body", b""))
        if not message.get("more_body", False):
            break
    return b"".join(parts)


def replayed(body: bytes, receive):
    """An ASGI `receive` that hands the app `body`, already read, then passes on what comes after it."""
    sent = [False]

    async def replay():
        if not sent[0]:
            sent[0] = True
            return {"type": "http.request", "body": body, "more_body": False}
        return await receive()

    return replay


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
            if too_big[0]:
                # The app caught the limit while reading (FastAPI turns any error there into "400: error
                # parsing the body") and answers on its own: the caller gets the 413 instead.
                if message["type"] == "http.response.start" and not started[0]:
                    started[0] = True
                    await self._reject(send, scope)
                return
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


# A NUL character as a JSON body carries it: `\u0000` after an even number of backslashes (after an odd number
# the backslash before `u` is itself escaped, and the text is a backslash and "u0000").
_JSON_NUL = re.compile(rb"(?<!\\)(?:\\\\)*\\u0000")
_TEXT_BODIES = (b"application/json", b"text/tab-separated-values", b"text/csv")


def _utf8(data: bytes) -> bool:
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return True


class NoNul:
    """Answers 422 (`invalid_text`) to an API request (`/v1/…`) whose path, query or text body (JSON, TSV, CSV)
    holds a NUL character (U+0000), naming where, before any route sees it. No text the service keeps may hold
    one: PostgreSQL refuses it in every text and JSON column, and SQLite would store what PostgreSQL refuses, so
    the same request is refused the same way on both, and nothing is written."""

    def __init__(self, app) -> None:
        self.app = app

    @staticmethod
    async def _refuse(send, scope, where: str) -> None:
        await send_problem(send, scope, 422, "invalid_text", f"{where} holds a NUL character (U+0000), which no "
                           "text the service stores may hold", [f"{where}: holds a NUL character"])

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or not scope["path"].startswith("/v1/"):
            return await self.app(scope, receive, send)
        if "\x00" in scope["path"]:
            return await self._refuse(send, scope, "the path")
        query = scope.get("query_string") or b""
        if b"%00" in query or b"\x00" in query:
            name = next((k for k, v in parse_qsl(query.decode("latin-1"), keep_blank_values=True)
                         if "\x00" in k + v), "?")
            return await self._refuse(send, scope, f"the query parameter `{name}`")
        kind = dict(scope.get("headers") or []).get(b"content-type", b"").split(b";")[0].strip().lower()
        if scope["method"] not in ("POST", "PUT", "PATCH") or kind not in _TEXT_BODIES:
            return await self.app(scope, receive, send)
        body = await read_body(receive)  # whole: BodyLimit, outside, bounds it
        at = body.find(b"\x00")
        if at >= 0 and not _utf8(body):
            at = -1  # not text at all (UTF-16, say): the route's own answer names that
        if kind == b"application/json" and (m := _JSON_NUL.search(body)) and (at < 0 or m.end() - 6 < at):
            at = m.end() - 6
        if at >= 0:
            return await self._refuse(send, scope, f"the body (at byte {at})")
        await self.app(scope, replayed(body, receive), send)


# Every answer: no MIME sniffing, no framing by other sites, no URLs leaked in Referer. Routes that set their
# own (the dashboard's pages: a full Content-Security-Policy) keep theirs.
SECURITY_HEADERS = ((b"x-content-type-options", b"nosniff"), (b"x-frame-options", b"DENY"),
                    (b"content-security-policy", b"frame-ancestors 'none'"), (b"referrer-policy", b"no-referrer"))


class SecurityHeaders:
    """Adds SECURITY_HEADERS where a response lacks them, and `Secure` to its cookies when `cookie_secure` is
    true (behind a TLS proxy the service cannot see)."""

    def __init__(self, app, cookie_secure: bool | None = None) -> None:
        self.app, self.cookie_secure = app, cookie_secure

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)

        async def send_with_headers(message):
            if message["type"] == "http.response.start":
                headers = list(message.get("headers") or [])
                present = {name.lower() for name, _ in headers}
                headers += [(name, value) for name, value in SECURITY_HEADERS if name not in present]
                if self.cookie_secure:
                    headers = [(name, value + b"; Secure") if name.lower() == b"set-cookie" and
                               b"secure" not in value.lower() else (name, value) for name, value in headers]
                message["headers"] = headers
            await send(message)

        await self.app(scope, receive, send_with_headers)


class LoginGuard:
    """Counts failed dashboard logins (401 from POST /dashboard/login) per client address; an address over
    the limit gets 429 with Retry-After before its key is even checked."""

    PATH = "/dashboard/login"

    def __init__(self, app, max_failures: int, window_s: float) -> None:
        from app.auth.ratelimit import FailureLimiter

        self.app, self.limiter = app, FailureLimiter(max_failures, window_s)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["method"] != "POST" or scope["path"] != self.PATH:
            return await self.app(scope, receive, send)
        address = (scope.get("client") or ("unknown",))[0]
        wait = self.limiter.wait(address)
        if wait > 0:
            return await self._refuse(send, wait)
        status = [0]

        async def watching_send(message):
            if message["type"] == "http.response.start":
                status[0] = message["status"]
            await send(message)

        await self.app(scope, receive, watching_send)
        if status[0] == 401:
            self.limiter.failed(address)

    async def _refuse(self, send, wait: float) -> None:
        from app.api.routers.dashboard import PAGE_HEADERS, PREFIX
        from app.auth.ratelimit import retry_after_header
        from app.dashboard.render import render

        retry = retry_after_header(wait)
        body = render("login.html", error=f"too many failed logins from this address; try again in {retry} s",
                      next=PREFIX, viewer=None).encode()
        headers = [(b"content-type", b"text/html; charset=utf-8"), (b"content-length", str(len(body)).encode()),
                   (b"retry-after", retry.encode()),
                   *((name.lower().encode(), value.encode()) for name, value in PAGE_HEADERS.items())]
        await send({"type": "http.response.start", "status": 429, "headers": headers})
        await send({"type": "http.response.body", "body": body})
