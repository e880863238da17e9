"""A running service in-process: real SQLite file, seeded graph, a small trained model, keys of each role."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from app.api.app import create_app, prepare
from app.auth import keys
from app.config import get_settings
from app.trainer import ensure_initial_model
from tests import pg

SMALL = {"IRMKG_DIM": "16", "IRMKG_INITIAL_STEPS": "300", "IRMKG_SESSION_STEPS": "150", "IRMKG_MODEL_POLL_S": "0",
         "IRMKG_KEY_CACHE_S": "0"}


@pytest.fixture(scope="session")
def service_dir(tmp_path_factory):
    """One seeded database with a first model, copied for each test that writes (training once is enough)."""
    import os

    base = tmp_path_factory.mktemp("service")
    old = {k: os.environ.get(k) for k in [*SMALL, "IRMKG_DATA_DIR", "IRMKG_DATABASE_URL"]}
    os.environ.update(SMALL, IRMKG_DATA_DIR=str(base / "data"))
    template = pg.create_database() if pg.SERVER else None  # PostgreSQL runs: each test copies this database
    if template:
        os.environ["IRMKG_DATABASE_URL"] = template
    else:
        os.environ.pop("IRMKG_DATABASE_URL", None)
    get_settings.cache_clear()
    settings = get_settings()
    db, schema = prepare(settings)
    ensure_initial_model(db, schema, settings)
    secret = keys.load_secret(None, settings.data_dir)
    tokens = {role: keys.create_key(db, secret, role, f"test {role}")[1] for role in keys.ROLES}
    db.dispose()
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
    get_settings.cache_clear()
    yield base / "data", tokens, template
    if template:
        pg.drop_database(template)


@pytest.fixture
def api(service_dir, tmp_path, monkeypatch):
    import shutil

    src, tokens, template = service_dir
    data = tmp_path / "data"
    shutil.copytree(src, data)
    monkeypatch.setenv("IRMKG_DATA_DIR", str(data))
    copy = pg.create_database(template=pg.database_name(template)) if template else None
    if copy:
        monkeypatch.setenv("IRMKG_DATABASE_URL", copy)
    else:
        monkeypatch.delenv("IRMKG_DATABASE_URL", raising=False)
    for k, v in SMALL.items():
        monkeypatch.setenv(k, v)
    get_settings.cache_clear()
    with TestClient(create_app(get_settings())) as client:
        client.tokens = tokens
        client.key = lambda role: {"Authorization": f"Bearer {tokens[role]}"}
        yield client
    get_settings.cache_clear()
    if copy:
        pg.drop_database(copy)


@pytest.fixture
def service_with(service_dir, tmp_path, monkeypatch):
    """A factory: the service on a copy of the seeded SQLite file with extra settings (`IRMKG_*` values), as
    TestClients from given client addresses. SQLite only: what it is for (rate limits, key caches, middleware)
    lives in the process, which one database run covers."""
    import shutil

    src, tokens, template = service_dir
    if template:
        pytest.skip("per-process behaviour; one database run is enough")
    shutil.copytree(src, tmp_path / "data")
    monkeypatch.delenv("IRMKG_DATABASE_URL", raising=False)
    clients = []

    def make(env: dict[str, str], addresses=(("203.0.113.7", 40000),)):
        for k, v in {**SMALL, "IRMKG_DATA_DIR": str(tmp_path / "data"), **env}.items():
            monkeypatch.setenv(k, v)
        get_settings.cache_clear()
        app = create_app(get_settings())
        made = []
        for address in addresses:
            client = TestClient(app, client=address)
            client.__enter__()
            client.tokens = tokens
            client.key = lambda role: {"Authorization": f"Bearer {tokens[role]}"}
            clients.append(client)
            made.append(client)
        return made

    yield make
    for client in reversed(clients):
        client.__exit__(None, None, None)
    get_settings.cache_clear()
