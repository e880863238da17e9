"""`irmkg db backup` / `irmkg db restore` on real SQLite files: an online snapshot while another connection
writes, refusal of damaged or too-new files, and a round trip that brings the data back."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
import threading
import time

import pytest

from app.auth import keys
from app.db import backup, migrate
from app.db.engine import Database
from tests import pg

pytestmark = pytest.mark.skipif(bool(pg.SERVER), reason="backups of the SQLite file; this run is on PostgreSQL")
SECRET = b"s" * 32


def _count(path, table="api_keys") -> int:
    conn = sqlite3.connect(path)
    try:
        return conn.execute(f"SELECT count(*) FROM {table}").fetchone()[0]
    finally:
        conn.close()


def _db_path(db: Database):
    from pathlib import Path

    return Path(db.url.database)


def _cli(tmp_path, *args, env_extra=None):
    env = {**os.environ, "IRMKG_DATA_DIR": str(tmp_path / "data"), **(env_extra or {})}
    if not (env_extra and "IRMKG_DATABASE_URL" in env_extra):
        env.pop("IRMKG_DATABASE_URL", None)
    return subprocess.run([sys.executable, "-m", "app.cli", *args], env=env, capture_output=True, text=True, timeout=120)


def test_a_backup_taken_while_another_connection_writes_is_a_consistent_verified_snapshot(db, tmp_path):
    for _ in range(50):
        keys.create_key(db, SECRET, "client", "before")
    stop, written = threading.Event(), [0]

    def writer():  # two keys per transaction: a consistent snapshot holds an even number
        while not stop.is_set():
            with db.write() as session:
                from app.db.models import ApiKey

                for i in range(2):
                    session.add(ApiKey(prefix=f"p{written[0]}_{i}", key_hash=f"h{written[0]}_{i}", role="client",
                                      name="during"))
            written[0] += 1

    thread = threading.Thread(target=writer)
    thread.start()
    try:
        deadline = time.monotonic() + 20
        while written[0] < 20 and thread.is_alive() and time.monotonic() < deadline:  # the writer is under way
            time.sleep(0.01)
        assert written[0] >= 20
        target = tmp_path / "snap.sqlite3"
        proc = _cli(tmp_path, "db", "backup", str(target))
        assert proc.returncode == 0, proc.stderr
    finally:
        stop.set()
        thread.join(timeout=30)
    assert "backup written" in proc.stdout and "0 triples" in proc.stdout and "0 model versions" in proc.stdout
    snapshot = _count(target)
    assert snapshot % 2 == 0 and 50 + 2 * 20 <= snapshot <= 50 + 2 * written[0]
    assert not (tmp_path / "snap.sqlite3-wal").exists()  # one self-contained file
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".snap")] == []  # no temp file left
    contents = backup.inspect_file(target)
    assert contents.revision == migrate.head_revision()

    again = _cli(tmp_path, "db", "backup", str(target))
    assert again.returncode == 2 and "exists; pass --force" in again.stderr and "Traceback" not in again.stderr
    assert _count(target) == snapshot  # untouched
    assert _cli(tmp_path, "db", "backup", str(target), "--force").returncode == 0
    assert _count(target) == _count(_db_path(db))


def test_a_backup_of_a_database_behind_the_newest_revision_is_refused_and_leaves_no_file(settings, tmp_path):
    db = Database.from_settings(settings)
    migrate.upgrade(db, "0003")
    with pytest.raises(backup.BackupError, match="not at this code's newest"):
        backup.backup(db, tmp_path / "b.sqlite3")
    assert not (tmp_path / "b.sqlite3").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []
    db.dispose()


@pytest.mark.parametrize("damage", ["garbage", "corrupted", "not_irmkg", "newer"])
def test_a_damaged_foreign_or_newer_file_is_refused_before_anything_changes(db, tmp_path, damage):
    keys.create_key(db, SECRET, "client", "live")
    bad = tmp_path / "bad.sqlite3"
    if damage == "garbage":
        bad.write_bytes(b"this is not a database\n" * 500)
        expected = "not a usable SQLite database"
    elif damage == "not_irmkg":
        conn = sqlite3.connect(bad)
        conn.execute("CREATE TABLE t (x)")
        conn.commit()
        conn.close()
        expected = "not an irmkg database"
    else:
        backup.backup(db, bad)
        if damage == "newer":
            conn = sqlite3.connect(bad)
            conn.execute("UPDATE alembic_version SET version_num = '9999_from_the_future'")
            conn.commit()
            conn.close()
            expected = "newer version of irmkg"
        else:  # overwrite pages in the middle of the file: a b-tree page of some table
            data = bytearray(bad.read_bytes())
            page = 4096
            assert len(data) > 6 * page
            data[3 * page: 5 * page] = os.urandom(2 * page)
            bad.write_bytes(bytes(data))
            expected = "integrity check fails|not a usable SQLite database"
    db.dispose()
    with pytest.raises(backup.BackupError, match=expected):
        backup.restore(db, bad, yes=True)
    proc = _cli(tmp_path, "db", "restore", str(bad), "--yes")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not _db_path(db).with_name("irmkg.sqlite3.before-restore").exists()
    assert _count(_db_path(db)) == 1


def test_restore_round_trip_brings_the_data_back_and_keeps_the_previous_file(db, tmp_path):
    for name in ("a", "b", "c"):
        keys.create_key(db, SECRET, "client", name)
    snap = tmp_path / "snap.sqlite3"
    backup.backup(db, snap)
    for name in ("d", "e"):
        keys.create_key(db, SECRET, "client", name)
    db.dispose()
    live = _db_path(db)

    refused = _cli(tmp_path, "db", "restore", str(snap))  # without --yes
    assert refused.returncode == 2 and "stop the service" in refused.stderr and "--yes" in refused.stderr
    assert _count(live) == 5

    proc = _cli(tmp_path, "db", "restore", str(snap), "--yes")
    assert proc.returncode == 0, proc.stderr
    assert "restored" in proc.stdout
    assert _count(live) == 3
    assert _count(live.with_name("irmkg.sqlite3.before-restore")) == 5
    restored = Database(f"sqlite:///{live}")
    assert migrate.current_revision(restored) == migrate.head_revision()
    restored.dispose()
    again = _cli(tmp_path, "db", "restore", str(snap), "--yes")  # would overwrite the kept previous file
    assert again.returncode == 2 and "before-restore exists" in again.stderr


def test_restore_upgrades_an_older_backup_to_the_newest_revision(settings, tmp_path):
    old = Database.from_settings(settings)
    migrate.upgrade(old, "0003")
    old.dispose()
    snap = tmp_path / "old.sqlite3"
    src, dst = sqlite3.connect(old.url.database), sqlite3.connect(snap)
    src.backup(dst)
    src.close(), dst.close()
    migrate.upgrade(old)
    old.dispose()
    contents = backup.restore(old, snap, yes=True)
    assert contents.revision == migrate.head_revision() == migrate.current_revision(old)
    old.dispose()


def test_restore_is_refused_while_another_process_holds_the_database_open(db, tmp_path):
    snap = tmp_path / "snap.sqlite3"
    backup.backup(db, snap)
    db.dispose()
    live = _db_path(db)
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sqlite3, sys, time\n"
        f"c = sqlite3.connect({str(live)!r}); c.execute('PRAGMA journal_mode=WAL'); c.execute('SELECT 1').fetchall()\n"
        "print('open', flush=True); time.sleep(60)")], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "open"
        assert backup.in_use(live)
        proc = _cli(tmp_path, "db", "restore", str(snap), "--yes")
        assert proc.returncode == 2 and "in use by another process" in proc.stderr
        assert not live.with_name("irmkg.sqlite3.before-restore").exists()
    finally:
        holder.kill()
        holder.wait(timeout=10)
    assert not backup.in_use(live)


def test_on_postgresql_backup_and_restore_point_to_pg_dump_and_hide_the_password(tmp_path):
    url = "postgresql+psycopg://irmkg:hunter2@127.0.0.1:1/irmkg"
    for args, tool in ((("db", "backup", str(tmp_path / "b")), "pg_dump"), (("db", "restore", str(tmp_path / "b")), "pg_restore")):
        proc = _cli(tmp_path, *args, env_extra={"IRMKG_DATABASE_URL": url})
        assert proc.returncode == 2 and tool in proc.stderr and "hunter2" not in proc.stderr + proc.stdout
        assert "Traceback" not in proc.stderr
    assert not (tmp_path / "b").exists()
