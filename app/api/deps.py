"""Typed dependencies: the database, the schema, the active model, the caller's key and role checks.

They are `async` on purpose: each is a dictionary lookup almost always (the database is asked at most once
per key per IRMKG_KEY_CACHE_S and once per IRMKG_MODEL_POLL_S), and a sync dependency would cost a
thread-pool hop per request. The model's poll, which may load a new version, takes that hop when it is due."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request
from starlette.concurrency import run_in_threadpool

from app.api.problems import ApiError
from app.auth import keys
from app.auth.ratelimit import retry_after_header
from app.db.engine import Database
from app.db.models import ApiKey
from app.kg.schema import GraphSchema
from app.models.serving import Loaded, NoActiveModel


async def get_db(request: Request) -> Database:
    return request.app.state.db


async def get_schema(request: Request) -> GraphSchema:
    return request.app.state.schema


async def get_loaded_or_none(request: Request) -> Loaded | None:
    models = request.app.state.models
    if models.due():  # the database is asked, and a new version perhaps loaded: in a worker thread, not here
        return await run_in_threadpool(models.current)
    return models.loaded


async def get_loaded(request: Request) -> Loaded:
    loaded = await get_loaded_or_none(request)
    if loaded is None:
        raise NoActiveModel()
    return loaded


DbDep = Annotated[Database, Depends(get_db)]
SchemaDep = Annotated[GraphSchema, Depends(get_schema)]
ModelDep = Annotated[Loaded, Depends(get_loaded)]
MaybeModelDep = Annotated[Loaded | None, Depends(get_loaded_or_none)]  # for routes that need a model only sometimes


def presented_key(authorization: str | None, x_api_key: str | None) -> str | None:
    """The key the caller sent: `Authorization: Bearer <key>` or `X-API-Key`."""
    if authorization and authorization.lower().startswith("bearer "):
        return authorization[7:].strip()
    return x_api_key


def known_key(state, presented: str) -> ApiKey | None:
    """The key's row if it is valid (from the cache, else one database lookup), else None."""
    row = state.key_cache.get(presented)
    if row is None:
        row = keys.verify(state.db, state.secret, presented)
        if row is not None:
            state.key_cache.put(presented, row)
    return row


async def _caller(request: Request) -> ApiKey:
    # Headers read directly, not as FastAPI header parameters: this runs on every request, and each declared
    # parameter costs a validation step (they are not in the OpenAPI document either way).
    headers = request.headers
    presented = presented_key(headers.get("authorization"), headers.get("x-api-key"))
    if not presented:
        raise ApiError(401, "unauthorized", "an API key is required (Authorization: Bearer <key>)",
                       headers={"WWW-Authenticate": "Bearer"})
    row = known_key(request.app.state, presented)
    if row is None:
        raise ApiError(401, "unauthorized", "the API key is not valid", headers={"WWW-Authenticate": "Bearer"})
    request.state.key_id = row.id
    wait = request.app.state.rate_limiter.take(row.id)
    if wait > 0:
        raise ApiError(429, "rate_limited", f"this key exceeded {request.app.state.rate_limiter.rate:g} requests/s; "
                       f"retry in {wait:.1f} s", headers={"Retry-After": retry_after_header(wait)})
    return row


def _a(word: str) -> str:
    return ("an " if word[:1].lower() in "aeiou" else "a ") + word


def require(role: str):
    """A dependency that admits keys whose role grants `role` (admin also grants client)."""

    async def check(request: Request) -> ApiKey:
        key = await _caller(request)
        if role not in keys.GRANTS[key.role]:
            raise ApiError(403, "forbidden", f"this route needs {_a(role)} key; yours is {_a(key.role)} key")
        return key

    return check


ClientKey = Annotated[ApiKey, Depends(require("client"))]
AdminKey = Annotated[ApiKey, Depends(require("admin"))]
WorkerKey = Annotated[ApiKey, Depends(require("worker"))]

