"""API keys: created by an admin, shown once, stored hashed, revocable."""

from __future__ import annotations

import time

import pytest

from app.auth import keys
from app.auth.keys import VerifiedKeys


@pytest.fixture
def cached(service_with):
    """The service with the production-like key cache (verified keys trusted for a minute)."""
    [client] = service_with({"IRMKG_KEY_CACHE_S": "60"})
    return client


def test_create_use_and_revoke_a_key(api):
    r = api.post("/v1/keys", json={"role": "client", "name": "MES line 3"}, headers=api.key("admin"))
    assert r.status_code == 201 and r.headers["cache-control"] == "no-store"  # the key is in this answer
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


def test_a_revoked_key_is_refused_at_once_even_while_it_is_in_the_cache(cached):
    r = cached.post("/v1/keys", json={"role": "client", "name": "line 5"}, headers=cached.key("admin"))
    key, key_id = r.json()["key"], r.json()["id"]
    headers = {"Authorization": f"Bearer {key}"}
    assert cached.get("/v1/schema", headers=headers).status_code == 200  # now cached for 60 s
    assert cached.delete(f"/v1/keys/{key_id}", headers=cached.key("admin")).status_code == 204
    r = cached.get("/v1/schema", headers=headers)
    assert r.status_code == 401 and r.json()["code"] == "unauthorized"
    assert cached.get("/v1/schema", headers=cached.key("client")).status_code == 200  # other keys stay cached


def test_forgetting_a_key_drops_only_its_entries():
    class Row:
        def __init__(self, id):
            self.id = id

    cache = VerifiedKeys(b"secret", ttl_s=60)
    cache.put("irmkg_c_one", Row(1))
    cache.put("irmkg_c_two", Row(2))
    cache.forget(1)
    assert cache.get("irmkg_c_one") is None and cache.get("irmkg_c_two").id == 2


def test_the_server_secret_is_created_once_whole_and_private_even_by_processes_racing(tmp_path):
    import os
    import stat
    from concurrent.futures import ProcessPoolExecutor

    data = tmp_path / "data"
    with ProcessPoolExecutor(4) as pool:
        got = list(pool.map(keys.load_secret, [None] * 8, [data] * 8))
    assert len(set(got)) == 1 and len(got[0]) == 64  # every process has the same, whole secret
    assert stat.S_IMODE(os.stat(data / "secret.key").st_mode) == 0o600
    assert sorted(p.name for p in data.iterdir()) == ["secret.key"]  # no temporary file left behind
    assert keys.load_secret(None, data) == got[0] and keys.load_secret("explicit", data) == b"explicit"
