"""ORM tables. Migrations in `migrations/versions` create exactly these; a test compares the two."""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import (JSON, Boolean, DateTime, Float, ForeignKey, Index, Integer, LargeBinary, MetaData, String, Text,
                        UniqueConstraint)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship
from sqlalchemy.types import TypeDecorator

NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utcnow() -> datetime:
    return datetime.now(UTC)


class UtcDateTime(TypeDecorator):
    """A timestamp that always comes back timezone-aware in UTC: SQLite stores it without an offset and
    hands it back naive, which would leave the API's times without their `Z`."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value, dialect):
        return value.astimezone(UTC) if value is not None and value.tzinfo is not None else value

    def process_result_value(self, value, dialect):
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING_CONVENTION)


class EntityTypeRow(Base):
    """One entity type of the loaded schema (Table 1)."""

    __tablename__ = "entity_types"
    name: Mapped[str] = mapped_column(String(64), primary_key=True)
    description: Mapped[str] = mapped_column(Text, default="")
    closed: Mapped[bool] = mapped_column(Boolean, default=False)


class RelationRow(Base):
    """One relation of the loaded schema with its domain and range (Table 2)."""

    __tablename__ = "relations"
    name: Mapped[str] = mapped_column(String(64), primary_key=True)
    domain_type: Mapped[str] = mapped_column(ForeignKey("entity_types.name"))
    range_type: Mapped[str] = mapped_column(ForeignKey("entity_types.name"))
    is_parameter: Mapped[bool] = mapped_column(Boolean, default=False)
    description: Mapped[str] = mapped_column(Text, default="")


class LearningSession(Base):
    """A batch of triples that entered the graph together (the seed, or one upload) and, for uploads,
    the continual learning session that trains a model version on them."""

    __tablename__ = "learning_sessions"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    kind: Mapped[str] = mapped_column(String(16))  # "seed" | "upload" | "initial"
    status: Mapped[str] = mapped_column(String(16), index=True)  # loaded | queued | running | succeeded | failed
    note: Mapped[str] = mapped_column(Text, default="")
    source_sha256: Mapped[str | None] = mapped_column(String(64), nullable=True)
    triple_count: Mapped[int] = mapped_column(Integer, default=0)
    created_at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)
    # The continual session (uploads): what it trains on, how far it got, what came out.
    triples_json: Mapped[list | None] = mapped_column(JSON, nullable=True)  # the uploaded triples, in order
    replaced_json: Mapped[list | None] = mapped_column(JSON, nullable=True)  # parameter triples it replaced
    progress: Mapped[float] = mapped_column(Float, default=0.0)  # 0..1
    loss_curve: Mapped[list | None] = mapped_column(JSON, nullable=True)  # [[step, loss], ...]
    metrics: Mapped[dict | None] = mapped_column(JSON, nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    model_version: Mapped[int | None] = mapped_column(Integer, nullable=True)
    started_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    heartbeat_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)


class ModelVersion(Base):
    """One trained SI-HAKE model: its artifact (in the database, so every API replica sees it), lineage and
    metrics. At most one version is active."""

    __tablename__ = "model_versions"
    version: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    parent_version: Mapped[int | None] = mapped_column(ForeignKey("model_versions.version"), nullable=True)
    session_id: Mapped[int | None] = mapped_column(ForeignKey("learning_sessions.id"), nullable=True)
    status: Mapped[str] = mapped_column(String(16))  # ready | rejected
    reason: Mapped[str] = mapped_column(Text, default="")
    metrics: Mapped[dict] = mapped_column(JSON, default=dict)
    hyperparameters: Mapped[dict] = mapped_column(JSON, default=dict)
    graph_sha256: Mapped[str] = mapped_column(String(64))
    artifact: Mapped[bytes] = mapped_column(LargeBinary)
    artifact_sha256: Mapped[str] = mapped_column(String(64))  # of the artifact as stored, kept when it is pruned
    created_at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)
    # set when `irmkg models prune` emptied the artifact: the version can no longer be loaded or activated
    artifact_pruned_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)


class ServiceState(Base):
    """Singleton row: which model version answers queries (changed by activation and rollback)."""

    __tablename__ = "service_state"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    active_version: Mapped[int | None] = mapped_column(ForeignKey("model_versions.version"), nullable=True)
    activated_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)


class ApiKey(Base):
    """An API key, stored as an HMAC-SHA256 of the key under the server secret (never the key itself)."""

    __tablename__ = "api_keys"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    prefix: Mapped[str] = mapped_column(String(16), index=True)  # shown in listings, identifies a key
    key_hash: Mapped[str] = mapped_column(String(64), unique=True)
    role: Mapped[str] = mapped_column(String(16))  # admin | client | worker
    name: Mapped[str] = mapped_column(String(200), default="")
    created_at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)
    revoked_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    # the dashboard's last sign-out with this key: it ends every dashboard session the key opened before it
    signed_out_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)


class Entity(Base):
    __tablename__ = "entities"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    type_name: Mapped[str] = mapped_column(ForeignKey("entity_types.name"), index=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("learning_sessions.id"))
    created_at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)


class Triple(Base):
    __tablename__ = "triples"
    # An entity's triples are found by head through the unique constraint's index and by tail through
    # (tail, relation) (migration 0014): a task's description asks for given relations into given tails.
    __table_args__ = (UniqueConstraint("head_id", "relation_name", "tail_id"),
                      Index("ix_triples_tail_id_relation_name", "tail_id", "relation_name"))
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    head_id: Mapped[int] = mapped_column(ForeignKey("entities.id"))
    relation_name: Mapped[str] = mapped_column(ForeignKey("relations.name"), index=True)
    tail_id: Mapped[int] = mapped_column(ForeignKey("entities.id"))
    session_id: Mapped[int] = mapped_column(ForeignKey("learning_sessions.id"), index=True)
    created_at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)


class Job(Base):
    """A task on an object for a simulation worker, with everything the worker needs: the object's
    semantics and the parameters to execute (resolved at submission by the job's method)."""

    __tablename__ = "jobs"
    __table_args__ = (Index("ix_jobs_state_id", "state", "id"),  # the claim: oldest queued first,
                      Index("ix_jobs_state_alternative", "state", "alternative"))  # queued retries before them
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    state: Mapped[str] = mapped_column(String(16))  # held | queued | leased | completed | dead | cancelled
    method: Mapped[str] = mapped_column(String(16))  # irmkg | rule | explicit
    task_category: Mapped[str] = mapped_column(String(32), index=True)  # indexed: the dashboard's options and
    task_instance: Mapped[str] = mapped_column(String(200), index=True)  # filters (migration 0008)
    object_instance: Mapped[str | None] = mapped_column(String(200), nullable=True)
    object_class: Mapped[str] = mapped_column(String(200), index=True)
    description: Mapped[list] = mapped_column(JSON)  # the components: [{"category", "material", "class"}]
    parameters: Mapped[dict] = mapped_column(JSON)  # gripper, force, setpoint, component, component_category, probabilities
    model_version: Mapped[int | None] = mapped_column(ForeignKey("model_versions.version"), nullable=True)
    tag: Mapped[str | None] = mapped_column(String(200), nullable=True, index=True)
    seed: Mapped[int] = mapped_column(Integer, default=0)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    max_attempts: Mapped[int] = mapped_column(Integer)
    # A chain of tries (`app.jobs.retries`): 0 = the model's first choice, n = its n-th alternative; how many
    # alternatives may still follow this one; the job this one retries, and the job that retried this one.
    alternative: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    retries: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    retry_of: Mapped[int | None] = mapped_column(ForeignKey("jobs.id"), nullable=True)
    retried_as: Mapped[int | None] = mapped_column(ForeignKey("jobs.id"), nullable=True)
    lease_token: Mapped[str | None] = mapped_column(String(64), nullable=True)
    lease_expires_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    worker: Mapped[str | None] = mapped_column(String(200), nullable=True)
    last_error: Mapped[str | None] = mapped_column(Text, nullable=True)
    created_at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)
    claimed_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    # When a client asked a leased job to stop (the first time): its worker is told with the next heartbeat.
    cancel_requested_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    # Review (migration 0010): a method-irmkg job whose probability that all three choices are right was under
    # `review_below` is `held` for a person (`held_reason`); releasing it queues it, perhaps with that person's
    # parameters — then its method is explicit and `model_parameters` keeps the model's plan and version.
    review_below: Mapped[float | None] = mapped_column(Float, nullable=True)
    held_reason: Mapped[str | None] = mapped_column(Text, nullable=True)
    released_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    released_by: Mapped[str | None] = mapped_column(String(200), nullable=True)
    model_parameters: Mapped[dict | None] = mapped_column(JSON, nullable=True)
    # A held job not released by `review_by` is cancelled (migration 0011; null: it waits until released).
    review_by: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    # When its job.review_due reminder goes out (migration 0012); cleared once it has, null when none is due.
    review_remind_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    # The model's probability that its plan's three choices are right, the product of the plan's own (migration
    # 0013; a retry's: its alternative's); null for a plan without probabilities (rule, explicit). Kept when a
    # person releases the job with their parameters: it is the model's.
    joint_probability: Mapped[float | None] = mapped_column(Float, nullable=True)
    outcome: Mapped[Outcome | None] = relationship(lazy="selectin", uselist=False)


class Outcome(Base):
    """What happened when a worker executed a job: one per job, with the worker's measured evidence. The
    job's method, task category, model version, object class, tag and alternative are copied for cheap grouping."""

    __tablename__ = "outcomes"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("jobs.id"), unique=True)
    success: Mapped[bool] = mapped_column(Boolean)
    failure_reason: Mapped[str | None] = mapped_column(String(64), nullable=True)  # slip, damage, no_seal, …
    message: Mapped[str] = mapped_column(Text, default="")
    evidence: Mapped[dict] = mapped_column(JSON, default=dict)  # opaque: lift height m, tilt deg, peak forces N, …
    worker: Mapped[str | None] = mapped_column(String(200), nullable=True)
    attempt: Mapped[int] = mapped_column(Integer)
    lease_token: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow, index=True)
    method: Mapped[str] = mapped_column(String(16))
    task_category: Mapped[str] = mapped_column(String(32))
    model_version: Mapped[int | None] = mapped_column(Integer, nullable=True)
    object_class: Mapped[str] = mapped_column(String(200))
    tag: Mapped[str | None] = mapped_column(String(200), nullable=True, index=True)
    alternative: Mapped[int] = mapped_column(Integer, default=0, server_default="0")


class IdempotencyKey(Base):
    """An `Idempotency-Key` a caller sent with a submission: reserved before the request runs (the unique
    key makes a concurrent duplicate wait or fail), then holding the response to replay."""

    __tablename__ = "idempotency_keys"
    __table_args__ = (UniqueConstraint("api_key_id", "key"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    api_key_id: Mapped[int] = mapped_column(ForeignKey("api_keys.id"))
    key: Mapped[str] = mapped_column(String(255))
    request_sha256: Mapped[str] = mapped_column(String(64))  # method, path and query, body, API key id
    state: Mapped[str] = mapped_column(String(16))  # in_progress | done
    token: Mapped[str] = mapped_column(String(32))  # the reservation's holder (a taken-over one gets a new token)
    status_code: Mapped[int | None] = mapped_column(Integer, nullable=True)
    response_headers: Mapped[list | None] = mapped_column(JSON, nullable=True)  # [[name, value], ...]
    response_body: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True)
    created_at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(UtcDateTime(), index=True)


class WebhookSubscription(Base):
    """A URL that receives signed event notifications of the chosen types."""

    __tablename__ = "webhook_subscriptions"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    url: Mapped[str] = mapped_column(String(2000))
    events: Mapped[list] = mapped_column(JSON)  # event types, e.g. ["job.completed"]
    description: Mapped[str] = mapped_column(Text, default="")
    secret: Mapped[str] = mapped_column(String(100))  # whsec_<base64>; the receiver verifies with it
    created_at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)
    deleted_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)


class WebhookEvent(Base):
    """The outbox: an event, written in the transaction of the change that caused it."""

    __tablename__ = "webhook_events"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    msg_id: Mapped[str] = mapped_column(String(64), unique=True)  # the webhook-id header, the same on every retry
    type: Mapped[str] = mapped_column(String(32), index=True)
    data: Mapped[dict] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)


class WebhookDelivery(Base):
    """One event to one subscription: pending until an attempt succeeds or the attempts run out. A
    dispatcher claims it (a lease with a token) for each attempt."""

    __tablename__ = "webhook_deliveries"
    __table_args__ = (Index("ix_webhook_deliveries_state_next_attempt_at", "state", "next_attempt_at"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    subscription_id: Mapped[int] = mapped_column(ForeignKey("webhook_subscriptions.id"), index=True)
    event_id: Mapped[int] = mapped_column(ForeignKey("webhook_events.id"))
    state: Mapped[str] = mapped_column(String(16))  # pending | sending | succeeded | failed | cancelled
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    next_attempt_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    claim_token: Mapped[str | None] = mapped_column(String(64), nullable=True)
    lease_expires_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    last_status_code: Mapped[int | None] = mapped_column(Integer, nullable=True)
    last_error: Mapped[str | None] = mapped_column(Text, nullable=True)
    created_at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)
    finished_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)
    event: Mapped[WebhookEvent] = relationship(lazy="joined")
    log: Mapped[list[WebhookAttempt]] = relationship(lazy="selectin", order_by="WebhookAttempt.attempt")


class WebhookAttempt(Base):
    """The delivery log: one row per attempt, with what the receiver answered."""

    __tablename__ = "webhook_attempts"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    delivery_id: Mapped[int] = mapped_column(ForeignKey("webhook_deliveries.id"), index=True)
    attempt: Mapped[int] = mapped_column(Integer)
    status_code: Mapped[int | None] = mapped_column(Integer, nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    started_at: Mapped[datetime] = mapped_column(UtcDateTime())
    finished_at: Mapped[datetime] = mapped_column(UtcDateTime())
    next_attempt_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)
