"""Who may look at the dashboard: a client or admin API key, given once on the login form.

The browser then holds a session cookie, never the key: `<key id>.<opened, ms>.<HMAC-SHA256 under the server
secret>`, HttpOnly, SameSite=Strict, Path=/dashboard (Secure over https). Every page checks the signature,
that the session is under `SESSION_S` old, that the key is still live and may read (client or admin) — so
revoking the key ends its dashboard sessions too — and that it was opened after the key last signed out:
signing out ends every session of the key, also a copy of the cookie somewhere else. Scripts may send `Authorization: Bearer <key>` instead, as for the API.

The pages' forms that change something (releasing or cancelling a held job) carry `form_token`, an HMAC of
the session cookie, besides the cookie itself: a request another site makes the browser send lacks it (and
SameSite=Strict keeps the cookie from such requests anyway, and the Origin header is checked)."""

from __future__ import annotations

import hashlib
import hmac
import time
from dataclasses import dataclass

from sqlalchemy import select, update

from app.auth import keys
from app.db.engine import Database
from app.db.models import ApiKey, utcnow

COOKIE = "irmkg_dashboard"
SESSION_S = 8 * 3600  # one working shift
ROLE = "client"  # what a key must grant to read the dashboard (admin grants client)
_PURPOSE = b"irmkg dashboard session\x00"  # the server secret also hashes API keys: keep the two apart
_FORM = b"irmkg dashboard form\x00"


@dataclass(frozen=True)
class Viewer:
    key_id: int
    role: str
    name: str
    prefix: str


class LoginRequired(Exception):
    """No credentials, or a session that expired, was forged or whose key was revoked."""


class NotAllowed(Exception):
    """A live key whose role may not read the dashboard (a worker key), or a page of it (a client key on the
    knowledge engineer's demonstrations)."""

    def __init__(self, role: str, what: str = "the dashboard", use: str = "a client or admin key") -> None:
        super().__init__(f"a {role} key cannot open {what}; use {use}")
        self.role = role


def may(viewer: Viewer, role: str) -> bool:
    """Whether the viewer's key grants `role` (admin grants client)."""
    return role in keys.GRANTS[viewer.role]


def _sign(secret: bytes, payload: str) -> str:
    return hmac.new(secret, _PURPOSE + payload.encode(), hashlib.sha256).hexdigest()


def form_token(secret: bytes, cookie: str) -> str:
    """What the forms of the pages shown under session `cookie` carry, to prove they came from those pages."""
    return hmac.new(secret, _FORM + cookie.encode("utf-8", "surrogatepass"), hashlib.sha256).hexdigest()


def form_token_ok(secret: bytes, cookie: str, token: str) -> bool:
    return hmac.compare_digest(token.encode("utf-8", "surrogatepass"), form_token(secret, cookie).encode())


def session_cookie(secret: bytes, key_id: int, *, now: float | None = None) -> str:
    payload = f"{key_id}.{int((now if now is not None else time.time()) * 1000)}"
    return f"{payload}.{_sign(secret, payload)}"


def session_of(secret: bytes, cookie: str, *, now: float | None = None) -> tuple[int, float] | None:
    """(key id, opened at, s since the epoch) of a genuine, unexpired session cookie; None otherwise."""
    parts = cookie.split(".")
    if len(parts) != 3 or not (parts[0].isdigit() and parts[1].isdigit()):
        return None
    key_id, opened_ms, signature = parts
    if not hmac.compare_digest(signature.encode("utf-8", "surrogatepass"), _sign(secret, f"{key_id}.{opened_ms}").encode()):
        return None
    opened = int(opened_ms) / 1000
    return (int(key_id), opened) if opened + SESSION_S > (now if now is not None else time.time()) else None


def _viewer(row: ApiKey) -> Viewer:
    if ROLE not in keys.GRANTS[row.role]:
        raise NotAllowed(row.role)
    return Viewer(row.id, row.role, row.name, row.prefix)


def by_key(db: Database, secret: bytes, presented: str) -> Viewer:
    """The viewer a presented API key stands for (the login form, or a Bearer header)."""
    row = keys.verify(db, secret, presented.strip())
    if row is None:
        raise LoginRequired("the API key is not valid")
    return _viewer(row)


def by_cookie(db: Database, secret: bytes, cookie: str) -> Viewer:
    found = session_of(secret, cookie)
    if found is None:
        raise LoginRequired("the dashboard session expired; log in again")
    key_id, opened = found
    with db.read() as session:
        row = session.scalars(select(ApiKey).where(ApiKey.id == key_id, ApiKey.revoked_at.is_(None))).first()
    if row is None:
        raise LoginRequired("the key of this session was revoked; log in again")
    if row.signed_out_at is not None and opened <= row.signed_out_at.timestamp():
        raise LoginRequired("this session was signed out; log in again")
    return _viewer(row)


def sign_out(db: Database, secret: bytes, cookie: str) -> None:
    """End every dashboard session the cookie's key opened until now (nothing for a cookie that is not genuine)."""
    found = session_of(secret, cookie)
    if found is not None:
        with db.write() as session:
            session.execute(update(ApiKey).where(ApiKey.id == found[0]).values(signed_out_at=utcnow()))
