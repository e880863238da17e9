"""Security: per-key rate limits (429 + Retry-After), CORS off by default, keys never in the logs."""

from __future__ import annotations

import logging
import shutil

import pytest
from fastapi.testclient import TestClient

from app.api.app import create_app
from app.auth.ratelimit import RateLimiter
from app.config import get_settings
from tests.app.api.conftest import SMALL


@pytest.fixture
def limited(service_dir, tmp_path, monkeypatch):
    src, tokens, template = service_dir
    if template:
        pytest.skip("the rate limiter is per process; one database run is enough")
    shutil.copytree(src, tmp_path / "data")
    for k, v in {**SMALL, "IRMKG_DATA_DIR": str(tmp_path / "data"), "IRMKG_RATE_LIMIT_PER_S": "0.5",
                 "IRMKG_RATE_LIMIT_BURST": "3"}.items():
        monkeypatch.setenv(k, v)
    monkeypatch.delenv("IRMKG_DATABASE_URL", raising=False)
    get_settings.cache_clear()
    with TestClient(create_app(get_settings())) as client:
        client.key = lambda role: {"Authorization": f"Bearer {tokens[role]}"}
        yield client
    get_settings.cache_clear()


def test_a_key_over_its_rate_gets_429_with_retry_after_and_other_keys_are_unaffected(limited):
    codes = [limited.get("/v1/schema", headers=limited.key("client")).status_code for _ in range(5)]
    assert codes[:3] == [200, 200, 200] and codes[3:] == [429, 429]
    r = limited.get("/v1/schema", headers=limited.key("client"))
    assert r.status_code == 429 and r.json()["code"] == "rate_limited"
    assert int(r.headers["Retry-After"]) >= 1
    assert limited.get("/v1/schema", headers=limited.key("admin")).status_code == 200


def test_the_bucket_refills_at_the_configured_rate():
    bucket = RateLimiter(2.0, 2)
    assert bucket.take(1, now=0.0) == 0 and bucket.take(1, now=0.0) == 0
    assert bucket.take(1, now=0.0) == pytest.approx(0.5)
    assert bucket.take(1, now=0.5) == 0  # one token back after 1/rate seconds
    assert RateLimiter(0, 1).take(1) == 0  # 0 = no limit


def test_cors_is_off_by_default(api):
    pre = api.options("/v1/predictions", headers={"Origin": "https://evil.example", "Access-Control-Request-Method": "POST"})
    assert "access-control-allow-origin" not in {k.lower() for k in pre.headers}
    r = api.get("/healthz", headers={"Origin": "https://evil.example"})
    assert "access-control-allow-origin" not in {k.lower() for k in r.headers}


def test_api_keys_never_reach_the_logs(api, caplog):
    token = api.tokens["client"]
    with caplog.at_level(logging.DEBUG):
        api.get("/v1/schema", headers={"Authorization": f"Bearer {token}"})
        api.get("/v1/schema", headers={"Authorization": "Bearer irmkg_c_not-a-real-key-at-all"})
    text = "\n".join(r.getMessage() for r in caplog.records)
    assert "/v1/schema" in text  # the access log did record the requests
    assert token not in text and "not-a-real-key-at-all" not in text
