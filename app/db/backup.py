"""Online backup and restore of the SQLite database, which is the installation's whole state (model
artifacts live in its rows; the data directory's `secret.key` is the only other file, see `irmkg db backup`).

A backup is taken with SQLite's online backup API, in one step: it reads a consistent snapshot under a
read transaction while the service keeps writing (WAL readers do not block writers), which a file copy
cannot (it can tear between the database file and its `-wal`). The copy is verified (`PRAGMA
integrity_check`, at this code's newest migration) before it is renamed into place, so a backup file that
exists is complete. A restore verifies the backup first, refuses while any process holds the database open,
keeps the previous file as `<name>.before-restore` and upgrades the restored one to the newest revision."""

from __future__ import annotations

import os
import sqlite3
from dataclasses import dataclass
from pathlib import Path

from app.db import migrate
from app.db.engine import Database
from app.errors import IrmkgError

COUNTED = ("triples", "model_versions", "jobs", "outcomes")
BUSY_TIMEOUT_S = 10.0  # how long the snapshot's read waits for a writer's lock (only a checkpoint takes one)


class BackupError(IrmkgError):
    code = "backup"


@dataclass
class Contents:
    path: Path
    size_bytes: int
    revision: str | None
    counts: dict[str, int]

    def summary(self) -> str:
        held = ", ".join(f"{n} {table.replace('_', ' ')}" for table, n in self.counts.items())
        return f"{self.path}: {self.size_bytes / 1e6:.1f} MB, revision {self.revision}; {held}"


def _sqlite_path(db: Database, doing: str) -> Path:
    if not db.is_sqlite:
        url = db.url.set(drivername="postgresql").render_as_string(hide_password=True)
        how = (f"pg_dump -Fc -f irmkg.dump '{url}'" if doing == "back up" else
               f"stop the service, then pg_restore --clean -d '{url}' irmkg.dump")
        raise BackupError(f"`irmkg db {'backup' if doing == 'back up' else 'restore'}` handles the SQLite file only; "
                          f"this installation uses {db.url.get_backend_name()}: {doing} with "
                          f"{'pg_dump' if doing == 'back up' else 'pg_restore'} ({how})")
    if not db.url.database or db.url.database == ":memory:":
        raise BackupError("the database is in memory: there is no file to back up or restore")
    return Path(db.url.database)


def inspect_file(path: Path) -> Contents:
    """Check that `path` is an intact irmkg SQLite database at a revision this code knows; what it holds."""
    if not path.is_file():
        raise BackupError(f"{path}: no such file")
    try:
        conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    except sqlite3.Error as exc:
        raise BackupError(f"{path}: cannot be opened as a SQLite database ({exc})") from None
    try:
        try:
            problems = [row[0] for row in conn.execute("PRAGMA integrity_check(20)")]
            if problems != ["ok"]:
                raise BackupError(f"{path}: the SQLite integrity check fails: " + "; ".join(problems[:5]))
            tables = {row[0] for row in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
            if "alembic_version" not in tables:
                raise BackupError(f"{path}: not an irmkg database (no alembic_version table)")
            row = conn.execute("SELECT version_num FROM alembic_version").fetchone()
            revision = row[0] if row else None
            if not migrate.is_known(revision):
                raise BackupError(f"{path}: at migration revision {revision!r}, which this code does not have (its "
                                  f"newest is {migrate.head_revision()!r}): written by a newer version of irmkg")
            counts = {t: conn.execute(f"SELECT count(*) FROM {t}").fetchone()[0] if t in tables else 0 for t in COUNTED}
        except sqlite3.DatabaseError as exc:  # "file is not a database", "database disk image is malformed"
            raise BackupError(f"{path}: not a usable SQLite database ({exc})") from None
    finally:
        conn.close()
    return Contents(path, path.stat().st_size, revision, counts)


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _copy(source: Path, target: Path, busy_timeout_s: float) -> None:
    """A consistent snapshot of `source` in `target` (a new, self-contained file: no -wal beside it)."""
    src = sqlite3.connect(f"file:{source}?mode=ro", uri=True, timeout=busy_timeout_s)
    dst = sqlite3.connect(target)
    try:
        src.backup(dst)  # pages=-1: the whole database in one step, under one read transaction
        dst.execute("PRAGMA journal_mode=DELETE")
    finally:
        dst.close()
        src.close()
    with open(target, "rb") as f:
        os.fsync(f.fileno())


def backup(db: Database, target: Path, *, force: bool = False) -> Contents:
    source = _sqlite_path(db, "back up")
    if not source.is_file():
        raise BackupError(f"there is no database at {source} to back up")
    target = target.absolute()
    if target.exists() and not force:
        raise BackupError(f"{target} exists; pass --force to overwrite it")
    if target.is_dir():
        raise BackupError(f"{target} is a directory; name the backup file")
    if not target.parent.is_dir():
        raise BackupError(f"{target.parent}: no such directory")
    if target.resolve() == source.resolve():
        raise BackupError(f"{target} is the database itself")
    temp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    try:
        _copy(source, temp, BUSY_TIMEOUT_S)
        contents = inspect_file(temp)
        if contents.revision != migrate.head_revision():
            raise BackupError(f"the database is at revision {contents.revision}, not at this code's newest "
                              f"({migrate.head_revision()}): run `irmkg db upgrade` (or the service) first")
        os.replace(temp, target)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise
    _fsync_dir(target.parent)
    contents.path = target
    return contents


def in_use(path: Path) -> bool:
    """Whether another connection holds the database open. Every open connection of a WAL database (the
    service's pooled ones, the trainer's) holds a shared lock, so an exclusive lock cannot be had."""
    if not path.exists():
        return False
    conn = sqlite3.connect(path, isolation_level=None, timeout=0.5)
    try:
        conn.execute("PRAGMA locking_mode=EXCLUSIVE")
        conn.execute("BEGIN EXCLUSIVE")
        conn.execute("ROLLBACK")
        return False
    except sqlite3.OperationalError as exc:
        if "locked" in str(exc) or "busy" in str(exc):
            return True
        raise BackupError(f"{path}: cannot be opened to check whether it is in use ({exc})") from None
    except sqlite3.DatabaseError:
        return False  # the current file is damaged (perhaps why it is being restored); nobody can use it
    finally:
        conn.close()


def restore(db: Database, backup_file: Path, *, yes: bool = False) -> Contents:
    target = _sqlite_path(db, "restore")
    contents = inspect_file(backup_file)  # refuse a damaged or too-new backup before touching anything
    if backup_file.resolve() == target.resolve():
        raise BackupError(f"{backup_file} is the database itself")
    if not yes:
        raise BackupError(f"restoring replaces {target} with {backup_file}: stop the service (the API, the "
                          "trainer) first, then run again with --yes")
    previous = target.with_name(target.name + ".before-restore")
    if target.exists() and previous.exists():
        raise BackupError(f"{previous} exists (an earlier restore's): move it away first")
    if in_use(target):
        raise BackupError(f"{target} is in use by another process (the service or its trainer?): stop it first")
    temp = target.with_name(f".{target.name}.{os.getpid()}.restoring")
    try:
        _copy(backup_file, temp, BUSY_TIMEOUT_S)
        if target.exists():
            os.replace(target, previous)
            # A -wal left beside the old file belongs to it; next to the restored file SQLite would apply it.
            for suffix in ("-wal", "-shm"):
                side = target.with_name(target.name + suffix)
                if side.exists():
                    os.replace(side, previous.with_name(previous.name + suffix))
        os.replace(temp, target)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise
    _fsync_dir(target.parent)
    restored = Database(str(db.url))
    try:
        migrate.upgrade(restored)
    finally:
        restored.dispose()
    contents.path, contents.revision = target, migrate.head_revision()
    contents.size_bytes = target.stat().st_size
    return contents
