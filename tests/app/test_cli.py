"""The `irmkg` command line, run as a user runs it: a real process on a real SQLite file."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from app.db import migrate
from app.kg.paper import PAPER_ENTITIES, PAPER_TRIPLES


@pytest.fixture
def run(tmp_path):
    env = {**os.environ, "IRMKG_DATA_DIR": str(tmp_path / "data")}
    env.pop("IRMKG_DATABASE_URL", None)

    def _run(*args, check=True):
        proc = subprocess.run([sys.executable, "-m", "app.cli", *args], env=env, capture_output=True, text=True, timeout=120)
        if check and proc.returncode != 0:
            raise AssertionError(f"irmkg {' '.join(args)} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
        return proc

    return _run


def test_seed_then_stats_json_in_the_design_form(run, tmp_path):
    assert "seed loaded" in run("seed").stdout
    assert (tmp_path / "data" / "irmkg.sqlite3").exists()
    assert "seed already loaded" in run("seed").stdout
    stats = json.loads(run("kg", "stats", "--json").stdout)
    assert list(stats["entities"]) == list(PAPER_ENTITIES)
    assert list(stats["triples"]) == list(PAPER_TRIPLES)
    table = run("kg", "stats").stdout
    assert "Object_Instance" in table and "paper" in table


def test_export_in_both_formats(run, tmp_path):
    run("seed")
    tsv = run("kg", "export", "--format", "tsv").stdout.splitlines()
    assert tsv[0] == "head\trelation\ttail" and len(tsv) > 4000
    out = tmp_path / "kg.jsonl"
    run("kg", "export", "--format", "jsonl", "--output", str(out))
    first = json.loads(out.read_text().splitlines()[0])
    assert {"head", "head_type", "relation", "tail", "tail_type", "session_id", "created_at"} <= set(first)


def test_a_malformed_seed_file_is_refused_with_file_and_line(run, tmp_path):
    bad = tmp_path / "bad.tsv"
    bad.write_text("head\trelation\ttail\nSaw\tInstantiate_Object\tCross_Saw\nSaw\tMake\n")
    proc = run("seed", "--path", str(bad), check=False)
    assert proc.returncode == 2
    assert f"{bad}: 1 malformed line(s)" in proc.stderr and f"{bad}:3: expected 3 fields" in proc.stderr
    stats = json.loads(run("kg", "stats", "--json").stdout)
    assert sum(stats["triples"].values()) == 0


def test_schema_problems_in_a_seed_file_name_the_file_and_line(run, tmp_path):
    bad = tmp_path / "bad.tsv"
    bad.write_text("head\trelation\ttail\nSaw\tInstantiate_Object\tCross_Saw\nWrench\tInstantiate_Object\tCross_Saw\n"
                   "Steel\tMake\tSaw_Blade\n")
    proc = run("seed", "--path", str(bad), check=False)
    assert proc.returncode == 2
    assert f"{bad}: 2 triple(s) violate the IRMKG schema" in proc.stderr
    assert f"  {bad}:3: (Wrench, Instantiate_Object, Cross_Saw): a second Instantiate_Object for Cross_Saw (also {bad}:2: " in proc.stderr
    assert f"  {bad}:4: (Steel, Make, Saw_Blade): 'Steel' is not a Material_Class" in proc.stderr
    stats = json.loads(run("kg", "stats", "--json").stdout)
    assert sum(stats["triples"].values()) == 0


def test_db_upgrade_and_downgrade(run):
    assert f"revision {migrate.head_revision()}" in run("db", "upgrade").stdout  # the newest migration
    assert "revision None" in run("db", "downgrade", "base").stdout


def test_the_committed_seed_and_suite_are_what_build_seed_makes(run):
    proc = run("kg", "build-seed", "--check")
    assert "seed and suite are current" in proc.stdout
    assert "RULE vs expert" in proc.stdout


def test_commands_that_need_no_model_start_without_loading_torch():
    # `irmkg keys create`, `kg stats`, `db upgrade`…: loading torch took 2.5 of their 3.5 s
    probe = "import sys, app.cli; print(sorted(m for m in sys.modules if m.split('.')[0] in ('torch', 'mujoco')))"
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True)
    assert proc.stdout.strip() == "[]"


def test_a_database_a_newer_version_migrated_is_refused_in_one_line(run, tmp_path):
    import socket
    import sqlite3

    run("db", "upgrade")
    conn = sqlite3.connect(tmp_path / "data" / "irmkg.sqlite3")
    conn.execute("UPDATE alembic_version SET version_num = '0099_from_a_newer_release'")
    conn.commit()
    conn.close()
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = str(s.getsockname()[1])
    for args in (("seed",), ("db", "upgrade"), ("serve", "--no-trainer", "--no-worker", "--port", port)):
        proc = run(*args, check=False)
        assert proc.returncode == 2, (args, proc.stdout, proc.stderr)
        assert "Traceback" not in proc.stderr and "0099_from_a_newer_release" in proc.stderr
        assert "newer version of irmkg" in proc.stderr
    assert "current: 0099_from_a_newer_release" in run("db", "current").stdout  # nothing was changed


def test_a_database_that_cannot_be_reached_is_one_line_without_the_password(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("IRMKG_")}
    env.update(IRMKG_DATA_DIR=str(tmp_path / "data"),
               IRMKG_DATABASE_URL="postgresql+psycopg://irmkg:hunter2@127.0.0.1:1/irmkg")
    for args in (("db", "current"), ("seed",)):
        proc = subprocess.run([sys.executable, "-m", "app.cli", *args], env=env, capture_output=True, text=True, timeout=60)
        assert proc.returncode == 3, proc.stderr
        assert proc.stderr.splitlines() == [proc.stderr.strip()] and "hunter2" not in proc.stderr
        assert proc.stderr.startswith("error [database]: postgresql+psycopg://irmkg:***@127.0.0.1:1/irmkg: connection")


def test_keys_are_listed_and_revoked_on_the_command_line(run, tmp_path):
    from app.auth import keys
    from app.db.engine import Database

    key = run("keys", "create", "--role", "client", "--name", "MES line 3").stdout.strip()
    run("keys", "create", "--role", "worker", "--name", "cell 2")
    table = run("keys", "list").stdout.splitlines()
    assert table[0].split() == ["id", "prefix", "role", "created", "(UTC)", "revoked", "(UTC)", "name"]
    [line] = [t for t in table if t.endswith("MES line 3")]
    key_id = int(line.split()[0])
    assert line.split()[1] == key[:12] and " client " in line and " — " in line  # not revoked
    db = Database(f"sqlite:///{tmp_path / 'data' / 'irmkg.sqlite3'}")
    secret = keys.load_secret(None, tmp_path / "data")
    try:
        assert keys.verify(db, secret, key) is not None
        assert run("keys", "revoke", str(key_id)).stdout.strip() == f"revoked key {key_id}"
        assert keys.verify(db, secret, key) is None  # the service refuses it
    finally:
        db.dispose()
    [line] = [t for t in run("keys", "list").stdout.splitlines() if t.endswith("MES line 3")]
    assert " — " not in line
    again = run("keys", "revoke", str(key_id), check=False)
    assert again.returncode == 2 and f"no live key with id {key_id}" in again.stderr
