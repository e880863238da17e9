"""Uploading triples: validate against the schema and the graph, store atomically, queue a session.

Once an upload is answered, its triples are in the graph and its session row is queued in the same
transaction, so nothing accepted is lost even if the trainer or the server dies right after."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import and_, delete, exists, func, select, update
from sqlalchemy.orm import aliased

from app.db.engine import Database
from app.db.models import Entity, LearningSession, Triple, utcnow
from app.errors import IrmkgError
from app.kg import repository as repo
from app.kg.schema import GraphSchema
from app.kg.service import validate_triples, write_batch
from app.kg.triples_io import SourcedTriple
from app.webhooks.outbox import emit


class UploadConflict(IrmkgError):
    """Parameter triples that contradict the graph, in an upload that did not ask to replace them."""

    code = "conflicts_with_graph"


class SessionNotFound(IrmkgError):
    code = "session_not_found"


def _validated(session, schema: GraphSchema, triples: list[SourcedTriple], replace: bool):
    if not triples:
        raise IrmkgError("the upload holds no triples")
    batch = validate_triples(schema, triples, repo.StoredGraph(session))
    if batch.conflicts and not replace:
        raise UploadConflict(
            f"{len(batch.conflicts)} parameter triple(s) contradict the graph; upload again with replace=true "
            "to replace the graph's values", details=batch.conflicts)
    return batch


def submit_upload(db: Database, schema: GraphSchema, triples: list[SourcedTriple], *, replace: bool = False,
                  note: str = "") -> LearningSession:
    """Validate, store and queue. Raises SchemaViolation / UploadConflict and writes nothing then."""
    with db.write() as session:
        repo.sync_schema(session, schema)
        batch = _validated(session, schema, triples, replace)
        replaced = []
        for triple_id, triple in _contradicted(session, schema, batch.triples) if batch.conflicts else []:
            session.execute(delete(Triple).where(Triple.id == triple_id))
            replaced.append(triple)
        ls = LearningSession(kind="upload", status="queued", note=note,
                             triples_json=[[t.head, t.relation, t.tail] for t in batch.triples], replaced_json=replaced)
        session.add(ls)
        session.flush()
        # Queued even when nothing in it is new to the graph: the trainer learns whatever the active model
        # still lacks (a version left inactive, held-out parameters), or ends it at once with nothing to do.
        ls.triple_count = write_batch(session, batch, ls)
        session.flush()
        session.expunge(ls)
        return ls


@dataclass(frozen=True)
class UploadCheck:
    """What an upload would do to the graph, found without writing anything."""

    triples: int  # distinct triples in the upload
    new_triples: int  # of them, those the graph does not hold yet
    new_entities: dict[str, int]  # entity type → how many names the graph does not know yet
    replaces: list[list[str]]  # the graph's parameter triples it would replace (replace=true)


def check_upload(db: Database, schema: GraphSchema, triples: list[SourcedTriple], *, replace: bool = False) -> UploadCheck:
    """What `submit_upload` would do with `triples`, without writing: the same errors (SchemaViolation,
    UploadConflict), or what would be new."""
    with db.read() as session:
        batch = _validated(session, schema, triples, replace)
        replaces = [t for _, t in _contradicted(session, schema, batch.triples)] if batch.conflicts else []
        ids = repo.entity_ids(session, {n for t in batch.triples for n in (t.head, t.tail)})
        keys = {(t.head, t.relation, t.tail) for t in batch.triples}
        present = repo.existing_triples(session, {(ids[h], r, ids[t]) for h, r, t in keys if h in ids and t in ids})
        new = sum(1 for h, r, t in keys if h not in ids or t not in ids or (ids[h], r, ids[t]) not in present)
    return UploadCheck(triples=len(keys), new_triples=new, new_entities=dict(sorted(Counter(batch.new_entities.values()).items())),
                       replaces=replaces)


def _contradicted(session, schema: GraphSchema, triples: list[SourcedTriple]) -> list[tuple[int, list[str]]]:
    """The graph's parameter triples that the upload's contradict: (id, [head, relation, tail])."""
    params = {r.name for r in schema.parameter_relations}
    heads = aliased(Entity)
    tails = aliased(Entity)
    found: list[tuple[int, list[str]]] = []
    for tr in triples:
        if tr.relation not in params:
            continue
        rows = session.execute(
            select(Triple.id, tails.name).join(heads, Triple.head_id == heads.id).join(tails, Triple.tail_id == tails.id)
            .where(heads.name == tr.head, Triple.relation_name == tr.relation, tails.name != tr.tail)
        ).all()
        found += [(tid, [tr.head, tr.relation, tail]) for tid, tail in rows if tid not in {f[0] for f in found}]
    return found  # each once, though an upload may repeat a triple


def get_session(db: Database, session_id: int) -> LearningSession:
    with db.read() as session:
        row = session.get(LearningSession, session_id)
        if row is None:
            raise SessionNotFound(f"learning session {session_id} does not exist")
        session.expunge(row)
        return row


def list_sessions(db: Database, *, status: str | None = None, offset: int = 0, limit: int = 50) -> tuple[list[LearningSession], int]:
    with db.read() as session:
        where = [LearningSession.status == status] if status else []
        total = session.scalar(select(func.count()).select_from(LearningSession).where(*where)) or 0
        rows = session.scalars(select(LearningSession).where(*where).order_by(LearningSession.id.desc()).offset(offset).limit(limit)).all()
        for r in rows:
            session.expunge(r)
        return list(rows), total


def claim_next(db: Database) -> int | None:
    """Atomically take the oldest queued session (one UPDATE … RETURNING in an immediate transaction) —
    none while another is running: each session continues the model the one before it activated, so they
    run one at a time, in order, also with several trainers; a dead trainer's session is requeued first
    (`requeue_stale`) and, being older, runs next."""
    oldest = select(func.min(LearningSession.id)).where(LearningSession.status == "queued").scalar_subquery()
    other = aliased(LearningSession)
    busy = exists(select(other.id).where(other.status == "running"))
    now = utcnow()
    with db.write() as session:
        row = session.execute(
            update(LearningSession)
            .where(and_(LearningSession.id == oldest, LearningSession.status == "queued", ~busy))
            .values(status="running", started_at=now, heartbeat_at=now, attempts=LearningSession.attempts + 1, error=None)
            .returning(LearningSession.id)
        ).first()
    return row[0] if row else None


def heartbeat(db: Database, session_id: int, *, progress: float, loss_curve: list) -> None:
    with db.write() as session:
        session.execute(update(LearningSession).where(LearningSession.id == session_id)
                        .values(progress=progress, loss_curve=loss_curve, heartbeat_at=utcnow()))


# Below this share done the pace is mostly the session's start (loading the parent model and the graph).
ETA_FROM_PROGRESS = 0.05


def seconds_left(row: LearningSession, now: datetime) -> float | None:
    """A running session's estimated seconds to go, at the pace it kept from its start to its last heartbeat:
    that time × (1 − progress) / progress, less the time since that heartbeat (never below 0). None unless it
    runs and has done ETA_FROM_PROGRESS of its work."""
    if row.status != "running" or row.started_at is None or row.heartbeat_at is None \
            or not ETA_FROM_PROGRESS <= (row.progress or 0) < 1:
        return None
    spent = (row.heartbeat_at - row.started_at).total_seconds()
    if spent <= 0:
        return None
    left = spent * (1 - row.progress) / row.progress - (now - row.heartbeat_at).total_seconds()
    return round(max(left, 0.0), 1)


def finish(db: Database, session_id: int, *, status: str, metrics: dict | None = None, error: str | None = None,
           model_version: int | None = None, loss_curve: list | None = None) -> None:
    with db.write() as session:
        finish_in(session, session_id, status=status, metrics=metrics, error=error, model_version=model_version,
                  loss_curve=loss_curve)


def finish_in(session, session_id: int, *, status: str, metrics: dict | None = None, error: str | None = None,
              model_version: int | None = None, loss_curve: list | None = None) -> None:
    """`finish`, in the caller's transaction."""
    values = {"status": status, "metrics": metrics, "error": error, "model_version": model_version,
              "finished_at": utcnow(), "progress": 1.0 if status == "succeeded" else None}
    if loss_curve is not None:
        values["loss_curve"] = loss_curve
    values = {k: v for k, v in values.items() if v is not None or k in ("error",)}
    session.execute(update(LearningSession).where(LearningSession.id == session_id).values(**values))
    if status in ("succeeded", "failed"):
        emit(session, f"session.{status}", finished_event(session_id, status, model_version, metrics, error))


def still_held(session, session_id: int, attempt: int) -> bool:
    """Whether the trainer that claimed `session_id` as its `attempt`-th try still holds it, in the caller's
    transaction — false once the session went stale and was requeued (and perhaps taken by another trainer).
    The check touches the row, so on PostgreSQL a concurrent `requeue_stale` waits for the caller's commit
    and then finds the session finished."""
    touched = session.execute(update(LearningSession)
                              .where(LearningSession.id == session_id, LearningSession.status == "running",
                                     LearningSession.attempts == attempt)
                              .values(heartbeat_at=utcnow()))
    return touched.rowcount == 1


def finished_event(session_id: int, status: str, model_version: int | None, metrics: dict | None, error: str | None) -> dict:
    """The `data` of a session.succeeded / session.failed webhook."""
    return {"session_id": session_id, "status": status, "model_version": model_version, "metrics": metrics, "error": error}


def requeue_interrupted(db: Database, session_id: int) -> None:
    """Put a session its trainer stopped (SIGTERM mid-session) back at the head of the queue; the stop is not one of its attempts."""
    with db.write() as session:
        session.execute(update(LearningSession)
                        .where(LearningSession.id == session_id, LearningSession.status == "running")
                        .values(status="queued", attempts=LearningSession.attempts - 1,
                                error="trainer stopped; requeued"))


def requeue_stale(db: Database, *, stale_after_s: float, max_attempts: int) -> list[int]:
    """Sessions whose trainer stopped heart-beating go back to the queue (or fail after too many tries)."""
    cutoff = utcnow() - timedelta(seconds=stale_after_s)
    with db.write() as session:
        stale = session.scalars(select(LearningSession).where(
            LearningSession.status == "running", LearningSession.heartbeat_at < cutoff)).all()
        for row in stale:
            if row.attempts >= max_attempts:
                row.status, row.error, row.finished_at = "failed", f"trainer died {row.attempts} times", utcnow()
                emit(session, "session.failed", finished_event(row.id, "failed", None, None, row.error))
            else:
                row.status, row.error = "queued", "trainer stopped; requeued"
        return [r.id for r in stale]
