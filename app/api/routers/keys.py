"""API keys (admin only): create, list, revoke."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from fastapi import APIRouter, Request, Response
from pydantic import BaseModel, ConfigDict, Field

from app.api.deps import AdminKey, DbDep
from app.api.problems import ApiError
from app.auth import keys
from app.db.models import ApiKey

router = APIRouter(prefix="/v1/keys", tags=["api keys"])


class KeyCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    role: Literal["admin", "client", "worker"]
    name: str = Field(default="", max_length=200, examples=["MES line 3"])


class KeyOut(BaseModel):
    id: int
    prefix: str
    role: str
    name: str
    created_at: datetime
    revoked_at: datetime | None


class KeyCreated(KeyOut):
    key: str = Field(description="The key itself: shown only in this answer, stored only as a hash.")


class KeyPage(BaseModel):
    items: list[KeyOut]
    total: int


def out(row: ApiKey) -> KeyOut:
    return KeyOut(id=row.id, prefix=row.prefix, role=row.role, name=row.name, created_at=row.created_at, revoked_at=row.revoked_at)


@router.post("", status_code=201, response_model=KeyCreated, summary="Create an API key")
def create(body: KeyCreate, request: Request, response: Response, db: DbDep, _: AdminKey):
    """A new key with a role: admin (sessions, activation, keys), client (predictions, reads, jobs) or
    worker (job claims and outcomes). The key is in this answer only (sent with Cache-Control: no-store)."""
    row, key = keys.create_key(db, request.app.state.secret, body.role, body.name)
    response.headers["Cache-Control"] = "no-store"  # no browser or proxy keeps a copy of the key
    return KeyCreated(**out(row).model_dump(), key=key)


@router.get("", response_model=KeyPage, summary="List API keys")
def list_keys(db: DbDep, _: AdminKey):
    """All keys (prefix, role, name, when created or revoked); never the keys themselves."""
    rows = keys.list_keys(db)
    return KeyPage(items=[out(r) for r in rows], total=len(rows))


@router.delete("/{key_id}", status_code=204, summary="Revoke an API key")
def revoke(key_id: int, request: Request, db: DbDep, caller: AdminKey):
    """Revoke a key; requests with it get 401 from now on (in other API processes of the service within
    IRMKG_KEY_CACHE_S, 5 s). An admin cannot revoke the key it is using."""
    if key_id == caller.id:
        raise ApiError(409, "cannot_revoke_own_key", "revoke this key with another admin key")
    if not keys.revoke(db, key_id):
        raise ApiError(404, "key_not_found", f"no live key with id {key_id}")
    request.app.state.key_cache.forget(key_id)  # its next request here is looked up again
