"""Real SQLite conditions for tests: a statement (a page limit, a short busy timeout) run on every connection an
engine opens."""

from __future__ import annotations

from sqlalchemy import event


def on_every_new_connection(db, statement: str):
    """Run `statement` on each connection the engine opens from now on; returns the undo."""
    def run(dbapi_conn, _record):
        dbapi_conn.execute(statement)

    event.listen(db.engine, "connect", run)
    db.engine.dispose()

    def undo():
        event.remove(db.engine, "connect", run)
        db.engine.dispose()

    return undo
