"""Webhooks: an MES registers a URL for event types and receives signed notifications (Standard
Webhooks), retried with backoff, each attempt in the delivery log."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request, Response
from pydantic import BaseModel, ConfigDict, Field

from app.api.deps import AdminKey, DbDep
from app.db.models import WebhookDelivery, WebhookSubscription
from app.jobs.service import as_utc
from app.webhooks import service
from app.webhooks.outbox import EVENTS

router = APIRouter(prefix="/v1/webhooks", tags=["webhooks"])

EventType = Literal[EVENTS]  # the outbox's list, so a new event type is declared in one place
SUBSCRIPTION_EXAMPLE = {"id": 3, "url": "https://mes.example.com/irmkg/events", "events": ["job.completed", "job.dead"],
                        "description": "line 4 cell controller", "created_at": "2026-12-13T08:00:00Z"}


class WebhookIn(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{
        "url": "https://mes.example.com/irmkg/events", "events": ["job.completed", "job.dead"],
        "description": "line 4 cell controller"}]})
    url: str = Field(min_length=8, max_length=2000, description="https:// (http:// only to loopback unless the service "
                                                                "allows it, IRMKG_WEBHOOK_ALLOW_HTTP) with a valid host "
                                                                "and port (1–65535) and no whitespace or control "
                                                                "characters, on a public address or in a network "
                                                                "the service allows (IRMKG_WEBHOOK_ALLOW_NETWORKS: "
                                                                "loopback, private and link-local addresses are "
                                                                "refused otherwise); anything else is refused (422).")
    events: list[EventType] = Field(min_length=1, description="The event types to receive.")
    description: str = Field(default="", max_length=2000)


class WebhookOut(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [SUBSCRIPTION_EXAMPLE]})
    id: int
    url: str
    events: list[str]
    description: str
    created_at: datetime


class WebhookCreated(WebhookOut):
    model_config = ConfigDict(json_schema_extra={"examples": [{**SUBSCRIPTION_EXAMPLE,
                                                               "secret": "whsec_MfKQ9r8GKYqrTwjUPD8ILPZIo2LaLaSw"}]})
    secret: str = Field(description="The signing secret (whsec_ + base64): shown only in this answer; keep it.")


class WebhookPage(BaseModel):
    items: list[WebhookOut]
    total: int


class AttemptOut(BaseModel):
    attempt: int = Field(description="1 = the first attempt.")
    status_code: int | None = Field(description="What the receiver answered; null when it could not be reached.")
    error: str | None
    started_at: datetime
    finished_at: datetime
    next_attempt_at: datetime | None = Field(description="When the retry after this attempt is due; null if none.")


class DeliveryOut(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{
        "id": 41, "event_id": "msg_2ZpWb0qk6T1yJq9dV3sX8fLm", "event_type": "job.completed", "state": "succeeded",
        "attempts": 2, "next_attempt_at": None, "last_status_code": 200, "last_error": None,
        "created_at": "2026-12-13T08:00:03Z", "finished_at": "2026-12-13T08:00:09Z", "log": [
            {"attempt": 1, "status_code": 500, "error": "the receiver answered 500: busy", "started_at": "2026-12-13T08:00:03Z",
             "finished_at": "2026-12-13T08:00:03Z", "next_attempt_at": "2026-12-13T08:00:08Z"},
            {"attempt": 2, "status_code": 200, "error": None, "started_at": "2026-12-13T08:00:08Z",
             "finished_at": "2026-12-13T08:00:09Z", "next_attempt_at": None}]}]})
    id: int
    event_id: str = Field(description="The webhook-id header: the same on every attempt (deduplicate on it).")
    event_type: str
    state: str = Field(description="pending (waiting for its next attempt), sending, succeeded, failed (attempts "
                                   "exhausted) or cancelled (the webhook was deleted).")
    attempts: int
    next_attempt_at: datetime | None
    last_status_code: int | None
    last_error: str | None
    created_at: datetime
    finished_at: datetime | None
    log: list[AttemptOut]


class DeliveryPage(BaseModel):
    items: list[DeliveryOut]
    total: int


def _utc(moment: datetime | None) -> datetime | None:
    return as_utc(moment) if moment is not None else None


def out(row: WebhookSubscription) -> WebhookOut:
    return WebhookOut(id=row.id, url=row.url, events=row.events, description=row.description, created_at=_utc(row.created_at))


def delivery_out(row: WebhookDelivery) -> DeliveryOut:
    return DeliveryOut(id=row.id, event_id=row.event.msg_id, event_type=row.event.type, state=row.state,
                       attempts=row.attempts, next_attempt_at=_utc(row.next_attempt_at),
                       last_status_code=row.last_status_code, last_error=row.last_error, created_at=_utc(row.created_at),
                       finished_at=_utc(row.finished_at),
                       log=[AttemptOut(attempt=a.attempt, status_code=a.status_code, error=a.error,
                                       started_at=_utc(a.started_at), finished_at=_utc(a.finished_at),
                                       next_attempt_at=_utc(a.next_attempt_at)) for a in row.log])


@router.post("", status_code=201, response_model=WebhookCreated, summary="Register a webhook")
def create(body: WebhookIn, request: Request, response: Response, db: DbDep, _: AdminKey):
    """Register a receiver URL for event types: `job.completed` (an outcome was recorded), `job.dead` (its
    attempts ran out), `job.cancelled` (its `reason`: `requested` — a queued or held job was cancelled;
    `stopped` — a job asked to stop while a worker executed it was stopped, with the `outcome`; `lease_expired` —
    its lease expired after that request; `review_expired` — a held job nobody released by its `review_by`),
    `job.held` (a job waits for a person: the model was not sure enough of it; `held_reason`, `review_by`, the
    plan), `job.review_due` (a held job is still not released, its `review_by` is IRMKG_JOB_REVIEW_REMIND_S
    away: the same data as `job.held`; once per job, none for a shorter wait), `session.succeeded` / `session.failed`
    (a learning session finished), `model.activated`.

    Each event is POSTed as JSON `{"type", "timestamp", "data"}` and signed per Standard Webhooks:
    `webhook-id` (the same on retries), `webhook-timestamp` (unix s) and `webhook-signature`
    (`v1,` + base64 HMAC-SHA256 of `{id}.{timestamp}.{body}` under the base64-decoded secret). Answer 2xx
    to acknowledge; anything else is retried with exponential backoff. The answer (201) carries the
    signing `secret`, shown only here."""
    settings = request.app.state.settings
    row = service.create(db, body.url, body.events, body.description, allow_http=settings.webhook_allow_http,
                         allow_networks=settings.webhook_allow_networks, server_secret=request.app.state.secret)
    response.headers["Location"] = f"/v1/webhooks/{row.id}"
    response.headers["Cache-Control"] = "no-store"  # the answer carries the signing secret
    return WebhookCreated(**out(row).model_dump(), secret=row.secret)


@router.get("", response_model=WebhookPage, summary="List webhooks")
def list_webhooks(db: DbDep, _: AdminKey, offset: Annotated[int, Query(ge=0)] = 0,
                  limit: Annotated[int, Query(ge=1, le=500)] = 50):
    """Registered webhooks newest first (without their secrets); paginated."""
    rows, total = service.list_all(db, offset=offset, limit=limit)
    return WebhookPage(items=[out(r) for r in rows], total=total)


@router.get("/{webhook_id}", response_model=WebhookOut, summary="One webhook")
def get_webhook(webhook_id: int, db: DbDep, _: AdminKey):
    """The webhook's URL, event types and description (the secret is shown only at registration)."""
    return out(service.get(db, webhook_id))


@router.delete("/{webhook_id}", status_code=204, summary="Delete a webhook",
               responses={204: {"description": "Deleted; deliveries not yet made are cancelled."}})
def delete_webhook(webhook_id: int, db: DbDep, _: AdminKey):
    """Stop sending to this webhook: deliveries still waiting are cancelled. 404 once it is gone."""
    service.delete(db, webhook_id)
    return Response(status_code=204)


@router.get("/{webhook_id}/deliveries", response_model=DeliveryPage, summary="A webhook's delivery log")
def list_deliveries(webhook_id: int, db: DbDep, _: AdminKey,
                    state: Literal["pending", "sending", "succeeded", "failed", "cancelled"] | None = None,
                    offset: Annotated[int, Query(ge=0)] = 0, limit: Annotated[int, Query(ge=1, le=500)] = 50):
    """Deliveries newest first: the event, its state, the next retry, and every attempt with the status
    code the receiver answered or the error (timeouts, refused connections)."""
    rows, total = service.deliveries(db, webhook_id, state=state, offset=offset, limit=limit)
    return DeliveryPage(items=[delivery_out(r) for r in rows], total=total)
