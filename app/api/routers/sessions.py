"""Learning sessions: upload new triples; a background trainer turns them into a new model version."""

from __future__ import annotations

import json
from dataclasses import asdict
from datetime import datetime
from typing import Annotated, Literal

from fastapi import APIRouter, Depends, Query, Request
from pydantic import BaseModel, ConfigDict, Field, ValidationError
from starlette.concurrency import run_in_threadpool

from app.api.deps import AdminKey, DbDep, SchemaDep
from app.api.idempotency import RESPONSES as IDEMPOTENT, idempotency_key
from app.api.problems import ApiError
from app.db.models import LearningSession, utcnow
from app.kg.triples_io import SourcedTriple, parse_triples, utf8_text
from app.sessions import service

router = APIRouter(prefix="/v1/sessions", tags=["learning sessions"])
Status = Literal["loaded", "queued", "running", "succeeded", "failed"]


class TripleIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    head: str = Field(max_length=200, examples=["Grasp_Cross_Saw"])
    relation: str = Field(max_length=64, examples=["Which_Gripper"])
    tail: str = Field(max_length=200, examples=["Parallel_Jaw_Gripper"])


class UploadJson(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"triples": [
        {"head": "Plier", "relation": "Instantiate_Object", "tail": "Plier_9"},
        {"head": "Plier_Handle", "relation": "Is_Component_Of", "tail": "Plier_9"},
        {"head": "Grasp_Plier", "relation": "Instantiate_Task", "tail": "Grasp_Plier_9"},
        {"head": "Grasp_Plier_9", "relation": "Include", "tail": "Plier_9"},
        {"head": "Grasp_Plier_9", "relation": "Which_Gripper", "tail": "Parallel_Jaw_Gripper"},
        {"head": "Grasp_Plier_9", "relation": "Which_Force", "tail": "Medium"},
        {"head": "Grasp_Plier_9", "relation": "Which_Component", "tail": "Plier_Handle"}], "note": "new pliers"}]})
    triples: list[TripleIn] = Field(min_length=1, max_length=100_000)
    replace: bool = Field(default=False, description="Replace the graph's parameter triples the upload contradicts.")
    note: str = Field(default="", max_length=2000)


class SessionOut(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{
        "id": 2, "kind": "upload", "status": "succeeded", "note": "new pliers", "triple_count": 28, "uploaded": 28,
        "replaced": [], "progress": 1.0, "eta_s": None, "loss_curve": [[15, 0.61], [1500, 0.05]],
        "metrics": {"heldout_accuracy": 1.0, "heldout_accuracy_parent": 0.67, "rem": 0.99, "activated": True},
        "model_version": 2, "error": None, "attempts": 1, "created_at": "2026-12-13T07:00:00Z",
        "started_at": "2026-12-13T07:00:01Z", "finished_at": "2026-12-13T07:00:19Z"}]})
    id: int
    kind: str
    status: str = Field(description="queued, running, succeeded or failed (the seed: loaded).")
    note: str
    triple_count: int = Field(description="Triples this session added to the graph.")
    uploaded: int = Field(description="Triples in the upload.")
    replaced: list[list[str]] = Field(description="Parameter triples the upload replaced.")
    progress: float = Field(description="Share of the session done, 0–1 (training is the first 0.95).")
    eta_s: float | None = Field(description=(
        "While it runs, from 5% done: the seconds it is estimated to need still (s), at the pace it kept so far; "
        "null otherwise."))
    loss_curve: list[list[float]]
    metrics: dict | None
    model_version: int | None = Field(description="The model version the session produced.")
    error: str | None
    attempts: int
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None


class SessionPage(BaseModel):
    items: list[SessionOut]
    total: int


def out(row: LearningSession) -> SessionOut:
    return SessionOut(id=row.id, kind=row.kind, status=row.status, note=row.note, triple_count=row.triple_count,
                      uploaded=len(row.triples_json or []), replaced=row.replaced_json or [], progress=row.progress or 0.0,
                      eta_s=service.seconds_left(row, utcnow()),
                      loss_curve=row.loss_curve or [], metrics=row.metrics, model_version=row.model_version, error=row.error,
                      attempts=row.attempts or 0, created_at=row.created_at, started_at=row.started_at, finished_at=row.finished_at)


UPLOAD_BODY = {"requestBody": {"required": True, "content": {
    "application/json": {"schema": UploadJson.model_json_schema()},  # self-contained ($defs inside)
    "text/tab-separated-values": {"schema": {"type": "string"}, "example": "head\trelation\ttail\nPlier\tInstantiate_Object\tPlier_9\n"},
    "text/csv": {"schema": {"type": "string"}, "example": "head,relation,tail\nPlier,Instantiate_Object,Plier_9\n"},
}}}


@router.post("", status_code=202, response_model=SessionOut, summary="Upload triples and start a learning session",
             openapi_extra=UPLOAD_BODY, dependencies=[Depends(idempotency_key)], responses=IDEMPOTENT)
async def upload(request: Request, db: DbDep, schema: SchemaDep, _: AdminKey,
                 replace: Annotated[bool | None, Query(description=(
                     "Replace contradicted parameter triples (default false). A JSON body may say it instead; "
                     "if both say it, they must agree."))] = None,
                 note: Annotated[str | None, Query(max_length=2000, description=(
                     "A note on the session. A JSON body may give it instead; if both do, they must agree."))] = None):
    """Upload new triples as JSON, or as a TSV or CSV file (`head relation tail` per line, optional header).

    Before anything is stored the upload is checked against the schema: unknown relations, entity types
    (inferred from each relation's domain and range), closed vocabularies, and parameter triples that
    contradict the graph (reported; applied only with `replace=true`, in the query or the JSON body), and
    contradictions the schema forbids: a second class for an object instance, a second object for a task
    instance, a second material or category for a component class, a second category for a task class, a
    second task class for a task instance, a `Which_Component` that is not a component of the task's object,
    parameters for a task instance with no `Include`, instances of one task class on objects of different
    classes (all against the graph plus the upload; each error names the triple). It is then stored in one
    transaction and queued: the answer (202) carries the session id to poll. Uploading the same triples
    again is harmless: the session learns only what the active model still lacks (triples of a version that
    was not activated, parameters held out earlier) and, with nothing to learn, ends without training."""
    triples, replace, note = await _upload(request, replace, note)
    row = await run_in_threadpool(service.submit_upload, db, schema, triples, replace=bool(replace), note=note or "")
    return out(row)


class UploadCheckOut(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{
        "triples": 12, "new_triples": 9, "new_entities": {"Component_Class": 2, "Object_Instance": 1, "Task_Instance": 2},
        "replaces": [["Grasp_Cross_Saw", "Which_Force", "Medium"]]}]})
    triples: int = Field(description="The upload's distinct triples.")
    new_triples: int = Field(description="Of them, those the graph does not hold yet: what the upload would add.")
    new_entities: dict[str, int] = Field(description="Per entity type, how many of the upload's names the graph does "
                                                     "not know yet.")
    replaces: list[list[str]] = Field(description="With replace=true: the graph's parameter triples the upload would "
                                                  "replace, as [head, relation, tail].")


@router.post(":check", response_model=UploadCheckOut, summary="Check an upload without storing it",
             openapi_extra=UPLOAD_BODY)
async def check_upload(request: Request, db: DbDep, schema: SchemaDep, _: AdminKey,
                       replace: Annotated[bool | None, Query(description="As for the upload.")] = None,
                       note: Annotated[str | None, Query(max_length=2000, description="As for the upload.")] = None):
    """The same body and checks as `POST /v1/sessions`, and the same refusals (422 with every offending triple,
    409 for parameters that contradict the graph without `replace=true`), but nothing is stored and no session
    starts: a knowledge engineer's dry run of a large upload. The answer says what the upload would add."""
    triples, replace, _note = await _upload(request, replace, note)
    done = await run_in_threadpool(service.check_upload, db, schema, triples, replace=bool(replace))
    return UploadCheckOut(**asdict(done))


async def _upload(request: Request, replace: bool | None, note: str | None) -> tuple[list[SourcedTriple], bool | None, str | None]:
    """The triples of an upload's body (JSON, TSV or CSV), and its replace and note settings."""
    raw = await request.body()
    kind = request.headers.get("content-type", "application/json").split(";")[0].strip().lower()
    text = utf8_text(raw, "the body", file=False)
    if kind == "application/json":
        try:
            body = UploadJson.model_validate(json.loads(text))
        except (json.JSONDecodeError, ValidationError) as exc:
            details = [str(exc)] if isinstance(exc, json.JSONDecodeError) else [
                f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in exc.errors()[:50]]
            raise ApiError(422, "invalid_request", "the JSON body is not a valid upload", details=details) from None
        triples = [SourcedTriple(t.head, t.relation, t.tail, line=None) for t in body.triples]
        replace, note = _one_of(body, "replace", replace), _one_of(body, "note", note)
    elif kind in ("text/tab-separated-values", "text/csv"):
        triples = parse_triples(text, source="upload", delimiter="," if kind == "text/csv" else "\t")
    else:
        raise ApiError(415, "unsupported_media_type", f"send application/json, text/tab-separated-values or text/csv, not {kind}")
    if not triples:
        raise ApiError(422, "invalid_file", "the upload holds no triples")
    return triples, replace, note


def _one_of(body: UploadJson, field: str, query: object):
    """A setting the JSON body and the query may both give: either one, or both when they agree."""
    if field not in body.model_fields_set:
        return query
    said = getattr(body, field)
    if query is not None and query != said:
        raise ApiError(422, "invalid_request", f"{field} is {json.dumps(query)} in the query but {json.dumps(said)} "
                       "in the body; give it once, or the same in both")
    return said


@router.get("", response_model=SessionPage, summary="List learning sessions")
def list_sessions(db: DbDep, _: AdminKey, status: Status | None = None, offset: Annotated[int, Query(ge=0)] = 0,
                  limit: Annotated[int, Query(ge=1, le=500)] = 50):
    """Sessions newest first, optionally with one `status` (loaded, queued, running, succeeded, failed);
    paginated."""
    rows, total = service.list_sessions(db, status=status, offset=offset, limit=limit)
    return SessionPage(items=[out(r) for r in rows], total=total)


@router.get("/{session_id}", response_model=SessionOut, summary="One learning session")
def get_session(session_id: int, db: DbDep, _: AdminKey):
    """Status, progress, loss curve, evaluation metrics (held-out accuracy, REM), the model version it
    produced and why it was or was not activated, or the error."""
    return out(service.get_session(db, session_id))
