"""Standard Webhooks signing: the published test vector, and what the verifier refuses."""

from __future__ import annotations

import base64

import pytest

from app.webhooks import signing

# The reference vector of the Standard Webhooks libraries.
VECTOR = {"secret": "whsec_MfKQ9r8GKYqrTwjUPD8ILPZIo2LaLaSw", "id": "msg_p5jXN8AQM9LWM0D4loKWxJek",
          "timestamp": 1614265330, "body": b'{"test": 2432232314}',
          "signature": "v1,g0hM9SsE+OTPJTGt/tmIKtSyZlE3uFJELVlNIOLJ1OE="}


def vector_headers(**override) -> dict:
    return {"webhook-id": VECTOR["id"], "webhook-timestamp": str(VECTOR["timestamp"]),
            "webhook-signature": VECTOR["signature"], **override}


def test_signing_reproduces_the_published_test_vector():
    assert signing.sign(VECTOR["secret"], VECTOR["id"], VECTOR["timestamp"], VECTOR["body"]) == VECTOR["signature"]


def test_the_verifier_accepts_the_vector_with_any_header_case_and_among_other_signatures():
    signing.verify(VECTOR["secret"], vector_headers(), VECTOR["body"], now=VECTOR["timestamp"] + 10)
    upper = {k.upper(): v for k, v in vector_headers(**{"webhook-signature": "v1,Zm9yZ2Vk " + VECTOR["signature"]}).items()}
    signing.verify(VECTOR["secret"], upper, VECTOR["body"], now=VECTOR["timestamp"])


@pytest.mark.parametrize("change", ["forged signature", "other body", "other id", "other secret", "v2 scheme", "no signature"])
def test_the_verifier_refuses_forgeries(change):
    headers, body, secret = vector_headers(), VECTOR["body"], VECTOR["secret"]
    if change == "forged signature":
        headers["webhook-signature"] = "v1," + base64.b64encode(b"x" * 32).decode()
    elif change == "other body":
        body = b'{"test": 2432232315}'
    elif change == "other id":
        headers["webhook-id"] = "msg_other"
    elif change == "other secret":
        secret = signing.new_secret()
    elif change == "v2 scheme":
        headers["webhook-signature"] = VECTOR["signature"].replace("v1,", "v2,")
    else:
        del headers["webhook-signature"]
    with pytest.raises(signing.InvalidSignature):
        signing.verify(secret, headers, body, now=VECTOR["timestamp"])


@pytest.mark.parametrize("offset", [-301, 301])
def test_the_verifier_refuses_stale_and_future_timestamps(offset):
    with pytest.raises(signing.InvalidSignature, match="stale or from the future"):
        signing.verify(VECTOR["secret"], vector_headers(), VECTOR["body"], now=VECTOR["timestamp"] - offset)


def test_new_secrets_are_whsec_base64_and_sign_what_verify_accepts():
    secret = signing.new_secret()
    assert secret.startswith("whsec_") and len(base64.b64decode(secret[6:])) == 24
    headers = signing.sign_headers(secret, "msg_1", 1_700_000_000, b"{}")
    signing.verify(secret, headers, b"{}", now=1_700_000_000)
