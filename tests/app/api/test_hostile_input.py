"""Hostile and malformed input: every class is answered with a clear 4xx problem, and nothing is written."""

from __future__ import annotations

import json

import pytest

GRAPH_AND_QUEUE = ("/v1/triples?limit=1", "/v1/jobs?limit=1", "/v1/outcomes?limit=1")


def totals(api) -> tuple[int, ...]:
    return tuple(api.get(path, headers=api.key("admin")).json()["total"] for path in GRAPH_AND_QUEUE)


def problem(r, status: int) -> dict:
    assert r.status_code == status, (r.status_code, r.text[:500])
    assert r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    assert body["status"] == status and body["code"] and body.get("detail") is not None
    return body


DEEP = "[" * 20000 + "]" * 20000
MOTOR = {"task": "Lift", "object": {"class": "Stepper_Motor", "name": "Stepper_Motor_NEMA23_76",
                                   "components": [{"category": "Body", "material": "Metal"}]}}

# (class of hostile input, method, path, role, body kwargs, expected status)
CASES = [
    ("wrong JSON types", "POST", "/v1/predictions", "client", {"json": {"task_instance": 123}}, 422),
    ("unknown task instance", "POST", "/v1/predictions", "client", {"json": {"task_instance": "Lift_Nothing"}}, 404),
    ("schema violation (material)", "POST", "/v1/predictions", "client",
     {"json": {**MOTOR, "object": {**MOTOR["object"], "components": [{"category": "Body", "material": "Steel"}]}}}, 422),
    ("unknown field", "POST", "/v1/jobs", "client", {"json": {**MOTOR, "method": "irmkg", "priority": 9}}, 422),
    ("unknown method", "POST", "/v1/jobs", "client", {"json": {**MOTOR, "method": "telepathy"}}, 422),
    ("oversized body", "POST", "/v1/sessions", "admin",
     {"content": b"head\trelation\ttail\n" + b"A\tMake\tB\n" * 700_000, "headers": {"Content-Type": "text/tab-separated-values"}}, 413),
    ("oversized JSON body, streamed without a Content-Length", "POST", "/v1/predictions:batch", "client",
     {"content": (b"x" * 65536 for _ in range(120)), "headers": {"Content-Type": "application/json"}}, 413),
    ("oversized JSON body, streamed to a job submission", "POST", "/v1/jobs", "client",
     {"content": (b" " * 65536 for _ in range(120)), "headers": {"Content-Type": "application/json"}}, 413),
    ("oversized upload, streamed without a Content-Length", "POST", "/v1/sessions", "admin",
     {"content": (b"A\tMake\tB\n" * 8000 for _ in range(120)), "headers": {"Content-Type": "text/tab-separated-values"}}, 413),
    ("deeply nested JSON", "POST", "/v1/jobs", "client", {"content": DEEP, "headers": {"Content-Type": "application/json"}}, 400),
    ("invalid UTF-8", "POST", "/v1/sessions", "admin",
     {"content": b"head\trelation\ttail\nPlier\tInstantiate_Object\tPlier_\xff\xfe\n", "headers": {"Content-Type": "text/tab-separated-values"}}, 422),
    ("NaN in JSON", "POST", "/v1/jobs/claim", "worker",
     {"content": '{"worker": "w", "lease_seconds": NaN}', "headers": {"Content-Type": "application/json"}}, 422),
    ("Infinity in JSON", "POST", "/v1/jobs/claim", "worker",
     {"content": '{"worker": "w", "lease_seconds": Infinity}', "headers": {"Content-Type": "application/json"}}, 422),
    ("SQL injection in a name", "POST", "/v1/predictions", "client", {"json": {"task_instance": "x'; DROP TABLE triples;--"}}, 422),
    ("SQL injection in a query filter", "GET", "/v1/triples?head=x%27%20OR%201%3D1%20--", "client", {}, 200),
    ("HTML injection in an upload", "POST", "/v1/sessions", "admin",
     {"json": {"triples": [{"head": "Plier", "relation": "Instantiate_Object", "tail": "<script>alert(1)</script>"}]}}, 422),
    ("path tricks in an export name", "GET", "/v1/kg/export?format=../../etc/passwd", "client", {}, 422),
    ("null byte in a name", "POST", "/v1/predictions", "client", {"json": {"task_instance": "Lift_Plier_1\u0000"}}, 422),
    ("over-long name", "POST", "/v1/predictions", "client", {"json": {"task_instance": "A" * 10_000}}, 422),
    ("batch over the limit", "POST", "/v1/predictions:batch", "client", {"json": {"items": [{"task_instance": "Lift_Plier_1"}] * 501}}, 413),
    ("bad pagination", "GET", "/v1/triples?limit=-5&offset=-1", "client", {}, 422),
    ("unsupported upload type", "POST", "/v1/sessions", "admin", {"content": b"hello", "headers": {"Content-Type": "text/plain"}}, 415),
    ("forged lease token", "POST", "/v1/jobs/1/outcome", "worker",
     {"json": {"lease_token": "forged-token-forged-token-forged", "success": True, "message": "", "evidence": {}}}, 404),
    ("wrong-role key: client claims", "POST", "/v1/jobs/claim", "client", {"json": {"worker": "w"}}, 403),
    ("wrong-role key: worker submits", "POST", "/v1/jobs", "worker", {"json": {**MOTOR, "method": "rule"}}, 403),
    ("wrong-role key: client uploads", "POST", "/v1/sessions", "client", {"json": {"triples": []}}, 403),
    ("no key", "POST", "/v1/jobs", None, {"json": {**MOTOR, "method": "rule"}}, 401),
    ("malformed Authorization header", "GET", "/v1/jobs", "garbage", {}, 401),
]


@pytest.mark.parametrize(("what", "method", "path", "role", "kw", "status"), CASES, ids=[c[0] for c in CASES])
def test_hostile_input_gets_a_clear_4xx_and_writes_nothing(api, what, method, path, role, kw, status):
    before = totals(api)
    headers = dict(kw.pop("headers", {}))
    if role == "garbage":
        headers["Authorization"] = "Basic Zm9vOmJhcg=="
    elif role:
        headers.update(api.key(role))
    r = api.request(method, path, headers=headers, **kw)
    if status == 200:  # an injection string in a filter is just a name that matches nothing
        assert r.status_code == 200 and r.json()["total"] == 0
    else:
        problem(r, status)
    assert totals(api) == before, what


def test_the_tables_survive_injection_strings(api):
    api.get("/v1/entities?prefix=%27%3B%20DROP%20TABLE%20entities%3B--", headers=api.key("client"))
    assert api.get("/v1/entities?limit=1", headers=api.key("client")).json()["total"] > 900


def test_a_replayed_lease_token_of_another_job_is_refused(api):
    client, worker = api.key("client"), api.key("worker")
    a = api.post("/v1/jobs", json={**MOTOR, "method": "rule"}, headers=client).json()["id"]
    b = api.post("/v1/jobs", json={**MOTOR, "method": "rule"}, headers=client).json()["id"]
    first = api.post("/v1/jobs/claim", json={"worker": "w"}, headers=worker).json()
    assert first["job"]["id"] == a
    outcome = {"lease_token": first["lease_token"], "success": True, "message": "ok", "evidence": {}}
    assert api.post(f"/v1/jobs/{a}/outcome", json=outcome, headers=worker).status_code == 201
    api.post("/v1/jobs/claim", json={"worker": "w"}, headers=worker)
    problem(api.post(f"/v1/jobs/{b}/outcome", json=outcome, headers=worker), 409)
    assert api.get(f"/v1/jobs/{b}", headers=client).json()["outcome"] is None


def test_error_bodies_do_not_echo_markup_unescaped_as_html(api):
    r = api.post("/v1/predictions", json={"task_instance": "<img src=x onerror=alert(1)>"}, headers=api.key("client"))
    assert r.headers["content-type"].startswith("application/problem+json")
    json.loads(r.text)  # JSON, never an HTML page that a browser would render


def test_errors_echo_at_most_80_characters_of_a_long_input(api):
    long = "A" * 150
    for r in (api.post("/v1/predictions", json={"task": long, "object": MOTOR["object"]}, headers=api.key("client")),
              api.post("/v1/jobs", json={"task": "Lift", "method": "rule", "object": {**MOTOR["object"], "components": [
                  {"category": "Body", "material": long}]}}, headers=api.key("client")),
              api.get("/v1/links", params={"relation": long, "head": "Grasp_Cross_Saw"}, headers=api.key("client")),
              api.get("/v1/links", params={"relation": "Which_Gripper", "head": long}, headers=api.key("client"))):
        body = problem(r, r.status_code)
        text = body["detail"] + " ".join(body["errors"])
        assert "A" * 80 + "…" in text and "A" * 81 not in text, text


def test_a_method_a_path_does_not_take_is_405_with_allow_and_healthz_answers_head(api):
    r = api.delete("/v1/predictions", headers=api.key("client"))
    assert r.status_code == 405 and r.json()["code"] == "method_not_allowed" and r.headers["allow"] == "POST"
    assert api.head("/healthz").status_code == 200


NUL_JSON = "\\u0000"  # how JSON writes U+0000


def test_a_nul_character_anywhere_in_an_api_request_is_refused_naming_where_and_writes_nothing(api):
    """PostgreSQL refuses U+0000 in every text and JSON column and SQLite would store it: the service refuses it
    at the door, on both, before any route runs."""
    client, worker, admin = api.key("client"), api.key("worker"), api.key("admin")
    api.post("/v1/jobs", json={**MOTOR, "method": "rule"}, headers=client)
    lease = api.post("/v1/jobs/claim", json={"worker": "w"}, headers=worker).json()
    job, outcome = lease["job"]["id"], {"lease_token": lease["lease_token"], "success": True, "evidence": {}}
    keys = len(api.get("/v1/keys", headers=admin).json()["items"])
    sessions = api.get("/v1/sessions", headers=admin).json()["total"]

    def refused(r, where: str) -> None:
        body = problem(r, 422)
        assert body["code"] == "invalid_text" and body["errors"] == [f"{where}: holds a NUL character"], body

    def post_json(path: str, value: dict, headers: dict):
        text = json.dumps(value)
        return api.post(path, content=text, headers={**headers, "Content-Type": "application/json"}), text.index(NUL_JSON)

    for path, value, headers in ((f"/v1/jobs/{job}/outcome", {**outcome, "message": "a\u0000b"}, worker),
                                 (f"/v1/jobs/{job}/outcome", {**outcome, "evidence": {"tilt\u0000": 1}}, worker),
                                 ("/v1/keys", {"role": "client", "name": "line 3\u0000"}, admin)):
        r, at = post_json(path, value, headers)
        refused(r, f"the body (at byte {at})")
    refused(api.get("/v1/jobs", params={"tag": "WO\u00004711"}, headers=client), "the query parameter `tag`")
    refused(api.get("/v1/entities/Plier%00", headers=client), "the path")
    tsv = b"head\trelation\ttail\nPlier\tInstantiate_Object\tPlier_\x00\n"
    refused(api.post("/v1/sessions", content=tsv, headers={**admin, "Content-Type": "text/tab-separated-values"}),
            f"the body (at byte {tsv.index(0)})")
    assert api.get(f"/v1/jobs/{job}", headers=client).json()["state"] == "leased"  # no outcome was written
    assert len(api.get("/v1/keys", headers=admin).json()["items"]) == keys
    assert api.get("/v1/sessions", headers=admin).json()["total"] == sessions
    # A backslash before "u0000" is text, not a NUL: a Windows path in a message is kept as it is.
    r = api.post(f"/v1/jobs/{job}/outcome", json={**outcome, "message": "log in C:\\u0000\\cell"}, headers=worker)
    assert r.status_code == 201, r.text
    assert api.get(f"/v1/jobs/{job}", headers=client).json()["outcome"]["message"] == "log in C:\\u0000\\cell"


def test_an_upload_saved_as_utf16_is_named_as_such_not_as_nul_characters(api):
    """A spreadsheet's "Unicode text" export is UTF-16: every other byte is 0, yet it holds no NUL character."""
    admin = api.key("admin")
    before = api.get("/v1/sessions", headers=admin).json()["total"]
    tsv = "head\trelation\ttail\nPlier\tInstantiate_Object\tPlier_9\n".encode("utf-16")
    body = problem(api.post("/v1/sessions", content=tsv, headers={**admin, "Content-Type": "text/tab-separated-values"}), 422)
    assert body["code"] == "invalid_file" and body["detail"] == (
        'the body: UTF-16 text (it begins with a UTF-16 byte-order mark, as a spreadsheet\'s "Unicode text" export '
        "does); save it as UTF-8")
    latin = "head\trelation\ttail\nPlier\tInstantiate_Object\tZange_\xe4\n".encode("latin-1")
    body = problem(api.post("/v1/sessions", content=latin, headers={**admin, "Content-Type": "text/csv"}), 422)
    assert body["detail"] == f"the body (line 2): not valid UTF-8 (byte {latin.index(0xe4)})"
    assert api.get("/v1/sessions", headers=admin).json()["total"] == before
