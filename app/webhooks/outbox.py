"""The event outbox: `emit` writes an event and its deliveries in the caller's transaction, so an event
exists exactly when the change that caused it was committed (nothing is lost if a process dies after)."""

from __future__ import annotations

import json
import secrets
from datetime import datetime

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db.models import WebhookDelivery, WebhookEvent, WebhookSubscription, utcnow

EVENTS = ("job.completed", "job.dead", "job.cancelled", "job.held", "job.review_due", "session.succeeded", "session.failed", "model.activated")


def emit(session: Session, event_type: str, data: dict, *, now: datetime | None = None) -> WebhookEvent | None:
    """Queue `event_type` for every live subscription to it (nothing is written when there is none)."""
    assert event_type in EVENTS, event_type
    subscribers = [s.id for s in session.scalars(select(WebhookSubscription).where(WebhookSubscription.deleted_at.is_(None)))
                   if event_type in s.events]
    if not subscribers:
        return None
    now = now or utcnow()
    event = WebhookEvent(msg_id="msg_" + secrets.token_urlsafe(18), type=event_type, data=data, created_at=now)
    session.add(event)
    session.flush()
    session.add_all(WebhookDelivery(subscription_id=sid, event_id=event.id, state="pending", attempts=0,
                                    next_attempt_at=now, created_at=now) for sid in subscribers)
    return event


def body_of(event: WebhookEvent) -> bytes:
    """The JSON body every attempt of this event sends (the same bytes each time)."""
    stamp = event.created_at.strftime("%Y-%m-%dT%H:%M:%S.%fZ")
    return json.dumps({"type": event.type, "timestamp": stamp, "data": event.data}, separators=(",", ":")).encode()
