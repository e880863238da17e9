"""/metrics: Prometheus text format, no key (restrict it by network with IRMKG_METRICS_ALLOW_FROM, or turn
it off with IRMKG_METRICS_ENABLED=false)."""

from __future__ import annotations

import ipaddress

from fastapi import APIRouter, Request, Response

from app.api.metrics import CONTENT_TYPE
from app.api.problems import ApiError

router = APIRouter(tags=["operations"])


def _allowed(client: str | None, networks: list[str]) -> bool:
    if not networks:
        return True
    try:
        address = ipaddress.ip_address(client or "")
    except ValueError:
        return False
    return any(address in ipaddress.ip_network(n, strict=False) for n in networks)


@router.get("/metrics", summary="Prometheus metrics", response_class=Response,
            responses={200: {"content": {CONTENT_TYPE: {}}, "description": "Prometheus text exposition format"}})
def metrics(request: Request):
    """Request latency histograms by route template and status, predictions by kind, jobs by state and
    the queue depth, outcomes by method and success, learning sessions and their durations, the active
    model version, webhook deliveries by state. Counters of requests and predictions are this process's
    own; the rest is read from the database at scrape time."""
    if not _allowed(request.client.host if request.client else None, request.app.state.settings.metrics_allow_from):
        raise ApiError(403, "forbidden", "this address may not scrape /metrics (IRMKG_METRICS_ALLOW_FROM)")
    return Response(request.app.state.metrics.render(), media_type=CONTENT_TYPE)
