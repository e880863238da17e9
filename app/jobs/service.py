"""Simulation jobs: submit, lease to workers, record outcomes; the outcome history and its summaries.

A job is fixed when it is submitted: the object's semantics (class, components with category, material
and class) and the parameters to execute, resolved by its method — `irmkg` (the active model), `rule` (the
RULE baseline) or `explicit` (the caller's) — so a worker needs nothing else, and a model activated later
never changes what a queued job does.

Leases: a claim hands out a random token and an expiry. Only the holder of a job's current token may
extend its lease or record its outcome; a lease that expired but was not yet taken away is still the
holder's. The next claim after an expiry returns the job to the queue, or makes it `dead` once it has
been claimed `max_attempts` times. A job gets at most one outcome (a unique key); posting the same outcome
again under the same token is a harmless replay, a different one a conflict.

Retries: a method-irmkg job submitted with `retries` keeps the model's ranked alternatives; when its outcome
is a manipulation failure, the same transaction that records it queues a follow-up job with the best
alternative the failure leaves (`app.jobs.retries`), which may retry once fewer. Each try is a job of its
own with one outcome, so the history counts every execution; `alternative` numbers the tries.

Review: a method-irmkg job whose probability that all three choices are right (the product of the three) is
under its `review_below` — or the service's default — is stored `held`, with the reason, and announced by a
`job.held` webhook; no worker takes it until a person releases it, as it is or with their own parameters
(then its method is explicit, and the model's plan is kept beside). A retry is never held: the failure that
queued it already chose among the model's alternatives. A held job not released by its `review_by` (its
`review_within_s`, or the service's default, after it was held) is cancelled, saying so, so a work order
nobody reviews still ends: by the review clock's next sweep (`expire_reviews`), or first by a release or
cancel of it, which check the deadline before they act. A deadline further off than the service's reminder time
is preceded, that long before, by one `job.review_due` webhook (`remind_reviews`, the same clock's sweep).

Cancelling: a queued job (or every queued job of a tag) becomes `cancelled` and never runs. A leased one
is being executed: it is asked to stop (`cancel_requested_at`), which its worker learns from the next
heartbeat. Its outcome is still recorded, whether the worker stopped (`cancelled`: the job ends `cancelled`)
or finished anyway (the job ends `completed`); either way no retry follows, so a chain of tries ends with
the cancel. If its lease expires instead, the job is `cancelled`, not requeued."""

from __future__ import annotations

import logging
import math
import secrets
import unicodedata
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

from sqlalchemy import Integer, String, case, cast, func, literal, or_, select, update

from app.baselines.rule import rule_parameters
from app.db.engine import Database
from app.db.models import Job, Outcome, utcnow
from app.errors import IrmkgError
from app.jobs import outcomes, retries
from app.jobs.outcomes import OutcomeConflict
from app.kg import views
from app.kg.describe import task_triples
from app.kg.queries import description_from_db
from app.kg.schema import GraphSchema
from app.kg.semantics import ComponentSpec, ObjectSpec, Parameters, TaskSpec
from app.kge.predict import Ranked
from app.models.serving import Loaded, NoActiveModel
from app.predictions.service import (GraphFacts, PredictionService, UnknownTaskInstance, check_against_graph,
                                     check_description)
from app.webhooks.outbox import emit

log = logging.getLogger("irmkg.jobs")
METHODS = ("irmkg", "rule", "explicit")
STATES = ("held", "queued", "leased", "completed", "dead", "cancelled")
GROUP_BY = ("task_category", "method", "model_version", "object_class", "failure_reason", "tag", "alternative")
TAG_MAX = 200  # a job's tag is free text, a work order as the MES writes it: "WO-4711", "line 3/WO 12.7"


def tag_problem(tag: str) -> str | None:
    """What is wrong with a job's tag, or None. A tag is matched exactly (`?tag=`, cancelling a work order), so
    it may not begin or end with white space, which no one sees on a page or types into a filter, nor hold control
    characters (a newline, a tab), which a page cannot show as they are."""
    if not tag:
        return "is empty"
    if len(tag) > TAG_MAX:
        return f"is longer than {TAG_MAX} characters"
    if tag != tag.strip():
        return "begins or ends with white space"
    if any(unicodedata.category(c) == "Cc" for c in tag):
        return "holds a control character (a newline, a tab, …)"
    return None


class JobNotFound(IrmkgError):
    code = "job_not_found"


class StaleLease(IrmkgError):
    """The lease token is not the job's current one: the lease expired and the job went back to the queue
    (or to another worker), or the job is finished."""

    code = "stale_lease"


class NotCancellable(IrmkgError):
    """A completed or dead job has ended: there is nothing left to cancel."""

    code = "job_not_cancellable"


class NotHeld(IrmkgError):
    """Only a held job waits to be released."""

    code = "job_not_held"


class InvalidParameters(IrmkgError):
    """Explicit parameters that are not a gripper, a force level or a component of the object."""

    code = "invalid_parameters"


class InvalidQuery(IrmkgError):
    code = "invalid_request"


@dataclass(frozen=True)
class JobRequest:
    """A task on an object to execute: a known task instance, or a task on a described object."""

    method: str  # irmkg | rule | explicit
    task_instance: str | None = None
    spec: TaskSpec | None = None
    parameters: Parameters | None = None  # method explicit only
    tag: str | None = None
    seed: int = 0
    retries: int = 0  # method irmkg only: how many of the model's alternatives to try after physical failures
    review_below: float | None = None  # method irmkg only: hold the job if its joint probability is lower (None: the default)
    review_within_s: float | None = None  # method irmkg only: a held job not released this long is cancelled (0: never)


REVIEW_WITHIN_MAX_S = 30 * 24 * 3600.0


@dataclass(frozen=True)
class Review:
    """The service's defaults for method-irmkg jobs that give none: hold a job whose joint probability is under
    `below` (0: none), cancel a held job not released within `within_s` seconds (0: never), and remind of it
    `remind_s` seconds before then (0: no reminder; none either when the whole wait is not longer)."""

    below: float = 0.0
    within_s: float = 0.0
    remind_s: float = 0.0


def _now(now: datetime | None) -> datetime:
    return utcnow() if now is None else as_utc(now)


def _same_token(stored: str, presented: str) -> bool:
    """Constant-time comparison that also takes any presented text (a token is ASCII; garbage is not)."""
    return secrets.compare_digest(stored.encode(), presented.encode("utf-8", "surrogatepass"))


def as_utc(moment: datetime) -> datetime:
    """Aware UTC; a naive time is taken as UTC (SQLite hands stored times back naive)."""
    return moment.replace(tzinfo=UTC) if moment.tzinfo is None else moment.astimezone(UTC)


# ------------------------------------------------------------------------------------------ submission

def _task(db: Database, schema: GraphSchema, request: JobRequest) -> TaskSpec:
    """The task's semantics: from the graph for a task instance, else the checked description."""
    if request.task_instance is not None:
        spec = views.task_specs(description_from_db(db, request.task_instance)).get(request.task_instance)
        if spec is None:
            raise UnknownTaskInstance.named(db, request.task_instance)
        return spec
    if request.spec is None:
        raise InvalidQuery("give a task instance, or a task and an object")
    check_description(schema, request.spec)
    return check_against_graph(request.spec, GraphFacts.from_db(db, request.spec))


def _category_of(spec: TaskSpec, component: str) -> str | None:
    """The category of the object's component named by class or, failing that, by category."""
    comps = spec.object.components
    return next((c.category for c in comps if c.component_class == component),
                next((c.category for c in comps if c.category == component), None))


def _check_explicit(schema: GraphSchema, spec: TaskSpec, chosen: Parameters | None,
                    named: dict[str, str | None] | None = None) -> Parameters:
    """`chosen` if it fits the schema and the object; `named` adds component classes (→ category) the model
    gave the parts of a described object."""
    if chosen is None:
        raise InvalidParameters("method explicit needs parameters", details=["parameters: required with method explicit"])
    problems = []
    for field, relation, value in (("gripper", "Which_Gripper", chosen.gripper), ("force", "Which_Force", chosen.force)):
        msg = schema.check_member(schema.relation(relation).range, value)
        if msg:
            problems.append(f"parameters.{field}: {msg}")
    if _category_of(spec, chosen.component) is None and chosen.component not in (named or {}):
        names = [c.component_class or c.category for c in spec.object.components] + sorted(named or {})
        problems.append(f"parameters.component: {chosen.component!r} is neither a class nor a category of the object's "
                        f"components ({', '.join(names)})")
    if problems:
        raise InvalidParameters("the explicit parameters do not fit the schema or the object", details=problems)
    return chosen


def _parameters(schema: GraphSchema, chosen: Parameters, category: str | None, probabilities: dict | None = None,
                warnings: Sequence[str] = ()) -> dict:
    """The stored plan: what to execute and, for method irmkg, the prediction's probabilities and warnings."""
    sp = schema.setpoint(chosen.gripper, chosen.force)
    return {"gripper": chosen.gripper, "force": chosen.force,
            "setpoint": {"value": sp[0], "unit": sp[1]} if sp else None,
            "component": chosen.component, "component_category": category, "probabilities": probabilities,
            "warnings": list(warnings)}


def joint_probability(parameters: dict | None) -> float | None:
    """The product of a stored plan's gripper, force and component probabilities (`Job.joint_probability`), or
    None for a plan without all three."""
    p = [((parameters or {}).get("probabilities") or {}).get(k) for k in ("gripper", "force", "component")]
    return None if None in p else p[0] * p[1] * p[2]


def alternatives_left(job: Job) -> list[dict]:
    """The model's joint choices a method-irmkg job with retries left may still try, best first, as stored
    (`app.jobs.retries.ranked`, before what a failure rules out): [{"gripper", "force", "component",
    "probability"}] while it is queued or leased; empty for every other job (an ended one has nothing left to
    try: a follow-up, if it failed, holds the rest)."""
    if job.method != "irmkg" or job.retries <= 0 or job.state not in ("held", "queued", "leased"):
        return []
    return [{k: a[k] for k in ("gripper", "force", "component", "probability")}
            for a in (job.parameters or {}).get("alternatives") or []]


def warnings_of(job: Job) -> list[str]:
    """What the prediction a job was planned from extrapolates beyond the graph (`Prediction.warnings`);
    empty for methods rule and explicit, and for jobs stored before jobs kept them."""
    return list((job.parameters or {}).get("warnings") or [])


def held_because(answers: dict[str, Ranked], joint: float, review_below: float) -> str:
    """Why a job is held: its joint probability beside the threshold, and the choice the model was least sure
    of with its runner-up."""
    name, ranked = min(answers.items(), key=lambda kv: kv[1].probabilities[0])
    runner_up = (f" (next: {ranked.names[1]} {ranked.probabilities[1]:.2f})" if len(ranked.names) > 1 else "")
    shown = math.floor(joint * 100) / 100  # rounded down: 0.897 under 0.9 reads 0.89, not 0.90
    return (f"the model's probability that all three choices are right is {shown:.2f}, under the review threshold "
            f"{review_below:g}; least sure of the {name}: {ranked.names[0]} {ranked.probabilities[0]:.2f}{runner_up}")


def _resolve(db: Database, schema: GraphSchema, loaded: Loaded | None, request: JobRequest, max_attempts: int,
             review: Review, now: datetime) -> Job:
    """The job row (not yet stored) with the parameters its method gives; `review` holds the service's
    defaults for method-irmkg jobs that give none."""
    if request.method not in METHODS:
        raise InvalidQuery(f"unknown method {request.method!r}", details=[f"method: one of {', '.join(METHODS)}"])
    if request.method != "explicit" and request.parameters is not None:
        raise InvalidParameters("parameters are given only with method explicit",
                                details=[f"parameters: not allowed with method {request.method}"])
    if request.retries and request.method != "irmkg":
        raise InvalidQuery("retries need method irmkg (the model's ranked alternatives)",
                           details=[f"retries: not allowed with method {request.method}"])
    if not 0 <= request.retries <= retries.MAX_RETRIES:
        raise InvalidQuery(f"retries must be 0 to {retries.MAX_RETRIES}", details=[f"retries: {request.retries}"])
    if request.review_below is not None and request.method != "irmkg":
        raise InvalidQuery("review_below needs method irmkg (the model's probabilities)",
                           details=[f"review_below: not allowed with method {request.method}"])
    if request.review_below is not None and not 0 <= request.review_below <= 1:
        raise InvalidQuery("review_below is a probability, 0 to 1", details=[f"review_below: {request.review_below}"])
    if request.review_within_s is not None and request.method != "irmkg":
        raise InvalidQuery("review_within_s needs method irmkg (only its jobs are held for review)",
                           details=[f"review_within_s: not allowed with method {request.method}"])
    if request.review_within_s is not None and not 0 <= request.review_within_s <= REVIEW_WITHIN_MAX_S:
        raise InvalidQuery(f"review_within_s is 0 (never) to {REVIEW_WITHIN_MAX_S:g} s (30 days)",
                           details=[f"review_within_s: {request.review_within_s}"])
    spec = _task(db, schema, request)
    task_instance = request.task_instance or task_triples(spec, is_known=lambda _: True, component_class_for=lambda *_: None)[0]
    model_version, threshold, joint, held, review_by, remind_at = None, None, None, None, None, None
    if request.method == "irmkg":
        if loaded is None:
            raise NoActiveModel()
        service = PredictionService(db, schema)
        p = service.for_task_instance(loaded, task_instance) if request.task_instance else service.for_description(loaded, spec)
        grip, force, comp = (p.answers[r] for r in views.PARAMETER_RELATIONS)
        if not (grip.names and force.names and comp.names):
            raise IrmkgError(f"the model has no candidates for {p.task_instance}")
        chosen = Parameters(grip.names[0], force.names[0], comp.names[0])
        probabilities = {"gripper": round(grip.probabilities[0], 6), "force": round(force.probabilities[0], 6),
                         "component": round(comp.probabilities[0], 6)}

        def category_of(component: str) -> str | None:
            return p.component_categories.get(component) or _category_of(spec, component)

        parameters = _parameters(schema, chosen, category_of(chosen.component), probabilities, p.warnings)
        # The object's parts as the model names them (its component candidates → category): what a person may
        # choose from when releasing the job from review.
        parameters["component_choices"] = {name: category_of(name) for name in comp.names}
        if request.retries:
            parameters["alternatives"] = [{**a, "component_category": category_of(a["component"])}
                                          for a in retries.ranked(grip, force, comp)]
        model_version = p.model_version
        threshold = review.below if request.review_below is None else request.review_below
        joint = grip.probabilities[0] * force.probabilities[0] * comp.probabilities[0]
        if joint < threshold:
            held = held_because({"gripper": grip, "force": force, "component": comp}, joint, threshold)
            within = review.within_s if request.review_within_s is None else request.review_within_s
            review_by = now + timedelta(seconds=within) if within else None
            if review_by is not None and 0 < review.remind_s < within:
                remind_at = review_by - timedelta(seconds=review.remind_s)
        threshold = threshold or None  # 0: no review asked
    else:
        chosen = rule_parameters(spec) if request.method == "rule" else _check_explicit(schema, spec, request.parameters)
        parameters = _parameters(schema, chosen, _category_of(spec, chosen.component))
    components = [{"category": c.category, "material": c.material, "class": c.component_class} for c in spec.object.components]
    return Job(state="held" if held else "queued", method=request.method, task_category=spec.task,
               task_instance=task_instance, object_instance=spec.object.name, object_class=spec.object.object_class,
               description=components, parameters=parameters, joint_probability=joint,  # what the hold compared
               model_version=model_version, tag=request.tag,
               seed=request.seed, attempts=0, max_attempts=max_attempts, alternative=0, retries=request.retries,
               review_below=threshold, held_reason=held, review_by=review_by, review_remind_at=remind_at,
               created_at=now, outcome=None)


def task_spec(job: Job, task_instance: str | None = None) -> TaskSpec:
    """The task and object a job was submitted with, as the description it stores them."""
    return TaskSpec(job.task_category, ObjectSpec(job.object_class, tuple(
        ComponentSpec(c["category"], c["material"], c["class"]) for c in job.description), job.object_instance),
        task_instance)


def held_event(job: Job) -> dict:
    """The `data` of a job.held webhook: what a person needs to decide on it."""
    plan = job.parameters
    return {"job_id": job.id, "task_instance": job.task_instance, "object_class": job.object_class, "tag": job.tag,
            "review_below": job.review_below, "held_reason": job.held_reason, "review_by": _stamp(job.review_by),
            "model_version": job.model_version,
            "parameters": {k: plan.get(k) for k in ("gripper", "force", "setpoint", "component", "probabilities")}}


def _store(session, jobs: Sequence[Job]) -> None:
    session.add_all(jobs)
    session.flush()
    for job in jobs:
        if job.state == "held":
            emit(session, "job.held", held_event(job))


def submit(db: Database, schema: GraphSchema, loaded: Loaded | None, request: JobRequest, *, max_attempts: int = 3,
           review: Review = Review(), now: datetime | None = None) -> Job:
    """Resolve the parameters and queue the job (or hold it for review). `loaded` (the active model) is needed
    by method irmkg only; `review` holds the defaults of method-irmkg jobs that give none."""
    job = _resolve(db, schema, loaded, request, max_attempts, review, _now(now))
    with db.write() as session:
        _store(session, [job])
    return job


def submit_many(db: Database, schema: GraphSchema, loaded: Loaded | None, requests: Sequence[JobRequest], *,
                max_attempts: int = 3, review: Review = Review(), now: datetime | None = None) -> list[Job | IrmkgError]:
    """Each request is accepted (a queued or held job) or fails on its own (its error); the accepted ones are
    stored in one transaction, all answered by the same model version."""
    results: list[Job | IrmkgError] = []
    now = _now(now)
    for request in requests:
        try:
            results.append(_resolve(db, schema, loaded, request, max_attempts, review, now))
        except IrmkgError as exc:
            results.append(exc)
    accepted = [r for r in results if isinstance(r, Job)]
    if accepted:
        with db.write() as session:
            _store(session, accepted)
    return results


def release(db: Database, schema: GraphSchema, job_id: int, *, by: str, parameters: Parameters | None = None,
            now: datetime | None = None) -> Job:
    """Queue a held job: as the model planned it, or with `parameters` a person chose (checked as for method
    explicit; the job's method becomes explicit, its retries go, and `model_parameters` keeps the model's plan
    and version). Raises JobNotFound, NotHeld (it is not held: released, cancelled, …) or InvalidParameters,
    and then changes nothing."""
    now = _now(now)
    with db.write() as session:  # committed on its own: a refused release still leaves an expired review cancelled
        _expire_reviews(session, now, Job.id == job_id)
    with db.write() as session:
        job = session.scalars(select(Job).where(Job.id == job_id).with_for_update()
                              .execution_options(populate_existing=True)).first()
        if job is None:
            raise JobNotFound(f"job {job_id} does not exist")
        if job.state != "held":
            why = (f", not released from review by its review_by {_stamp(job.review_by)}"
                   if job.last_error == REVIEW_EXPIRED else "")
            raise NotHeld(f"job {job_id} is {job.state}{why}: only a held job can be released")
        if parameters is not None:
            spec = task_spec(job)
            plan = job.parameters
            # The model's names for a described object's parts (its plan's component and its alternatives') are
            # the names a person reads on the held job, so they are accepted beside the description's.
            named = {**(plan.get("component_choices") or {}),
                     **{a["component"]: a.get("component_category") for a in [plan, *(plan.get("alternatives") or [])]}}
            named = {name: category for name, category in named.items() if _category_of(spec, name) is None}
            chosen = _check_explicit(schema, spec, parameters, named)
            job.model_parameters = {**plan, "model_version": job.model_version}
            job.parameters = _parameters(schema, chosen, _category_of(spec, chosen.component) or named.get(chosen.component))
            job.method, job.model_version, job.retries = "explicit", None, 0
        job.state, job.released_at, job.released_by = "queued", now, by
        session.flush()
        return job


# ------------------------------------------------------------------------------------------ leasing

def _expire_leases(session, now: datetime) -> None:
    """Expired leases: cancelled when a cancel was requested, else back to the queue, or dead after
    max_attempts claims. Conditional UPDATEs, so a concurrent claimer that already re-leased a job is never
    overwritten."""
    expired = (Job.state == "leased", Job.lease_expires_at < now)
    cleared = {"lease_token": None, "lease_expires_at": None}
    plain = {"synchronize_session": False}
    stopped = session.execute(update(Job).where(*expired, Job.cancel_requested_at.is_not(None)).values(
        state="cancelled", finished_at=now,
        last_error=(literal("lease expired on attempt ") + cast(Job.attempts, String)
                    + literal(" after a cancel request; cancelled")),
        **cleared).returning(Job.id, Job.task_instance, Job.method, Job.tag, Job.cancel_requested_at)
        .execution_options(**plain)).all()
    for job_id, task_instance, method, tag, requested in stopped:
        emit(session, "job.cancelled", cancelled_event(job_id, task_instance, method, tag, "lease_expired", requested),
             now=now)
    dead = session.execute(update(Job).where(*expired, Job.attempts >= Job.max_attempts).values(
        state="dead", finished_at=now, last_error=literal("lease expired ") + cast(Job.attempts, String) + literal(" times"),
        **cleared).returning(Job.id, Job.task_instance, Job.method, Job.tag, Job.attempts, Job.last_error)
        .execution_options(**plain)).all()
    for job_id, task_instance, method, tag, attempts, last_error in dead:
        emit(session, "job.dead", {"job_id": job_id, "task_instance": task_instance, "method": method, "tag": tag,
                                   "attempts": attempts, "last_error": last_error}, now=now)
    session.execute(update(Job).where(*expired).values(
        state="queued", last_error=literal("lease expired on attempt ") + cast(Job.attempts, String) + literal("; requeued"),
        **cleared).execution_options(**plain))


def claim(db: Database, worker: str, lease_s: float, *, now: datetime | None = None) -> tuple[Job, str] | None:
    """Lease the oldest queued retry, else the oldest queued job, to `worker` for `lease_s` seconds: (the
    job, its lease token), or None when nothing is queued. A retry goes first because its task is already
    under way: a client waits for it, and it would otherwise queue behind everything submitted since.
    Expired leases are requeued (or made dead) first, in the same transaction. Held jobs are never claimed, so
    their review deadlines are left to the review clock (`expire_reviews`), off this hot path."""
    now = _now(now)
    token = secrets.token_urlsafe(24)
    values = {"state": "leased", "lease_token": token, "lease_expires_at": now + timedelta(seconds=lease_s),
              "attempts": Job.attempts + 1, "worker": worker, "claimed_at": now}
    # Each on an index of its own (ix_jobs_state_alternative, ix_jobs_state_id): no sort over the queue.
    retry = select(Job.id).where(Job.state == "queued", Job.alternative > 0).order_by(Job.id).limit(1)
    oldest = select(Job.id).where(Job.state == "queued").order_by(Job.id).limit(1)
    with db.write() as session:
        _expire_leases(session, now)
        if db.engine.dialect.name == "sqlite":  # one UPDATE … RETURNING under the immediate transaction's lock
            first = func.coalesce(retry.scalar_subquery(), oldest.scalar_subquery())
            job_id = session.execute(update(Job).where(Job.id == first, Job.state == "queued")
                                     .values(**values).returning(Job.id).execution_options(synchronize_session=False)).scalar()
        else:  # concurrent claimers skip each other's locked rows instead of queueing on them
            job_id = session.scalar(retry.with_for_update(skip_locked=True))
            if job_id is None:
                job_id = session.scalar(oldest.with_for_update(skip_locked=True))
            if job_id is not None:
                session.execute(update(Job).where(Job.id == job_id).values(**values)
                                .execution_options(synchronize_session=False))
        if job_id is None:
            return None
        job = session.scalars(select(Job).where(Job.id == job_id).execution_options(populate_existing=True)).one()
    return job, token


@dataclass(frozen=True)
class Heartbeat:
    """A lease extended: its new expiry, and whether a client asked for the job to stop."""

    lease_expires_at: datetime
    cancel_requested: bool


def heartbeat(db: Database, job_id: int, token: str, lease_s: float, *, now: datetime | None = None) -> Heartbeat:
    """Extend the lease to `lease_s` seconds from now; returns the new expiry and whether the job was asked
    to stop (the worker should end the episode and report `cancelled`)."""
    expires = _now(now) + timedelta(seconds=lease_s)
    with db.write() as session:
        hit = session.execute(update(Job).where(Job.id == job_id, Job.state == "leased", Job.lease_token == token)
                              .values(lease_expires_at=expires).returning(Job.cancel_requested_at)
                              .execution_options(synchronize_session=False)).first()
        if hit is None:
            raise _refusal(session.get(Job, job_id), job_id)
    return Heartbeat(expires, hit[0] is not None)


def _refusal(job: Job | None, job_id: int) -> IrmkgError:
    if job is None:
        return JobNotFound(f"job {job_id} does not exist")
    if job.state == "leased":
        return StaleLease(f"job {job_id} is leased under another token (your lease expired and it was claimed again)")
    return StaleLease(f"job {job_id} is {job.state}; the lease token is no longer valid")


def record_outcome(db: Database, job_id: int, token: str, *, success: bool, failure_reason: str | None = None,
                   message: str = "", evidence: dict | None = None, worker: str | None = None,
                   schema: GraphSchema | None = None, now: datetime | None = None) -> tuple[Outcome, bool]:
    """Store the job's outcome and complete it, in one transaction: (outcome, True); a manipulation failure
    of a job with retries left queues its follow-up in that transaction (`schema` orders the force levels
    for it, so it is needed then). A `cancelled` outcome (the worker stopped) ends the job `cancelled`, and
    is refused (InvalidOutcome) for a job nobody asked to stop; a job asked to stop never queues a
    follow-up, whatever its outcome. Posting the same
    outcome again under the token it was recorded with returns the stored one and writes nothing:
    (outcome, False); posting a different one under that token raises OutcomeConflict. An outcome that
    does not fit the vocabulary or the evidence rules raises InvalidOutcome (`app.jobs.outcomes.check`)."""
    outcomes.check(success, failure_reason, evidence)
    now = _now(now)
    with db.write() as session:
        job = session.scalars(select(Job).where(Job.id == job_id).with_for_update()).first()
        if job is not None and job.outcome is not None:
            if not _same_token(job.outcome.lease_token, token):
                raise StaleLease(f"job {job_id} already has an outcome, recorded under another lease")
            differs = _differences(job.outcome, success=success, failure_reason=failure_reason, message=message,
                                   evidence=evidence or {}, worker=worker or job.worker)
            if differs:
                raise OutcomeConflict(f"job {job_id} already has an outcome under this lease, and this one differs",
                                      details=[f"{f}: recorded {old!r}, posted {new!r}"[:300] for f, old, new in differs])
            return job.outcome, False
        if job is None or job.state != "leased" or not _same_token(job.lease_token or "", token):
            raise _refusal(job, job_id)
        stopped = failure_reason in outcomes.CANCELLED
        if stopped and job.cancel_requested_at is None:
            raise outcomes.InvalidOutcome(
                f"job {job_id} was not asked to stop: failure_reason 'cancelled' is for a job a client cancelled "
                "while it ran (its heartbeat said cancel_requested)", details=["failure_reason: 'cancelled'"])
        outcome = Outcome(job_id=job.id, success=success, failure_reason=failure_reason, message=message,
                          evidence=evidence or {}, worker=worker or job.worker, attempt=job.attempts, lease_token=token,
                          created_at=now, method=job.method, task_category=job.task_category,
                          model_version=job.model_version, object_class=job.object_class, tag=job.tag,
                          alternative=job.alternative)
        session.add(outcome)
        job.outcome = outcome
        job.state, job.finished_at, job.lease_token, job.lease_expires_at = ("cancelled" if stopped else "completed",
                                                                             now, None, None)
        retrying = not success and job.cancel_requested_at is None  # a cancel ends the chain of tries
        follow_up = _follow_up(job, schema, failure_reason, evidence, now) if retrying else None
        if follow_up is not None:
            session.add(follow_up)
            session.flush()
            job.retried_as = follow_up.id
        session.flush()
        if stopped:
            emit(session, "job.cancelled", {**cancelled_event(job.id, job.task_instance, job.method, job.tag, "stopped",
                                                              job.cancel_requested_at),
                                            "outcome": completed_event(job, outcome)["outcome"]}, now=now)
        else:
            emit(session, "job.completed", completed_event(job, outcome), now=now)
    return outcome, True


def _follow_up(job: Job, schema: GraphSchema | None, reason: str | None, evidence: dict | None,
               now: datetime) -> Job | None:
    """The next try after a manipulation failure of `job`: the best alternative the failure leaves, or None
    (no retries left, nothing left to try, or a task that was never tried)."""
    if job.retries <= 0 or reason not in outcomes.MANIPULATION_FAILURES:
        return None
    if schema is None:
        raise ValueError("recording a failure of a job with retries needs the schema")
    p = job.parameters
    failed = Parameters(p["gripper"], p["force"], p["component"])
    left = retries.remaining(schema, p.get("alternatives") or [], failed, reason, evidence)
    if not left:
        return None
    nxt, rest = left[0], left[1:]
    parameters = _parameters(schema, Parameters(nxt["gripper"], nxt["force"], nxt["component"]), nxt["component_category"],
                             nxt["probabilities"], warnings_of(job))
    parameters["alternatives"] = rest
    return Job(state="queued", method=job.method, task_category=job.task_category, task_instance=job.task_instance,
               object_instance=job.object_instance, object_class=job.object_class, description=job.description,
               parameters=parameters, joint_probability=joint_probability(parameters), model_version=job.model_version,
               tag=job.tag, seed=job.seed, attempts=0,
               max_attempts=job.max_attempts, alternative=job.alternative + 1, retries=job.retries - 1,
               retry_of=job.id, created_at=now, outcome=None)


def _differences(stored: Outcome, **posted) -> list[tuple[str, object, object]]:
    """The fields in which a posted outcome differs from the stored one: (field, recorded, posted)."""
    found = []
    for field, value in posted.items():
        recorded = getattr(stored, field) if field != "evidence" else stored.evidence or {}
        if recorded != value:
            found.append((field, recorded, value))
    return found


def completed_event(job: Job, outcome: Outcome) -> dict:
    """The `data` of a job.completed webhook: the job, what it executed and what happened."""
    p = job.parameters
    return {"job_id": job.id, "task_instance": job.task_instance, "task_category": job.task_category,
            "object_instance": job.object_instance, "object_class": job.object_class, "method": job.method,
            "model_version": job.model_version, "tag": job.tag,
            "parameters": {k: p.get(k) for k in ("gripper", "force", "setpoint", "component")},
            "warnings": warnings_of(job), "alternative": job.alternative, "retry_of": job.retry_of,
            "retried_as": job.retried_as, "cancel_requested_at": _stamp(job.cancel_requested_at),
            "outcome": {"id": outcome.id, "success": outcome.success, "failure_reason": outcome.failure_reason,
                        "message": outcome.message, "attempt": outcome.attempt, "worker": outcome.worker,
                        "evidence": outcome.evidence}}


# ------------------------------------------------------------------------------------------ cancelling

def _stamp(moment: datetime | None) -> str | None:
    """A time as an event's data holds it (ISO 8601, UTC)."""
    return as_utc(moment).isoformat().replace("+00:00", "Z") if moment is not None else None


CANCEL_REASONS = ("requested", "stopped", "lease_expired", "review_expired")
REVIEW_EXPIRED = "not released from review by its review_by; cancelled"  # the job's last_error


def cancelled_event(job_id: int, task_instance: str, method: str, tag: str | None, reason: str,
                    cancel_requested_at: datetime | None = None) -> dict:
    """The `data` of a job.cancelled webhook. `reason`: `requested` (cancelled while queued or held), `stopped`
    (its worker stopped the episode: the event has the outcome), `lease_expired` (after a cancel request) or
    `review_expired` (held, and not released by its `review_by`). `cancel_requested_at` is null unless a client
    asked a leased job to stop."""
    assert reason in CANCEL_REASONS, reason
    return {"job_id": job_id, "task_instance": task_instance, "method": method, "tag": tag, "reason": reason,
            "cancel_requested_at": _stamp(cancel_requested_at)}


def _cancel_queued(session, now: datetime, *where) -> list[int]:
    """Cancel the queued (or held) jobs matching `where`, each with its `job.cancelled` event: their ids, oldest
    first. A conditional UPDATE, so a worker's concurrent claim either got a job first or never gets it."""
    hits = sorted(session.execute(update(Job).where(*where, Job.state.in_(("queued", "held")))
                                  .values(state="cancelled", finished_at=now, last_error="cancelled")
                                  .returning(Job.id, Job.task_instance, Job.method, Job.tag)
                                  .execution_options(synchronize_session=False)).all())
    for job_id, task_instance, method, tag in hits:
        emit(session, "job.cancelled", cancelled_event(job_id, task_instance, method, tag, "requested"), now=now)
    return [h[0] for h in hits]


def _expire_reviews(session, now: datetime, *where) -> list[int]:
    """Cancel the held jobs (matching `where`) whose `review_by` has passed, each with a `job.cancelled` event
    (reason `review_expired`): their ids. A conditional UPDATE, so a release that got there first keeps its job."""
    hits = sorted(session.execute(update(Job).where(*where, Job.state == "held", Job.review_by <= now)
                                  .values(state="cancelled", finished_at=now, last_error=REVIEW_EXPIRED)
                                  .returning(Job.id, Job.task_instance, Job.method, Job.tag, Job.review_by)
                                  .execution_options(synchronize_session=False)).all())
    for job_id, task_instance, method, tag, review_by in hits:
        emit(session, "job.cancelled", {**cancelled_event(job_id, task_instance, method, tag, "review_expired"),
                                        "review_by": _stamp(review_by)}, now=now)
        log.info("job %d (%s%s) was not released from review by %s: cancelled", job_id, task_instance,
                 f", tag {tag}" if tag else "", _stamp(review_by))
    return [h[0] for h in hits]


def expire_reviews(db: Database, *, now: datetime | None = None) -> list[int]:
    """Cancel every held job past its `review_by` (the sweep the API processes run; releases and
    cancels do the same first): their ids. Reads before it writes, so an idle sweep takes no write lock."""
    now = _now(now)
    with db.read() as session:
        due = session.scalar(select(Job.id).where(Job.state == "held", Job.review_by <= now).limit(1))
    if due is None:
        return []
    with db.write() as session:
        return _expire_reviews(session, now)


def remind_reviews(db: Database, *, now: datetime | None = None) -> list[int]:
    """Announce every held job whose reminder is due (`review_remind_at` has passed, its `review_by` has not) by a
    `job.review_due` webhook, once: their ids. The clock's second sweep, after `expire_reviews`; reads before it
    writes, and the reminder is claimed by a conditional UPDATE, so several API processes send each one once."""
    now = _now(now)
    due_now = (Job.state == "held", Job.review_remind_at <= now, Job.review_by > now)
    with db.read() as session:
        if session.scalar(select(Job.id).where(*due_now).limit(1)) is None:
            return []
    with db.write() as session:
        due = sorted(session.scalars(update(Job).where(*due_now).values(review_remind_at=None).returning(Job)
                                     .execution_options(synchronize_session=False)).all(), key=lambda j: j.id)
        for job in due:
            emit(session, "job.review_due", held_event(job), now=now)
            log.info("job %d (%s%s) is still held for review: cancelled at %s unless released", job.id,
                     job.task_instance, f", tag {job.tag}" if job.tag else "", _stamp(job.review_by))
    return [job.id for job in due]


def _request_stop(session, now: datetime, *where) -> list[int]:
    """Ask the leased jobs matching `where` to stop: their ids, oldest first, those asked before included
    (they keep the time of the first request). Conditional on the state, so a job whose outcome or lease
    expiry got there first is left as it ended."""
    session.execute(update(Job).where(*where, Job.state == "leased", Job.cancel_requested_at.is_(None))
                    .values(cancel_requested_at=now).execution_options(synchronize_session=False))
    return list(session.scalars(select(Job.id).where(*where, Job.state == "leased", Job.cancel_requested_at.is_not(None))
                                .order_by(Job.id)))


def cancel(db: Database, job_id: int, *, now: datetime | None = None) -> Job:
    """Cancel a queued job (it will never run), or ask a leased one to stop (it stays `leased` with
    `cancel_requested_at` until its outcome or its lease's expiry ends it); asking again returns the job
    unchanged. A completed or dead job raises NotCancellable."""
    now = _now(now)
    with db.write() as session:
        _expire_reviews(session, now, Job.id == job_id)
        _cancel_queued(session, now, Job.id == job_id)
        _request_stop(session, now, Job.id == job_id)
        job = session.scalars(select(Job).where(Job.id == job_id).execution_options(populate_existing=True)).first()
        if job is None:
            raise JobNotFound(f"job {job_id} does not exist")
        if job.state not in ("cancelled", "leased"):
            raise NotCancellable(f"job {job_id} is {job.state}: it has ended, there is nothing left to cancel")
    return job


def cancel_held(db: Database, job_id: int, *, now: datetime | None = None) -> Job:
    """Cancel a job only while it is held (a person's decision on the review panel): one released (or ended)
    meanwhile raises NotHeld and is left as it is; JobNotFound for no such job."""
    now = _now(now)
    with db.write() as session:  # committed on its own, as for a release
        _expire_reviews(session, now, Job.id == job_id)
    with db.write() as session:
        if not _cancel_queued(session, now, Job.id == job_id, Job.state == "held"):
            job = session.get(Job, job_id)
            if job is None:
                raise JobNotFound(f"job {job_id} does not exist")
            raise NotHeld(f"job {job_id} is {job.state} now, no longer held: nothing changed")
        return session.scalars(select(Job).where(Job.id == job_id).execution_options(populate_existing=True)).one()


@dataclass(frozen=True)
class TagCancel:
    """What cancelling a tag did: the queued jobs cancelled, and the leased ones asked to stop (oldest first)."""

    cancelled: list[int]
    cancel_requested: list[int]


def cancel_tagged(db: Database, tag: str, *, now: datetime | None = None) -> TagCancel:
    """Cancel every queued job with `tag` (e.g. a work order called off) and ask every leased one to stop.
    Ended jobs are left as they are."""
    now = _now(now)
    with db.write() as session:
        _expire_reviews(session, now, Job.tag == tag)
        return TagCancel(_cancel_queued(session, now, Job.tag == tag), _request_stop(session, now, Job.tag == tag))


# ------------------------------------------------------------------------------------------ reading

def _equal(model, **values) -> list:
    return [getattr(model, name) == value for name, value in values.items() if value is not None]


def get_job(db: Database, job_id: int) -> Job:
    with db.read() as session:
        job = session.get(Job, job_id)
        if job is None:
            raise JobNotFound(f"job {job_id} does not exist")
        return job


def list_jobs(db: Database, *, state: str | None = None, method: str | None = None, tag: str | None = None,
              task_category: str | None = None, task_instance: str | None = None, offset: int = 0,
              limit: int = 50) -> tuple[list[Job], int]:
    """Jobs newest first, with their outcomes; paginated."""
    where = _equal(Job, state=state, method=method, tag=tag, task_category=task_category, task_instance=task_instance)
    with db.read() as session:
        total = session.scalar(select(func.count()).select_from(Job).where(*where)) or 0
        rows = session.scalars(select(Job).where(*where).order_by(Job.id.desc()).offset(offset).limit(limit)).all()
        return list(rows), total


def counts(db: Database) -> dict[str, int]:
    """Queue depth: how many jobs are in each state."""
    with db.read() as session:
        found = dict(session.execute(select(Job.state, func.count()).group_by(Job.state)).all())
    return {state: found.get(state, 0) for state in STATES}


@dataclass(frozen=True)
class OutcomeFilter:
    """Which outcomes to list or summarise; None admits everything. `since` ≤ created_at < `until`."""

    method: str | None = None
    task_category: str | None = None
    model_version: int | None = None
    object_class: str | None = None
    success: bool | None = None
    failure_reason: str | None = None
    tag: str | None = None
    task_instance: str | None = None
    alternative: int | None = None  # 0: the model's first choices only
    since: datetime | None = None
    until: datetime | None = None
    tried_only: bool = False  # leave out the outcomes of tasks never tried or stopped (`outcomes.NOT_JUDGED`)

    def where(self) -> list:
        where = _equal(Outcome, method=self.method, task_category=self.task_category, model_version=self.model_version,
                       object_class=self.object_class, success=self.success, failure_reason=self.failure_reason, tag=self.tag,
                       alternative=self.alternative)
        if self.task_instance is not None:
            where.append(Outcome.job_id.in_(select(Job.id).where(Job.task_instance == self.task_instance)))
        if self.tried_only:
            where.append(or_(Outcome.failure_reason.is_(None), Outcome.failure_reason.not_in(outcomes.NOT_JUDGED)))
        if self.since is not None:
            where.append(Outcome.created_at >= as_utc(self.since))
        if self.until is not None:
            where.append(Outcome.created_at < as_utc(self.until))
        return where


def list_outcomes(db: Database, filters: OutcomeFilter = OutcomeFilter(), *, offset: int = 0,
                  limit: int = 50) -> tuple[list[Outcome], int]:
    """Outcomes newest first; paginated."""
    where = filters.where()
    with db.read() as session:
        total = session.scalar(select(func.count()).select_from(Outcome).where(*where)) or 0
        rows = session.scalars(select(Outcome).where(*where).order_by(Outcome.id.desc()).offset(offset).limit(limit)).all()
        return list(rows), total


def _tally(success: int | None, count: int, not_run: int | None) -> dict:
    success, not_run = int(success or 0), int(not_run or 0)
    total = count - not_run
    return {"success": success, "total": total, "rate": round(success / total, 4) if total else None, "not_run": not_run}


def summary(db: Database, group_by: Sequence[str], filters: OutcomeFilter = OutcomeFilter(),
            extra: Sequence = ()) -> dict:
    """Successes, totals and success rates per group of outcomes (e.g. per task category and method), and
    overall: {"group_by": [...], "groups": [{"key": {...}, "success", "total", "rate", "not_run"}],
    "overall": {...}}; `extra`: further conditions on Outcome, beside the filters'. Outcomes whose task was never tried (failure reasons in `outcomes.NOT_RUN`, e.g. an
    object the cell does not stock) or was stopped by a cancel (`outcomes.CANCELLED`) are counted in
    `not_run` and left out of `total` and `rate`."""
    unknown = [g for g in group_by if g not in GROUP_BY]
    if unknown:
        raise InvalidQuery(f"cannot group outcomes by {', '.join(map(repr, unknown))}",
                           details=[f"group_by: {g!r} is not a field to group by (allowed: {', '.join(GROUP_BY)})"
                                    for g in unknown])
    fields = list(dict.fromkeys(group_by))
    cols = [getattr(Outcome, g) for g in fields]
    successes = func.sum(case((Outcome.success.is_(True), 1), else_=0), type_=Integer)
    not_run = func.sum(case((Outcome.failure_reason.in_(outcomes.NOT_JUDGED), 1), else_=0), type_=Integer)
    tallies = (successes, func.count(), not_run)
    where = [*filters.where(), *extra]
    with db.read() as session:
        if not cols:
            return {"group_by": [], "groups": [], "overall": _tally(*session.execute(select(*tallies).select_from(Outcome)
                                                                                     .where(*where)).one())}
        rows = session.execute(select(*cols, *tallies).select_from(Outcome).where(*where)
                               .group_by(*cols).order_by(*(c.nulls_first() for c in cols))).all()
    groups = [{"key": dict(zip(fields, row[:-3], strict=True)), **_tally(*row[-3:])} for row in rows]
    # The tallies add up, so the groups' sum is the overall one: one scan of the outcomes, not two.
    overall = [sum(row[i] or 0 for row in rows) for i in (-3, -2, -1)]
    return {"group_by": fields, "groups": groups, "overall": _tally(*overall)}
