"""An example MES client for the IRMKG service: submit a work order's tasks, receive signed webhooks,
print the results.

What it does, in the order an MES integration would:
1. starts a tiny webhook receiver (http.server on 127.0.0.1) that verifies every request's Standard
   Webhooks signature (`app/webhooks/signing.py`: standard library only, copy it into your MES) and
   refuses forged or stale ones with 401;
2. registers it for `job.completed` and `job.dead` (an admin key; the answer carries the signing secret);
3. submits the work order's tasks as one batch of jobs with an `Idempotency-Key`, and sends the same
   request again as a network retry would: the service replays its first answer (the same job ids,
   `Idempotent-Replayed: true`) instead of queueing the tasks twice;
4. waits until every job's `job.completed` (or `job.dead`) event has arrived, then prints a results table
   (gripper, force and its setpoint, component, success, failure reason, lift height) and the jobs' warnings
   (what a model-planned job extrapolates beyond the graph), and deletes the webhook. With `--retries N`
   (method irmkg) a task whose try fails physically is tried again with the model's next alternative: the
   event names the follow-up job (`retried_as`), the client waits for that one, and the table shows the
   try that ended the task and how many it took. With `--review-below P` (method irmkg) a job whose three
   choices the model gives a joint probability under P is held for a person: the client lists it with the
   service's reason and how to release it, and does not wait for it.

Usage, against the whole system on one machine (`irmkg serve` starts a local MuJoCo sim worker and on its
first start writes an admin key to data/initial-admin.key; more keys: `irmkg keys create --role admin`):

    IRMKG_WEBHOOK_ALLOW_NETWORKS='["127.0.0.0/8"]' irmkg serve &   # the receiver below is on this host
    python examples/mes_client.py --server http://127.0.0.1:8000 --admin-key <ADMIN_KEY> \\
        [--client-key <CLIENT_KEY>] [--work-order WO-4711] [--method irmkg|rule] [--retries 0-5] \\
        [--review-below 0.9] [--task Grasp_Cross_Saw ...]

Keys may also come from IRMKG_ADMIN_KEY and IRMKG_CLIENT_KEY. When the service runs elsewhere (e.g. in
Docker), let it reach the receiver: `--listen 0.0.0.0:9000 --callback-url http://<this host>:9000/hooks`
(a non-loopback http:// URL needs IRMKG_WEBHOOK_ALLOW_HTTP=true on the service; use https in production), and
list this host's network in IRMKG_WEBHOOK_ALLOW_NETWORKS unless it has a public address (the service refuses
receivers on loopback, private and link-local addresses by default).
Exit status 0 when every task ended, 1 when some did not arrive in time (--timeout, default 300 s), were
refused or wait for review.
Needs httpx and the standard library."""

from __future__ import annotations

import argparse
import json
import os
import queue
import sys
import threading
import time
import uuid
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import httpx

try:
    from app.webhooks import signing
except ImportError:  # run from a checkout without the package installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from app.webhooks import signing

DEFAULT_TASKS = ["Grasp_Cross_Saw", "Lift_Plier_1", "Open_Biscuit_Tin_1", "Pour_Oil_Can_1"]
# A task on an object the graph has never seen, described by its components (folded in by the model): a
# NEMA 34 motor that stands in the simulated cell (sim_worker/world/objects.yaml) but not in the seed graph.
NEW_MOTOR = {"task": "Lift", "object": {"class": "Stepper_Motor", "name": "Stepper_Motor_NEMA34", "components": [
    {"category": "Body", "material": "Metal", "component_class": "Stepper_Motor_Body"},
    {"category": "Head", "material": "Metal", "component_class": "Motor_Shaft"}]}}


class WebhookReceiver:
    """Receives webhooks, verifies them with the subscription's secret and queues the genuine events."""

    def __init__(self, host: str, port: int) -> None:
        self.secret = ""
        self.events: queue.Queue[dict] = queue.Queue()
        self.rejected = 0
        receiver = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):  # noqa: N802 - http.server's naming
                body = self.rfile.read(int(self.headers.get("content-length", 0)))
                try:
                    signing.verify(receiver.secret, dict(self.headers.items()), body)
                except (signing.InvalidSignature, ValueError) as exc:
                    receiver.rejected += 1
                    print(f"  rejected a webhook: {exc}", file=sys.stderr)
                    self.send_response(401)
                    self.end_headers()
                    return
                self.send_response(204)  # acknowledge first, process after: the sender must not wait on us
                self.end_headers()
                receiver.events.put(json.loads(body))

            def log_message(self, *args):
                pass

        self.server = ThreadingHTTPServer((host, port), Handler)
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    @property
    def url(self) -> str:
        host, port = self.server.server_address[:2]
        return f"http://{'127.0.0.1' if host in ('0.0.0.0', '') else host}:{port}/hooks"

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


def check(r: httpx.Response, *expected: int) -> httpx.Response:
    if r.status_code not in expected:
        sys.exit(f"{r.request.method} {r.request.url.path} → {r.status_code}: {r.text[:500]}")
    return r


def submit(http: httpx.Client, items: list[dict], key: str) -> tuple[list[dict], int]:
    """Submit the batch; then the same request again, as after a lost answer: replayed, not queued twice.
    The jobs accepted, and how many tasks were refused (each printed with the service's reason)."""
    first = check(http.post("/v1/jobs:batch", json={"items": items}, headers={"Idempotency-Key": key}), 200)
    retry = check(http.post("/v1/jobs:batch", json={"items": items}, headers={"Idempotency-Key": key}), 200)
    replayed = retry.headers.get("idempotent-replayed") == "true" and retry.content == first.content
    print(f"submitted {first.json()['accepted']} job(s) with Idempotency-Key {key}; "
          f"the retry was {'replayed' if replayed else 'NOT replayed'}")
    for item in first.json()["items"]:
        if not item["ok"]:
            error = item["error"]
            why = "; ".join(error.get("errors") or []) or error["detail"]  # the specifics, where the problem has them
            print(f"  task {item['index']} refused: {error['code']}: {why}", file=sys.stderr)
    return [item["job"] for item in first.json()["items"] if item["ok"]], first.json()["failed"]


def wait_for_events(receiver: WebhookReceiver, http: httpx.Client, jobs: list[dict], timeout: float) -> dict[int, dict]:
    """submitted job id → the event data of the try that ended its task (a job retried after a failure is
    followed to its `retried_as`, and `tries` counts them), from webhooks; tries that had already ended (a
    replayed order) are read back."""
    waiting = {j["id"]: j["id"] for j in jobs}  # the try waited for → the submitted job it continues
    tries = {j["id"]: 1 for j in jobs}
    ended: dict[int, dict] = {}

    def finished(job_id: int, data: dict, dead: bool) -> None:
        root = waiting.pop(job_id)
        if data.get("retried_as"):
            waiting[data["retried_as"]] = root
            tries[root] += 1
            return
        ended[root] = {**data, "dead": dead, "tries": tries[root]}

    for job_id in list(waiting):
        while job_id in waiting:
            job = check(http.get(f"/v1/jobs/{job_id}"), 200).json()
            if job["state"] not in ("completed", "dead"):
                break
            finished(job_id, {"job_id": job_id, "outcome": job["outcome"], "parameters": job["parameters"],
                              "retried_as": job["retried_as"]}, job["state"] == "dead")
            job_id = job["retried_as"]
    deadline = time.monotonic() + timeout
    while waiting and time.monotonic() < deadline:
        try:
            event = receiver.events.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            break
        data = event["data"]
        if data.get("job_id") in waiting:
            finished(data["job_id"], data, event["type"] == "job.dead")
            then = f", retried as job {data['retried_as']}" if data.get("retried_as") else f" ({len(ended)}/{len(jobs)})"
            print(f"  {event['type']}: job {data['job_id']}{then}")
    return ended


def still_held(http: httpx.Client, jobs: list[dict]) -> list[dict]:
    """The jobs that wait for a person's review now (a replayed order's may have been released since)."""
    return [job for j in jobs if j["state"] == "held" and (job := check(http.get(f"/v1/jobs/{j['id']}"), 200).json())["state"] == "held"]


def table(jobs: list[dict], ended: dict[int, dict], held: set[int] = frozenset()) -> str:
    head = ["job", "task instance", "method", "gripper", "force", "setpoint", "component", "result", "lift_height_m"]
    rows = []
    for j in jobs:
        e = ended.get(j["id"])
        p = (e or {}).get("parameters") or j["parameters"]  # the parameters of the try that ended the task
        sp = p.get("setpoint") or {}
        outcome = (e or {}).get("outcome") or {}
        result = "held for review" if j["id"] in held else "—" if e is None else "dead" if e["dead"] else \
            "ok" if outcome.get("success") else f"failed: {outcome.get('failure_reason')}"
        if e is not None and e.get("tries", 1) > 1:
            result += f" (try {e['tries']})"
        lift = (outcome.get("evidence") or {}).get("lift_height_m")
        rows.append([str(j["id"]), j["task_instance"], j["method"], p["gripper"], p["force"],
                     f"{sp.get('value')} {sp.get('unit')}" if sp else "", p["component"], result,
                     "" if lift is None else f"{lift:.3f}"])
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    line = lambda r: "  ".join(c.ljust(w) for c, w in zip(r, widths))  # noqa: E731
    # what a model-planned job extrapolates beyond the graph: worth a person's look before the cell runs it
    warnings = [f"job {j['id']}: {w}" for j in jobs for w in j.get("warnings", [])]
    return "\n".join([line(head), line(["-" * w for w in widths]), *map(line, rows),
                      *(["", "warnings:", *warnings] if warnings else [])])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--server", default="http://127.0.0.1:8000")
    ap.add_argument("--admin-key", default=os.environ.get("IRMKG_ADMIN_KEY"), help="Registers the webhook.")
    ap.add_argument("--client-key", default=os.environ.get("IRMKG_CLIENT_KEY"), help="Submits jobs (default: the admin key).")
    ap.add_argument("--work-order", default="WO-4711")
    ap.add_argument("--method", default="irmkg", choices=["irmkg", "rule"])
    ap.add_argument("--retries", type=int, default=0, choices=range(6), metavar="0-5",
                    help="Method irmkg: after a physical failure, try the model's next alternatives up to N times.")
    ap.add_argument("--review-below", type=float, metavar="P",
                    help="Method irmkg: hold a job for a person when the model's probability that all three choices "
                         "are right is under P (0 to 1; default: the service's IRMKG_JOB_REVIEW_BELOW).")
    ap.add_argument("--task", action="append", dest="tasks", help="A task instance (repeat); default: a small work order.")
    ap.add_argument("--idempotency-key", help="Default: the work order and a random suffix.")
    ap.add_argument("--listen", default="127.0.0.1:0", help="host:port of the webhook receiver.")
    ap.add_argument("--callback-url", help="The URL the service posts to (default: the receiver's own).")
    ap.add_argument("--timeout", type=float, default=300.0)
    args = ap.parse_args(argv)
    if not args.admin_key:
        ap.error("an admin key is needed (--admin-key or IRMKG_ADMIN_KEY)")
    if args.retries and args.method != "irmkg":
        ap.error("--retries needs --method irmkg (the model's ranked alternatives)")
    if args.review_below is not None and (args.method != "irmkg" or not 0 <= args.review_below <= 1):
        ap.error("--review-below needs --method irmkg and a probability from 0 to 1")
    host, _, port = args.listen.rpartition(":")
    receiver = WebhookReceiver(host or "127.0.0.1", int(port))
    admin = httpx.Client(base_url=args.server, headers={"Authorization": f"Bearer {args.admin_key}"}, timeout=60)
    client = httpx.Client(base_url=args.server, headers={"Authorization": f"Bearer {args.client_key or args.admin_key}"},
                          timeout=60)
    hook = check(admin.post("/v1/webhooks", json={"url": args.callback_url or receiver.url, "events": ["job.completed", "job.dead"],
                                                  "description": f"example MES client, {args.work_order}"}), 201).json()
    receiver.secret = hook["secret"]
    print(f"webhook {hook['id']} → {hook['url']}")
    try:
        tag = args.work_order
        extra = {**({"retries": args.retries} if args.retries else {}),
                 **({"review_below": args.review_below} if args.review_below is not None else {})}
        items = [{"task_instance": t, "method": args.method, "tag": tag, **extra} for t in (args.tasks or DEFAULT_TASKS)]
        if not args.tasks:
            items.append({**NEW_MOTOR, "method": args.method, "tag": tag, **extra})
        jobs, refused = submit(client, items, args.idempotency_key or f"{args.work_order}-{uuid.uuid4().hex[:12]}")
        held = still_held(client, jobs)
        for job in held:
            deadline = f" by {job['review_by']}, or it is cancelled" if job.get("review_by") else ""
            print(f"  job {job['id']} ({job['task_instance']}) is held for review: {job['held_reason']}; a person "
                  f"releases it with POST /v1/jobs/{job['id']}/release (as planned, or with their own "
                  f"parameters){deadline}")
        held_ids = {job["id"] for job in held}
        ended = wait_for_events(receiver, client, [j for j in jobs if j["id"] not in held_ids], args.timeout)
        print(f"\nwork order {args.work_order}: {sum(1 for e in ended.values() if (e.get('outcome') or {}).get('success'))}"
              f"/{len(jobs)} succeeded{f', {len(held)} held for review' if held else ''}\n")
        print(table(jobs, ended, held_ids))
        if receiver.rejected:
            print(f"\n{receiver.rejected} webhook(s) with a bad signature were rejected", file=sys.stderr)
        if refused:
            print(f"\n{refused} task(s) of the work order were refused, and did not run", file=sys.stderr)
        if held:
            print(f"\n{len(held)} job(s) of the work order wait for a person's review, and did not run yet", file=sys.stderr)
        return 0 if len(ended) == len(jobs) and not refused else 1
    finally:
        admin.delete(f"/v1/webhooks/{hook['id']}")
        receiver.close()


if __name__ == "__main__":
    sys.exit(main())
