"""Migrations up and down on a real SQLite file (or PostgreSQL with IRMKG_TEST_POSTGRES), and the
connection settings every connection gets."""

from __future__ import annotations

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect, text

from app.db import migrate
from app.db.engine import Database
from app.db.models import Base
from tests import pg

sqlite_only = pytest.mark.skipif(bool(pg.SERVER), reason="SQLite connection settings; this run is on PostgreSQL")

TABLES = {"entity_types", "relations", "learning_sessions", "entities", "triples"}


def test_upgrade_creates_every_table_and_downgrade_removes_them(settings):
    db = Database.from_settings(settings)
    assert db.url.database.endswith("irmkg.sqlite3") or (pg.SERVER and db.url.get_backend_name() == "postgresql")
    migrate.upgrade(db)
    assert TABLES <= set(inspect(db.engine).get_table_names())
    assert migrate.current_revision(db) == migrate.head_revision(db)
    migrate.downgrade(db, "base")
    assert not TABLES & set(inspect(db.engine).get_table_names())
    assert migrate.current_revision(db) is None
    migrate.upgrade(db)  # and up again
    assert TABLES <= set(inspect(db.engine).get_table_names())


def test_a_seeded_database_goes_down_to_base_and_up_again(settings, schema):
    """Batch mode copies and drops tables that others refer to: on SQLite that needs the foreign keys off
    during the migration, and back on after it for every connection."""
    from app.kg.service import load_seed

    db = Database.from_settings(settings)
    migrate.upgrade(db)
    load_seed(db, schema, settings.seed_path)
    migrate.downgrade(db, "base")
    assert migrate.current_revision(db) is None and set(inspect(db.engine).get_table_names()) <= {"alembic_version"}
    migrate.upgrade(db)
    assert load_seed(db, schema, settings.seed_path).added > 0
    if not pg.SERVER:
        with db.engine.connect() as conn:
            assert conn.execute(text("PRAGMA foreign_keys")).scalar() == 1


def test_the_joint_probability_column_is_filled_in_from_the_stored_plans(settings):
    """Migration 0013 computes each job's joint probability from its parameters, and leaves plans without
    probabilities (rule, explicit) null."""
    import json

    db = Database.from_settings(settings)
    migrate.upgrade(db, "0012")
    plans = {1: {"gripper": "Soft_Gripper", "probabilities": {"gripper": 0.5, "force": 0.8, "component": 0.25}},
             2: {"gripper": "Parallel_Jaw_Gripper", "probabilities": None}, 3: {"gripper": "Parallel_Jaw_Gripper"}}
    with db.engine.begin() as conn:
        for job_id, plan in plans.items():
            conn.execute(text("INSERT INTO jobs (id, state, method, task_category, task_instance, object_class, "
                              "description, parameters, tag, seed, attempts, max_attempts, alternative, retries, "
                              "created_at) VALUES (:id, 'completed', 'irmkg', 'Grasp', 'Grasp_X', 'Saw', '[]', :p, "
                              "NULL, 0, 1, 3, 0, 0, '2026-12-01 08:00:00')"), {"id": job_id, "p": json.dumps(plan)})
    migrate.upgrade(db)
    with db.engine.connect() as conn:
        found = dict(conn.execute(text("SELECT id, joint_probability FROM jobs ORDER BY id")).all())
    assert found == {1: 0.1, 2: None, 3: None}


def test_migrations_create_exactly_the_orm_tables(db):
    with db.engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
    assert diff == []


def test_ensure_current_upgrades_a_fresh_file_once(settings):
    db = Database.from_settings(settings)
    assert migrate.current_revision(db) is None
    migrate.ensure_current(db)
    migrate.ensure_current(db)  # a no-op the second time
    assert migrate.current_revision(db) == migrate.head_revision(db)


@sqlite_only
def test_every_connection_uses_wal_foreign_keys_and_busy_timeout(db):
    with db.engine.connect() as conn:
        assert conn.execute(text("PRAGMA journal_mode")).scalar() == "wal"
        assert conn.execute(text("PRAGMA foreign_keys")).scalar() == 1
        assert conn.execute(text("PRAGMA busy_timeout")).scalar() == 10_000


@sqlite_only
def test_write_sessions_take_the_write_lock_at_begin(db, tmp_path):
    """A second writer cannot start while the first holds an immediate transaction."""
    import sqlite3

    other = sqlite3.connect(db.url.database, timeout=0.05, isolation_level=None)
    with db.write() as session:
        session.execute(text("SELECT 1"))  # nothing written yet, but BEGIN IMMEDIATE already holds the lock
        try:
            other.execute("BEGIN IMMEDIATE")
            locked = False
            other.execute("ROLLBACK")
        except sqlite3.OperationalError as exc:
            locked = "locked" in str(exc)
    other.close()
    assert locked
