"""The committed OpenAPI document is the one the service serves (run `irmkg openapi export` after changes)."""

from __future__ import annotations

import json

from app.api.app import create_app
from app.cli import OPENAPI_PATH, openapi_text


def test_openapi_document_is_current():
    assert OPENAPI_PATH.read_text(encoding="utf-8") == openapi_text(create_app()), "run `irmkg openapi export`"


def test_every_route_has_a_summary_and_a_description():
    doc = json.loads(openapi_text(create_app()))
    for path, ops in doc["paths"].items():
        for method, op in ops.items():
            assert op.get("summary") and len(op.get("description", "")) > 20, (method, path)


def test_routes_document_the_problem_statuses_they_can_answer_with():
    doc = json.loads(openapi_text(create_app()))
    problem = {"$ref": "#/components/schemas/Problem"}
    expected = {("post", "/v1/predictions"): {"400", "422", "429", "503"}, ("post", "/v1/predictions:batch"): {"400", "503"},
                ("get", "/v1/links"): {"422", "429", "503"}, ("post", "/v1/jobs"): {"400", "409", "429", "503"},
                ("post", "/v1/jobs:batch"): {"400", "503"}, ("post", "/v1/sessions"): {"415", "429"}}
    for (method, path), statuses in expected.items():
        responses = doc["paths"][path][method]["responses"]
        for status in statuses:
            assert responses[status]["content"]["application/json"]["schema"] == problem, (method, path, status)
    assert "rate_limited" in doc["paths"]["/v1/predictions"]["post"]["responses"]["429"]["description"]
    assert "Retry-After" in doc["paths"]["/v1/predictions"]["post"]["responses"]["429"]["headers"]
    assert "malformed_body" in doc["paths"]["/v1/jobs"]["post"]["responses"]["400"]["description"]
    conflict = doc["paths"]["/v1/jobs"]["post"]["responses"]["409"]["description"]
    assert "idempotency_in_progress" in conflict and "description_conflicts_with_graph" in conflict
    assert "400" not in doc["paths"]["/v1/links"]["get"]["responses"]  # no body to parse
    assert "503" not in doc["paths"]["/v1/entities"]["get"]["responses"]  # reads the graph, not the model
