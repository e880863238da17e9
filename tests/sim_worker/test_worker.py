"""The worker's side of a job: what it executes for a job document, and how it reports."""

from __future__ import annotations

import json
import logging
import os
import socket
import subprocess
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from sim_worker import worker as worker_module
from sim_worker.sim.episode import Result
from sim_worker.worker import Worker, WorkerConfig, execute
from sim_worker.world.catalog import load_world

WORLD = load_world()


def job(**over) -> dict:
    base = {"id": 1, "method": "explicit", "task_category": "Lift", "task_instance": "Lift_Stepper_Motor_NEMA23_76",
            "object_instance": "Stepper_Motor_NEMA23_76",
            "parameters": {"gripper": "Parallel_Jaw_Gripper", "force": "Strong", "component": "Stepper_Motor_Body",
                           "component_category": "Body"}}
    return {**base, **over}


def test_a_job_runs_its_parameters_on_its_object():
    r = execute(job(), WORLD)
    assert r.success and r.evidence["finger_force_N"] == 35.0


def test_an_object_the_cell_does_not_stock_is_a_failed_outcome_not_a_crash():
    r = execute(job(object_instance="Flux_Capacitor_9"), WORLD)
    assert not r.success and r.failure_reason == "object_not_in_cell" and "Flux_Capacitor_9" in r.message
    r = execute(job(object_instance=None), WORLD)
    assert r.failure_reason == "object_not_in_cell"


def test_a_component_named_only_by_a_class_the_cell_does_not_know_falls_back_to_its_category():
    params = {"gripper": "Parallel_Jaw_Gripper", "force": "Strong", "component": "Stepper_Motor_Body_Folded",
              "component_category": "Body"}
    r = execute(job(parameters=params), WORLD)
    assert r.success and r.evidence["component"] == "Stepper_Motor_Body"


def _dead_port() -> int:
    with socket.socket() as s:  # bound, then closed: nothing listens there
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_worker_told_to_stop_gives_up_an_outcome_the_downed_service_cannot_take(monkeypatch):
    """Not the lease's 3 × 1 h: the stop's grace. The job's lease then expires and the job runs again."""
    monkeypatch.setattr(worker_module, "STOP_GRACE_S", 0.5)
    w = Worker(WorkerConfig(server=f"http://127.0.0.1:{_dead_port()}", api_key="irmkg_w_x", lease_s=3600))
    posted: list[bool] = []
    poster = threading.Thread(target=lambda: posted.append(w.post_outcome(7, "token", Result(True, None, "held"))))
    poster.start()
    poster.join(1.5)
    assert poster.is_alive() and posted == []  # not stopping: it keeps trying while the lease may be valid
    w.stopping.set()
    poster.join(60)
    assert posted == [False]


# ---------------------------------------------------------------------- the worker against a scripted service
class Scripted:
    """A stand-in service on loopback that answers each path (without its query) from a script of (status,
    content type, body); a path's last answer repeats. Every request's method and path is recorded."""

    def __init__(self, *claims: tuple[int, str, str], routes: dict[str, list[tuple[int, str, str]]] | None = None):
        self.routes = {"/v1/jobs/claim": list(claims), **(routes or {})}
        self.requests: list[str] = []
        self.bodies: dict[str, list[bytes]] = {}  # path → the bodies posted to it
        scripted = self

        class Handler(BaseHTTPRequestHandler):
            def answer(self):
                body = self.rfile.read(int(self.headers.get("Content-Length", 0)))
                path = self.path.partition("?")[0]
                scripted.bodies.setdefault(path, []).append(body)
                scripted.requests.append(path if self.command == "POST" else f"GET {path}")
                answers = scripted.routes.get(path) or [(404, "text/plain", "no such path")]
                status, kind, text = answers[0] if len(answers) == 1 else answers.pop(0)
                data = text.encode()
                self.send_response(status)
                if status != 204:
                    self.send_header("Content-Type", kind)
                    self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                if status != 204:
                    self.wfile.write(data)

            do_GET = do_POST = answer  # noqa: N815

            def log_message(self, *args):
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


def problem(status: int, code: str, detail: str) -> tuple[int, str, str]:
    return status, "application/problem+json", json.dumps({"type": "about:blank", "title": code.replace("_", " "),
                                                          "status": status, "code": code, "detail": detail})


EMPTY = (204, "", "")
NOT_JSON = (200, "text/html", '<html><p class="proxy">"upstream" is warming up</p></html>')


def sim_work(url: str, *extra: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    env.pop("IRMKG_SIM_API_KEY", None)
    return subprocess.run([sys.executable, "-m", "sim_worker", "work", "--server", url, *extra], env=env,
                          capture_output=True, text=True, timeout=240)


@pytest.mark.parametrize(("answer", "line"), [
    (problem(401, "unauthorized", "the API key is not valid"), "error: API key rejected (401): the API key is not valid"),
    (problem(403, "forbidden", "this needs a worker key"), "error: this key's role cannot claim jobs (403): this needs a worker key (give a worker-role key)"),
])
def test_a_refused_key_stops_the_worker_with_one_line_and_a_failing_exit(answer, line):
    service = Scripted(answer)
    try:
        done = sim_work(service.url, "--api-key", "irmkg_w_bad")
    finally:
        service.close()
    assert done.returncode == worker_module.EXIT_REFUSED
    assert line in done.stderr.splitlines() and "Traceback" not in done.stderr, done.stderr
    assert service.requests == ["/v1/jobs/claim"]  # a refusal is not retried


def test_the_parent_fails_when_its_worker_processes_are_refused():
    service = Scripted(problem(401, "unauthorized", "the API key is not valid"))
    try:
        done = sim_work(service.url, "--api-key", "irmkg_w_bad", "--concurrency", "2")
    finally:
        service.close()
    assert done.returncode != 0, done.stderr
    assert done.stderr.count("error: API key rejected (401)") == 2 and "Traceback" not in done.stderr, done.stderr


@pytest.mark.parametrize(("answer", "warned"), [
    (NOT_JSON, "HTTP 200 with a body that is not a JSON object"),  # a proxy's page: retried like a server error
    (problem(503, "storage_full", "the database's disk is full"), "HTTP 503 storage_full"),  # the code named
])
def test_a_claim_the_service_cannot_answer_now_is_retried_and_the_warning_says_why(caplog, answer, warned):
    service = Scripted(answer, EMPTY)
    try:
        w = Worker(WorkerConfig(server=service.url, api_key="irmkg_w_x"))
        with caplog.at_level(logging.WARNING, logger="irmkg.sim.worker"):
            assert w.claim() is None  # the retry found the queue empty
    finally:
        service.close()
    assert service.requests == ["/v1/jobs/claim", "/v1/jobs/claim"]
    assert any(f"unavailable ({warned}" in r.getMessage() and "retrying" in r.getMessage() for r in caplog.records)


def test_the_worker_logs_one_valid_json_object_per_line_and_no_per_poll_http_lines():
    service = Scripted(NOT_JSON, EMPTY)
    try:
        done = sim_work(service.url, "--api-key", "irmkg_w_x", "--idle-exit", "2.5")
    finally:
        service.close()
    assert done.returncode == 0, done.stderr
    lines = [json.loads(line) for line in done.stderr.splitlines()]  # each line parses
    assert len(service.requests) >= 3  # the retry, then ≥ 1 s polls of an empty queue
    assert [line["logger"] for line in lines] == ["irmkg.sim.worker"] * 2, lines  # httpx's INFO per poll is quiet
    # the service's field names, so one log pipeline reads both programs
    assert all(set(line) == {"ts", "level", "logger", "message"} for line in lines), lines
    assert lines[0]["message"].startswith(f"worker {socket.gethostname()}-") and lines[0]["level"] == "info"
    assert f"taking jobs from {service.url} (a poll every 1 s when the queue is empty" in lines[0]["message"]
    assert lines[1]["message"].startswith(f"service at {service.url} unavailable (HTTP 200 with a body that is not")
    assert '"upstream" is warming up' in lines[1]["message"] and lines[1]["level"] == "warning"


def test_the_worker_takes_the_service_log_level_and_refuses_an_unknown_one(monkeypatch):
    service = Scripted(NOT_JSON, EMPTY)
    monkeypatch.setenv("IRMKG_LOG_LEVEL", "WARNING")
    try:
        done = sim_work(service.url, "--api-key", "irmkg_w_x", "--idle-exit", "1.5")
    finally:
        service.close()
    assert done.returncode == 0, done.stderr
    assert [json.loads(line)["level"] for line in done.stderr.splitlines()] == ["warning"], done.stderr
    monkeypatch.setenv("IRMKG_LOG_LEVEL", "verbose")
    refused = sim_work("http://127.0.0.1:9", "--api-key", "irmkg_w_x")
    assert refused.returncode == 2 and "'verbose' is not one of" in refused.stderr, refused.stderr


def test_a_job_of_an_unknown_task_category_is_a_failed_outcome_naming_it():
    r = execute(job(task_category="Fly", task_instance="Fly_Stepper_Motor_NEMA23_76"), WORLD)
    assert not r.success and r.failure_reason == "unknown_task" and "'Fly'" in r.message


@pytest.mark.parametrize("task_instance", ["Fly_Stepper_Motor_NEMA23_76", "lift_Stepper_Motor_NEMA23_76"])
def test_run_refuses_a_task_instance_without_a_known_task_category(task_instance):
    done = subprocess.run([sys.executable, "-m", "sim_worker", "run", "--task-instance", task_instance,
                           "--gripper", "Parallel_Jaw_Gripper", "--force", "Strong", "--component", "Stepper_Motor_Body"],
                          env={**os.environ, "OMP_NUM_THREADS": "1", "COLUMNS": "300"},  # the usage panel unwrapped
                          capture_output=True, text=True, timeout=240)
    assert done.returncode == 2 and done.stdout == "", done.stdout
    assert task_instance in done.stderr and "Grasp, Lift, Open" in done.stderr, done.stderr


def test_the_job_seed_reaches_the_simulation():
    assert execute(job(), WORLD).evidence["placement_offset_m"] == [0.0, 0.0]
    seeded = execute(job(seed=12345), WORLD)
    assert seeded.success and seeded.evidence["seed"] == 12345 and seeded.evidence["placement_offset_m"] != [0.0, 0.0]


def test_a_stop_signal_that_arrives_while_the_worker_holds_its_stop_events_lock_still_stops_it():
    # The handler runs in the main thread between two bytecodes, e.g. inside `stopping.wait()` while the event's
    # lock is held: setting the event from the handler itself would wait for that lock forever.
    script = """if True:
        import os, signal, threading, time
        from sim_worker.worker import stop_on_signals
        stopping = threading.Event()
        stop_on_signals(stopping)
        with stopping._cond:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.2)  # the handler runs here, with the lock held
        print("stopped" if stopping.wait(10) else "not stopped")
    """
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert (done.returncode, done.stdout.strip()) == (0, "stopped"), done.stderr


@pytest.mark.parametrize("after_claims", [0, 4])
def test_sigterm_stops_worker_processes_cleanly_while_starting_or_polling(after_claims):
    import signal
    import time

    service = Scripted(EMPTY)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "IRMKG_SIM_API_KEY": "irmkg_w_test"}
    proc = subprocess.Popen([sys.executable, "-m", "sim_worker", "work", "--server", service.url, "--concurrency", "2"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        def children() -> int:
            with open(f"/proc/{proc.pid}/task/{proc.pid}/children") as f:
                return len(f.read().split())

        deadline = time.monotonic() + 120
        # 0: the worker processes are spawned but still starting (importing MuJoCo), so none polls yet
        while (children() < 2 or len(service.requests) < after_claims) and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(0.1)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
        service.close()
    assert len(service.requests) >= after_claims
    assert proc.returncode == 0 and "exited with status" not in err, err


def test_sigterm_while_the_worker_processes_are_being_started_leaves_none_running():
    """The stop used to kill the parent by the signal's default when it came before its handler, between
    starting the processes; the ones already started ran on (holding its pipes: communicate never returned)."""
    import signal
    import time

    service = Scripted(EMPTY)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "IRMKG_SIM_API_KEY": "irmkg_w_test"}
    proc = subprocess.Popen([sys.executable, "-m", "sim_worker", "work", "--server", service.url, "--concurrency", "3"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # the first worker process is started, the others are not yet
            with open(f"/proc/{proc.pid}/task/{proc.pid}/children") as f:
                kids = f.read().split()
            if any("spawn_main" in _cmdline(k) for k in kids):
                break
            time.sleep(0.001)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)  # returns once no process holds its pipes
    finally:
        if proc.poll() is None:
            proc.kill()
        service.close()
    assert proc.returncode == 0 and "exited with status" not in err, err


def _cmdline(pid: str) -> str:
    try:
        with open(f"/proc/{pid}/cmdline") as f:
            return f.read()
    except OSError:  # gone already
        return ""


def long_episode(monkeypatch) -> None:
    """Episodes take ~0.2 s, less than a heartbeat's interval: this one waits (at most 20 s) for the stop
    before it starts simulating, so the stop always comes mid-episode."""
    real = worker_module.run_episode

    def waiting(*args, stop=None, **kw):
        deadline = time.monotonic() + 20
        while stop is not None and not stop() and time.monotonic() < deadline:
            time.sleep(0.01)
        return real(*args, stop=stop, **kw)

    monkeypatch.setattr(worker_module, "run_episode", waiting)


def test_a_heartbeat_that_says_cancel_requested_stops_the_episode_and_the_outcome_says_cancelled(monkeypatch):
    long_episode(monkeypatch)
    beat = json.dumps({"lease_expires_at": "2026-12-18T08:00:00Z", "cancel_requested": True})
    service = Scripted((200, "application/json", json.dumps({"job": job(), "lease_token": "t1"})), EMPTY,
                       routes={"/v1/jobs/1/heartbeat": [(200, "application/json", beat)],
                               "/v1/jobs/1/outcome": [(201, "application/json", "{}")]})
    try:
        w = Worker(WorkerConfig(server=service.url, api_key="irmkg_w_x", lease_s=0.3))  # a beat every 0.1 s
        started = time.monotonic()
        assert w.run_one()
        took = time.monotonic() - started
    finally:
        service.close()
    [posted] = [json.loads(b) for b in service.bodies["/v1/jobs/1/outcome"]]
    assert (posted["lease_token"], posted["success"], posted["failure_reason"]) == ("t1", False, "cancelled")
    assert posted["evidence"]["steps"] == 0 and took < 10
    assert "/v1/jobs/1/heartbeat" in service.requests
