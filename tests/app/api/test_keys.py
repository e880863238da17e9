"""API keys: created by an admin, shown once, stored hashed, revocable."""

from __future__ import annotations

import time

from app.auth.keys import VerifiedKeys


def test_create_use_and_revoke_a_key(api):
    r = api.post("/v1/keys", json={"role": "client", "name": "MES line 3"}, headers=api.key("admin"))
    assert r.status_code == 201
    key, key_id = r.json()["key"], r.json()["id"]
    listed = api.get("/v1/keys", headers=api.key("admin")).json()["items"]
    assert all("key" not in k for k in listed) and any(k["name"] == "MES line 3" for k in listed)
    headers = {"Authorization": f"Bearer {key}"}
    assert api.get("/v1/schema", headers=headers).status_code == 200
    assert api.get("/v1/schema", headers={"X-API-Key": key}).status_code == 200
    assert api.delete(f"/v1/keys/{key_id}", headers=api.key("admin")).status_code == 204
    assert api.get("/v1/schema", headers=headers).status_code == 401
    assert api.delete(f"/v1/keys/{key_id}", headers=api.key("admin")).status_code == 404
    assert api.post("/v1/keys", json={"role": "root"}, headers=api.key("admin")).status_code == 422


def test_keys_are_stored_only_as_hashes(api):
    key = api.post("/v1/keys", json={"role": "worker"}, headers=api.key("admin")).json()["key"]
    raw = api.app.state.db.engine.raw_connection()
    try:
        rows = raw.execute("SELECT prefix, key_hash FROM api_keys").fetchall()
    finally:
        raw.close()
    assert all(key != h and key[12:] not in h for _, h in rows)


def test_the_verified_key_cache_expires():
    cache = VerifiedKeys(b"secret", ttl_s=0.05)
    cache.put("irmkg_c_abc", "row")
    assert cache.get("irmkg_c_abc") == "row" and cache.get("irmkg_c_other") is None
    time.sleep(0.06)
    assert cache.get("irmkg_c_abc") is None
