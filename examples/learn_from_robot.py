"""An example of the service learning from the robot: an object it was never shown, tried in simulation, its
successes uploaded as demonstrations, and the new model version tried again.

What it does, as a knowledge engineer would:
1. asks the active model for a Lift, a Grasp and a Push of a NEMA 34 stepper motor — it stands in the
   simulated cell (sim_worker/world/objects.yaml) but not in the seed graph — and runs the model's answers
   as jobs on the simulated robot;
2. runs the engineer's own try for the Lift (`--try GRIPPER FORCE`, default the hard suction cup at Medium)
   twice, at two placements (job seeds 0 and 1);
3. reads what the successes would teach (`GET /v1/demonstrations?tag=…`), uploads exactly that
   (`POST /v1/sessions`) and waits for the session's model version;
4. asks the new version the same three questions and runs its answers again.
It prints each answer, each job's outcome, the demonstrations and the session; `--json PATH` also writes
them as JSON.

Usage, against a running service with its sim worker (`irmkg serve` writes an admin key to
data/initial-admin.key on first start):

    python examples/learn_from_robot.py --server http://127.0.0.1:8000 --admin-key <ADMIN_KEY> [--tag wo-34]

Exit status 0 when the session produced an active model version, 1 otherwise. Needs httpx."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import uuid

import httpx

MOTOR = {"class": "Stepper_Motor", "name": "Stepper_Motor_NEMA34", "components": [
    {"category": "Body", "material": "Metal", "component_class": "Stepper_Motor_Body"},
    {"category": "Head", "material": "Metal", "component_class": "Motor_Shaft"}]}
TASKS = ("Lift", "Grasp", "Push")


def wait(check, what: str, timeout: float):
    deadline = time.monotonic() + timeout
    while (done := check()) is None:
        if time.monotonic() > deadline:
            raise SystemExit(f"timed out waiting for {what}")
        time.sleep(0.5)
    return done


def ask(http: httpx.Client) -> list[dict]:
    out = []
    for task in TASKS:
        p = http.post("/v1/predictions", json={"task": task, "object": MOTOR}).raise_for_status().json()
        out.append({"task": task, "model_version": p["model_version"], "gripper": p["gripper"]["name"],
                    "force": p["force"]["name"], "component": p["component"]["name"],
                    "probability": round(p["gripper"]["probability"], 3), "known_task": not p["unseen"]["task"]})
        print(f"  v{p['model_version']} {task:<6} {p['gripper']['name']} at {p['force']['name']} on "
              f"{p['component']['name']} (gripper p = {p['gripper']['probability']:.2f})")
    return out


def run(http: httpx.Client, items: list[dict], timeout: float) -> list[dict]:
    r = http.post("/v1/jobs:batch", json={"items": items}).raise_for_status().json()
    ids = [i["job"]["id"] for i in r["items"] if i.get("job")]
    if len(ids) != len(items):
        raise SystemExit(f"jobs refused: {[i.get('error') for i in r['items'] if not i.get('job')]}")

    def finished():
        jobs = [http.get(f"/v1/jobs/{i}").raise_for_status().json() for i in ids]
        return jobs if all(j["state"] in ("completed", "dead") for j in jobs) else None

    out = []
    for j in wait(finished, "the jobs", timeout):
        o, p = j["outcome"] or {}, j["parameters"]
        result = "success" if o.get("success") else o.get("failure_reason") or j["state"]
        print(f"  job {j['id']:<4} {j['method']:<8} {j['task_category']:<6} {p['gripper']} at {p['force']} → {result}")
        out.append({"job": j["id"], "method": j["method"], "task": j["task_category"], "gripper": p["gripper"],
                    "force": p["force"], "result": result})
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--server", default="http://127.0.0.1:8000")
    ap.add_argument("--admin-key", default=os.environ.get("IRMKG_ADMIN_KEY"))
    ap.add_argument("--tag", default=f"learn-{uuid.uuid4().hex[:6]}", help="Tags this run's jobs.")
    ap.add_argument("--try", nargs=2, metavar=("GRIPPER", "FORCE"), dest="trial",
                    default=("Hard_Suction_Cup", "Medium"), help="The engineer's own parameters for the Lift.")
    ap.add_argument("--timeout", type=float, default=600.0, help="For the jobs and the session (s).")
    ap.add_argument("--json", dest="json_path", help="Also write the results here.")
    args = ap.parse_args(argv)
    if not args.admin_key:
        ap.error("--admin-key (or IRMKG_ADMIN_KEY) is required")
    report: dict = {"tag": args.tag}
    with httpx.Client(base_url=args.server, timeout=120, headers={"Authorization": f"Bearer {args.admin_key}"}) as http:
        print("The active model's answers for a motor it was never shown:")
        report["before"] = ask(http)
        print("Its answers on the simulated robot, and the engineer's own try for the Lift:")
        gripper, force = args.trial
        report["jobs_before"] = run(http, [{"task": t, "object": MOTOR, "method": "irmkg", "tag": args.tag} for t in TASKS] + [
            {"task": "Lift", "object": MOTOR, "method": "explicit", "seed": seed, "tag": args.tag,
             "parameters": {"gripper": gripper, "force": force, "component": "Stepper_Motor_Body"}} for seed in (0, 1)],
            args.timeout)
        found = http.get("/v1/demonstrations", params={"tag": args.tag}).raise_for_status().json()
        report["demonstrations"] = {k: found[k] for k in ("demonstrations", "confirmed", "unused")}
        print("What the successes would teach:")
        for d in found["demonstrations"]:
            print(f"  {d['task_instance']}: {d['gripper']} at {d['force']} on {d['component']} (jobs {d['jobs']})")
        for u in found["unused"]:
            print(f"  not used: {u['task_instance']}: {u['reason']}")
        if not found["triples"]:
            print("nothing new to teach")
            return 1
        started = time.monotonic()
        session = http.post("/v1/sessions", json={"triples": found["triples"], "note": f"demonstrations {args.tag}"},
                            headers={"Idempotency-Key": f"learn-{args.tag}"}).raise_for_status().json()
        session = wait(lambda: s if (s := http.get(f"/v1/sessions/{session['id']}").raise_for_status().json())["status"]
                       not in ("queued", "running") else None, "the session", args.timeout)
        activated = session["status"] == "succeeded" and bool((session["metrics"] or {}).get("activated"))
        report["session"] = {"id": session["id"], "status": session["status"], "model_version": session["model_version"],
                             "seconds": round(time.monotonic() - started, 1), "activated": activated,
                             "rem": (session["metrics"] or {}).get("rem"), "error": session["error"]}
        print(f"Session {session['id']}: {session['status']}, model version {session['model_version']}"
              f"{' (active)' if activated else ' (not active: ' + str((session['metrics'] or {}).get('not_activated_because') or session['error']) + ')'}")
        if activated:
            wait(lambda: True if http.post("/v1/predictions", json={"task": "Lift", "object": MOTOR}).json().get(
                "model_version") == session["model_version"] else None, "the new version to serve", 60)
            print("The new version's answers, and on the simulated robot:")
            report["after"] = ask(http)
            report["jobs_after"] = run(http, [{"task": t, "object": MOTOR, "method": "irmkg", "tag": args.tag + "-after"}
                                              for t in TASKS], args.timeout)
    if args.json_path:
        with open(args.json_path, "w") as f:
            json.dump(report, f, indent=2)
    return 0 if activated else 1


if __name__ == "__main__":
    sys.exit(main())
