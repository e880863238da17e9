"""PostgreSQL for the database-facing and end-to-end suites: with IRMKG_TEST_POSTGRES set to a server URL
(e.g. postgresql+psycopg://irmkg:irmkg@127.0.0.1/postgres, a role allowed to create databases) every test
gets a fresh database there instead of a SQLite file; `.ci/run` runs those suites both ways."""

from __future__ import annotations

import os
import uuid

from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url

SERVER = os.environ.get("IRMKG_TEST_POSTGRES")


def _admin():
    return create_engine(SERVER, isolation_level="AUTOCOMMIT", pool_pre_ping=True)


def create_database(template: str | None = None) -> str:
    """A new empty database (or a copy of `template`); returns its URL."""
    name = f"irmkg_t_{uuid.uuid4().hex[:12]}"
    engine = _admin()
    with engine.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"' + (f' TEMPLATE "{template}"' if template else "")))
    engine.dispose()
    return make_url(SERVER).set(database=name).render_as_string(hide_password=False)


def drop_database(url: str) -> None:
    name = make_url(url).database
    engine = _admin()
    with engine.connect() as conn:
        conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    engine.dispose()


def database_name(url: str) -> str:
    return make_url(url).database
