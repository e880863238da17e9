"""Security: per-key rate limits (429 + Retry-After), CORS off by default, keys never in the logs."""

from __future__ import annotations

import logging
import re

import pytest

from app.auth.ratelimit import RateLimiter


@pytest.fixture
def limited(service_with):
    [client] = service_with({"IRMKG_RATE_LIMIT_PER_S": "0.5", "IRMKG_RATE_LIMIT_BURST": "3"})
    client.app.state.rate_limiter.clock = lambda: 1000.0  # stopped: a slow machine's pauses refill nothing
    return client


def test_a_key_over_its_rate_gets_429_with_retry_after_and_other_keys_are_unaffected(limited):
    codes = [limited.get("/v1/schema", headers=limited.key("client")).status_code for _ in range(5)]
    assert codes[:3] == [200, 200, 200] and codes[3:] == [429, 429]
    r = limited.get("/v1/schema", headers=limited.key("client"))
    assert r.status_code == 429 and r.json()["code"] == "rate_limited"
    assert int(r.headers["Retry-After"]) >= 1
    assert limited.get("/v1/schema", headers=limited.key("admin")).status_code == 200


def test_forwarding_headers_do_not_give_a_key_a_fresh_bucket(limited):
    spoofed = [{"X-Forwarded-For": f"192.0.2.{n}", "X-Real-IP": f"198.51.100.{n}", "Forwarded": f"for=203.0.113.{n}"}
               for n in range(5)]
    codes = [limited.get("/v1/schema", headers={**limited.key("client"), **h}).status_code for h in spoofed]
    assert codes == [200, 200, 200, 429, 429]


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


# ------------------------------------------------------------------------------------------ headers, cookies, logins

def test_every_answer_forbids_sniffing_and_framing(api):
    for path, headers in (("/healthz", {}), ("/v1/schema", {}), ("/v1/schema", api.key("client")), ("/docs", {}),
                          ("/v1/no-such-route", {})):
        r = api.get(path, headers=headers)
        assert r.headers["x-content-type-options"] == "nosniff", path
        assert r.headers["x-frame-options"] == "DENY" and "frame-ancestors 'none'" in r.headers["content-security-policy"]
        assert r.headers["referrer-policy"] == "no-referrer", path
    page = api.get("/dashboard", headers=api.key("client"))  # the dashboard keeps its own, stricter policy
    assert "script-src 'self'" in page.headers["content-security-policy"]
    assert page.headers["referrer-policy"] == "same-origin"


def test_behind_a_tls_proxy_the_session_cookie_can_be_made_secure(service_with):
    [plain] = service_with({})
    r = plain.post("/dashboard/login", data={"api_key": plain.tokens["client"]}, follow_redirects=False)
    assert r.status_code == 303 and "secure" not in r.headers["set-cookie"].lower()  # over http, by default
    [behind_tls] = service_with({"IRMKG_COOKIE_SECURE": "true"})
    r = behind_tls.post("/dashboard/login", data={"api_key": behind_tls.tokens["client"]}, follow_redirects=False)
    cookie = r.headers["set-cookie"]
    assert r.status_code == 303 and "; Secure" in cookie and "HttpOnly" in cookie and "SameSite=strict" in cookie


def test_failed_logins_are_limited_per_client_address_and_forged_forwarding_headers_do_not_help(service_with):
    attacker, colleague = service_with({"IRMKG_LOGIN_MAX_FAILURES": "3"},
                                       addresses=(("203.0.113.7", 40000), ("198.51.100.9", 40000)))
    for n in range(3):
        r = attacker.post("/dashboard/login", data={"api_key": f"irmkg_c_guess-{n}"}, follow_redirects=False)
        assert r.status_code == 401
    for forged in ({}, {"X-Forwarded-For": "192.0.2.1"}, {"X-Real-IP": "192.0.2.2", "Forwarded": "for=192.0.2.3"}):
        # even the right key is not checked now
        r = attacker.post("/dashboard/login", data={"api_key": attacker.tokens["client"]}, headers=forged,
                          follow_redirects=False)
        assert r.status_code == 429 and "set-cookie" not in r.headers, forged
        assert int(r.headers["retry-after"]) >= 1 and "too many failed logins" in r.text
        assert r.headers["content-type"].startswith("text/html") and "frame-ancestors 'none'" in r.headers["content-security-policy"]
    r = colleague.post("/dashboard/login", data={"api_key": colleague.tokens["client"]}, follow_redirects=False)
    assert r.status_code == 303 and r.headers["set-cookie"]


def test_the_failure_window_slides():
    from app.auth.ratelimit import FailureLimiter

    limiter = FailureLimiter(2, window_s=60)
    limiter.failed("a", now=0.0)
    limiter.failed("a", now=10.0)
    assert limiter.wait("a", now=10.0) == pytest.approx(50.0) and limiter.wait("b", now=10.0) == 0
    assert limiter.wait("a", now=60.0) == 0  # the first failure left the window
    limiter.failed("a", now=60.0)
    assert limiter.wait("a", now=60.0) == pytest.approx(10.0)
    assert FailureLimiter(0, 60).wait("a") == 0  # 0 = no limit


def test_the_interactive_docs_load_nothing_from_outside_the_service(api):
    for page in ("/docs", "/redoc"):
        html = api.get(page).text
        sources = re.findall(r'(?:src|href)="([^"]+)"', html) + re.findall(r"url: ?'([^']+)'", html)
        assert sources and all(s.startswith("/") for s in sources), (page, sources)  # no CDN: the plant has no internet
        for s in sources:
            assert api.get(s).status_code == 200, s
