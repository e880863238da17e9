"""Schemathesis against the live OpenAPI document of a real `irmkg serve` on loopback: generated requests
(examples, coverage, fuzzing, stateful sequences through the documented links) must never get a server error
or a response that violates the documented schema."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from tests.e2e.test_service_e2e import admin_key

CHECKS = "not_a_server_error,response_schema_conformance"
# One schemathesis worker: with two threads, hypothesis describing its lambdas calls ast.parse concurrently,
# and CPython 3.11's AST conversion keeps its recursion depth in shared state, so the two crashed it now and
# then ("SystemError: AST constructor recursion depth mismatch", CPython gh-106905, seen in threaded programs)
# — a crash of the tool, not an answer of ours.


def schemathesis(service, tmp_path, name: str, key: str, *extra: str, examples: int = 10) -> dict:
    report = tmp_path / f"{name}.json"
    cmd = [str(Path(sys.executable).with_name("schemathesis")), "run", f"{service.url}/openapi.json",
           "--header", f"Authorization: Bearer {key}", "--checks", CHECKS, "--max-examples", str(examples),
           "--seed", "20261213", "--workers", "1", "--no-color", "--generation-database", "none",
           "--request-timeout", "120", "--report", "json", "--report-json-path", str(report), *extra]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=1500)
    (tmp_path / f"{name}.txt").write_text(run.stdout + run.stderr)
    assert run.returncode == 0, run.stdout[-8000:] + run.stderr[-2000:]
    return json.loads(report.read_text())


def test_schemathesis_finds_no_server_error_and_no_schema_violation(service, tmp_path):
    service.start("serve", "--no-trainer", "--no-worker", "--port", str(service.port))
    service.wait_ready()
    admin = schemathesis(service, tmp_path, "admin", admin_key(service))  # every phase, every operation
    worker_key = service.cli("keys", "create", "--role", "worker").stdout.strip()
    worker = schemathesis(service, tmp_path, "worker", worker_key, "--include-path-regex",
                         "^/v1/jobs/(claim|\\{job_id\\}/(heartbeat|outcome))$")  # the routes a worker key may call
    cases = admin["test_cases"]["generated"] + worker["test_cases"]["generated"]
    assert admin["operations"]["tested"] >= 30 and worker["operations"]["tested"] >= 3
    assert admin["test_cases"]["with_failures"] == 0 and worker["test_cases"]["with_failures"] == 0
    assert cases >= 1000, f"only {cases} generated cases"
