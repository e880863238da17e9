"""Liveness and readiness (no key needed)."""

from __future__ import annotations

import asyncio
import logging
from concurrent.futures import ThreadPoolExecutor

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from sqlalchemy import text

router = APIRouter(tags=["health"])
log = logging.getLogger("irmkg.health")


class Health(BaseModel):
    status: str


class Ready(BaseModel):
    status: str
    database: bool
    model_version: int | None


@router.get("/healthz", response_model=Health, summary="Liveness")
@router.head("/healthz", response_model=Health, include_in_schema=False)  # load balancers probe with HEAD
async def healthz():
    """The process is up and answering (no database check: use /readyz for that)."""
    return Health(status="ok")


# The readiness checks block (a query; loading a newly activated model version), so they run off the event
# loop — but on threads of their own: on the request thread pool a probe queued behind slow requests (batches,
# uploads) and answered after seconds, and an orchestrator would take a busy API process for a dead one.
_probe_threads = ThreadPoolExecutor(max_workers=2, thread_name_prefix="readyz")


@router.get("/readyz", response_model=Ready, summary="Readiness", responses={503: {"model": Ready}})
async def readyz(request: Request):
    """Ready when the database answers and a model version is loaded; 503 otherwise."""
    body = await asyncio.get_running_loop().run_in_executor(_probe_threads, _readiness, request.app.state)
    return JSONResponse(body.model_dump(), status_code=200 if body.status == "ready" else 503)


def _readiness(state) -> Ready:
    db_ok = True
    try:
        with state.db.read() as session:
            session.execute(text("SELECT 1"))
    except Exception:  # noqa: BLE001 - any failure means not ready
        db_ok = False
    loaded = None
    if db_ok:
        try:  # may load a newly activated version; a version that cannot be loaded means not ready, not a 500
            loaded = state.models.current()
        except Exception:  # noqa: BLE001
            log.exception("readyz: the active model version cannot be loaded")
    return Ready(status="ready" if db_ok and loaded else "not ready", database=db_ok,
                 model_version=loaded.version if loaded else None)
