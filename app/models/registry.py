"""Storing, listing and activating model versions, and pruning old ones' artifacts. The artifact lives in the
database row, so every API process (and replica) loads the same bytes; activation is one row update."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

from sqlalchemy import func, select, update
from sqlalchemy.orm import defer

from app.db.engine import Database
from app.db.models import ModelVersion, ServiceState, utcnow
from app.errors import IrmkgError
from app.kg.schema import GraphSchema
from app.kge.state import ModelState
from app.webhooks.outbox import emit


class ModelNotFound(IrmkgError):
    code = "model_not_found"


class ModelNotActivatable(IrmkgError):
    code = "model_not_activatable"


def save_version(
    db: Database,
    state: ModelState,
    *,
    parent: int | None,
    session_id: int | None,
    activate: bool = False,
) -> int:
    """Store a trained state as a new, ready version (and make it active if asked), in one transaction."""
    row = _row(state, parent=parent, session_id=session_id, status="ready")
    with db.write() as session:
        session.add(row)
        session.flush()
        if activate:
            _set_active(session, row.version)
        return row.version


@dataclass(frozen=True)
class Artifact:
    """A trained state with its artifact serialised (outside any transaction: it takes a while), ready to be
    stored — again, if a first transaction failed."""

    state: ModelState
    data: bytes

    @classmethod
    def of(cls, state: ModelState) -> "Artifact":
        return cls(state, state.to_bytes())


def add_session_version(session, artifact: Artifact, *, parent: int, session_id: int,
                        refused: str = "") -> tuple[int, bool, str]:
    """Store a learning session's model, in the caller's transaction, and activate it unless the gate
    `refused` it (then it is stored as rejected, with that reason) or the active version is no longer its
    parent — an admin activated another while it trained; activating it then would drop that choice.
    Returns (version, activated, why it was not)."""
    row = _row(artifact.state, parent=parent, session_id=session_id, status="rejected" if refused else "ready",
               data=artifact.data)
    _hold_service_state(session)
    current = session.scalar(select(ServiceState.active_version).where(ServiceState.id == 1))
    why_not = refused or ("" if current == parent else
                          f"model version {current} was activated while it trained on version {parent}")
    row.reason = why_not
    session.add(row)
    session.flush()
    if not why_not:
        _set_active(session, row.version)
    return row.version, not why_not, why_not


def _row(state: ModelState, *, parent: int | None, session_id: int | None, status: str, data: bytes | None = None) -> ModelVersion:
    """A new version's row, its artifact serialised unless given (outside the write transaction: it takes a while)."""
    data = state.to_bytes() if data is None else data
    return ModelVersion(
        parent_version=parent, session_id=session_id, status=status, reason="", metrics=state.metrics,
        hyperparameters={"hake": state.hake.to_dict(), "training": state.training.to_dict(), "sessions": state.sessions},
        graph_sha256=state.graph_sha256, artifact=data, artifact_sha256=hashlib.sha256(data).hexdigest(),
    )


def _set_active(session, version: int) -> None:
    state = session.get(ServiceState, 1)
    previous = state.active_version if state is not None else None
    if state is None:
        session.add(ServiceState(id=1, active_version=version, activated_at=utcnow()))
    else:
        state.active_version, state.activated_at = version, utcnow()
    emit(session, "model.activated", {"version": version, "previous_version": previous,
                                      "session_id": session.get(ModelVersion, version).session_id})


def activate(db: Database, version: int, *, force: bool = False) -> ModelVersion:
    """Make `version` the one that answers queries (roll back or forward). A version the activation gate
    rejected needs `force`: the admin has read why and overrules it."""
    with db.write() as session:
        _hold_service_state(session)
        row = session.get(ModelVersion, version, options=[defer(ModelVersion.artifact, raiseload=True)])
        if row is None:
            raise ModelNotFound(f"model version {version} does not exist")
        if row.artifact_pruned_at is not None:
            raise ModelNotActivatable(_pruned(row.version, row.artifact_pruned_at, "activated"))
        if row.status != "ready" and not force:
            raise ModelNotActivatable(f"model version {version} is {row.status} ({row.reason}); "
                                      "activate it with force=true to overrule that")
        _set_active(session, version)
        session.flush()
        session.expunge(row)
        return row


def _hold_service_state(session) -> None:
    """Lock the service-state row (PostgreSQL; SQLite's write transactions are serial anyway): activations and
    pruning take it first, so a version cannot be activated while it is being pruned, or pruned as it becomes
    the active one."""
    session.execute(select(ServiceState.id).where(ServiceState.id == 1).with_for_update())


def _pruned(version: int, when, what: str) -> str:
    return (f"model version {version}'s artifact was pruned on {when:%Y-%m-%d %H:%M} UTC (irmkg models prune): it "
            f"cannot be {what}; its metrics and lineage stay")


@dataclass(frozen=True)
class Pruning:
    pruned: list[int]  # the versions whose artifacts were emptied (or, in a dry run, would be), oldest first
    kept: list[int]  # the versions that keep theirs (pruned before: in neither list)
    freed_bytes: int
    applied: bool


def prune_artifacts(db: Database, *, keep: int, apply: bool) -> Pruning:
    """Empty the artifacts of every version but the newest `keep` and the active one, to free space; each
    version keeps its row (metrics, lineage, checksum) with `artifact_pruned_at` set, and can no longer be
    loaded or activated. With `apply` false, only say what it would do."""
    if keep < 1:
        raise ValueError("keep at least one version")
    with (db.write() if apply else db.read()) as session:
        if apply:
            _hold_service_state(session)
        active = session.scalar(select(ServiceState.active_version).where(ServiceState.id == 1))
        newest = set(session.scalars(select(ModelVersion.version).order_by(ModelVersion.version.desc()).limit(keep)))
        rows = session.execute(select(ModelVersion.version, func.length(ModelVersion.artifact))
                               .where(ModelVersion.artifact_pruned_at.is_(None)).order_by(ModelVersion.version)).all()
        spared = newest | ({active} if active is not None else set())
        kept = [v for v, _ in rows if v in spared]
        pruned = [(v, size or 0) for v, size in rows if v not in spared]
        if apply and pruned:
            session.execute(update(ModelVersion).where(ModelVersion.version.in_([v for v, _ in pruned]))
                            .values(artifact=b"", artifact_pruned_at=utcnow()).execution_options(synchronize_session=False))
    return Pruning([v for v, _ in pruned], kept, sum(size for _, size in pruned), apply)


def active_version(db: Database) -> int | None:
    with db.read() as session:
        return session.scalar(select(ServiceState.active_version).where(ServiceState.id == 1))


def load(db: Database, version: int, schema: GraphSchema) -> ModelState:
    with db.read() as session:
        row = session.execute(
            select(ModelVersion.artifact, ModelVersion.artifact_sha256, ModelVersion.artifact_pruned_at)
            .where(ModelVersion.version == version)
        ).first()
    if row is None:
        raise ModelNotFound(f"model version {version} does not exist")
    if row.artifact_pruned_at is not None:
        raise ModelNotActivatable(_pruned(version, row.artifact_pruned_at, "loaded"))
    if hashlib.sha256(row.artifact).hexdigest() != row.artifact_sha256:
        raise IrmkgError(f"model version {version}: artifact checksum mismatch")
    return ModelState.from_bytes(row.artifact, schema)


def get(db: Database, version: int) -> ModelVersion:
    """A version's row without its artifact (megabytes that a listing or a status never needs)."""
    with db.read() as session:
        row = session.get(ModelVersion, version, options=[defer(ModelVersion.artifact, raiseload=True)])
        if row is None:
            raise ModelNotFound(f"model version {version} does not exist")
        session.expunge(row)
        return row


def list_versions(db: Database, *, offset: int = 0, limit: int = 50) -> tuple[list[ModelVersion], int]:
    cols = [c for c in ModelVersion.__table__.columns if c.name != "artifact"]
    with db.read() as session:
        total = session.scalar(select(func.count()).select_from(ModelVersion)) or 0
        rows = session.execute(select(*cols).order_by(ModelVersion.version.desc()).offset(offset).limit(limit)).all()
    return list(rows), total


def count(db: Database) -> int:
    with db.read() as session:
        return session.scalar(select(func.count()).select_from(ModelVersion)) or 0

