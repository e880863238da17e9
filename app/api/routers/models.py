"""Model versions: list, inspect, activate (roll back or forward)."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated

from fastapi import APIRouter, Query, Request
from pydantic import BaseModel, Field

from app.api.deps import AdminKey, ClientKey, DbDep
from app.models import registry

router = APIRouter(prefix="/v1/models", tags=["model versions"])


class ModelOut(BaseModel):
    version: int
    parent_version: int | None
    session_id: int | None
    status: str = Field(description="ready (can be activated), or rejected: the activation gate refused it "
                                    "(`reason` says why); activating it then needs force=true.")
    active: bool
    reason: str = Field(description="Why it was not activated automatically, if it was not.")
    metrics: dict
    hyperparameters: dict
    graph_sha256: str
    artifact_sha256: str
    created_at: datetime
    artifact_pruned_at: datetime | None = Field(description="When `irmkg models prune` emptied its artifact to free "
                                                            "space; such a version can no longer be activated.")


class ModelPage(BaseModel):
    items: list[ModelOut]
    total: int
    active_version: int | None


def out(row, active: int | None) -> ModelOut:
    return ModelOut(version=row.version, parent_version=row.parent_version, session_id=row.session_id, status=row.status,
                    active=row.version == active, reason=row.reason, metrics=row.metrics or {},
                    hyperparameters=row.hyperparameters or {}, graph_sha256=row.graph_sha256,
                    artifact_sha256=row.artifact_sha256, created_at=row.created_at,
                    artifact_pruned_at=row.artifact_pruned_at)


@router.get("", response_model=ModelPage, summary="List model versions")
def list_models(db: DbDep, _: ClientKey, offset: Annotated[int, Query(ge=0)] = 0, limit: Annotated[int, Query(ge=1, le=500)] = 50):
    """Model versions newest first, with the active one marked."""
    rows, total = registry.list_versions(db, offset=offset, limit=limit)
    active = registry.active_version(db)
    return ModelPage(items=[out(r, active) for r in rows], total=total, active_version=active)


@router.get("/{version}", response_model=ModelOut, summary="One model version")
def get_model(version: int, db: DbDep, _: ClientKey):
    """Metrics, parent version, the learning session that produced it, hyper-parameters, creation time."""
    return out(registry.get(db, version), registry.active_version(db))


@router.post("/{version}/activate", response_model=ModelOut, summary="Activate a model version")
def activate(version: int, request: Request, db: DbDep, _: AdminKey,
             force: Annotated[bool, Query(description="Activate a version the activation gate rejected.")] = False):
    """Make this version answer all queries (roll back or forward). Every API process switches within
    about a second, without a restart; requests in flight finish on the version they started with. A
    rejected version (it forgot, or lost held-out accuracy) answers 409 model_not_activatable unless
    force=true; a version whose artifact was pruned answers 409 model_not_activatable whatever force says."""
    row = registry.activate(db, version, force=force)
    request.app.state.models.refresh()
    return out(row, version)
