"""The `Idempotency-Key` header on submissions (POST /v1/jobs, /v1/jobs:batch, /v1/sessions and
/v1/predictions:batch): the first request with a key runs and its response is stored; a retry with the
same key and the same request (a JSON body compared canonically: key order and whitespace do not matter)
gets that response replayed exactly (status, body, Location, plus `Idempotent-Replayed: true`); the same
key with a different request is refused (422 `idempotency_key_reused`); a duplicate that arrives while
the first still runs gets 409 `idempotency_in_progress`. An answer that means "not processed, retry"
(408, 425, 429 rate limited — with its Retry-After — and any 5xx) is passed on but not kept, so the retry
runs. Keys are scoped per API key and kept IRMKG_IDEMPOTENCY_TTL_S (24 h).

ASGI middleware, because it must see the raw body bytes and the finished response."""

from __future__ import annotations

from typing import Annotated

from fastapi import Header
from starlette.concurrency import run_in_threadpool

from app.api.deps import known_key, presented_key
from app.api.middleware import read_body, replayed, send_problem
from app.api.problems import STATUS
from app.errors import IrmkgError
from app.idempotency import service

PATHS = frozenset({"/v1/jobs", "/v1/jobs:batch", "/v1/sessions", "/v1/predictions:batch"})
KEPT_HEADERS = frozenset({"content-type", "location"})
RESPONSES = {409: {"description": "`idempotency_in_progress`: a request with this Idempotency-Key is still running"}}


async def idempotency_key(idempotency_key: Annotated[str | None, Header(
        max_length=255, description="Any unique string (e.g. a UUID) per logical request: a retry with the same key and "
                                    "body answers what the first request did, without doing it again (kept 24 h, per "
                                    "API key; JSON bodies compared canonically). The same key with another body is "
                                    "refused (422). An answer of 408, 425, 429 or 5xx is not kept: retrying with the "
                                    "same key runs the request.")] = None) -> None:
    """Documents the header in the OpenAPI spec; the middleware below does the work."""


class Idempotency:
    def __init__(self, app, paths: frozenset[str] = PATHS) -> None:
        self.app, self.paths = app, paths

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["method"] != "POST" or scope["path"] not in self.paths:
            return await self.app(scope, receive, send)
        headers = {k.decode("latin-1"): v.decode("latin-1") for k, v in scope.get("headers") or []}
        key = headers.get("idempotency-key")
        if key is None:
            return await self.app(scope, receive, send)
        key = key.strip()
        if not 1 <= len(key) <= 255 or not key.isprintable():
            return await send_problem(send, scope, 422, "invalid_request", "Idempotency-Key must be 1–255 printable characters")
        state = scope["app"].state
        presented = presented_key(headers.get("authorization"), headers.get("x-api-key"))
        caller = await run_in_threadpool(known_key, state, presented) if presented else None
        if caller is None:  # the route answers 401 itself
            return await self.app(scope, receive, send)
        body = await read_body(receive)
        query = scope.get("query_string", b"").decode("latin-1")
        canonical = service.canonical_body(headers.get("content-type"), body)
        digest = service.request_digest("POST", scope["path"], query, canonical, caller.id)
        raw = () if canonical == body else (service.request_digest("POST", scope["path"], query, body, caller.id),)
        settings = state.settings
        try:
            found = await run_in_threadpool(service.reserve, state.db, caller.id, key, digest,
                                            ttl_s=settings.idempotency_ttl_s, stale_s=settings.idempotency_stale_s,
                                            also=raw)
        except IrmkgError as exc:
            return await send_problem(send, scope, STATUS[exc.code], exc.code, exc.message)
        if isinstance(found, service.Stored):
            return await _replay(send, found)
        await self._run(scope, receive, send, body, state, found)

    async def _run(self, scope, receive, send, body: bytes, state, reservation: service.Reservation) -> None:
        start, chunks, stored = [None], [], [False]

        async def store_then_send(message):
            # The answer is held back until it is stored: a caller that got it and retries must get the replay.
            if message["type"] == "http.response.start":
                start[0] = message
                return
            if message["type"] != "http.response.body":
                return await send(message)
            chunks.append(message.get("body", b""))
            if message.get("more_body", False):
                return
            status = start[0]["status"]
            if service.stored_status(status):
                kept = [[k.decode("latin-1"), v.decode("latin-1")] for k, v in start[0].get("headers", [])
                        if k.decode("latin-1").lower() in KEPT_HEADERS]
                await run_in_threadpool(service.complete, state.db, reservation, status, kept, b"".join(chunks))
                stored[0] = True
            await send(start[0])
            await send({"type": "http.response.body", "body": b"".join(chunks)})

        try:
            await self.app(scope, replayed(body, receive), store_then_send)
        finally:
            if not stored[0]:  # failed, interrupted, 5xx or "retry": nothing to replay, the caller may try again
                await run_in_threadpool(service.release, state.db, reservation)


async def _replay(send, stored: service.Stored) -> None:
    headers = [(k.encode("latin-1"), v.encode("latin-1")) for k, v in stored.headers]
    headers += [(b"content-length", str(len(stored.body)).encode()), (b"idempotent-replayed", b"true")]
    await send({"type": "http.response.start", "status": stored.status, "headers": headers})
    await send({"type": "http.response.body", "body": stored.body})
