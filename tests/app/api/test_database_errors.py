"""When the database, not the request, is the problem — its disk is full, or it is locked — the API answers
503 with a code that says which and a Retry-After, writes nothing, and serves again once it passes. Both are
real SQLite conditions: a page limit the inserts run into, and another process holding the write lock."""

from __future__ import annotations

import sqlite3

import pytest
from sqlalchemy import func, select
from sqlalchemy.exc import OperationalError

from app.db.engine import database_unusable
from app.db.models import Job
from tests.sqlite import on_every_new_connection

JOB = {"task_instance": "Lift_Plier_1", "method": "rule"}


def jobs_stored(db) -> int:
    with db.read() as session:
        return session.scalar(select(func.count()).select_from(Job))


def test_a_full_disk_is_503_storage_full_and_nothing_is_written(api, caplog):
    db = api.app.state.db
    if not db.is_sqlite:
        pytest.skip("a page limit is SQLite's; PostgreSQL's disk-full error takes the same path by its SQLSTATE")
    before = jobs_stored(db)
    with db.read() as session:
        pages = session.connection().exec_driver_sql("PRAGMA page_count").scalar()
    undo = on_every_new_connection(db, f"PRAGMA max_page_count = {pages}")
    try:
        batch = {"items": [{**JOB, "tag": f"WO-{i:04d}-" + "x" * 150} for i in range(400)]}  # more than the free pages
        r = api.post("/v1/jobs:batch", json=batch, headers=api.key("client"))
    finally:
        undo()
    assert r.status_code == 503 and r.headers["retry-after"] == "60", r.text
    assert r.json()["code"] == "storage_full" and "disk is full" in r.json()["detail"]
    assert jobs_stored(db) == before  # the batch is all or nothing
    assert any(rec.levelname == "ERROR" and "storage_full" in rec.getMessage() for rec in caplog.records)
    assert api.post("/v1/jobs", json=JOB, headers=api.key("client")).status_code == 201  # space again


def test_a_database_locked_by_another_process_is_503_database_unavailable_until_it_is_released(api):
    db = api.app.state.db
    if not db.is_sqlite:
        pytest.skip("SQLite's write lock")
    undo = on_every_new_connection(db, "PRAGMA busy_timeout = 200")  # the service waits 10 s by default
    holder = sqlite3.connect(db.url.database, isolation_level=None)
    try:
        holder.execute("BEGIN IMMEDIATE")
        r = api.post("/v1/jobs", json=JOB, headers={**api.key("client"), "Idempotency-Key": "order-1"})
        assert r.status_code == 503 and r.headers["retry-after"] == "5", r.text
        assert r.json()["code"] == "database_unavailable" and "Idempotency-Key" in r.json()["detail"]
        holder.execute("ROLLBACK")
        again = api.post("/v1/jobs", json=JOB, headers={**api.key("client"), "Idempotency-Key": "order-1"})
        assert again.status_code == 201, again.text  # the 503 was not kept as the key's answer
    finally:
        holder.close()
        undo()


@pytest.mark.parametrize(("driver_error", "code"), [
    (sqlite3.OperationalError("database or disk is full"), "storage_full"),
    (sqlite3.OperationalError("database is locked"), "database_unavailable"),
    (sqlite3.OperationalError("no such table: jobs"), None),  # a fault of the service (a missed migration): 500
    (sqlite3.OperationalError('near "SELEC": syntax error'), None),
])
def test_what_a_database_error_tells_the_client(driver_error, code):
    unusable = database_unusable(OperationalError("SELECT 1", {}, driver_error))
    assert (unusable[0] if unusable else None) == code


def test_postgresql_errors_are_told_apart_by_their_sqlstate():
    psycopg = pytest.importorskip("psycopg")
    full = OperationalError("INSERT …", {}, psycopg.errors.DiskFull("could not extend file \"base/16384/16402\""))
    down = OperationalError("SELECT 1", {}, psycopg.OperationalError("connection refused"))
    assert database_unusable(full)[0] == "storage_full" and database_unusable(down)[0] == "database_unavailable"
