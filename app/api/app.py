"""The FastAPI application: `create_app()` with a lifespan that migrates, seeds on first start and loads
the active model; one router per domain; problem+json errors."""

from __future__ import annotations

import logging
from contextlib import asynccontextmanager

import torch
from fastapi import FastAPI

from app.api import problems
from app.api.idempotency import Idempotency
from app.api.metrics import Metrics, RequestMetrics
from app.api.middleware import BodyLimit, RequestContext
from app.api.routers import health, jobs, keys, kg, models, predictions, sessions, webhooks
from app.api.routers import metrics as metrics_routes
from app.api.routers import dashboard
from app.auth.ratelimit import RateLimiter
from app.auth.keys import VerifiedKeys, load_secret
from app.config import Settings, get_settings
from app.db import migrate
from app.db.engine import Database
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
        yield
        if dispatcher:  # after uvicorn drained the requests in flight: let the attempt in flight finish
            dispatcher.stop()
        db.dispose()

    app = FastAPI(title="IRMKG manipulation-parameter service", version="1.0.0", description=DESCRIPTION, lifespan=lifespan)
    problems.install(app)
    app.state.metrics = Metrics(app)
    errors = {code: {"model": problems.Problem, "content": {problems.PROBLEM: {}}, "description": text}
              for code, text in ((401, "No or bad API key"), (403, "The key's role may not do this"),
                                 (404, "Unknown name"), (409, "Conflicts with the graph or the service state, or a stale lease"),
                                 (413, "Body or batch over the limit"), (422, "Malformed or schema-violating input"))}
    # Routes are matched in order: the hot ones (health probes, predictions) first.
    app.include_router(health.router)
    app.include_router(predictions.router, responses=errors)
    for router in (jobs.router, jobs.outcomes_router, kg.router, sessions.router, models.router, keys.router,
                   webhooks.router):
        app.include_router(router, responses=errors)
    app.include_router(dashboard.router)  # HTML pages, not in the OpenAPI document
    if settings.metrics_enabled:
        app.include_router(metrics_routes.router)
    app.add_middleware(Idempotency)
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(RequestMetrics)
    app.add_middleware(RequestContext)
    return app
