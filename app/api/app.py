"""The FastAPI application: `create_app()` with a lifespan that migrates, seeds on first start and loads
the active model; one router per domain; problem+json errors."""

from __future__ import annotations

import logging
from contextlib import asynccontextmanager

import torch
from fastapi import FastAPI
from fastapi_offline import FastAPIOffline
from fastapi.routing import APIRoute

from app.api import problems
from app.api.deps import get_loaded
from app.api.idempotency import Idempotency
from app.api.metrics import Metrics, RequestMetrics
from app.api.middleware import BodyLimit, DatabaseUnusable, LoginGuard, NoNul, RequestContext, SecurityHeaders
from app.api.routers import demonstrations, health, jobs, keys, kg, models, predictions, sessions, webhooks
from app.api.routers import metrics as metrics_routes
from app.api.routers import dashboard
from app.auth.ratelimit import RateLimiter
from app.auth.keys import VerifiedKeys, load_secret
from app.config import Settings, get_settings
from app.db import migrate
from app.db.engine import Database
from app.jobs.reviews import ReviewClock
from app.kg import service as kg_service
from app.kg.schema import load_schema
from app.models.serving import ActiveModel
from app.webhooks.dispatcher import Dispatcher

log = logging.getLogger("irmkg.api")

DESCRIPTION = """Manipulation-parameter inference for industrial hybrid robots (AGV + arm + automatic tool
changer): for a task on an object — also one the graph has never seen — which gripper, which grasping
force (with its physical setpoint) and which component to grasp, by SI-HAKE link prediction over the
Industrial Robot Manipulation Knowledge Graph.

Authenticate with `Authorization: Bearer <key>`. Errors are `application/problem+json` with a stable
`code`. Lists share one shape: `items` and `total`."""


def prepare(settings: Settings) -> tuple[Database, object]:
    """Migrate and seed on first start (idempotent); returns the database and the schema."""
    db = Database.from_settings(settings)
    migrate.ensure_current(db)
    schema = load_schema(settings.schema_path)
    if not any(kg_service.graph_stats(db)["triples"].values()):
        result = kg_service.load_seed(db, schema, settings.seed_path)
        log.info("seeded the graph: %s triples", result.added)
    return db, schema


# Routes that take bodies of other media types than JSON (the upload: JSON, TSV or CSV).
OTHER_MEDIA_TYPES = {("POST", "/v1/sessions")}


def _calls(dependant):
    for dep in dependant.dependencies:
        yield dep.call
        yield from _calls(dep)


def document_problems(router) -> None:
    """Add to each of the router's routes the problem answers it can give beyond the ones every keyed route
    can: 400 where a JSON body is parsed, 503 where the active model is needed, 415 where the media type is
    checked. An entry a route has already without the problem schema (e.g. 409 for Idempotency-Key) keeps
    its text and gains the general one. Before `include_router`, which builds the routes' response models."""
    for route in router.routes:
        if not isinstance(route, APIRoute) or not route.include_in_schema:
            continue
        statuses = [400] if route.body_field is not None else []
        statuses += [503] if get_loaded in set(_calls(route.dependant)) else []
        statuses += [415] if any((m, route.path) in OTHER_MEDIA_TYPES for m in route.methods) else []
        route.responses = dict(route.responses)  # often a dict shared by several routes (IDEMPOTENT)
        for status in statuses:
            route.responses.setdefault(status, {})
        for status, entry in list(route.responses.items()):
            if status not in problems.MEANINGS or "model" in entry:
                continue
            general = problems.documented(status)[status]
            own = entry.get("description")
            route.responses[status] = {**general, "description": f"{own}; {general['description']}" if own else
                                       general["description"]}


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        db, schema = prepare(settings)
        app.state.settings, app.state.db, app.state.schema = settings, db, schema
        app.state.secret = load_secret(settings.secret_key, settings.data_dir)
        app.state.key_cache = VerifiedKeys(app.state.secret, settings.key_cache_s)
        app.state.rate_limiter = RateLimiter(settings.rate_limit_per_s, settings.rate_limit_burst)
        torch.set_num_threads(1)  # requests run in a thread pool: one thread each beats contention
        app.state.models = ActiveModel(db, schema, poll_s=settings.model_poll_s)
        app.state.models.refresh()
        dispatcher = Dispatcher(db, settings) if settings.webhook_dispatcher else None
        if dispatcher:
            dispatcher.start()
        review_clock = ReviewClock(db, settings.job_review_poll_s)
        review_clock.start()
        yield
        review_clock.stop()
        if dispatcher:  # after uvicorn drained the requests in flight: let the attempt in flight finish
            dispatcher.stop()
        db.dispose()

    # /docs and /redoc load their scripts from this service, not from a CDN: the plant network has no internet.
    app = FastAPIOffline(title="IRMKG manipulation-parameter service", version="1.0.0", description=DESCRIPTION,
                         lifespan=lifespan)
    problems.install(app)
    app.state.metrics = Metrics(app)
    errors = problems.documented(401, 403, 404, 409, 413, 422, 429)
    # Routes are matched in order: the hot ones (health probes, predictions) first.
    app.include_router(health.router)
    for router in (predictions.router, jobs.router, jobs.outcomes_router, kg.router, sessions.router,
                   demonstrations.router, models.router, keys.router, webhooks.router):
        document_problems(router)
        app.include_router(router, responses=errors)
    app.include_router(dashboard.router)  # HTML pages, not in the OpenAPI document
    if settings.metrics_enabled:
        app.include_router(metrics_routes.router)
    app.add_middleware(Idempotency)
    app.add_middleware(NoNul)  # inside BodyLimit, which bounds the body it reads
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(LoginGuard, max_failures=settings.login_max_failures, window_s=settings.login_failure_window_s)
    app.add_middleware(DatabaseUnusable)  # outside every layer that reads or writes the database
    app.add_middleware(SecurityHeaders, cookie_secure=settings.cookie_secure)
    app.add_middleware(RequestMetrics)
    app.add_middleware(RequestContext)
    return app
