"""The worker's side of a job: what it executes for a job document, and how it reports."""

from __future__ import annotations

import socket
import threading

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
