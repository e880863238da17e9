"""The trainer when the database cannot be used: another process holds SQLite's write lock (a real lock, from a
second connection). It logs that in one line and tries again, rather than crash and be restarted with a
traceback; once the lock is released it takes the queued session (here one it must fail: there is no model)."""

from __future__ import annotations

import logging
import sqlite3
import threading
import time

from app.config import Settings
from app.db import migrate
from app.db.engine import Database
from app.kg.triples_io import SourcedTriple
from app.sessions import service as sessions
from app.trainer import serve_forever


def test_the_trainer_waits_out_a_locked_database_and_then_runs_the_queue(tmp_path, schema, caplog):
    path = tmp_path / "irmkg.sqlite3"
    db = Database(f"sqlite:///{path}", busy_timeout_ms=100)
    migrate.upgrade(db)
    queued = sessions.submit_upload(db, schema, [SourcedTriple("Plier", "Instantiate_Object", "Plier_9", line=None)])
    holder = sqlite3.connect(path, isolation_level=None)
    holder.execute("BEGIN IMMEDIATE")
    stop = threading.Event()
    trainer = threading.Thread(target=serve_forever, args=(db, schema, Settings(data_dir=tmp_path, trainer_poll_s=0.05), stop),
                               daemon=True)
    try:
        with caplog.at_level(logging.ERROR, logger="irmkg.trainer"):
            trainer.start()
            deadline = time.monotonic() + 30
            while not caplog.records and time.monotonic() < deadline:
                time.sleep(0.05)
        assert trainer.is_alive()
        [line] = [r.getMessage() for r in caplog.records]
        assert line.startswith("database unusable (database_unavailable: database is locked); trying again in 5 s")
        holder.execute("ROLLBACK")
        deadline = time.monotonic() + 60
        while sessions.get_session(db, queued.id).status in ("queued", "running") and time.monotonic() < deadline:
            time.sleep(0.1)
        done = sessions.get_session(db, queued.id)
        assert (done.status, done.error) == ("failed", "no active model to continue from")
    finally:
        stop.set()
        holder.close()
        trainer.join(timeout=30)
        db.dispose()
    assert not trainer.is_alive()
