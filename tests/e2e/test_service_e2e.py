"""End to end through real processes: serve → upload → trainer → new version → predictions change,
predictions keep answering while the trainer trains, rollback; an accepted upload survives a killed server
and a killed trainer; `irmkg serve` restarts a trainer that dies."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import httpx

UPLOAD = "head\trelation\ttail\n" + "".join(
    f"{h}\t{r}\t{t}\n" for h, r, t in [
        ("Plier", "Instantiate_Object", "Plier_88"), ("Plier_Handle", "Is_Component_Of", "Plier_88"),
        ("Plier_Head", "Is_Component_Of", "Plier_88"),
        *[x for task in ("Grasp", "Lift", "Push", "Pull", "Rotate") for x in [
            (f"{task}_Plier", "Instantiate_Task", f"{task}_Plier_88"), (f"{task}_Plier_88", "Include", "Plier_88"),
            (f"{task}_Plier_88", "Which_Gripper", "Parallel_Jaw_Gripper"), (f"{task}_Plier_88", "Which_Force", "Medium"),
            (f"{task}_Plier_88", "Which_Component", "Plier_Handle")]],
    ])


def admin_key(service) -> str:
    """The first admin key, from the file `serve` writes it to on first start."""
    return (Path(service.env["IRMKG_DATA_DIR"]) / "initial-admin.key").read_text().strip()


def poll_session(client, sid, headers, until=("succeeded", "failed"), timeout=240):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        s = client.get(f"/v1/sessions/{sid}", headers=headers).json()
        if s["status"] in until:
            return s
        time.sleep(0.3)
    raise AssertionError(f"session {sid} stuck: {s}")


def test_upload_train_activate_rollback_through_real_processes(service):
    service.start("serve", "--no-trainer", "--no-worker", "--port", str(service.port))
    service.wait_ready()
    admin = {"Authorization": f"Bearer {admin_key(service)}"}
    client_key = service.cli("keys", "create", "--role", "client").stdout.strip()
    client = {"Authorization": f"Bearer {client_key}"}
    with httpx.Client(base_url=service.url, timeout=30) as http:
        first = http.post("/v1/predictions", json={"task_instance": "Lift_Plier_1"}, headers=client)
        assert first.status_code == 200 and first.json()["model_version"] == 1
        r = http.post("/v1/sessions", content=UPLOAD, headers={**admin, "Content-Type": "text/tab-separated-values"})
        assert r.status_code == 202, r.text
        sid = r.json()["id"]
        # Predictions keep answering while the trainer trains.
        stop, answers, failures = threading.Event(), [], []

        def hammer():  # a client asking about 100 times a second: well inside its key's rate limit (500/s)
            with httpx.Client(base_url=service.url, timeout=30) as h:
                while not stop.wait(0.01):
                    res = h.post("/v1/predictions", json={"task_instance": "Lift_Plier_1"}, headers=client)
                    (answers if res.status_code == 200 else failures).append(res.status_code)

        t = threading.Thread(target=hammer)
        t.start()
        service.start("trainer")
        done = poll_session(http, sid, admin)
        time.sleep(0.5)
        stop.set()
        t.join()
        assert done["status"] == "succeeded", done
        assert answers and not failures
        version = done["model_version"]
        if done["metrics"]["activated"]:
            new = http.post("/v1/predictions", json={"task_instance": "Grasp_Plier_88"}, headers=client).json()
            assert new["model_version"] == version and not new["unseen"]["task"]
        r = http.post("/v1/models/1/activate", headers=admin)
        assert r.status_code == 200
        time.sleep(0.5)  # every API process picks it up within model_poll_s
        back = http.post("/v1/predictions", json={"task_instance": "Lift_Plier_1"}, headers=client).json()
        assert back["model_version"] == 1


def test_an_accepted_upload_survives_a_killed_server_and_a_killed_trainer(service):
    server = service.start("serve", "--no-trainer", "--no-worker", "--port", str(service.port))
    service.wait_ready()
    admin = {"Authorization": f"Bearer {admin_key(service)}"}
    with httpx.Client(base_url=service.url, timeout=30) as http:
        sid = http.post("/v1/sessions", content=UPLOAD, headers={**admin, "Content-Type": "text/tab-separated-values"}).json()["id"]
        server.kill()  # SIGKILL right after the 202
        server.wait()
        service.start("serve", "--no-trainer", "--no-worker", "--port", str(service.port))
        service.wait_ready()
        assert http.get(f"/v1/sessions/{sid}", headers=admin).json()["status"] == "queued"
        service.env["IRMKG_SESSION_STEPS"] = "20000"  # long enough to be killed mid-session
        trainer = service.start("trainer")
        poll_session(http, sid, admin, until=("running",))
        trainer.kill()
        trainer.wait()
        s = http.get(f"/v1/sessions/{sid}", headers=admin).json()
        assert s["status"] == "running"  # until its heartbeat goes stale
        assert http.get("/v1/models", headers=admin).json()["active_version"] == 1  # nothing partial activated
        service.env.update(IRMKG_SESSION_STEPS="200", IRMKG_TRAINER_STALE_AFTER_S="1")
        time.sleep(1.5)
        service.start("trainer")
        done = poll_session(http, sid, admin)
        assert done["status"] == "succeeded" and done["attempts"] == 2


def children_of(pid: int) -> dict[int, str]:
    """The live child processes of `pid` and their command lines (Linux /proc)."""
    found = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
                with open(f"/proc/{entry}/cmdline", "rb") as f:
                    cmd = f.read().replace(b"\0", b" ").decode()
            except (OSError, ValueError, IndexError):
                continue
            if ppid == pid:
                found[int(entry)] = cmd
    return found


def test_serve_restarts_its_killed_trainer_and_the_session_completes(service):
    service.env.update(IRMKG_SESSION_STEPS="1500", IRMKG_TRAINER_STALE_AFTER_S="2")
    server = service.start("serve", "--no-worker", "--port", str(service.port))
    service.wait_ready()
    admin = {"Authorization": f"Bearer {admin_key(service)}"}
    with httpx.Client(base_url=service.url, timeout=30) as http:
        sid = http.post("/v1/sessions", content=UPLOAD, headers={**admin, "Content-Type": "text/tab-separated-values"}).json()["id"]
        poll_session(http, sid, admin, until=("running",))
        [victim] = [pid for pid, cmd in children_of(server.pid).items() if "app.cli trainer" in cmd]
        os.kill(victim, signal.SIGKILL)
        done = poll_session(http, sid, admin)
        assert done["status"] == "succeeded" and done["attempts"] == 2
        [successor] = [pid for pid, cmd in children_of(server.pid).items() if "app.cli trainer" in cmd]
        assert successor != victim
    service.log.seek(0)
    log = service.log.read()
    assert f"trainer (pid {victim}) exited with code -9" in log and "trainer restarted" in log
