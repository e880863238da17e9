"""A real `irmkg serve` (uvicorn on loopback) and a real `irmkg trainer` process on a real SQLite file."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import httpx
import pytest

from tests import pg

SMALL = {"IRMKG_DIM": "16", "IRMKG_INITIAL_STEPS": "300", "IRMKG_SESSION_STEPS": "200", "IRMKG_MODEL_POLL_S": "0.2",
         "IRMKG_TRAINER_POLL_S": "0.2"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Service:
    def __init__(self, tmp_path) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = {**os.environ, **SMALL, "IRMKG_DATA_DIR": str(tmp_path / "data")}
        self.env.pop("IRMKG_DATABASE_URL", None)
        self.database_url = pg.create_database() if pg.SERVER else None  # PostgreSQL runs (IRMKG_TEST_POSTGRES)
        if self.database_url:
            self.env["IRMKG_DATABASE_URL"] = self.database_url
        self.log = open(tmp_path / "serve.log", "w+")
        self.procs: list[subprocess.Popen] = []

    def cli(self, *args, **kw) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "app.cli", *args], env=self.env, capture_output=True, text=True,
                              timeout=300, **kw)

    def start(self, *args) -> subprocess.Popen:
        proc = subprocess.Popen([sys.executable, "-m", "app.cli", *args], env=self.env, stdout=self.log, stderr=subprocess.STDOUT)
        self.procs.append(proc)
        return proc

    def wait_ready(self, timeout: float = 240) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                if httpx.get(self.url + "/readyz", timeout=2).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.3)
        self.log.seek(0)
        raise AssertionError("service did not become ready:\n" + self.log.read()[-3000:])

    def stop(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
        self.log.close()
        if self.database_url:
            pg.drop_database(self.database_url)


@pytest.fixture
def service(tmp_path):
    s = Service(tmp_path)
    yield s
    s.stop()
