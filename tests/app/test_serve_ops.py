"""`irmkg serve` as an operator meets it: a port in use, JSON log lines, Ctrl-C / SIGTERM stopping it and its
trainer (a real process on 127.0.0.1 and a real SQLite file)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest


def _env(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("IRMKG_")}
    env.update(IRMKG_DATA_DIR=str(tmp_path / "data"), IRMKG_INITIAL_STEPS="20", OMP_NUM_THREADS="1")
    return env


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_port_in_use_is_refused_at_once_before_anything_is_written(tmp_path):
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        port = holder.getsockname()[1]
        started = time.monotonic()
        proc = subprocess.run([sys.executable, "-m", "app.cli", "serve", "--no-trainer", "--no-worker", "--port",
                               str(port)], env=_env(tmp_path), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and time.monotonic() - started < 30
    assert proc.stderr.strip() == (f"error [serve]: cannot listen on 127.0.0.1:{port}: in use by another process "
                                   "(choose another with --port / IRMKG_PORT, --host / IRMKG_HOST)")
    assert not (tmp_path / "data" / "irmkg.sqlite3").exists()  # no migrating, seeding or training first
