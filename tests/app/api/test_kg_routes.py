"""Knowledge-graph reads through the API."""

from __future__ import annotations


def test_schema_lists_types_relations_and_setpoints(api):
    body = api.get("/v1/schema", headers=api.key("client")).json()
    assert len(body["entity_types"]) == 10 and len(body["relations"]) == 10
    assert body["setpoints"]["Electric_Screwdriver"] == {"unit": "Nm", "levels": {"Weak": 3.0, "Medium": 5.0, "Strong": 8.0}}


def test_entities_filter_by_type_and_prefix_with_one_pagination_shape(api):
    r = api.get("/v1/entities", params={"type": "Object_Class", "limit": 10}, headers=api.key("client")).json()
    assert r["total"] == 97 and len(r["items"]) == 10
    r = api.get("/v1/entities", params={"prefix": "Cross_"}, headers=api.key("client")).json()
    assert [i["name"] for i in r["items"]] == ["Cross_Saw"]
    r = api.get("/v1/entities", params={"prefix": "%"}, headers=api.key("client")).json()
    assert r["total"] == 0  # LIKE wildcards are literal
    r = api.get("/v1/entities", params={"type": "Spaceship"}, headers=api.key("client"))
    assert r.status_code == 422


def test_a_prefix_is_case_sensitive_like_every_name_lookup(api):
    get = lambda path, **params: api.get(path, params=params, headers=api.key("client"))  # noqa: E731
    assert [i["name"] for i in get("/v1/entities", prefix="Cross_S").json()["items"]] == ["Cross_Saw"]
    assert get("/v1/entities", prefix="cross_s").json() == {"items": [], "total": 0}
    assert get("/v1/entities", prefix="CROSS_SAW").json()["total"] == 0
    # the exact lookups the names found by prefix are used with
    assert get("/v1/entities/cross_saw").status_code == 404 and get("/v1/triples", head="grasp_cross_saw").json()["total"] == 0
    assert get("/v1/links", head="grasp_cross_saw", relation="Which_Gripper").status_code == 404
    # … and the 404 names the one meant
    assert get("/v1/entities/cross_saw").json()["detail"] == "unknown entity 'cross_saw' (did you mean Cross_Saw?)"
    assert get("/v1/links", head="grasp_cross_saw", relation="Which_Gripper").json()["detail"] == \
        "the model does not know 'grasp_cross_saw' (did you mean Grasp_Cross_Saw?)"
    assert get("/v1/links", head="Grasp_Cross_Saw", relation="which_gripper").json()["detail"].startswith(
        "unknown relation 'which_gripper' (did you mean Which_Gripper?)")
    assert get("/v1/entities/Nothing_Like_It").json()["detail"] == "unknown entity 'Nothing_Like_It'"


def test_errors_quote_at_most_80_characters_of_a_name(api):
    long = "N" * 300
    for path, params, status in (("/v1/entities/" + long, {}, 404), ("/v1/entities", {"type": long}, 422)):
        r = api.get(path, params=params, headers=api.key("client"))
        assert r.status_code == status and "N" * 80 + "…" in r.json()["detail"] and "N" * 81 not in r.json()["detail"]


def test_entity_detail_and_triples_filters(api):
    saw = api.get("/v1/entities/Cross_Saw", headers=api.key("client")).json()
    assert saw["type"] == "Object_Instance"
    assert {t["relation"] for t in saw["incoming"]} >= {"Instantiate_Object", "Is_Component_Of", "Include"}
    assert api.get("/v1/entities/Nope", headers=api.key("client")).status_code == 404
    r = api.get("/v1/triples", params={"relation": "Which_Gripper", "limit": 5}, headers=api.key("client")).json()
    assert r["total"] == 625 and len(r["items"]) == 5
    r = api.get("/v1/triples", params={"head": "Grasp_Cross_Saw"}, headers=api.key("client")).json()
    assert {t["relation"] for t in r["items"]} == {"Include", "Which_Gripper", "Which_Force", "Which_Component"}
    r = api.get("/v1/triples", params={"relation": "which_gripper"}, headers=api.key("client"))  # not an empty page
    assert r.status_code == 422 and r.json()["code"] == "schema_violation"
    assert r.json()["detail"] == "unknown relation 'which_gripper' (did you mean Which_Gripper?)"


def test_export_streams_tsv_and_jsonl(api):
    r = api.get("/v1/kg/export", params={"format": "tsv"}, headers=api.key("client"))
    lines = r.text.splitlines()
    assert r.headers["content-type"].startswith("text/tab-separated-values") and lines[0] == "head\trelation\ttail"
    assert len(lines) == 4229 + 1
    r = api.get("/v1/kg/export", params={"format": "jsonl"}, headers=api.key("client"))
    assert len(r.text.splitlines()) == 4229
