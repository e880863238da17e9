"""Standard Webhooks signatures (standardwebhooks.com), for the sender and for receivers.

Standard library only, so a receiver (e.g. `examples/mes_client.py`) can use this module as it is. A
secret is `whsec_` + base64 of random bytes; the signature is
`v1,` + base64(HMAC-SHA256(key = the decoded secret, message = "{webhook-id}.{webhook-timestamp}.{body}")),
sent in `webhook-signature` beside `webhook-id` and `webhook-timestamp` (unix seconds)."""

from __future__ import annotations

import base64
import binascii
import hashlib
import hmac
import secrets
import time
from collections.abc import Mapping

SECRET_PREFIX = "whsec_"
TOLERANCE_S = 300  # the spec's suggested window against replays of captured requests


class InvalidSignature(Exception):
    """The request is not a genuine, fresh webhook from the holder of the secret."""


def new_secret(n_bytes: int = 24) -> str:
    return SECRET_PREFIX + base64.b64encode(secrets.token_bytes(n_bytes)).decode()


def _key(secret: str) -> bytes:
    raw = secret[len(SECRET_PREFIX):] if secret.startswith(SECRET_PREFIX) else secret
    try:
        return base64.b64decode(raw, validate=True)
    except binascii.Error as exc:
        raise ValueError("a webhook secret is whsec_ followed by base64") from exc


def sign(secret: str, msg_id: str, timestamp: int, body: bytes) -> str:
    """The `webhook-signature` value for one message: `v1,<base64 HMAC-SHA256>`."""
    mac = hmac.new(_key(secret), f"{msg_id}.{timestamp}.".encode() + body, hashlib.sha256).digest()
    return "v1," + base64.b64encode(mac).decode()


def sign_headers(secret: str, msg_id: str, timestamp: int, body: bytes) -> dict[str, str]:
    return {"webhook-id": msg_id, "webhook-timestamp": str(timestamp), "webhook-signature": sign(secret, msg_id, timestamp, body)}


def verify(secret: str, headers: Mapping[str, str], body: bytes, *, now: float | None = None,
           tolerance_s: float = TOLERANCE_S) -> None:
    """Raise InvalidSignature unless `headers` (any letter case) carry a v1 signature of `body` under
    `secret`, with a timestamp within `tolerance_s` of now. Several space-separated signatures may be
    sent (e.g. during a secret rotation): one match suffices."""
    lower = {k.lower(): v for k, v in headers.items()}
    msg_id, stamp, signatures = (lower.get(h) for h in ("webhook-id", "webhook-timestamp", "webhook-signature"))
    if not (msg_id and stamp and signatures):
        raise InvalidSignature("missing webhook-id, webhook-timestamp or webhook-signature")
    try:
        timestamp = int(stamp)
    except ValueError:
        raise InvalidSignature("webhook-timestamp is not an integer") from None
    now = time.time() if now is None else now
    if abs(now - timestamp) > tolerance_s:
        raise InvalidSignature(f"webhook-timestamp is {now - timestamp:+.0f} s away from now (stale or from the future)")
    expected = sign(secret, msg_id, timestamp, body).split(",", 1)[1]
    for candidate in signatures.split():
        version, _, value = candidate.partition(",")
        if version == "v1" and hmac.compare_digest(value.encode("utf-8", "surrogatepass"), expected.encode()):
            return
    raise InvalidSignature("no signature matches")
