"""The dashboard's reads that the domain services do not offer: outcomes per hour, outcomes by the model's
confidence, recent jobs with their outcomes, which try of its task a job was, learning
sessions and graph growth in a time window, the values filters can take."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

from sqlalchemy import case, func, select

from app.dashboard.filters import DashboardFilter
from app.db.engine import Database
from app.db.functions import epoch_seconds
from app.db.models import Entity, Job, LearningSession, ModelVersion, Outcome, Triple
from app.jobs import outcomes
from app.jobs import service as jobs
from app.jobs.service import METHODS

EPOCH = datetime(1970, 1, 1, tzinfo=UTC)
IN_CHUNK = 500  # ids per IN (…): far under any database's limit on bound parameters
# The filter form offers the newest work orders, and the task instances of the graph with the newest of the jobs
# (objects described on a job, which the graph may never learn): years of them would weigh on every page.
TAG_OPTIONS = 200
TASK_INSTANCE_OPTIONS = 200


@dataclass(frozen=True)
class HourTally:
    """The filtered outcomes of one method in one hour (UTC), counted as the success rates count them."""

    start: datetime  # UTC, on the hour
    method: str
    success: int
    total: int


def hourly_outcomes(db: Database, f: DashboardFilter) -> list[HourTally]:
    """The filtered outcomes of tasks that were tried, per hour and method, oldest first: counted by the
    database, so the timeline reads a row an hour and method however long the history."""
    hour = epoch_seconds(Outcome.created_at) // 3600
    query = (select(hour, Outcome.method, func.count().filter(Outcome.success.is_(True)), func.count())
             .where(*f.outcomes(tried_only=True).where()).group_by(hour, Outcome.method).order_by(hour, Outcome.method))
    with db.read() as session:
        rows = session.execute(query).all()
    return [HourTally(EPOCH + timedelta(hours=h), method, ok, n) for h, method, ok, n in rows]


# Bands of the model's probability that all three of a job's choices are right, for the confidence panel.
CONFIDENCE_BANDS = ((0.0, 0.5), (0.5, 0.7), (0.7, 0.9), (0.9, 0.99), (0.99, 1.0))


def band_of(p: float) -> str:
    """The label of the band `p` falls in: "0.7–0.9" holds 0.7 ≤ p < 0.9; the last band holds 1."""
    lo, hi = next((b for b in CONFIDENCE_BANDS if p < b[1]), CONFIDENCE_BANDS[-1])
    return f"{lo:g}–{hi:g}"


def confidence_bands(db: Database, f: DashboardFilter) -> list[dict]:
    """The filtered outcomes of jobs the model answered (method irmkg, with probabilities), by the band of their
    `joint_probability` — the model's chance that all three choices are the expert's, taking them as
    independent — for tasks that were tried: per band with outcomes, its label, successes, total, rate and the
    mean probability, in the bands' order. Counted by the database."""
    if f.method not in (None, "irmkg"):
        return []
    p = Job.joint_probability
    band = case(*((p < hi, i) for i, (_, hi) in enumerate(CONFIDENCE_BANDS[:-1])), else_=len(CONFIDENCE_BANDS) - 1)
    query = (select(band, func.count().filter(Outcome.success.is_(True)), func.count(), func.avg(p))
             .join(Job, Job.id == Outcome.job_id)
             .where(*f.outcomes(tried_only=True).where(), Outcome.method == "irmkg", p.is_not(None)).group_by(band))
    with db.read() as session:
        found = {i: (ok, n, mean) for i, ok, n, mean in session.execute(query).all()}
    return [{"band": band_of(CONFIDENCE_BANDS[i][0]), "success": ok, "total": n, "rate": round(ok / n, 4),
             "mean_probability": mean} for i, (ok, n, mean) in sorted(found.items())]


def _job_where(f: DashboardFilter) -> list:
    where = [getattr(Job, k) == v for k, v in
             (("method", f.method), ("task_category", f.task_category), ("object_class", f.object_class),
              ("model_version", f.model_version), ("task_instance", f.task_instance), ("tag", f.tag)) if v is not None]
    if f.failure_reason is not None:  # jobs whose outcome failed for that reason
        where.append(Job.id.in_(select(Outcome.job_id).where(Outcome.failure_reason == f.failure_reason)))
    if f.since:
        where.append(Job.created_at >= f.since)
    if f.until:
        where.append(Job.created_at < f.until)
    return where


def recent_jobs(db: Database, f: DashboardFilter, limit: int = 25) -> tuple[list[Job], int]:
    """Jobs submitted in the window that pass the filters, newest first, with their outcomes; and how many."""
    where = _job_where(f)
    with db.read() as session:
        total = session.scalar(select(func.count()).select_from(Job).where(*where)) or 0
        rows = session.scalars(select(Job).where(*where).order_by(Job.id.desc()).limit(limit)).all()
    return list(rows), total


def held_jobs(db: Database, f: DashboardFilter, limit: int = 50) -> tuple[list[Job], int]:
    """Jobs held for a person's review that pass the filters, the longest waiting first; and how many."""
    where = [*_job_where(f), Job.state == "held"]
    with db.read() as session:
        total = session.scalar(select(func.count()).select_from(Job).where(*where)) or 0
        rows = session.scalars(select(Job).where(*where).order_by(Job.id).limit(limit)).all()
    return list(rows), total


@dataclass(frozen=True)
class Try:
    """A job as one try of its task: what it was asked to do, and where it stands in a chain of retries."""

    job: int
    task_category: str
    object_class: str
    object_instance: str | None
    alternative: int  # 0: the model's first choice (or a rule or explicit job); k: its k-th alternative
    retry_of: int | None


def tries_of(db: Database, ids: Iterable[int]) -> dict[int, Try]:
    """The jobs `ids` as tries, by id (ids that name no job are left out)."""
    ids = sorted(set(ids))
    cols = (Job.id, Job.task_category, Job.object_class, Job.object_instance, Job.alternative, Job.retry_of)
    found: dict[int, Try] = {}
    with db.read() as session:
        for start in range(0, len(ids), IN_CHUNK):
            for row in session.execute(select(*cols).where(Job.id.in_(ids[start:start + IN_CHUNK]))).all():
                found[row.id] = Try(*row)
    return found


# What became of the jobs held for review, in the order the review panel's summary lists them.
DECISIONS = ("released as planned", "released with a person's parameters", "cancelled", "not reviewed in time",
             "waiting")


def review_decisions(db: Database, f: DashboardFilter) -> dict[str, dict]:
    """The jobs that were held for review and pass the filters, by what became of them (DECISIONS), each with
    how many and, of those a worker ran, how many succeeded (`tried`: outcomes of tasks that were tried, as the
    success rates count them). A job released with a person's parameters is method explicit."""
    decision = case((Job.state == "held", "waiting"), (Job.last_error == jobs.REVIEW_EXPIRED, "not reviewed in time"),
                    (Job.released_at.is_(None), "cancelled"), (Job.method == "irmkg", "released as planned"),
                    else_="released with a person's parameters")
    tried = Outcome.failure_reason.is_(None) | Outcome.failure_reason.not_in(outcomes.NOT_JUDGED)
    query = (select(decision, func.count(Job.id), func.count(Outcome.id).filter(tried),
                    func.count(Outcome.id).filter(tried, Outcome.success.is_(True)))
             .outerjoin(Outcome, Outcome.job_id == Job.id)
             .where(*_job_where(f), Job.held_reason.is_not(None)).group_by(decision))
    with db.read() as session:
        found = {d: {"jobs": n, "tried": t, "success": ok} for d, n, t, ok in session.execute(query).all()}
    return {d: found[d] for d in DECISIONS if d in found}


def job_states(db: Database, f: DashboardFilter) -> dict[str, int]:
    with db.read() as session:
        return dict(session.execute(select(Job.state, func.count()).where(*_job_where(f)).group_by(Job.state)).all())


@dataclass(frozen=True)
class WorkOrder:
    """A tag's jobs that pass the filters: how many are in each state, when the newest was submitted, and the
    tally of their outcomes (counting the tries the filter says), as `jobs.summary` counts it."""

    tag: str
    states: dict[str, int]
    last_submitted: datetime
    tally: dict | None  # None: none of its outcomes pass the filters yet


def work_orders(db: Database, f: DashboardFilter, limit: int = 20) -> tuple[list[WorkOrder], int]:
    """The tags whose jobs pass the filters, newest first (by their newest job), at most `limit`; and how many."""
    where = [*_job_where(f), Job.tag.is_not(None), Job.tag != ""]
    with db.read() as session:
        # Every tag with its newest job's id: unfiltered, the tag index answers it (jobs' rows are large).
        every = session.execute(select(Job.tag, func.max(Job.id)).where(*where).group_by(Job.tag)).all()
        newest = sorted(every, key=lambda row: row[1], reverse=True)[:limit]
        tags = [tag for tag, _ in newest]
        submitted = dict(session.execute(select(Job.id, Job.created_at).where(Job.id.in_([i for _, i in newest]))).all())
        states: dict[str, dict[str, int]] = {tag: {} for tag in tags}
        for tag, state, n in session.execute(select(Job.tag, Job.state, func.count()).where(*where, Job.tag.in_(tags))
                                             .group_by(Job.tag, Job.state)).all():
            states[tag][state] = n
    tallies = {g["key"]["tag"]: g for g in jobs.summary(db, ["tag"], f.outcomes(), [Outcome.tag.in_(tags)])["groups"]}
    return [WorkOrder(tag, states[tag], submitted[i], tallies.get(tag)) for tag, i in newest], len(every)


def learning_sessions(db: Database, f: DashboardFilter, limit: int = 20) -> list[LearningSession]:
    """Learning sessions created in the window, newest first (the seed load included)."""
    where = []
    if f.since:
        where.append(LearningSession.created_at >= f.since)
    if f.until:
        where.append(LearningSession.created_at < f.until)
    with db.read() as session:
        rows = session.scalars(select(LearningSession).where(*where).order_by(LearningSession.id.desc()).limit(limit)).all()
        for row in rows:
            session.expunge(row)
    return list(rows)


def model_versions(db: Database) -> list[dict]:
    """Every model version without its artifact: version, parent, session, status, metrics, created_at, and
    when its artifact was pruned."""
    cols = (ModelVersion.version, ModelVersion.parent_version, ModelVersion.session_id, ModelVersion.status,
            ModelVersion.metrics, ModelVersion.created_at, ModelVersion.artifact_pruned_at)
    with db.read() as session:
        rows = session.execute(select(*cols).order_by(ModelVersion.version)).all()
    return [dict(r._mapping) for r in rows]


def graph_growth(db: Database, f: DashboardFilter) -> dict[str, dict[str, int]] | None:
    """Entities by type and triples by relation that entered the graph in the window; None without one."""
    if not (f.since or f.until):
        return None

    def window(col) -> list:
        return [c for c in ((col >= f.since) if f.since else None, (col < f.until) if f.until else None) if c is not None]

    with db.read() as session:
        entities = dict(session.execute(select(Entity.type_name, func.count()).where(*window(Entity.created_at))
                                        .group_by(Entity.type_name)).all())
        triples = dict(session.execute(select(Triple.relation_name, func.count()).where(*window(Triple.created_at))
                                       .group_by(Triple.relation_name)).all())
    return {"entities": entities, "triples": triples}


def filter_options(db: Database, f: DashboardFilter | None = None) -> dict[str, list[str]]:
    """The values the filter form offers: methods; the task categories and object classes that the graph or
    the job history knows; the model versions (registered or in outcomes, oldest first); the failure reasons
    of the outcomes; the task instances of the graph and the newest TASK_INSTANCE_OPTIONS of the jobs; the
    newest TAG_OPTIONS tags of the jobs; each "newest" by their latest job, with `f`'s value if a job has it.
    Sorted."""
    with db.read() as session:
        def newest(column, limit: int, chosen: str | None) -> set[str]:
            found = set(session.scalars(select(column).where(column.is_not(None), column != "").group_by(column)
                                        .order_by(func.max(Job.id).desc()).limit(limit)).all())
            if chosen and chosen not in found and session.scalar(select(Job.id).where(column == chosen).limit(1)):
                found.add(chosen)
            return found

        def names(type_name: str, history: Iterable[str]) -> list[str]:
            graph = session.scalars(select(Entity.name).where(Entity.type_name == type_name)).all()
            return sorted({*graph, *history})

        def distinct(column) -> list[str]:
            return session.scalars(select(column).distinct()).all()

        versions = {*session.scalars(select(ModelVersion.version)).all(),
                    *session.scalars(select(Outcome.model_version).distinct().where(Outcome.model_version.is_not(None))).all()}
        reasons = session.scalars(select(Outcome.failure_reason).distinct().where(Outcome.failure_reason.is_not(None))).all()
        return {"method": list(METHODS), "task_category": names("Task_Category", distinct(Job.task_category)),
                "object_class": names("Object_Class", distinct(Job.object_class)),
                "model_version": [str(v) for v in sorted(versions)], "failure_reason": sorted(reasons),
                "task_instance": names("Task_Instance", newest(Job.task_instance, TASK_INSTANCE_OPTIONS,
                                                               f.task_instance if f else None)),
                "tag": sorted(newest(Job.tag, TAG_OPTIONS, f.tag if f else None))}
