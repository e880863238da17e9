"""API keys: random tokens shown once, stored only as HMAC-SHA256 under the server secret, with a role."""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import tempfile
import time
from pathlib import Path

from sqlalchemy import func, select

from app.db.engine import Database
from app.db.models import ApiKey, utcnow

ROLES = ("admin", "client", "worker")
# Which roles may do what a route asks for: admin may do everything a client may.
GRANTS = {"admin": {"admin", "client"}, "client": {"client"}, "worker": {"worker"}}


def load_secret(explicit: str | None, data_dir: Path) -> bytes:
    """The server secret: IRMKG_SECRET_KEY if set, else a random one kept in `<data_dir>/secret.key` (0600)."""
    if explicit:
        return explicit.encode()
    path = data_dir / "secret.key"
    if not path.exists():
        # Of two processes creating it at once, both end up with the one that was linked first.
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            write_new_file(path, secrets.token_hex(32))
        except FileExistsError:
            pass
    return path.read_text().strip().encode()


def write_new_file(path: Path, text: str) -> None:
    """Create `path` (mode 0600) holding `text`: written whole to a temporary file, then linked into place,
    which never replaces a file (FileExistsError if `path` exists) — a process reading at the same moment
    sees no file or the whole text."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")  # mode 0600
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.link(tmp, path)
    finally:
        os.unlink(tmp)


def hash_key(secret: bytes, key: str) -> str:
    return hmac.new(secret, key.encode(), hashlib.sha256).hexdigest()


def create_key(db: Database, secret: bytes, role: str, name: str = "") -> tuple[ApiKey, str]:
    if role not in ROLES:
        raise ValueError(f"unknown role {role!r} (roles: {', '.join(ROLES)})")
    key = _new_key(role)
    return _store(db, secret, key, role, name), key


def _new_key(role: str) -> str:
    return f"irmkg_{role[0]}_{secrets.token_urlsafe(24)}"


def _store(db: Database, secret: bytes, key: str, role: str, name: str) -> ApiKey:
    row = ApiKey(prefix=key[:12], key_hash=hash_key(secret, key), role=role, name=name)
    with db.write() as session:
        session.add(row)
    return row


def create_key_file(db: Database, secret: bytes, path: Path, name: str) -> None:
    """A new admin key, written only to the new file `path` (mode 0600; FileExistsError if it exists) and then
    stored as a hash: it never appears on stdout or in a log. If storing fails, the file goes again."""
    key = _new_key("admin")
    write_new_file(path, key + "\n")
    try:
        _store(db, secret, key, "admin", name)
    except BaseException:
        path.unlink(missing_ok=True)
        raise


def verify(db: Database, secret: bytes, presented: str) -> ApiKey | None:
    """The key's row if `presented` is a live key. Compared in constant time against the stored hashes."""
    digest = hash_key(secret, presented)
    with db.read() as session:
        candidates = session.scalars(select(ApiKey).where(ApiKey.prefix == presented[:12], ApiKey.revoked_at.is_(None))).all()
    match = None
    for row in candidates:
        if hmac.compare_digest(row.key_hash, digest):
            match = row
    return match


def list_keys(db: Database) -> list[ApiKey]:
    """Every key, oldest first (hashes, never the keys themselves)."""
    with db.read() as session:
        rows = list(session.scalars(select(ApiKey).order_by(ApiKey.id)))
        for row in rows:
            session.expunge(row)
        return rows


def count_keys(db: Database) -> int:
    with db.read() as session:
        return session.scalar(select(func.count()).select_from(ApiKey).where(ApiKey.revoked_at.is_(None))) or 0


def replace_named_key(db: Database, secret: bytes, role: str, name: str) -> str:
    """A fresh key named `name`, revoking earlier live keys of that name (for processes `irmkg serve` starts:
    their key lives only in the child's environment, so each start issues a new one)."""
    with db.write() as session:
        for row in session.scalars(select(ApiKey).where(ApiKey.name == name, ApiKey.revoked_at.is_(None))):
            row.revoked_at = utcnow()
    return create_key(db, secret, role, name)[1]


def revoke(db: Database, key_id: int) -> bool:
    with db.write() as session:
        row = session.get(ApiKey, key_id)
        if row is None or row.revoked_at is not None:
            return False
        row.revoked_at = utcnow()
        return True


class VerifiedKeys:
    """Keys verified in the last `ttl_s` seconds. A key revoked through this process's API is forgotten at
    once; one revoked through another API process stops working here within `ttl_s`."""

    def __init__(self, secret: bytes, ttl_s: float) -> None:
        self.secret, self.ttl_s = secret, ttl_s
        self._rows: dict[str, tuple[float, ApiKey]] = {}

    def get(self, presented: str) -> ApiKey | None:
        hit = self._rows.get(hash_key(self.secret, presented))
        if hit is None or time.monotonic() - hit[0] > self.ttl_s:
            return None
        return hit[1]

    def put(self, presented: str, row: ApiKey) -> None:
        if len(self._rows) > 10_000:
            self._rows.clear()
        self._rows[hash_key(self.secret, presented)] = (time.monotonic(), row)

    def forget(self, key_id: int) -> None:
        """Drop every cached entry of key `key_id` (it was just revoked): its next request is looked up."""
        for digest, (_, row) in list(self._rows.items()):
            if row.id == key_id:
                self._rows.pop(digest, None)
