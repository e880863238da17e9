"""Webhook signing secrets at rest: the sender needs each secret itself (an HMAC key cannot be stored as a
hash), so the database holds it sealed under the server secret (IRMKG_SECRET_KEY or `<data_dir>/secret.key`,
which lives apart from the database: a dump or backup of it, or read access to a PostgreSQL database, no
longer gives anyone the means to forge webhooks to the MES).

AES-256-GCM (the `cryptography` package) under a random 12-byte nonce, with a key derived from the server
secret for this purpose alone (HKDF-SHA256): 96 characters for a 38-character secret. Rows written before
sealing (a plain `whsec_…`) are read as they are."""

from __future__ import annotations

import base64
import binascii
import secrets

from cryptography.exceptions import InvalidTag
from cryptography.hazmat.primitives import hashes
from cryptography.hazmat.primitives.ciphers.aead import AESGCM
from cryptography.hazmat.primitives.kdf.hkdf import HKDF

PREFIX = "sealed1:"
_NONCE = 12


def _cipher(server_secret: bytes) -> AESGCM:
    key = HKDF(algorithm=hashes.SHA256(), length=32, salt=None, info=b"irmkg webhook secret at rest").derive(server_secret)
    return AESGCM(key)


def seal(server_secret: bytes, secret: str) -> str:
    nonce = secrets.token_bytes(_NONCE)
    return PREFIX + base64.b64encode(nonce + _cipher(server_secret).encrypt(nonce, secret.encode(), None)).decode()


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
    try:
        return _cipher(server_secret).decrypt(raw[:_NONCE], raw[_NONCE:], None).decode()
    except (InvalidTag, ValueError):
        raise ValueError("the webhook secret was sealed under another server secret (IRMKG_SECRET_KEY) or altered") from None
