"""Simulation jobs and their outcomes: clients submit tasks, workers lease and execute them, the outcome
history answers "how often does each method succeed"."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Literal

from fastapi import APIRouter, Depends, Query, Request, Response
from fastapi.responses import StreamingResponse
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, SkipValidation, model_validator

from app.api.deps import ClientKey, DbDep, MaybeModelDep, SchemaDep, WorkerKey
from app.api.idempotency import RESPONSES as IDEMPOTENT, idempotency_key
from app.api.problems import ApiError, Problem, check_closed, parse_item, problem_of
from app.api.routers.predictions import NAME, PredictionRequest, Setpoint
from app.db.models import Job, Outcome
from app.jobs import outcomes, retries, service
from app.jobs.export import COLUMNS, outcome_csv
from app.jobs.service import as_utc
from app.kg.semantics import Parameters

router = APIRouter(prefix="/v1/jobs", tags=["jobs"])
outcomes_router = APIRouter(prefix="/v1/outcomes", tags=["outcomes"])

Method = Literal["irmkg", "rule", "explicit"]
State = Literal["held", "queued", "leased", "completed", "dead", "cancelled"]
TOKEN = "pV3m2xQ0c5kz7b1rTn8YwLhA4uJ9sE6d"


def _tag(value: str) -> str:
    if problem := service.tag_problem(value):
        raise ValueError(f"the tag {problem}")
    return value


# A job's tag as it is written; it is matched exactly, so it is refused rather than trimmed.
Tag = Annotated[str, Field(max_length=service.TAG_MAX), AfterValidator(_tag)]
TAG_RULE = ("Matched exactly: at most 200 characters, no white space at either end and no control characters "
            "(a 422 names the problem).")
NEEDS_MODEL = {503: {"description": "Method irmkg (a batch: any irmkg item) while no model version is active"}}


class ExplicitParameters(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"gripper": "Parallel_Jaw_Gripper", "force": "Medium", "component": "Saw_Handle"}]})
    gripper: str = Field(pattern=NAME, description="A Gripper_Type, e.g. Parallel_Jaw_Gripper.")
    force: str = Field(pattern=NAME, description="A force level: Weak, Medium or Strong.")
    component: str = Field(pattern=NAME, description="A component class of the object, or a component category.")


class JobIn(PredictionRequest):
    """A task on an object (as for predictions) and how to choose the parameters to execute."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"task_instance": "Grasp_Cross_Saw", "method": "irmkg"},
        {"task": "Lift", "object": {"class": "Screwdriver", "name": "Flexible_Screwdriver", "components": [
            {"category": "Handle", "material": "Plastic", "component_class": "Screwdriver_Handle"},
            {"category": "Head", "material": "Metal", "component_class": "Screwdriver_Head"}]},
         "method": "rule", "tag": "eval-1", "seed": 0},
        {"task_instance": "Grasp_Cross_Saw", "method": "explicit",
         "parameters": {"gripper": "Parallel_Jaw_Gripper", "force": "Medium", "component": "Saw_Handle"}},
    ]})
    method: Method = Field(default="irmkg", description="irmkg: the active model's parameters; rule: the RULE baseline "
                                                        "(paper §4.3); explicit: the `parameters` given.")
    parameters: ExplicitParameters | None = Field(default=None, description="Required with method explicit, refused otherwise.")
    tag: Tag | None = Field(default=None, examples=["eval-1"],
                            description="Groups jobs, e.g. one work order or evaluation run. " + TAG_RULE)
    seed: int = Field(default=0, ge=0, le=2**31 - 1, description="The simulation's random seed.")
    retries: int = Field(default=0, ge=0, le=retries.MAX_RETRIES, description=(
        "Method irmkg: after a manipulation failure (slip, damage, no_seal, …) queue a follow-up job with the model's "
        "next-best joint choice that the failure has not ruled out (a crush rules out the same grip at the same or a "
        "stronger level, a slip the same or a weaker one, a wrong tool that tool), up to this many times. Each try is "
        "a job of its own (`retry_of`, `retried_as`, `alternative`)."))
    review_below: float | None = Field(default=None, ge=0, le=1, examples=[0.9], description=(
        "Method irmkg: if the model's probability that all three choices are right (the product of the three) is "
        "under this, the job is `held` for a person instead of queued (a `job.held` webhook; release it with "
        "`POST /v1/jobs/{id}/release`, as planned or with other parameters). Default: IRMKG_JOB_REVIEW_BELOW "
        "(0: none held); 0 here holds none."))
    review_within_s: float | None = Field(default=None, ge=0, le=service.REVIEW_WITHIN_MAX_S, examples=[3600], description=(
        "Method irmkg: if the job is held, how long it waits for its release (s) before it is cancelled (a "
        "`job.cancelled` webhook, reason `review_expired`); its `review_by` says when. Default: "
        "IRMKG_JOB_REVIEW_WITHIN_S (8 h); 0 here: it waits until released or cancelled."))

    @model_validator(mode="after")
    def _parameters_only_with_explicit(self):
        if (self.method == "explicit") != (self.parameters is not None):
            raise ValueError("parameters are required with method explicit and allowed only with it")
        if self.retries and self.method != "irmkg":
            raise ValueError("retries need method irmkg (the model's ranked alternatives)")
        if self.review_below is not None and self.method != "irmkg":
            raise ValueError("review_below needs method irmkg (the model's probabilities)")
        if self.review_within_s is not None and self.method != "irmkg":
            raise ValueError("review_within_s needs method irmkg (only its jobs are held for review)")
        return self

    def request(self) -> service.JobRequest:
        p = self.parameters
        return service.JobRequest(method=self.method, task_instance=self.task_instance,
                                  spec=None if self.task_instance else self.spec(),
                                  parameters=Parameters(p.gripper, p.force, p.component) if p else None,
                                  tag=self.tag, seed=self.seed, retries=self.retries, review_below=self.review_below,
                                  review_within_s=self.review_within_s)


class ComponentOut(BaseModel):
    model_config = ConfigDict(populate_by_name=True)
    category: str = Field(examples=["Handle"])
    material: str = Field(examples=["Wood"])
    component_class: str | None = Field(alias="class", examples=["Saw_Handle"], description="The component class, if known.")


class JobParameters(BaseModel):
    gripper: str = Field(description="The end effector to mount.", examples=["Parallel_Jaw_Gripper"])
    force: str = Field(description="The force level.", examples=["Medium"])
    setpoint: Setpoint | None = Field(description="The force level's physical value on this gripper: jaw force per "
                                                  "finger (N), pneumatic pressure (MPa) or torque (Nm).")
    component: str = Field(description="The component to grasp: a class of the object's components, or a category.",
                           examples=["Saw_Handle"])
    component_category: str | None = Field(description="That component's category.", examples=["Handle"])
    probabilities: dict[str, float] | None = Field(description="Method irmkg: the model's probability of each choice "
                                                               "(gripper, force, component); null otherwise.")


class ModelPlan(JobParameters):
    model_version: int = Field(description="The model version that planned it.")


OUTCOME_EXAMPLE = {
    "id": 7, "job_id": 12, "success": True, "failure_reason": None, "message": "lifted 0.12 m",
    "evidence": {"lift_height_m": 0.12, "tilt_deg": 1.5, "peak_force_N": {"Saw_Handle": 25.0}, "sim_time_s": 2.4,
                 "steps": 1200, "wall_time_s": 0.08},
    "worker": "host-123", "attempt": 1, "created_at": "2026-12-13T08:00:03Z", "method": "irmkg", "task_category": "Grasp",
    "model_version": 1, "object_class": "Saw", "tag": "eval-1", "alternative": 0}


class OutcomeOut(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [OUTCOME_EXAMPLE]})
    id: int
    job_id: int
    success: bool
    failure_reason: str | None = Field(description="A short code when it failed: slip, damage, no_seal, wrong_tool, "
                                                   "unreachable, lid_not_opened, not_fastened, …")
    message: str
    evidence: dict = Field(description="What the worker measured (lift height m, tilt deg, peak forces N, sim time s, …).")
    worker: str | None
    attempt: int = Field(description="The claim of the job that produced this outcome (1 = first).")
    created_at: datetime
    method: str
    task_category: str
    model_version: int | None
    object_class: str
    tag: str | None
    alternative: int = Field(description="The job's place in its chain of tries: 0 = the model's first choice.")


JOB_EXAMPLE = {
    "id": 12, "state": "leased", "method": "irmkg", "task_category": "Grasp", "task_instance": "Grasp_Cross_Saw",
    "object_instance": "Cross_Saw", "object_class": "Saw",
    "components": [{"category": "Handle", "material": "Wood", "class": "Saw_Handle"},
                   {"category": "Blade", "material": "Metal", "class": "Saw_Blade"}],
    "parameters": {"gripper": "Parallel_Jaw_Gripper", "force": "Medium", "setpoint": {"value": 25.0, "unit": "N"},
                   "component": "Saw_Handle", "component_category": "Handle",
                   "probabilities": {"gripper": 0.93, "force": 0.81, "component": 0.97}},
    "warnings": [], "model_version": 1, "tag": "eval-1", "seed": 0, "attempts": 1, "max_attempts": 3, "worker": "host-123",
    "lease_expires_at": "2026-12-13T08:01:00Z", "created_at": "2026-12-13T07:59:58Z", "claimed_at": "2026-12-13T08:00:00Z",
    "finished_at": None, "last_error": None, "alternative": 0, "retries": 0, "retry_of": None, "retried_as": None,
    "cancel_requested_at": None, "review_below": None, "held_reason": None, "review_by": None, "released_at": None,
    "released_by": None, "model_parameters": None, "outcome": None}


class JobOut(BaseModel):
    """Everything a worker needs to execute the task, and where the job stands."""

    model_config = ConfigDict(json_schema_extra={"examples": [JOB_EXAMPLE]})
    id: int
    state: str = Field(description="held (for a person to release: `held_reason`), queued, leased (a worker holds it), "
                                   "completed (it has its outcome), dead "
                                   "(its lease expired max_attempts times) or cancelled (while queued or held: it "
                                   "never ran — held past its `review_by` too; while leased: its worker stopped, with "
                                   "a `cancelled` outcome, or its lease expired).")
    method: str
    task_category: str
    task_instance: str
    object_instance: str | None = Field(description="The physical object's instance name, when known.")
    object_class: str
    components: list[ComponentOut]
    parameters: JobParameters
    warnings: list[str] = Field(description=(
        "Method irmkg: the `warnings` of the prediction the parameters come from — what it extrapolates beyond the "
        "graph (an object class the graph does not know; a task class no object of the class has, e.g. a Screw on a "
        "plier). Empty otherwise."))
    model_version: int | None = Field(description="The model version that chose the parameters (method irmkg).")
    tag: str | None
    seed: int
    attempts: int = Field(description="How many times it was claimed.")
    max_attempts: int
    worker: str | None = Field(description="The worker that claimed it last.")
    lease_expires_at: datetime | None
    created_at: datetime
    claimed_at: datetime | None
    finished_at: datetime | None
    last_error: str | None
    alternative: int = Field(description="0: the model's first choice; n: its n-th alternative, tried after the jobs "
                                         "before it in the chain failed.")
    retries: int = Field(description="How many more alternatives may follow this job after a manipulation failure.")
    retry_of: int | None = Field(description="The failed job this one retries.")
    retried_as: int | None = Field(description="The follow-up job queued when this one failed: follow it for the "
                                               "task's result.")
    cancel_requested_at: datetime | None = Field(description=(
        "When a client asked this job to stop while a worker executed it (the first request). Its worker learns it "
        "from its next heartbeat; the job then ends with its outcome (`cancelled` if the worker stopped) and no retry "
        "follows it."))
    review_below: float | None = Field(description="Method irmkg: the review threshold it was submitted under "
                                                   "(null: none).")
    held_reason: str | None = Field(description=(
        "Why it was held: the joint probability beside the threshold, and the choice the model was least sure of "
        "with its runner-up. Stays after the release."), examples=[
        "the model's probability that all three choices are right is 0.48, under the review threshold 0.9; least "
        "sure of the force: Weak 0.48 (next: Medium 0.48)"])
    review_by: datetime | None = Field(description=(
        "Held: when it is cancelled unless released (`review_within_s` after it was held); stays after the release. "
        "Null when it was not held, or waits until released."))
    released_at: datetime | None = Field(description="When a person released it from review.")
    released_by: str | None = Field(description="The API key that released it: its name and id.")
    model_parameters: ModelPlan | None = Field(description=(
        "Released with a person's parameters: what the model had planned, and its version (the job's method is "
        "then explicit). Null otherwise."))
    outcome: OutcomeOut | None


class AlternativeOut(BaseModel):
    gripper: str = Field(examples=["Soft_Gripper"])
    force: str = Field(examples=["Medium"])
    component: str = Field(examples=["Saw_Handle"])
    probability: float = Field(description="The joint choice's probability: the product of the model's probabilities "
                                           "of its gripper, force and component.", examples=[0.412])


class JobDetailOut(JobOut):
    """A job as `GET /v1/jobs/{id}` shows it: with the alternatives its retries may still try."""

    model_config = ConfigDict(json_schema_extra={"examples": [{**JOB_EXAMPLE, "retries": 1, "alternatives_left": [
        {"gripper": "Soft_Gripper", "force": "Medium", "component": "Saw_Handle", "probability": 0.412}]}]})
    alternatives_left: list[AlternativeOut] = Field(description=(
        "Method irmkg with `retries` left, while queued or leased: the model's other joint choices that this job's "
        "follow-ups choose from, best first (before what a failure rules out; at most 24). Empty otherwise (an ended "
        "job's follow-up, if it failed, shows the rest). Not in job lists."))


class JobPage(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{"items": [JOB_EXAMPLE], "total": 1}]})
    items: list[JobOut]
    total: int


def review_defaults(settings) -> service.Review:
    return service.Review(settings.job_review_below, settings.job_review_within_s, settings.job_review_remind_s)


def _utc(moment: datetime | None) -> datetime | None:
    return as_utc(moment) if moment is not None else None


def outcome_out(row: Outcome) -> OutcomeOut:
    return OutcomeOut(id=row.id, job_id=row.job_id, success=row.success, failure_reason=row.failure_reason,
                      message=row.message, evidence=row.evidence or {}, worker=row.worker, attempt=row.attempt,
                      created_at=_utc(row.created_at), method=row.method, task_category=row.task_category,
                      model_version=row.model_version, object_class=row.object_class, tag=row.tag,
                      alternative=row.alternative)


def job_out(row: Job) -> JobOut:
    return JobOut(id=row.id, state=row.state, method=row.method, task_category=row.task_category,
                  task_instance=row.task_instance, object_instance=row.object_instance, object_class=row.object_class,
                  components=[ComponentOut.model_validate(c) for c in row.description],
                  parameters=JobParameters.model_validate(row.parameters), warnings=service.warnings_of(row),
                  model_version=row.model_version, tag=row.tag,
                  seed=row.seed, attempts=row.attempts, max_attempts=row.max_attempts, worker=row.worker,
                  lease_expires_at=_utc(row.lease_expires_at), created_at=_utc(row.created_at),
                  claimed_at=_utc(row.claimed_at), finished_at=_utc(row.finished_at), last_error=row.last_error,
                  alternative=row.alternative, retries=row.retries, retry_of=row.retry_of, retried_as=row.retried_as,
                  cancel_requested_at=_utc(row.cancel_requested_at), review_below=row.review_below,
                  held_reason=row.held_reason, review_by=_utc(row.review_by), released_at=_utc(row.released_at),
                  released_by=row.released_by,
                  model_parameters=ModelPlan.model_validate(row.model_parameters) if row.model_parameters else None,
                  outcome=outcome_out(row.outcome) if row.outcome is not None else None)


def job_detail_out(row: Job) -> JobDetailOut:
    return JobDetailOut(**dict(job_out(row)), alternatives_left=service.alternatives_left(row))


@router.post("", status_code=201, response_model=JobOut, summary="Submit a simulation job",
             dependencies=[Depends(idempotency_key)], responses={**IDEMPOTENT, **NEEDS_MODEL})
def submit(body: JobIn, request: Request, response: Response, db: DbDep, schema: SchemaDep, loaded: MaybeModelDep,
           _: ClientKey):
    """Queue a task on an object for a simulation worker. Name a known `task_instance` (its object comes
    from the graph), or give a `task` and an `object` described by class, instance name and components as
    for predictions.

    The parameters are fixed now and stored with the job: `irmkg` asks the active model (503 while none is
    active), `rule` applies the RULE baseline, `explicit` takes `parameters` (a gripper type, a force level
    and a component class or category of the object; anything else is refused naming the field). The
    answer (201, `Location` header) is the queued job — or, method irmkg, the job `held` for review when the
    model's probability that all three choices are right is under `review_below`."""
    settings = request.app.state.settings
    job = service.submit(db, schema, loaded, body.request(), max_attempts=settings.job_max_attempts,
                         review=review_defaults(settings))
    response.headers["Location"] = f"/v1/jobs/{job.id}"
    return job_out(job)


class JobBatchIn(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"items": [
        {"task_instance": "Grasp_Cross_Saw", "method": "irmkg", "tag": "eval-1"},
        {"task_instance": "Grasp_Cross_Saw", "method": "rule", "tag": "eval-1"}]}]})
    # Items are validated one by one in the route: an invalid one fails alone (the envelope is checked here).
    items: list[SkipValidation[JobIn]] = Field(min_length=1, description="Up to 500 jobs.")


class JobBatchItem(BaseModel):
    index: int
    ok: bool
    job: JobOut | None = None
    error: Problem | None = Field(default=None, description="The problem a single submission would answer with.")


class JobBatchOut(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{"items": [
        {"index": 0, "ok": True, "job": {**JOB_EXAMPLE, "state": "queued", "attempts": 0, "worker": None,
                                         "lease_expires_at": None, "claimed_at": None}, "error": None},
        {"index": 1, "ok": False, "job": None, "error": {
            "type": "about:blank", "title": "unknown task instance", "status": 404, "code": "unknown_task_instance",
            "detail": "unknown task instance 'Grasp_Unicorn'", "errors": [], "request_id": None}}],
        "accepted": 1, "failed": 1}]})
    items: list[JobBatchItem]
    accepted: int
    failed: int


@router.post(":batch", response_model=JobBatchOut, summary="Submit many simulation jobs",
             dependencies=[Depends(idempotency_key)], responses={**IDEMPOTENT, **NEEDS_MODEL})
def submit_batch(body: JobBatchIn, request: Request, db: DbDep, schema: SchemaDep, loaded: MaybeModelDep, _: ClientKey):
    """Up to 500 jobs in one call, e.g. a whole evaluation suite for one method. Each item is accepted or
    fails on its own (`ok`, and `error` with the problem a single submission would get, an item that does
    not match the schema included); only the envelope (a list of 1 to 500 items) fails the whole request.
    The accepted ones are queued together in one transaction, their irmkg parameters all from the same
    model version."""
    settings = request.app.state.settings
    if len(body.items) > settings.batch_max_items:
        raise ApiError(413, "payload_too_large",
                       f"a batch holds at most {settings.batch_max_items} items, this one {len(body.items)}")
    parsed = [parse_item(JobIn, raw, i, request) for i, raw in enumerate(body.items)]
    submitted = iter(service.submit_many(db, schema, loaded, [p.request() for p in parsed if isinstance(p, JobIn)],
                                         max_attempts=settings.job_max_attempts, review=review_defaults(settings)))
    results = [p if isinstance(p, Problem) else next(submitted) for p in parsed]
    items = [JobBatchItem(index=i, ok=True, job=job_out(r)) if isinstance(r, Job) else
             JobBatchItem(index=i, ok=False, error=r if isinstance(r, Problem) else problem_of(r, request))
             for i, r in enumerate(results)]
    accepted = sum(i.ok for i in items)
    return JobBatchOut(items=items, accepted=accepted, failed=len(items) - accepted)


@router.get("", response_model=JobPage, summary="List simulation jobs")
def list_jobs(db: DbDep, schema: SchemaDep, _: ClientKey, state: State | None = None, method: Method | None = None,
              tag: Annotated[str | None, Query(max_length=200)] = None, task_category: str | None = None,
              task_instance: Annotated[str | None, Query(max_length=200, description="The job's task instance (as "
                                                         "`/v1/outcomes?task_instance=`).")] = None,
              offset: Annotated[int, Query(ge=0)] = 0, limit: Annotated[int, Query(ge=1, le=500)] = 50):
    """Jobs newest first, each with its outcome once completed; filter by `state`, `method`, `tag`,
    `task_category` and `task_instance`; paginated."""
    check_closed("task_category", task_category, task_categories(schema), "a task category")
    rows, total = service.list_jobs(db, state=state, method=method, tag=tag, task_category=task_category,
                                    task_instance=task_instance, offset=offset, limit=limit)
    return JobPage(items=[job_out(r) for r in rows], total=total)


class ClaimIn(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"worker": "host-123", "lease_seconds": 60}]})
    worker: str = Field(min_length=1, max_length=200, description="Who claims (shown on the job and its outcome).")
    lease_seconds: float | None = Field(default=None, ge=5, le=600,
                                        description="Lease length; default IRMKG_JOB_LEASE_S (60 s).")


class ClaimOut(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{
        "job": JOB_EXAMPLE, "lease_token": TOKEN, "lease_expires_at": "2026-12-13T08:01:00Z"}]})
    job: JobOut
    lease_token: str = Field(description="Proves the lease: send it with heartbeats and the outcome.")
    lease_expires_at: datetime


@router.post("/claim", response_model=ClaimOut, summary="Lease the next job (workers)",
             responses={204: {"description": "Nothing is queued; poll again later."}})
def claim(body: ClaimIn, request: Request, db: DbDep, _: WorkerKey):
    """Atomically lease the oldest queued retry (a task already under way), else the oldest queued job: the
    job, a lease token and the lease's expiry. Send
    heartbeats before it expires; an expired lease puts the job back in the queue (after `max_attempts`
    claims it is `dead`). 204 with no body when nothing is queued."""
    lease_s = body.lease_seconds or request.app.state.settings.job_lease_s
    claimed = service.claim(db, body.worker, lease_s)
    if claimed is None:
        return Response(status_code=204)
    job, token = claimed
    return ClaimOut(job=job_out(job), lease_token=token, lease_expires_at=_utc(job.lease_expires_at))


class HeartbeatIn(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"lease_token": TOKEN, "lease_seconds": 60}]})
    lease_token: str = Field(min_length=1, max_length=64)
    lease_seconds: float | None = Field(default=None, ge=5, le=600,
                                        description="New lease length from now; default IRMKG_JOB_LEASE_S.")


class HeartbeatOut(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{"lease_expires_at": "2026-12-13T08:02:00Z",
                                                               "cancel_requested": False}]})
    lease_expires_at: datetime
    cancel_requested: bool = Field(description="A client cancelled the job: stop the episode and post the outcome "
                                               "`cancelled` (failure_reason), or the outcome if it has finished.")


@router.post("/{job_id}/heartbeat", response_model=HeartbeatOut, summary="Extend a job's lease (workers)")
def heartbeat(job_id: int, body: HeartbeatIn, request: Request, db: DbDep, _: WorkerKey):
    """Keep the lease: it now expires `lease_seconds` from now. `cancel_requested` true: a client cancelled
    the job, so stop executing it and post the outcome `cancelled` (keep beating until it is posted). 409
    `stale_lease` when the token is no longer the job's (the lease expired and the job was claimed again,
    or the job is finished): stop working on it."""
    beat = service.heartbeat(db, job_id, body.lease_token, body.lease_seconds or request.app.state.settings.job_lease_s)
    return HeartbeatOut(lease_expires_at=beat.lease_expires_at, cancel_requested=beat.cancel_requested)


class OutcomeIn(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{
        "lease_token": TOKEN, "success": True, "failure_reason": None, "message": "lifted 0.12 m",
        "evidence": OUTCOME_EXAMPLE["evidence"]}]})
    lease_token: str = Field(min_length=1, max_length=64)
    success: bool
    failure_reason: str | None = Field(default=None, max_length=64, examples=["slip"],
                                       description="Null when it succeeded; when it failed, one of: "
                                                   + ", ".join(outcomes.FAILURE_REASONS) + ".")
    message: str = Field(default="", max_length=10_000)
    evidence: dict = Field(default_factory=dict, description=(
        "What was measured: values are finite numbers, text, booleans or null, nested in objects or lists at most "
        f"{outcomes.MAX_DEPTH} levels deep; a key named with its unit (`lift_height_m`, `tilt_deg`, "
        "`peak_contact_force_N`, `steps`, …) holds numbers (or an object of numbers, e.g. per component). No NaN or "
        "infinity. Stored as given."))
    worker: str | None = Field(default=None, max_length=200, description="Default: the worker that claimed the job.")


@router.post("/{job_id}/outcome", status_code=201, response_model=OutcomeOut, summary="Record a job's outcome (workers)",
             responses={200: {"model": OutcomeOut,
                              "description": "A replay: the same outcome was already recorded under this token."},
                        409: {"model": Problem, "description": "`stale_lease`: the token is not the job's lease; "
                                                               "`outcome_conflict`: a different outcome was already "
                                                               "recorded under this token."},
                        422: {"model": Problem, "description": "`invalid_outcome`: the failure reason or the evidence "
                                                               "does not fit (the errors name each field)."}})
def record_outcome(job_id: int, body: OutcomeIn, response: Response, db: DbDep, schema: SchemaDep, _: WorkerKey):
    """Record what happened and complete the job (201). A success has `failure_reason` null; a failure
    has one of the failure reasons (listed on the field), and outcomes whose reason says the task was never
    tried (`object_not_in_cell`, `simulator_error`, `unknown_task`) or was stopped by a cancel
    (`cancelled`, refused for a job nobody asked to stop) are counted apart in summaries (`not_run`).
    Anything else is refused (422 `invalid_outcome`, naming each problem) and nothing is written.

    Posting the same outcome again under the same lease token is harmless: the stored outcome comes back
    with 200 and nothing changes; a *different* outcome under that token is refused (409
    `outcome_conflict`, naming the fields that differ). 409 `stale_lease` when the token is not the job's
    current lease (nothing is written): a job never gets two outcomes.

    A manipulation failure of a job with `retries` left queues its follow-up in the same transaction (the
    job's `retried_as`), unless the job was cancelled while it ran (`cancel_requested_at`): then no retry
    follows, and the job ends `cancelled` if the outcome is `cancelled`, else `completed`."""
    outcome, created = service.record_outcome(db, job_id, body.lease_token, success=body.success,
                                              failure_reason=body.failure_reason, message=body.message,
                                              evidence=body.evidence, worker=body.worker, schema=schema)
    if not created:
        response.status_code = 200
    return outcome_out(outcome)


class CancelTagIn(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"tag": "WO-4711"}]})
    tag: Tag = Field(description="Cancel every queued job with this tag and stop the leased ones. " + TAG_RULE)


class CancelTagOut(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{"tag": "WO-4711", "cancelled": [12, 13], "count": 2,
                                                               "cancel_requested": [11]}]})
    tag: str
    cancelled: list[int] = Field(description="The ids of the queued and held jobs cancelled now, oldest first.")
    count: int = Field(description="How many jobs were cancelled now (the length of `cancelled`).")
    cancel_requested: list[int] = Field(description="The ids of the jobs workers are executing that are asked to stop "
                                                    "(also those asked by an earlier call), oldest first.")


NOT_CANCELLABLE = {409: {"model": Problem, "description": "`job_not_cancellable`: the job has ended (completed or "
                                                         "dead)."}}
STOP_REQUESTED = {202: {"model": JobOut, "description": "The job is leased: its worker is asked to stop. The job "
                                                        "stays `leased` with `cancel_requested_at` until its outcome "
                                                        "(or its lease's expiry) ends it."}}


@router.post(":cancel", response_model=CancelTagOut, summary="Cancel the jobs of a tag",
             dependencies=[Depends(idempotency_key)], responses=IDEMPOTENT)
def cancel_tagged(body: CancelTagIn, db: DbDep, _: ClientKey):
    """Cancel every queued or held job with `tag` (a work order called off, a batch sent by mistake), queued
    retries included: they will never run, and each gets a `job.cancelled` webhook. Jobs a worker is executing are
    asked to stop (`cancel_requested`, as for one job): each ends with its outcome, `cancelled` when the
    worker stopped, and queues no retry, so one call ends the work order. Ended jobs stay as they are. An
    unknown tag cancels nothing (`count` 0, both lists empty)."""
    done = service.cancel_tagged(db, body.tag)
    return CancelTagOut(tag=body.tag, cancelled=done.cancelled, count=len(done.cancelled),
                        cancel_requested=done.cancel_requested)


@router.post("/{job_id}/cancel", response_model=JobOut, summary="Cancel a job",
             responses={**STOP_REQUESTED, **NOT_CANCELLABLE})
def cancel(job_id: int, response: Response, db: DbDep, _: ClientKey):
    """Cancel a queued (or held) job: it is `cancelled` and will never run (a `job.cancelled` webhook); 200. A job a
    worker is executing is asked to stop: 202 with the job, still `leased`, and `cancel_requested_at`. The
    worker learns it from its next heartbeat (within a third of its lease); its outcome is still recorded
    (`cancelled` if it stopped: the job ends `cancelled` with a `job.cancelled` webhook; else the job ends
    `completed`), and no retry follows it. If its lease expires first, the job is `cancelled`. Cancelling
    again answers the same (the first request's time is kept). 409 `job_not_cancellable` when the job has
    ended; nothing changes then."""
    job = service.cancel(db, job_id)
    if job.state == "leased":
        response.status_code = 202
    return job_out(job)


class ReleaseIn(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {}, {"parameters": {"gripper": "Electric_Screwdriver", "force": "Medium", "component": "Screw_Head"}}]})
    parameters: ExplicitParameters | None = Field(default=None, description=(
        "The parameters to execute instead of the model's, checked as for method explicit. Omitted: the model's plan "
        "runs as it is."))


NOT_HELD = {409: {"model": Problem, "description": "`job_not_held`: the job is not held (queued, released before, "
                                                  "cancelled, past its `review_by`, …); nothing changes."},
            422: {"model": Problem, "description": "`invalid_parameters`: the parameters do not fit the schema or the "
                                                   "job's object (naming each field); nothing changes."}}


@router.post("/{job_id}/release", response_model=JobOut, summary="Release a job held for review",
             responses=NOT_HELD)
def release(job_id: int, db: DbDep, schema: SchemaDep, key: ClientKey, body: ReleaseIn | None = None):
    """A person has looked at a job held for review (`held_reason`, the alternatives in `GET /v1/jobs/{id}`)
    and lets it run: without a body, or without `parameters`, as the model planned it; with `parameters`, as
    they chose — the job's method becomes explicit, it loses its retries (the model's alternatives) and
    `model_parameters` keeps the model's plan and version, so the outcome counts for the person's choice, not
    the model's. The job is queued in its place by age; `released_at` and `released_by` (the key) record
    who let it go. Past its `review_by` it has been cancelled instead, and this is 409."""
    p = body.parameters if body is not None else None
    job = service.release(db, schema, job_id, by=f"{key.name} (key {key.id})",
                          parameters=Parameters(p.gripper, p.force, p.component) if p else None)
    return job_out(job)


@router.get("/{job_id}", response_model=JobDetailOut, summary="One simulation job")
def get_job(job_id: int, db: DbDep, _: ClientKey):
    """The job with its parameters, state and attempts, its outcome once completed, and (method irmkg with
    `retries`) the alternatives its retries may still try."""
    return job_detail_out(service.get_job(db, job_id))


class OutcomePage(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{"items": [OUTCOME_EXAMPLE], "total": 1}]})
    items: list[OutcomeOut]
    total: int


def task_categories(schema) -> tuple[str, ...]:
    return schema.entity_types["Task_Category"].members or ()


def outcome_filter(schema: SchemaDep, method: Method | None = None, task_category: str | None = None,
                   model_version: Annotated[int | None, Query(ge=1, le=2**31 - 1)] = None,
                   object_class: str | None = None, success: bool | None = None,
                   failure_reason: Annotated[str | None, Query(max_length=64)] = None,
                   tag: Annotated[str | None, Query(max_length=200)] = None,
                   task_instance: Annotated[str | None, Query(max_length=200, description="The job's task instance.")] = None,
                   alternative: Annotated[int | None, Query(ge=0, le=retries.MAX_RETRIES, description="The try in a chain of retries: 0 = the "
                                                            "model's first choices only.")] = None,
                   since: Annotated[datetime | None, Query(description="Recorded at or after (ISO 8601; naive = UTC).")] = None,
                   until: Annotated[datetime | None, Query(description="Recorded before (ISO 8601; naive = UTC).")] = None,
                   ) -> service.OutcomeFilter:
    check_closed("task_category", task_category, task_categories(schema), "a task category")
    check_closed("failure_reason", failure_reason, outcomes.FAILURE_REASONS, "a failure reason")
    return service.OutcomeFilter(method=method, task_category=task_category, model_version=model_version,
                                 object_class=object_class, success=success, failure_reason=failure_reason, tag=tag,
                                 task_instance=task_instance, alternative=alternative, since=since, until=until)


OutcomeFilterDep = Annotated[service.OutcomeFilter, Depends(outcome_filter)]


@outcomes_router.get("", response_model=OutcomePage, summary="List outcomes")
def list_outcomes(db: DbDep, _: ClientKey, filters: OutcomeFilterDep, offset: Annotated[int, Query(ge=0)] = 0,
                  limit: Annotated[int, Query(ge=1, le=500)] = 50):
    """Outcomes newest first with their evidence; filter by method, task category, model version, object
    class, success, failure reason, tag, task instance and time (`since` ≤ recorded < `until`); paginated."""
    rows, total = service.list_outcomes(db, filters, offset=offset, limit=limit)
    return OutcomePage(items=[outcome_out(r) for r in rows], total=total)


@outcomes_router.get("/export", summary="Export outcomes as CSV", response_class=StreamingResponse,
                     responses={200: {"content": {"text/csv": {"example": ",".join(COLUMNS[:6]) + ",…\r\n"}},
                                      "description": "RFC 4180 CSV with a header row"}})
def export_outcomes(db: DbDep, _: ClientKey, filters: OutcomeFilterDep,
                    format: Annotated[Literal["csv"], Query(description="Only csv for now.")] = "csv"):
    """The whole outcome history that passes the filters (the same as for listing), oldest first, streamed
    as CSV: a header row, one row per outcome with the job's task, parameters (the force setpoint in the
    column of its unit: `setpoint_N`, `setpoint_MPa` or `setpoint_Nm`) and the measured evidence with
    units in the column names (`lift_height_m`, `tilt_deg`, `peak_force_N`, `sim_time_s`, …), and the
    full evidence as JSON. Text that a spreadsheet would evaluate as a formula is prefixed with `'`."""
    return StreamingResponse(outcome_csv(db, filters), media_type="text/csv; charset=utf-8",
                             headers={"Content-Disposition": 'attachment; filename="outcomes.csv"'})


class Tally(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{"success": 40, "total": 41, "rate": 0.9756, "not_run": 0}]})
    success: int
    total: int = Field(description="Outcomes of tasks that were tried (successes and manipulation failures).")
    rate: float | None = Field(description="success / total, 4 decimals; null when there is nothing to count.")
    not_run: int = Field(description="Outcomes of tasks that were never tried or were stopped by a cancel (failure "
                                     "reasons " + ", ".join(outcomes.NOT_JUDGED) + ", e.g. an object the simulated "
                                     "cell does not stock): in neither total nor rate.")


class SummaryGroup(Tally):
    model_config = ConfigDict(json_schema_extra={"examples": [{
        "key": {"task_category": "Grasp", "method": "irmkg"}, "success": 40, "total": 41, "rate": 0.9756,
        "not_run": 0}]})
    key: dict[str, str | int | None] = Field(description="The group's value of each group_by field.")


class SummaryOut(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{
        "group_by": ["task_category", "method"],
        "groups": [{"key": {"task_category": "Grasp", "method": "irmkg"}, "success": 40, "total": 41, "rate": 0.9756,
                    "not_run": 0},
                   {"key": {"task_category": "Grasp", "method": "rule"}, "success": 33, "total": 41, "rate": 0.8049,
                    "not_run": 1}],
        "overall": {"success": 73, "total": 82, "rate": 0.8902, "not_run": 1}}]})
    group_by: list[str]
    groups: list[SummaryGroup]
    overall: Tally


@outcomes_router.get("/summary", response_model=SummaryOut, summary="Success rates by group")
def summary(db: DbDep, _: ClientKey, filters: OutcomeFilterDep,
            group_by: Annotated[str, Query(description="Comma-separated: " + ", ".join(service.GROUP_BY) + ".",
                                           examples=["task_category,method,model_version"])] = ""):
    """Successes, totals and success rates of the outcomes that pass the filters, per group (e.g.
    `group_by=task_category,method` gives the paper's Table 4) and overall. Outcomes of tasks that were
    never tried (the object is not in the simulated cell, the simulator failed) are counted in `not_run`,
    outside `total` and `rate`: they say nothing about the method. An unknown group_by field is refused
    (422) naming it."""
    fields = [f.strip() for f in group_by.split(",") if f.strip()]
    return service.summary(db, fields, filters)
