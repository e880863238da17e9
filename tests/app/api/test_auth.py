"""Every route but health and metrics needs a key, and the right role (a test that enumerates the routes)."""

from __future__ import annotations

import re

import pytest

from app.api.app import create_app

OPEN = {"/healthz", "/readyz", "/metrics"}  # /metrics: restricted by network, if at all (test_metrics)


def routes():
    doc = create_app().openapi()
    return sorted((m.upper(), p) for p, ops in doc["paths"].items() for m in ops if p not in OPEN)


def policy(method: str, path: str) -> set[str]:
    """Which roles may call a route: admin work (sessions and the demonstrations for them, keys, activation),
    worker work (leasing jobs and reporting outcomes), client work (the rest)."""
    if path.startswith(("/v1/sessions", "/v1/demonstrations", "/v1/keys", "/v1/webhooks")) or path.endswith("/activate"):
        return {"admin"}
    if path.startswith("/v1/jobs") and path.endswith(("/claim", "/heartbeat", "/outcome")):
        return {"worker"}
    return {"admin", "client"}


def test_the_service_has_the_routes_we_expect():
    paths = {p for _, p in routes()}
    assert {"/v1/predictions", "/v1/predictions:batch", "/v1/links", "/v1/schema", "/v1/entities", "/v1/triples",
            "/v1/sessions", "/v1/models", "/v1/keys", "/v1/jobs", "/v1/jobs:batch", "/v1/jobs/claim",
            "/v1/jobs/{job_id}/heartbeat", "/v1/jobs/{job_id}/outcome", "/v1/outcomes", "/v1/outcomes/summary",
            "/v1/outcomes/export", "/v1/webhooks", "/v1/webhooks/{webhook_id}/deliveries", "/v1/demonstrations"} <= paths


@pytest.mark.parametrize(("method", "path"), routes())
def test_no_key_is_401_and_only_the_allowed_roles_get_past_the_role_check(api, method, path):
    url = re.sub(r"\{[^}]+\}", "1", path)
    r = api.request(method, url)
    assert r.status_code == 401 and r.json()["code"] == "unauthorized"
    assert r.headers["content-type"] == "application/problem+json"
    r = api.request(method, url, headers={"Authorization": "Bearer irmkg_a_forged-key-0000000000000000"})
    assert r.status_code == 401
    for role in ("admin", "client", "worker"):
        r = api.request(method, url, headers=api.key(role))
        if role in policy(method, path):
            assert r.status_code not in (401, 403), (role, r.status_code, r.text)
        else:
            assert r.status_code == 403 and r.json()["code"] == "forbidden", (role, r.status_code)


def test_health_and_metrics_need_no_key(api):
    assert api.get("/healthz").json() == {"status": "ok"}
    assert api.get("/metrics").status_code == 200
    ready = api.get("/readyz")
    assert ready.status_code == 200 and ready.json()["model_version"] == 1


def test_the_forbidden_answer_names_the_role_needed_and_the_callers(api):
    r = api.get("/v1/sessions", headers=api.key("client"))
    assert r.status_code == 403 and r.json()["detail"] == "this route needs an admin key; yours is a client key"
    r = api.post("/v1/jobs/claim", headers=api.key("client"))
    assert r.status_code == 403 and r.json()["detail"] == "this route needs a worker key; yours is a client key"
