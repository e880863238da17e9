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
