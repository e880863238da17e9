"""A session the database cannot take for a while — its disk is full, or another process holds the write lock —
is neither failed nor lost: the trainer trains on through heartbeats it cannot write, keeps the trained model in
memory and stores it once the database takes it, without training again. If meanwhile another trainer took
the session over, this one drops its model rather than store a second one. Real SQLite conditions: a page
limit, and a second connection holding the lock."""

from __future__ import annotations

import logging
import sqlite3
import threading
import time

import pytest

from app.config import get_settings
from app.models import registry
from app.sessions import service as sessions
from app.trainer import run_session
from tests.app.api.test_sessions import as_json, pliers_tasks
from tests.sqlite import on_every_new_connection


@pytest.fixture
def trainer(api, caplog):
    """Starts `run_session` for a freshly uploaded and claimed session in a thread; yields (start, session id)."""
    db = api.app.state.db
    if not db.is_sqlite:
        pytest.skip("SQLite's page limit and write lock; PostgreSQL's errors take the same path by their SQLSTATE")
    r = api.post("/v1/sessions", json=as_json(pliers_tasks(5)), headers=api.key("admin"))
    assert r.status_code == 202, r.text
    sid = r.json()["id"]
    assert sessions.claim_next(db) == sid
    stop = threading.Event()
    thread = threading.Thread(target=run_session, args=(db, api.app.state.schema, get_settings(), sid, stop), daemon=True)
    caplog.set_level(logging.INFO, logger="irmkg.trainer")
    yield thread.start, sid, thread
    stop.set()
    thread.join(timeout=60)
    assert not thread.is_alive()


def logged(caplog, text: str) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == "irmkg.trainer" and text in r.getMessage()]


def wait_for_store_refused(caplog, thread, timeout_s: float = 120.0) -> None:
    """Until the trainer says the database refused its model (or its thread ended, which fails the test)."""
    deadline = time.monotonic() + timeout_s
    while not logged(caplog, "cannot store its model"):
        assert thread.is_alive(), "the trainer ended without waiting to store its model"
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def test_a_model_the_full_database_cannot_take_waits_in_memory_and_is_stored_once_there_is_room(api, trainer, caplog):
    db = api.app.state.db
    start, sid, thread = trainer
    with db.read() as session:
        pages = session.connection().exec_driver_sql("PRAGMA page_count").scalar()
    undo = on_every_new_connection(db, f"PRAGMA max_page_count = {pages + 25}")  # room for heartbeats, not a model
    try:
        start()
        wait_for_store_refused(caplog, thread)
        waiting = sessions.get_session(db, sid)
        assert (waiting.status, waiting.model_version) == ("running", None)
        assert registry.count(db) == 1
    finally:
        undo()
    thread.join(timeout=60)
    done = sessions.get_session(db, sid)
    assert (done.status, done.model_version, done.attempts) == ("succeeded", 2, 1), done.error
    assert registry.get(db, 2).session_id == sid and "rem" in done.metrics
    [error] = logged(caplog, "cannot store its model")
    assert "(storage_full: database or disk is full)" in error
    assert logged(caplog, "the database took its model after all")


def test_a_lock_through_training_and_storing_neither_fails_the_session_nor_loses_its_model(api, trainer, caplog):
    db = api.app.state.db
    start, sid, thread = trainer
    undo = on_every_new_connection(db, "PRAGMA busy_timeout = 100")  # the service waits 10 s by default
    holder = sqlite3.connect(db.url.database, isolation_level=None)
    try:
        holder.execute("BEGIN IMMEDIATE")
        start()
        wait_for_store_refused(caplog, thread)
        assert logged(caplog, "heartbeat not written (database_unavailable); training goes on")
        assert sessions.get_session(db, sid).status == "running"
        holder.execute("ROLLBACK")
        thread.join(timeout=60)
    finally:
        holder.close()
        undo()
    done = sessions.get_session(db, sid)
    assert (done.status, done.model_version, done.attempts) == ("succeeded", 2, 1), done.error


def test_a_session_another_trainer_took_over_meanwhile_is_not_stored_twice(api, trainer, caplog):
    db = api.app.state.db
    start, sid, thread = trainer
    undo = on_every_new_connection(db, "PRAGMA busy_timeout = 100")
    holder = sqlite3.connect(db.url.database, isolation_level=None)
    try:
        holder.execute("BEGIN IMMEDIATE")
        start()
        wait_for_store_refused(caplog, thread)
        # What requeue_stale and another trainer's claim_next do once this one's heartbeat has gone stale.
        holder.execute("UPDATE learning_sessions SET attempts = attempts + 1 WHERE id = ?", (sid,))
        holder.execute("COMMIT")
        thread.join(timeout=60)
    finally:
        holder.close()
        undo()
    assert logged(caplog, "another trainer took it over")
    row = sessions.get_session(db, sid)
    assert (row.status, row.model_version, row.attempts) == ("running", None, 2)  # the other trainer's to finish
    assert registry.count(db) == 1
