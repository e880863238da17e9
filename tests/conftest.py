"""Shared fixtures: every test gets its own data directory and a real SQLite file in it."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.config import Settings, get_settings
from app.db import migrate
from app.db.engine import Database
from app.kg.schema import GraphSchema, load_schema
from tests import pg


@pytest.fixture
def database_url():
    """None (the SQLite file in the data directory), or a fresh PostgreSQL database (IRMKG_TEST_POSTGRES)."""
    if not pg.SERVER:
        yield None
        return
    url = pg.create_database()
    yield url
    pg.drop_database(url)


@pytest.fixture
def settings(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, database_url: str | None) -> Settings:
    monkeypatch.setenv("IRMKG_DATA_DIR", str(tmp_path / "data"))
    if database_url:
        monkeypatch.setenv("IRMKG_DATABASE_URL", database_url)
    else:
        monkeypatch.delenv("IRMKG_DATABASE_URL", raising=False)
    get_settings.cache_clear()
    yield get_settings()
    get_settings.cache_clear()


@pytest.fixture
def db(settings: Settings) -> Database:
    database = Database.from_settings(settings)
    migrate.upgrade(database)
    yield database
    database.dispose()


@pytest.fixture(scope="session")
def schema() -> GraphSchema:
    return load_schema(Settings().schema_path)
