"""Signing secrets sealed under the server secret: round trip, a fresh nonce each time, tampering and another
server secret refused, plain rows from before sealing read as they are."""

from __future__ import annotations

import base64

import pytest

from app.webhooks import signing, vault


def test_a_sealed_secret_opens_only_under_its_server_secret_and_unaltered():
    secret = signing.new_secret()
    sealed = vault.seal(b"server secret", secret)
    assert sealed.startswith(vault.PREFIX) and secret not in sealed and secret[6:] not in sealed
    assert len(sealed) <= 100  # the column's width
    assert vault.unseal(b"server secret", sealed) == secret
    assert vault.seal(b"server secret", secret) != sealed  # a fresh nonce every time
    with pytest.raises(ValueError, match="another server secret"):
        vault.unseal(b"another secret", sealed)
    raw = bytearray(base64.b64decode(sealed[len(vault.PREFIX):]))
    raw[15] ^= 1
    with pytest.raises(ValueError, match="altered"):
        vault.unseal(b"server secret", vault.PREFIX + base64.b64encode(bytes(raw)).decode())
    with pytest.raises(ValueError):
        vault.unseal(None, sealed)


def test_a_plain_secret_from_before_sealing_is_read_as_it_is():
    secret = signing.new_secret()
    assert vault.unseal(b"server secret", secret) == secret
