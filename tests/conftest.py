"""Shared fixtures: every test gets its own data directory and a real SQLite file in it."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.config import Settings, get_settings
from app.db import migrate
from app.db.engine import Database
from app.kg.schema import GraphSchema, load_schema


@pytest.fixture
def settings(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Settings:
    monkeypatch.setenv("IRMKG_DATA_DIR", str(tmp_path / "data"))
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
