"""Webhook signing secrets at rest: the sender needs each secret itself (an HMAC key cannot be stored as a
hash), so the database holds it sealed under the server secret (IRMKG_SECRET_KEY or `<data_dir>/secret.key`,
which lives apart from the database: a dump or backup of it, or read access to a PostgreSQL database, no
longer gives anyone the means to forge webhooks to the MES).

Standard library only: an HMAC-SHA256 keystream in counter mode under a random 12-byte nonce, then an
HMAC-SHA256 tag over nonce and ciphertext (encrypt-then-MAC), with keys derived from the server secret for
this purpose alone. Rows written before sealing (a plain `whsec_…`) are read as they are."""

from __future__ import annotations

import base64
import binascii
import hashlib
import hmac
import secrets

PREFIX = "sealed1:"
_NONCE, _TAG = 12, 16


def _keys(server_secret: bytes) -> tuple[bytes, bytes]:
    root = hmac.new(server_secret, b"irmkg webhook secret at rest\x00", hashlib.sha256).digest()
    return (hmac.new(root, b"encrypt", hashlib.sha256).digest(), hmac.new(root, b"authenticate", hashlib.sha256).digest())


def _stream(key: bytes, nonce: bytes, n: int) -> bytes:
    blocks = (hmac.new(key, nonce + i.to_bytes(4, "big"), hashlib.sha256).digest() for i in range((n + 31) // 32))
    return b"".join(blocks)[:n]


def seal(server_secret: bytes, secret: str) -> str:
    enc, mac = _keys(server_secret)
    nonce, plain = secrets.token_bytes(_NONCE), secret.encode()
    cipher = bytes(a ^ b for a, b in zip(plain, _stream(enc, nonce, len(plain)), strict=True))
    tag = hmac.new(mac, nonce + cipher, hashlib.sha256).digest()[:_TAG]
    return PREFIX + base64.b64encode(nonce + cipher + tag).decode()


def unseal(server_secret: bytes | None, stored: str) -> str:
    """The secret itself. ValueError if it was sealed under another server secret or altered."""
    if not stored.startswith(PREFIX):
        return stored  # written before secrets were sealed
    if server_secret is None:
        raise ValueError("the webhook secret is sealed and no server secret was given")
    try:
        raw = base64.b64decode(stored[len(PREFIX):], validate=True)
    except binascii.Error:
        raise ValueError("the sealed webhook secret is not base64") from None
    nonce, cipher, tag = raw[:_NONCE], raw[_NONCE:-_TAG], raw[-_TAG:]
    enc, mac = _keys(server_secret)
    if len(raw) < _NONCE + _TAG or not hmac.compare_digest(tag, hmac.new(mac, nonce + cipher, hashlib.sha256).digest()[:_TAG]):
        raise ValueError("the webhook secret was sealed under another server secret (IRMKG_SECRET_KEY) or altered")
    return bytes(a ^ b for a, b in zip(cipher, _stream(enc, nonce, len(cipher)), strict=True)).decode()
