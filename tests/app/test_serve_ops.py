"""`irmkg serve` as an operator meets it: a port in use, the first admin key in a file, JSON log lines, Ctrl-C /
SIGTERM stopping it and its trainer (a real process on 127.0.0.1 and a real SQLite file)."""

from __future__ import annotations

import contextlib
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


def _children(pid: int) -> list[int]:
    found = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        found += [int(c) for c in (task / "children").read_text().split()]
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


def _wait_ready(proc: subprocess.Popen, port: int) -> None:
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=2).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.5)
    raise AssertionError(f"serve did not get ready: {proc.poll()}")


@pytest.mark.parametrize("how", ["ctrl-c", "sigterm"])
def test_serve_logs_json_lines_without_keys_and_stops_with_its_trainer(tmp_path, how):
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--no-worker", "--port", str(port)],
                            env=_env(tmp_path), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # its own group, as a shell gives a foreground job
    secret = "irmkg_c_ThisIsNotARealKeyButMustNotBeLogged"
    try:
        _wait_ready(proc, port)
        answer = httpx.get(f"http://127.0.0.1:{port}/v1/schema", timeout=5,
                           headers={"Authorization": f"Bearer {secret}", "X-Request-ID": "ops-test-1"})
        assert answer.status_code == 401 and answer.headers["x-request-id"] == "ops-test-1"
        children = _children(proc.pid)
        assert len(children) == 1  # the trainer
        if how == "ctrl-c":
            os.killpg(proc.pid, signal.SIGINT)  # what a terminal sends to the foreground job
        else:
            proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate(timeout=10)
    assert proc.returncode == 0, stderr[-2000:]
    assert not any(_alive(c) for c in children)
    assert "Fatal Python error" not in stderr and "Traceback" not in stderr, stderr[-2000:]  # the children's too
    assert secret not in stdout + stderr
    records = [json.loads(line) for line in stderr.splitlines() if line.startswith("{")]
    assert not [line for line in stderr.splitlines() if line.startswith(("INFO:", "WARNING:", "ERROR:"))]
    assert any(r.get("request_id") == "ops-test-1" and r.get("status") == 401 and r["logger"] == "irmkg.access"
               for r in records)
    assert any(r["logger"].startswith("uvicorn") and "startup complete" in r.get("message", "") for r in records)
    assert all({"ts", "level", "logger"} <= set(r) for r in records)
    assert not [r for r in records if "exited with code" in r.get("message", "")]  # no child taken for a crash


def test_a_killed_serve_takes_its_trainer_and_sim_worker_with_it(tmp_path):
    # SIGKILL (the OOM killer) gives serve no chance to stop its children, which run in their own session: they
    # see their stdin close and stop, instead of living on beside the next serve's trainer and worker.
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", str(port)], env=_env(tmp_path),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        _wait_ready(proc, port)
        children = _children(proc.pid)
        assert len(children) == 2  # the trainer and the sim worker
        proc.kill()
        proc.wait(timeout=10)
        deadline = time.monotonic() + 60
        while any(_alive(c) for c in children) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not any(_alive(c) for c in children), [Path(f"/proc/{c}/cmdline").read_bytes() for c in children if _alive(c)]
    finally:
        for c in _children(proc.pid) if proc.poll() is None else []:
            os.kill(c, signal.SIGKILL)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)


@contextlib.contextmanager
def _serving(tmp_path, run: str, **env):
    """`serve` (no trainer, no worker) on the data directory under tmp_path, ready; its port. Stopped (SIGTERM)
    after the block, which must exit 0; its stdout and stderr are in tmp_path/<run>.out and .err."""
    port = _free_port()
    with open(tmp_path / f"{run}.out", "w") as out, open(tmp_path / f"{run}.err", "w") as err:
        proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--no-trainer", "--no-worker", "--port",
                                 str(port)], env={**_env(tmp_path), **env}, stdout=out, stderr=err)
        try:
            _wait_ready(proc, port)
            yield port
            proc.terminate()
            assert proc.wait(timeout=90) == 0, (tmp_path / f"{run}.err").read_text()[-2000:]
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)


def test_the_first_admin_key_goes_to_a_0600_file_never_to_the_output(tmp_path):
    key_file = (tmp_path / "data" / "initial-admin.key").resolve()
    for run in ("first", "second"):
        with _serving(tmp_path, run) as port:
            key = key_file.read_text().strip()
            r = httpx.get(f"http://127.0.0.1:{port}/v1/keys", headers={"Authorization": f"Bearer {key}"}, timeout=10)
            assert r.status_code == 200, r.text  # an admin route
    first, second = ((tmp_path / f"{run}.out").read_text() for run in ("first", "second"))
    assert key.startswith("irmkg_a_") and key_file.stat().st_mode & 0o777 == 0o600
    assert not [f for f in tmp_path.glob("*.*") if key in f.read_text()]  # neither on stdout nor on stderr
    assert f"admin API key written to {key_file} (mode 0600" in first and "then delete that file" in first
    # The next start creates no other key and leaves the file alone, reminding the operator of it.
    assert [k["name"] for k in r.json()["items"]] == ["created on first start"]
    assert "admin API key written" not in second
    assert f"{key_file} still holds the first admin key: store the key and delete the file" in second


def test_a_key_file_left_from_another_database_is_never_overwritten(tmp_path):
    key_file = (tmp_path / "data" / "initial-admin.key").resolve()
    key_file.parent.mkdir()
    key_file.write_text("irmkg_a_from-an-earlier-database\n")
    proc = subprocess.run([sys.executable, "-m", "app.cli", "serve", "--no-trainer", "--no-worker", "--port",
                           str(_free_port())], env=_env(tmp_path), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert [line for line in proc.stderr.splitlines() if not line.startswith("{")] == [  # besides the JSON log
        f"error [serve]: {key_file}: already exists, but the database has no API key (left from another "
        "database?): delete or move it, then start again"]
    assert key_file.read_text() == "irmkg_a_from-an-earlier-database\n"
    assert "training" not in proc.stdout + proc.stderr  # refused before training the first model


@pytest.mark.parametrize(("setting", "trusted"), [(None, True), ("", False), ("10.0.0.0/8", False), ("127.0.0.0/8", True)])
def test_x_forwarded_for_counts_only_from_the_peers_irmkg_forwarded_allow_ips_trusts(tmp_path, setting, trusted):
    # The sign-in limit counts failures per client address: with a trusted peer (this test, on 127.0.0.1) it is
    # the one X-Forwarded-For names, so two forwarded clients fail separately; otherwise both are 127.0.0.1.
    env = {"IRMKG_LOGIN_MAX_FAILURES": "1"} | ({} if setting is None else {"IRMKG_FORWARDED_ALLOW_IPS": setting})
    with _serving(tmp_path, "serve", **env) as port:
        codes = [httpx.post(f"http://127.0.0.1:{port}/dashboard/login", data={"api_key": "irmkg_c_wrong-key"},
                            headers={"X-Forwarded-For": client}, timeout=10).status_code
                 for client in ("192.0.2.1", "192.0.2.2", "192.0.2.1")]
    assert codes == ([401, 401, 429] if trusted else [401, 429, 429])
