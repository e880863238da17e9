"""The outbox and the delivery queue on a real SQLite file: events are written with the change that
causes them (and only then), one delivery per live subscriber; each attempt is claimed by one sender
only, retried on the schedule, given up after the last; the log is forgotten past its retention. Time is
passed in (`now=`)."""

from __future__ import annotations

import threading
from datetime import UTC, datetime, timedelta

import pytest
from sqlalchemy import func, select

from app.db.models import LearningSession, WebhookAttempt, WebhookDelivery, WebhookEvent
from app.jobs import service as jobs
from app.jobs.service import JobRequest, StaleLease
from app.kg.semantics import ComponentSpec, ObjectSpec, TaskSpec
from app.sessions import service as sessions
from app.webhooks import outbox, service

T0 = datetime(2026, 12, 13, 8, 0, tzinfo=UTC)
SAW = TaskSpec("Grasp", ObjectSpec("Saw", (ComponentSpec("Handle", "Wood", "Saw_Handle"),
                                          ComponentSpec("Blade", "Metal", "Saw_Blade")), "Cross_Saw"))
URL = "https://mes.example.com/hooks"


def later(seconds: float) -> datetime:
    return T0 + timedelta(seconds=seconds)


def events(db, event_type: str | None = None) -> list[WebhookEvent]:
    with db.read() as session:
        where = [WebhookEvent.type == event_type] if event_type else []
        return list(session.scalars(select(WebhookEvent).where(*where).order_by(WebhookEvent.id)))


def deliveries(db) -> list[WebhookDelivery]:
    with db.read() as session:
        return list(session.scalars(select(WebhookDelivery).order_by(WebhookDelivery.id)))


def leased_job(db, schema, *, max_attempts: int = 3):
    [job] = jobs.submit_many(db, schema, None, [JobRequest(method="rule", spec=SAW, tag="hooks")], max_attempts=max_attempts)
    got, token = jobs.claim(db, "w1", 60, now=T0)
    assert got.id == job.id
    return got, token


def test_a_recorded_outcome_queues_one_job_completed_delivery_per_live_subscriber(db, schema):
    completed = service.create(db, URL, ["job.completed"])
    service.create(db, URL, ["job.dead"])  # another event type
    gone = service.create(db, URL, ["job.completed"])
    service.delete(db, gone.id)
    job, token = leased_job(db, schema)
    jobs.record_outcome(db, job.id, token, success=True, message="held", evidence={"lift_height_m": 0.12}, now=later(3))
    jobs.record_outcome(db, job.id, token, success=True, message="held", evidence={"lift_height_m": 0.12},
                        now=later(4))  # a replay writes nothing
    with pytest.raises(StaleLease):
        jobs.record_outcome(db, job.id, "not-the-token", success=False, failure_reason="slip", now=later(5))
    [event] = events(db)
    assert event.type == "job.completed" and event.msg_id.startswith("msg_")
    assert event.data["job_id"] == job.id and event.data["outcome"]["success"] is True
    assert event.data["outcome"]["evidence"] == {"lift_height_m": 0.12}
    assert event.data["parameters"]["gripper"] == "Parallel_Jaw_Gripper" and event.data["tag"] == "hooks"
    [delivery] = deliveries(db)
    assert (delivery.subscription_id, delivery.state, delivery.attempts) == (completed.id, "pending", 0)


def test_without_subscribers_nothing_is_written(db, schema):
    job, token = leased_job(db, schema)
    jobs.record_outcome(db, job.id, token, success=False, failure_reason="slip", now=later(1))
    assert events(db) == [] and deliveries(db) == []


def test_a_job_whose_last_lease_expires_emits_job_dead(db, schema):
    service.create(db, URL, ["job.dead"])
    job, _ = leased_job(db, schema, max_attempts=1)
    assert jobs.claim(db, "w2", 60, now=later(61)) is None  # the expiry makes it dead
    [event] = events(db, "job.dead")
    assert event.data == {"job_id": job.id, "task_instance": job.task_instance, "method": "rule", "tag": "hooks",
                          "attempts": 1, "last_error": "lease expired 1 times"}


def test_finished_learning_sessions_emit_succeeded_or_failed(db):
    service.create(db, URL, ["session.succeeded", "session.failed"])
    with db.write() as s:
        a, b = LearningSession(kind="upload", status="running"), LearningSession(kind="upload", status="running")
        s.add_all([a, b])
    sessions.finish(db, a.id, status="succeeded", metrics={"rem": 1.0}, model_version=None)
    sessions.finish(db, b.id, status="failed", error="diverged")
    got = {e.type: e.data for e in events(db)}
    assert got["session.succeeded"]["session_id"] == a.id and got["session.succeeded"]["metrics"] == {"rem": 1.0}
    assert got["session.failed"] == {"session_id": b.id, "status": "failed", "model_version": None, "metrics": None,
                                     "error": "diverged"}


def queued_delivery(db, schema):
    service.create(db, URL, ["job.completed"])
    job, token = leased_job(db, schema)
    jobs.record_outcome(db, job.id, token, success=True, now=T0)


def fail(db, claimed, at: float, schedule=(5.0, 30.0), max_attempts: int = 3):
    return service.record_attempt(db, claimed, status_code=500, error="the receiver answered 500", started_at=later(at),
                                  finished_at=later(at), schedule=list(schedule), max_attempts=max_attempts)


def test_a_failed_attempt_is_retried_on_the_schedule_and_given_up_after_the_last(db, schema):
    queued_delivery(db, schema)
    [first] = service.claim_due(db, limit=5, lease_s=60, max_attempts=3, now=later(1))
    assert first.attempt == 1 and first.url == URL and b'"type":"job.completed"' in first.body
    assert service.claim_due(db, limit=5, lease_s=60, max_attempts=3, now=later(1)) == []  # leased: nobody else sends it
    log = fail(db, first, at=2)
    assert log.next_attempt_at.replace(tzinfo=UTC) == later(7)  # 5 s after the first failure
    assert service.claim_due(db, limit=5, lease_s=60, max_attempts=3, now=later(6)) == []
    [second] = service.claim_due(db, limit=5, lease_s=60, max_attempts=3, now=later(7))
    assert second.attempt == 2 and second.msg_id == first.msg_id and second.body == first.body
    fail(db, second, at=8)
    assert service.claim_due(db, limit=5, lease_s=60, max_attempts=3, now=later(37)) == []  # 30 s after the second
    [third] = service.claim_due(db, limit=5, lease_s=60, max_attempts=3, now=later(38))
    fail(db, third, at=39)
    [delivery] = deliveries(db)
    assert (delivery.state, delivery.attempts, delivery.next_attempt_at) == ("failed", 3, None)
    assert [a.attempt for a in delivery.log] == [1, 2, 3] and all(a.status_code == 500 for a in delivery.log)
    assert service.claim_due(db, limit=5, lease_s=60, max_attempts=3, now=later(10_000)) == []


def test_a_sender_that_died_loses_nothing_and_its_late_report_changes_nothing(db, schema):
    queued_delivery(db, schema)
    [lost] = service.claim_due(db, limit=1, lease_s=60, max_attempts=3, now=later(1))
    [retry] = service.claim_due(db, limit=1, lease_s=60, max_attempts=3, now=later(62))  # the lease ran out
    assert retry.attempt == 2 and retry.token != lost.token
    service.record_attempt(db, retry, status_code=204, error=None, started_at=later(62), finished_at=later(63),
                           schedule=[5.0], max_attempts=3)
    fail(db, lost, at=64)  # the first sender comes back and reports
    [delivery] = deliveries(db)
    assert (delivery.state, delivery.last_status_code) == ("succeeded", 204)
    with db.read() as session:
        assert session.scalar(select(func.count()).select_from(WebhookAttempt)) == 2  # both attempts are logged


def test_concurrent_senders_never_claim_the_same_attempt(db, schema):
    service.create(db, URL, ["job.completed"])
    for _ in range(12):
        j, token = leased_job(db, schema)
        jobs.record_outcome(db, j.id, token, success=True, now=T0)
    got: list[int] = []
    lock = threading.Lock()

    def sender():
        while True:
            claimed = service.claim_due(db, limit=2, lease_s=60, max_attempts=3, now=later(1))
            if not claimed:
                return
            with lock:
                got.extend(c.delivery_id for c in claimed)

    threads = [threading.Thread(target=sender) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(got) == sorted(d.id for d in deliveries(db)) and len(got) == 12


def count(db, table) -> int:
    with db.read() as session:
        return session.scalar(select(func.count()).select_from(table))


def test_the_delivery_log_forgets_what_ended_past_its_retention_and_never_what_is_still_due(db):
    a, b = service.create(db, URL, ["session.failed"]), service.create(db, URL + "/b", ["session.failed"])
    with db.write() as session:
        for n in (1, 2):
            outbox.emit(session, "session.failed", {"session_id": n}, now=T0)
    claimed = {(c.url, c.body): c for c in service.claim_due(db, limit=10, lease_s=60, max_attempts=3, now=T0)}
    by = {(hook, n): claimed[(hook.url, outbox.body_of(e))] for hook in (a, b) for n, e in enumerate(events(db), 1)}
    day = timedelta(days=1)
    ok = dict(status_code=200, error=None, schedule=[5.0], max_attempts=3)
    service.record_attempt(db, by[a, 1], started_at=T0, finished_at=T0, **ok)  # succeeded on day 0
    service.record_attempt(db, by[b, 1], started_at=T0 + 20 * day, finished_at=T0 + 20 * day, **ok)  # on day 20
    fail(db, by[a, 2], at=0, schedule=[10 * 86400.0])  # to be tried again in 10 days: pending, however old
    fail(db, by[b, 2], at=0, max_attempts=1)  # given up on day 0
    assert count(db, WebhookAttempt) == 4

    first = service.prune(db, retention_days=30, now=T0 + 31 * day, batch=1)  # one delivery per transaction
    assert first == service.Pruned(deliveries=2, attempts=2, events=0)  # each event still has a delivery
    assert {(d.subscription_id, d.state) for d in deliveries(db)} == {(b.id, "succeeded"), (a.id, "pending")}
    assert service.deliveries(db, a.id)[1] == 1 and count(db, WebhookAttempt) == 2

    second = service.prune(db, retention_days=30, now=T0 + 51 * day)
    assert second == service.Pruned(deliveries=1, attempts=1, events=1)
    assert [(d.subscription_id, d.state) for d in deliveries(db)] == [(a.id, "pending")]
    assert [e.data for e in events(db)] == [{"session_id": 2}]  # the pending delivery's event stays
    assert service.prune(db, retention_days=30, now=T0 + 400 * day) == service.Pruned(0, 0, 0)


def test_the_dispatcher_prunes_at_its_start_then_hourly_and_not_at_all_with_a_retention_of_0(db, tmp_path, monkeypatch):
    from app.config import Settings
    from app.webhooks import dispatcher as dispatcher_module

    d = dispatcher_module.Dispatcher(db, Settings(data_dir=tmp_path, webhook_retention_days=30))
    clock = [1000.0]
    monkeypatch.setattr(dispatcher_module.time, "monotonic", lambda: clock[0])
    try:
        assert d.prune_if_due() == service.Pruned(0, 0, 0)
        clock[0] += dispatcher_module.PRUNE_EVERY_S - 1
        assert d.prune_if_due() is None
        clock[0] += 1
        assert d.prune_if_due() == service.Pruned(0, 0, 0)
    finally:
        d._http.close()
    never = dispatcher_module.Dispatcher(db, Settings(data_dir=tmp_path, webhook_retention_days=0))
    assert never.prune_if_due() is None
    never._http.close()
