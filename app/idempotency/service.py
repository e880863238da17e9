"""Idempotency keys: reserve before the request runs, store its response after, replay it on a retry.

The reservation is a row with a unique (API key, Idempotency-Key) pair written in an immediate
transaction, so of two concurrent duplicates exactly one runs; the other finds the reservation in
progress (409) or, once the first finished, its stored response. An answer that means "not processed,
try again" is not stored (`stored_status`: 408, 425, 429 and every 5xx): the reservation is released
and the caller's retry runs. A reservation whose request died without releasing it (the process was
killed) can be taken over after IRMKG_IDEMPOTENCY_STALE_S.

Two requests are the same when method, path, query, API key and body agree, a JSON body compared in a
canonical form (keys sorted, no whitespace), so a client that re-serialises it is not refused."""

from __future__ import annotations

import hashlib
import json
import secrets
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import delete, select, update
from sqlalchemy.exc import IntegrityError

from app.db.engine import Database
from app.db.models import IdempotencyKey, utcnow
from app.errors import IrmkgError
from app.jobs.service import as_utc


class KeyReused(IrmkgError):
    """The key was used with a different request (method, path, query, body or API key)."""

    code = "idempotency_key_reused"


class InProgress(IrmkgError):
    """The first request with this key has not finished yet."""

    code = "idempotency_in_progress"


@dataclass(frozen=True)
class Stored:
    """A response to replay."""

    status: int
    headers: list[list[str]]
    body: bytes


@dataclass(frozen=True)
class Reservation:
    row_id: int
    token: str


RETRY_STATUSES = frozenset({408, 425, 429})  # request timeout, too early, rate limited: nothing was done


def stored_status(status: int) -> bool:
    """Whether an answer with this status is kept for replay: not when it says "not processed, retry"."""
    return status < 500 and status not in RETRY_STATUSES


def _is_json(content_type: str | None) -> bool:
    media = (content_type or "").split(";")[0].strip().lower()
    return media == "application/json" or (media.startswith("application/") and media.endswith("+json"))


def canonical_body(content_type: str | None, body: bytes) -> bytes:
    """A JSON body as sorted, compact JSON (the same document however it was serialised); any other body,
    or JSON that does not parse, as it came."""
    if not _is_json(content_type):
        return body
    try:
        return json.dumps(json.loads(body), sort_keys=True, separators=(",", ":"), ensure_ascii=False).encode()
    except (ValueError, RecursionError):  # not JSON after all (bad UTF-8, nested too deep): the bytes are the request
        return body


def request_digest(method: str, path: str, query: str, body: bytes, api_key_id: int) -> str:
    """SHA-256 over the request's identity; each part length-prefixed so no two requests collide by shifting."""
    h = hashlib.sha256()
    for part in (method.upper().encode(), path.encode(), query.encode(), str(api_key_id).encode(), body):
        h.update(len(part).to_bytes(8, "big") + part)
    return h.hexdigest()


def reserve(db: Database, api_key_id: int, key: str, digest: str, *, ttl_s: float, stale_s: float,
            now: datetime | None = None, also: Sequence[str] = ()) -> Reservation | Stored:
    """Reserve `key` for this request (run it, then `complete` or `release`), or the stored response to
    replay. A stored key matches the request's `digest` or one of `also` (the digest of the raw body,
    as keys stored before bodies were made canonical hold it). Raises KeyReused or InProgress."""
    now = utcnow() if now is None else as_utc(now)
    same = {digest, *also}
    for _ in range(2):  # PostgreSQL: a concurrent insert of the same key fails once, then the row is found
        try:
            with db.write() as session:
                session.execute(delete(IdempotencyKey).where(IdempotencyKey.expires_at < now))
                row = session.scalars(select(IdempotencyKey).where(IdempotencyKey.api_key_id == api_key_id,
                                                                   IdempotencyKey.key == key)).first()
                if row is not None:
                    if row.request_sha256 not in same:
                        raise KeyReused("this Idempotency-Key was already used with a different request; use a new "
                                        "key for a new request")
                    if row.state == "done":
                        return Stored(row.status_code, row.response_headers or [], row.response_body or b"")
                    if as_utc(row.created_at) > now - timedelta(seconds=stale_s):
                        raise InProgress("a request with this Idempotency-Key is still being processed; retry shortly")
                    session.delete(row)
                    session.flush()
                fresh = IdempotencyKey(api_key_id=api_key_id, key=key, request_sha256=digest, state="in_progress",
                                       token=secrets.token_hex(16), created_at=now, expires_at=now + timedelta(seconds=ttl_s))
                session.add(fresh)
                session.flush()
                return Reservation(fresh.id, fresh.token)
        except IntegrityError:
            continue
    raise InProgress("a request with this Idempotency-Key is still being processed; retry shortly")


def complete(db: Database, reservation: Reservation, status: int, headers: list[list[str]], body: bytes) -> None:
    with db.write() as session:
        session.execute(update(IdempotencyKey).where(IdempotencyKey.id == reservation.row_id,
                                                     IdempotencyKey.token == reservation.token,
                                                     IdempotencyKey.state == "in_progress")
                        .values(state="done", status_code=status, response_headers=headers, response_body=body))


def release(db: Database, reservation: Reservation) -> None:
    with db.write() as session:
        session.execute(delete(IdempotencyKey).where(IdempotencyKey.id == reservation.row_id,
                                                     IdempotencyKey.token == reservation.token,
                                                     IdempotencyKey.state == "in_progress"))
