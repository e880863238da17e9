"""The job queue on a real SQLite file: claim order, leases that expire, heartbeats, stale tokens,
idempotent outcomes, and concurrent claimers that never share a job. Time is passed in (`now=`), so
nothing here waits or depends on the machine's speed."""

from __future__ import annotations

import threading
from datetime import UTC, datetime, timedelta

import pytest
from sqlalchemy import func, select

from app.db.engine import Database
from app.db.models import Outcome
from app.jobs import service
from app.jobs.outcomes import OutcomeConflict
from app.jobs.service import JobNotFound, JobRequest, StaleLease
from app.kg.semantics import ComponentSpec, ObjectSpec, TaskSpec

T0 = datetime(2026, 12, 13, 8, 0, tzinfo=UTC)
SAW = TaskSpec("Grasp", ObjectSpec("Saw", (ComponentSpec("Handle", "Wood", "Saw_Handle"),
                                          ComponentSpec("Blade", "Metal", "Saw_Blade")), "Cross_Saw"))


def later(seconds: float) -> datetime:
    return T0 + timedelta(seconds=seconds)


def queue(db, schema, n: int = 1, *, max_attempts: int = 3) -> list[int]:
    jobs = service.submit_many(db, schema, None, [JobRequest(method="rule", spec=SAW, tag="q")] * n, max_attempts=max_attempts)
    return [j.id for j in jobs]


def outcomes(db) -> int:
    with db.read() as session:
        return session.scalar(select(func.count()).select_from(Outcome))


def test_claims_take_the_oldest_queued_job_first_and_none_when_empty(db, schema):
    ids = queue(db, schema, 3)
    got = [service.claim(db, "w1", 60, now=T0) for _ in range(3)]
    assert [job.id for job, _ in got] == ids
    job, token = got[0]
    assert job.state == "leased" and job.attempts == 1 and job.worker == "w1" and len(token) >= 32
    assert job.parameters["gripper"] == "Parallel_Jaw_Gripper" and job.outcome is None
    assert len({t for _, t in got}) == 3
    assert service.claim(db, "w1", 60, now=T0) is None
    assert service.counts(db) == {"held": 0, "queued": 0, "leased": 3, "completed": 0, "dead": 0, "cancelled": 0}


def test_an_expired_lease_requeues_the_job_until_it_is_dead_after_max_attempts(db, schema):
    [jid] = queue(db, schema, max_attempts=2)
    _, token1 = service.claim(db, "w1", 60, now=T0)
    assert service.claim(db, "w2", 60, now=later(59)) is None  # still leased to w1
    again, token2 = service.claim(db, "w2", 60, now=later(61))  # expired: back in the queue, claimed at once
    assert again.id == jid and again.attempts == 2 and again.worker == "w2" and token2 != token1
    assert again.last_error == "lease expired on attempt 1; requeued"
    with pytest.raises(StaleLease):
        service.heartbeat(db, jid, token1, 60, now=later(62))
    with pytest.raises(StaleLease):
        service.record_outcome(db, jid, token1, success=True, now=later(62))
    assert service.claim(db, "w3", 60, now=later(200)) is None  # second lease expired: dead, not queued
    dead = service.get_job(db, jid)
    assert dead.state == "dead" and dead.last_error == "lease expired 2 times" and dead.lease_token is None
    with pytest.raises(StaleLease):
        service.record_outcome(db, jid, token2, success=True, now=later(201))
    assert outcomes(db) == 0


def test_a_heartbeat_extends_the_lease(db, schema):
    [jid] = queue(db, schema)
    _, token = service.claim(db, "w1", 60, now=T0)
    assert service.heartbeat(db, jid, token, 60, now=later(50)).lease_expires_at == later(110)
    assert service.claim(db, "w2", 60, now=later(100)) is None  # the first lease alone would have expired at 60 s
    job, _ = service.claim(db, "w2", 60, now=later(111))
    assert job.id == jid and job.attempts == 2


def test_a_lease_that_expired_but_was_not_taken_away_still_counts(db, schema):
    [jid] = queue(db, schema)
    _, token = service.claim(db, "w1", 60, now=T0)
    assert service.heartbeat(db, jid, token, 60, now=later(90)).lease_expires_at == later(150)
    outcome, created = service.record_outcome(db, jid, token, success=True, now=later(95))
    assert created and outcome.attempt == 1


def test_unknown_jobs_and_wrong_tokens_are_refused(db, schema):
    [jid] = queue(db, schema)
    with pytest.raises(JobNotFound):
        service.heartbeat(db, 999, "x", 60)
    with pytest.raises(JobNotFound):
        service.record_outcome(db, 999, "x", success=True)
    with pytest.raises(StaleLease, match="queued"):
        service.record_outcome(db, jid, "never-issued", success=True)
    service.claim(db, "w1", 60, now=T0)
    with pytest.raises(StaleLease, match="another token"):
        service.heartbeat(db, jid, "never-issued", 60, now=T0)
    assert outcomes(db) == 0 and service.get_job(db, jid).state == "leased"


def test_an_outcome_is_recorded_once_and_a_replay_returns_it_writing_nothing(db, schema):
    [jid] = queue(db, schema)
    _, token = service.claim(db, "w1", 60, now=T0)
    first, created = service.record_outcome(db, jid, token, success=False, failure_reason="slip", message="slid 3 cm",
                                            evidence={"slip_m": 0.03}, now=later(5))
    assert created and first.worker == "w1" and first.method == "rule" and first.task_category == "Grasp"
    assert first.object_class == "Saw" and first.tag == "q"
    replay, created = service.record_outcome(db, jid, token, success=False, failure_reason="slip", message="slid 3 cm",
                                             evidence={"slip_m": 0.03}, now=later(6))
    assert not created and replay.id == first.id and not replay.success and replay.evidence == {"slip_m": 0.03}
    with pytest.raises(OutcomeConflict) as conflict:  # the same lease saying something else is no replay
        service.record_outcome(db, jid, token, success=True, message="different", now=later(7))
    assert [d.split(":")[0] for d in conflict.value.details] == ["success", "failure_reason", "message", "evidence"]
    assert outcomes(db) == 1 and service.get_job(db, jid).outcome.message == "slid 3 cm"
    job = service.get_job(db, jid)
    assert job.state == "completed" and job.lease_token is None and job.outcome.id == first.id
    assert job.finished_at is not None
    with pytest.raises(StaleLease, match="another lease"):
        service.record_outcome(db, jid, "other-token", success=True)
    with pytest.raises(StaleLease, match="completed"):
        service.heartbeat(db, jid, token, 60)


def test_concurrent_claimers_on_one_file_each_get_distinct_jobs_and_each_job_one_outcome(db, schema):
    ids = queue(db, schema, 200)
    start = threading.Barrier(4)
    taken: dict[str, list[int]] = {}
    errors: list[BaseException] = []

    def work(name: str) -> None:
        own = Database(db.url.render_as_string(hide_password=False))  # its own engine and connections, as a separate worker process would have
        mine = taken.setdefault(name, [])
        try:
            start.wait()
            while (claimed := service.claim(own, name, 60)) is not None:
                job, token = claimed
                mine.append(job.id)
                service.record_outcome(own, job.id, token, success=True, worker=name)
        except BaseException as exc:  # surfaced below: a thread's failure must fail the test
            errors.append(exc)
        finally:
            own.dispose()

    threads = [threading.Thread(target=work, args=(f"w{i}",)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    claimed = [jid for mine in taken.values() for jid in mine]
    assert sorted(claimed) == ids  # every job claimed, none twice
    assert outcomes(db) == 200
    assert service.counts(db) == {"held": 0, "queued": 0, "leased": 0, "completed": 200, "dead": 0, "cancelled": 0}
    with db.read() as session:
        by_worker = dict(session.execute(select(Outcome.worker, func.count()).group_by(Outcome.worker)).all())
    assert by_worker == {name: len(mine) for name, mine in taken.items() if mine}
