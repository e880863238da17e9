"""Engine and sessions. On SQLite: WAL, foreign keys and busy_timeout on every connection; writes run in
`BEGIN IMMEDIATE` transactions so two writers queue on the lock instead of failing mid-transaction."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
import os
import shutil
from pathlib import Path

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session, sessionmaker

from app.config import ConfigError, Settings


def _configure_sqlite(engine: Engine, busy_timeout_ms: int) -> None:
    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_conn, _record):  # noqa: ANN001 - DBAPI types
        dbapi_conn.isolation_level = None  # let the "begin" hook below emit BEGIN itself
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA foreign_keys=ON")
        cur.execute(f"PRAGMA busy_timeout={int(busy_timeout_ms)}")
        cur.execute("PRAGMA synchronous=NORMAL")  # durable under WAL except on power loss mid-checkpoint
        cur.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn):  # noqa: ANN001
        mode = conn.get_execution_options().get("sqlite_begin", "DEFERRED")
        conn.exec_driver_sql(f"BEGIN {mode}")


def database_unusable(exc: OperationalError) -> tuple[str, str, int] | None:
    """What a database error tells the client, when it is the database's state and passes: its disk is full, or
    it is locked, restarting or unreachable — (code, detail, seconds to wait). None for a fault of the service
    (SQLite reports a missing table or a bad statement as an OperationalError too)."""
    text = str(exc.orig).lower()
    if any(fault in text for fault in ("no such table", "no such column", "syntax error", "has no column")):
        return None
    if "disk is full" in text or "no space left" in text or getattr(exc.orig, "sqlstate", None) == "53100":
        return ("storage_full", "the database's disk is full, so the request was not carried out; free space (old "
                "backups, `irmkg models prune`) and retry", 60)
    return ("database_unavailable", "the database cannot be used right now (it is locked, restarting or unreachable), "
            "so the request may not have been carried out; retry it, with the same Idempotency-Key", 5)


class Database:
    """The service's database: one engine, read sessions and immediate write sessions."""

    def __init__(self, url: str, *, busy_timeout_ms: int = 10_000) -> None:
        self.url = make_url(url)
        self.is_sqlite = self.url.get_backend_name() == "sqlite"
        if self.is_sqlite and self.url.database and self.url.database != ":memory:":
            Path(self.url.database).parent.mkdir(parents=True, exist_ok=True)
        self.engine = create_engine(self.url, pool_pre_ping=not self.is_sqlite)
        if self.is_sqlite:
            _configure_sqlite(self.engine, busy_timeout_ms)
        self._writer = self.engine.execution_options(sqlite_begin="IMMEDIATE") if self.is_sqlite else self.engine
        self._read_sessions = sessionmaker(self.engine, expire_on_commit=False)
        self._write_sessions = sessionmaker(self._writer, expire_on_commit=False)

    @classmethod
    def from_settings(cls, settings: Settings) -> Database:
        """The configured database; a data directory or SQLite file that cannot be written is a ConfigError."""
        if not settings.database_url or not settings.secret_key:  # the SQLite file or secret.key live there
            settings.check_data_dir()
        try:
            db = cls(settings.resolved_database_url, busy_timeout_ms=settings.sqlite_busy_timeout_ms)
        except OSError as exc:  # the directory of an IRMKG_DATABASE_URL SQLite file
            raise ConfigError(f"IRMKG_DATABASE_URL: cannot create the SQLite file's directory ({exc})") from None
        path = Path(db.url.database) if db.is_sqlite and db.url.database not in (None, "", ":memory:") else None
        if path is not None and (not os.access(path.parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK))):
            raise ConfigError(f"{path}: the SQLite database (or its directory) is not writable by this user "
                              f"({'IRMKG_DATABASE_URL' if settings.database_url else 'IRMKG_DATA_DIR'})")
        return db

    @contextmanager
    def read(self) -> Iterator[Session]:
        with self._read_sessions() as session:
            yield session

    @contextmanager
    def write(self) -> Iterator[Session]:
        """One all-or-nothing write transaction: committed on success, rolled back on any error."""
        with self._write_sessions() as session, session.begin():
            yield session

    def storage(self) -> tuple[int, int | None]:
        """(bytes the database takes, bytes free on the disk that holds it). SQLite: the file with its -wal;
        PostgreSQL: pg_database_size, and None for the free space, which is the server's disk."""
        if not self.is_sqlite:
            with self.read() as session:
                return int(session.connection().exec_driver_sql("SELECT pg_database_size(current_database())").scalar()), None
        path = Path(self.url.database or "")
        if not self.url.database or self.url.database == ":memory:" or not path.exists():
            return 0, None
        size = sum(p.stat().st_size for p in (path, path.with_name(path.name + "-wal")) if p.exists())
        return size, shutil.disk_usage(path.parent).free

    def dispose(self) -> None:
        self.engine.dispose()
