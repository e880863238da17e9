"""The sim worker: lease task jobs from the service, run each in MuJoCo, post the outcome with its evidence.

Reliability: a lease is extended by a heartbeat thread while the episode runs; if the worker dies the lease
expires and the service hands the job to another worker. Posting an outcome is retried (the service treats a
replay under the same lease token as harmless) until it lands or the lease is known to be stale. When the
service is down the worker backs off (1 s doubling to 30 s) and carries on when it returns. SIGTERM or
SIGINT stop the worker after the current episode's outcome is posted, or after STOP_GRACE_S of trying to
post it to a service that is down too (the job's lease then expires and it runs again). A claim the service
refuses (401: the key is not valid; 403: not a worker key) stops the worker with one line and exit status
EXIT_REFUSED: retrying cannot help. Logs are JSON lines on stderr.

Cancelling: a heartbeat answer with `cancel_requested` (a client cancelled the job) makes the episode stop
before its next stretch of simulation; its outcome `cancelled` is posted as any other. The heartbeats every
lease_s / 3 bound how late the worker learns it.
"""

from __future__ import annotations

import json
import logging
import multiprocessing as mp
import os
import queue
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import httpx

from sim_worker.sim.episode import Result, run_episode
from sim_worker.world.catalog import WORLD_PATH, ObjectWorld, load_world

log = logging.getLogger("irmkg.sim.worker")
MAX_BACKOFF_S = 30.0
STOP_GRACE_S = 10.0  # how long a stopping worker still tries to post an outcome the service does not take
EXIT_REFUSED = 3  # the process exit status when the service refuses the worker's claims (its key)


class ClaimRefused(Exception):
    """The service will not give this worker jobs (a bad key, a key without the worker role, a bad request):
    retrying cannot help, so the worker stops with this one-line reason."""


class JsonLogFormatter(logging.Formatter):
    """One JSON object per line, as the service writes them: ts (UTC, ISO 8601), level, logger, message, and
    exception (a traceback) when there is one."""

    def format(self, record: logging.LogRecord) -> str:
        line = {"ts": datetime.fromtimestamp(record.created, timezone.utc).isoformat(timespec="milliseconds"),
                "level": record.levelname.lower(), "logger": record.name, "message": record.getMessage()}
        if record.exc_info:
            line["exception"] = self.formatException(record.exc_info)
        return json.dumps(line, ensure_ascii=False)


def configure_logging(level: str = "info") -> None:
    """JSON lines on stderr from `level` up; httpx's and httpcore's per-request INFO lines (one per 1 s claim
    poll) are hidden."""
    handler = logging.StreamHandler()
    handler.setFormatter(JsonLogFormatter())
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level.upper())
    for name in ("httpx", "httpcore"):
        logging.getLogger(name).setLevel(logging.WARNING)


@dataclass
class WorkerConfig:
    server: str
    api_key: str
    name: str = ""
    lease_s: float = 60.0
    poll_s: float = 1.0
    world_path: Path = WORLD_PATH
    max_jobs: int | None = None  # stop after this many jobs (tests, batch runs)
    idle_exit_s: float | None = None  # stop after this long with an empty queue
    log_level: str = "info"


def execute(job: dict, world: ObjectWorld, stop: Callable[[], bool] | None = None) -> Result:
    """Run one job's episode; once `stop()` says True it ends early as `cancelled`. Jobs the cell cannot set
    up become failed outcomes with the reason."""
    params = job.get("parameters") or {}
    name = job.get("object_instance")
    obj = world.instances.get(name) if name else None
    if obj is None:
        return Result(False, "object_not_in_cell", f"the simulated cell has no object {name!r} "
                      f"(it stocks the {len(world.instances)} objects of {world.source})")
    component = params.get("component") or ""
    classes = {c.component_class for c in obj.components}
    if component not in classes and params.get("component_category"):
        component = params["component_category"]
    return run_episode(obj, job["task_category"], params.get("gripper", ""), params.get("force", ""), component,
                       seed=int(job.get("seed") or 0), stop=stop)


class Worker:
    def __init__(self, config: WorkerConfig, client: httpx.Client | None = None):
        self.config = config
        self.name = config.name or f"{socket.gethostname()}-{os.getpid()}"
        self.client = client or httpx.Client(base_url=config.server, timeout=30.0,
                                             headers={"Authorization": f"Bearer {config.api_key}"})
        self.world = load_world(config.world_path)
        self.stopping = threading.Event()
        self.done = 0

    # ------------------------------------------------------------------ HTTP with backoff
    def _call(self, method: str, path: str, *, stop_grace_s: float = 0.0, deadline: float | None = None,
              expect_json: bool = False, **kw) -> httpx.Response | None:
        """One request, retried with backoff while the service is unreachable or answers 5xx/429 (or, with
        `expect_json`, a 200 whose body is not a JSON object: a proxy's page, a truncated answer). None when
        the deadline (monotonic seconds) has passed, or once the worker is stopping and `stop_grace_s` more
        seconds went by without an answer."""
        delay, give_up_at = 1.0, None
        while True:
            try:
                r = self.client.request(method, path, **kw)
                if r.status_code < 500 and r.status_code != 429:
                    if not (expect_json and r.status_code == 200) or _json_object(r) is not None:
                        return r
                    reason = f"HTTP 200 with a body that is not a JSON object ({r.text[:80]!r})"
                else:  # with the service's problem code, if it sent one (database_unavailable, storage_full)
                    code = (_json_object(r) or {}).get("code")
                    reason = f"HTTP {r.status_code}" + (f" {code}" if isinstance(code, str) else "")
            except httpx.TransportError as exc:
                reason = type(exc).__name__
            now = time.monotonic()
            if self.stopping.is_set() and give_up_at is None:
                give_up_at = now + stop_grace_s
            if (give_up_at is not None and now >= give_up_at) or (deadline is not None and now > deadline):
                return None
            log.warning("service at %s unavailable (%s) for %s %s; retrying in %.0f s", self.config.server, reason,
                        method, path, delay)
            if give_up_at is None:
                self.stopping.wait(delay)  # a stop cuts the wait short
            else:
                time.sleep(min(delay, give_up_at - now))
            delay = min(delay * 2, MAX_BACKOFF_S)

    def claim(self) -> tuple[dict, str] | None:
        """The next job and its lease token; None when the queue is empty (or the worker is stopping).
        Raises ClaimRefused when the service refuses this worker (401, 403, another 4xx)."""
        r = self._call("POST", "/v1/jobs/claim", expect_json=True,
                       json={"worker": self.name, "lease_seconds": self.config.lease_s})
        if r is None or r.status_code == 204:
            return None
        if r.status_code != 200:
            body = _json_object(r) or {}
            detail = body.get("detail") or r.text[:300] or r.reason_phrase
            if r.status_code == 401:
                raise ClaimRefused(f"API key rejected (401): {detail}")
            if r.status_code == 403:
                raise ClaimRefused(f"this key's role cannot claim jobs (403): {detail} (give a worker-role key)")
            raise ClaimRefused(f"the service refused the claim (HTTP {r.status_code}): {detail}")
        body = r.json()
        if not isinstance(body.get("job"), dict) or not isinstance(body.get("lease_token"), str):
            log.warning("claim answer without a job and lease token (%s); ignored", r.text[:200])
            return None
        return body["job"], body["lease_token"]

    def _heartbeat(self, job_id: int, token: str, finished: threading.Event, cancelled: threading.Event) -> None:
        """Extend the lease every lease_s / 3 until `finished`; set `cancelled` when the service says a client
        cancelled the job (the beats go on: the lease must last until the outcome is posted)."""
        while not finished.wait(self.config.lease_s / 3):
            try:
                r = self.client.post(f"/v1/jobs/{job_id}/heartbeat",
                                     json={"lease_token": token, "lease_seconds": self.config.lease_s})
                if r.status_code == 409:
                    log.warning("job %s: lease lost (%s)", job_id, (_json_object(r) or {}).get("detail", r.text[:200]))
                    return
                if (_json_object(r) or {}).get("cancel_requested") is True and not cancelled.is_set():
                    log.info("job %s: cancelled by a client; stopping the episode", job_id)
                    cancelled.set()
            except httpx.TransportError:
                pass  # the next beat or the outcome post will retry

    def post_outcome(self, job_id: int, token: str, result: Result) -> bool:
        body = {"lease_token": token, **result.as_dict()}
        # Keep trying for as long as the lease could still be valid, or for STOP_GRACE_S once the worker is told
        # to stop; after that the lease expires and the job runs again elsewhere: nothing is lost.
        r = self._call("POST", f"/v1/jobs/{job_id}/outcome", stop_grace_s=STOP_GRACE_S,
                       deadline=time.monotonic() + 3 * self.config.lease_s, json=body)
        if r is not None and r.status_code in (200, 201):
            return True
        detail = r.text[:300] if r is not None else "stopped"
        log.warning("job %s: outcome not recorded (%s): %s", job_id, r.status_code if r is not None else "-", detail)
        return False

    # ------------------------------------------------------------------ loop
    def run_one(self) -> bool:
        """Claim and execute one job; False when the queue was empty."""
        claimed = self.claim()
        if claimed is None:
            return False
        job, token = claimed
        finished, cancelled = threading.Event(), threading.Event()
        beat = threading.Thread(target=self._heartbeat, args=(job["id"], token, finished, cancelled), daemon=True)
        beat.start()
        try:
            result = execute(job, self.world, stop=cancelled.is_set)
        except Exception as exc:  # a bug in the simulator must not take the worker down; the job still ends
            log.exception("job %s: episode crashed", job["id"])
            result = Result(False, "simulator_error", f"{type(exc).__name__}: {exc}")
        finally:
            finished.set()
        self.post_outcome(job["id"], token, result)
        self.done += 1
        log.info("job %s %s %s: %s (%s)", job["id"], job["method"], job.get("task_instance"),
                 "success" if result.success else f"failure: {result.failure_reason}", result.message)
        return True

    def serve_forever(self) -> int:
        log.info("worker %s: taking jobs from %s (a poll every %g s when the queue is empty, leases of %g s)",
                 self.name, self.config.server, self.config.poll_s, self.config.lease_s)
        idle_since = time.monotonic()
        while not self.stopping.is_set():
            if self.config.max_jobs is not None and self.done >= self.config.max_jobs:
                break
            if self.run_one():
                idle_since = time.monotonic()
                continue
            if self.config.idle_exit_s is not None and time.monotonic() - idle_since > self.config.idle_exit_s:
                break
            self.stopping.wait(self.config.poll_s)
        return self.done


def _json_object(r: httpx.Response) -> dict | None:
    try:
        body = r.json()
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None
    return body if isinstance(body, dict) else None


def stop_on_signals(stopping: threading.Event) -> None:
    """SIGTERM and SIGINT set `stopping`. Not in the handler itself: it runs in the main thread between two
    bytecodes, possibly while that thread holds the event's lock (inside `stopping.wait`), and `set` would then
    wait for it forever. A SimpleQueue's put is safe in a signal handler; a thread sets the event."""
    requests: queue.SimpleQueue[int] = queue.SimpleQueue()

    def relay() -> None:
        requests.get()
        stopping.set()

    threading.Thread(target=relay, name="stop-on-signal", daemon=True).start()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda signum, _frame: requests.put(signum))


def _serve(config: WorkerConfig, index: int) -> int:
    """One worker process's life; its exit status: 0, or EXIT_REFUSED when the service refused its claims."""
    configure_logging(config.log_level)
    worker = Worker(WorkerConfig(**{**config.__dict__, "name": config.name and f"{config.name}-{index}"}))
    stop_on_signals(worker.stopping)
    try:
        worker.serve_forever()
    except ClaimRefused as exc:
        sys.stderr.write(f"error: {exc}\n")
        return EXIT_REFUSED
    return 0


def _process_main(config: WorkerConfig, index: int) -> None:
    sys.exit(_serve(config, index))


def lifeline() -> None:
    """Under a supervisor (`--stop-when-stdin-closes`): stop as on SIGTERM — finishing the episode in hand —
    once stdin reaches end of file, which is when the supervisor exits, however it died. (The service has its
    own copy, `app.supervisor.lifeline`: app and sim_worker share no code.)"""
    def watch() -> None:
        # The file descriptor itself, not sys.stdin: a daemon thread blocked in a buffered read holds the
        # buffer's lock, and the interpreter aborts on it at exit ("could not acquire lock for <stdin>").
        while os.read(0, 4096):
            pass
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="lifeline", daemon=True).start()


def run_workers(config: WorkerConfig, concurrency: int) -> int:
    """Run `concurrency` worker processes (one episode at a time each) until they stop. Returns 0 when all
    stopped cleanly, else the first failed process's exit status (1 for a crash)."""
    if concurrency == 1:
        return _serve(config, 0)
    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=_process_main, args=(config, i), daemon=False) for i in range(concurrency)]
    started: list = []
    stopped = []

    def _stop(*_):
        stopped.append(True)
        for p in started:
            if p.is_alive():
                os.kill(p.pid, signal.SIGTERM)

    # The handlers come before the first process starts: a stop while they start must not end this process by
    # the signal's default and leave the ones already started running on their own.
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    for p in procs:
        if stopped:
            break
        p.start()
        started.append(p)
    if stopped:
        _stop()  # the process that was starting when the stop came
    for p in started:
        p.join()
    # A process the stop reached while it was still starting (before its own handler) ends by the signal:
    # it had no episode to finish, so that is a clean stop too.
    clean = (0, -signal.SIGTERM) if stopped else (0,)
    failed = [(i, p.exitcode) for i, p in enumerate(started) if p.exitcode not in clean]
    for i, code in failed:
        if code != EXIT_REFUSED:  # a refused process has said why itself
            log.error("worker process %d exited with status %s", i, code)
    if not failed:
        return 0
    code = failed[0][1]
    return code if isinstance(code, int) and code > 0 else 1  # a negative code: killed by a signal
