"""Prometheus metrics of an API process, served at /metrics.

Two kinds, and what each process reports:
- counted in this process (request latency by route template and status, predictions by kind): every
  API process has its own registry, so with several processes (replicas, or uvicorn workers) scrape each
  one — Prometheus tells them apart by `instance` — and sum in queries;
- read from the database at scrape time (jobs by state, queue depth, outcomes by method and success,
  learning sessions and their durations, the active model version, webhook deliveries by state, the
  database's size and its disk's free space): the
  same numbers from every process, since they are the shared state (take `max` across instances, not `sum`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from prometheus_client import CONTENT_TYPE_LATEST, CollectorRegistry, Counter, Histogram, generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, HistogramMetricFamily
from prometheus_client.process_collector import ProcessCollector
from sqlalchemy import func, select

from app.db.engine import Database
from app.db.models import Job, LearningSession, Outcome, ServiceState
from app.jobs.service import STATES, as_utc
from app.webhooks import service as webhooks

log = logging.getLogger("irmkg.metrics")
CONTENT_TYPE = CONTENT_TYPE_LATEST
PREDICTION_KINDS = ("known", "folded_in", "batch")
LATENCY_BUCKETS = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0)
SESSION_BUCKETS = (5.0, 10.0, 30.0, 60.0, 120.0, 300.0, 600.0, 1800.0, 3600.0)


class DatabaseCollector:
    """Families computed from the database on each scrape (cheap grouped counts)."""

    def __init__(self, db: Callable[[], Database | None], loaded_version: Callable[[], int | None]) -> None:
        self.db, self.loaded_version = db, loaded_version

    def collect(self):
        loaded = GaugeMetricFamily("irmkg_loaded_model_version", "The model version this process answers with (0: none).")
        loaded.add_metric([], self.loaded_version() or 0)
        yield loaded
        up = GaugeMetricFamily("irmkg_metrics_database_up", "1 when the database answered this scrape.")
        db = self.db()
        try:
            families = list(self._from_database(db)) if db is not None else []
            up.add_metric([], 1 if db is not None else 0)
        except Exception:  # noqa: BLE001 - a scrape must answer even when the database does not
            log.exception("metrics: database query failed")
            families = []
            up.add_metric([], 0)
        yield up
        yield from families

    def _from_database(self, db: Database):
        with db.read() as session:
            jobs = dict(session.execute(select(Job.state, func.count()).group_by(Job.state)).all())
            outcomes = session.execute(select(Outcome.method, Outcome.success, func.count())
                                       .group_by(Outcome.method, Outcome.success)).all()
            sessions = dict(session.execute(select(LearningSession.status, func.count())
                                            .where(LearningSession.kind == "upload").group_by(LearningSession.status)).all())
            finished = session.execute(select(LearningSession.status, LearningSession.started_at, LearningSession.finished_at)
                                       .where(LearningSession.kind == "upload", LearningSession.started_at.is_not(None),
                                              LearningSession.finished_at.is_not(None))).all()
            active = session.scalar(select(ServiceState.active_version).where(ServiceState.id == 1))
            deadline = session.scalar(select(func.min(Job.review_by)).where(Job.state == "held"))
        by_state = GaugeMetricFamily("irmkg_jobs", "Simulation jobs by state.", labels=["state"])
        for state in STATES:
            by_state.add_metric([state], jobs.get(state, 0))
        yield by_state
        depth = GaugeMetricFamily("irmkg_job_queue_depth", "Jobs waiting for a worker (state queued).")
        depth.add_metric([], jobs.get("queued", 0))
        yield depth
        if deadline is not None:  # alert on it: `irmkg_job_review_deadline_earliest_timestamp_seconds - time() < 3600`
            review = GaugeMetricFamily("irmkg_job_review_deadline_earliest_timestamp_seconds", "The earliest review_by "
                                       "of a job held for review (unix s; absent while no held job has one).")
            review.add_metric([], as_utc(deadline).timestamp())
            yield review
        done = CounterMetricFamily("irmkg_outcomes", "Recorded job outcomes by method and success.", labels=["method", "success"])
        for method, success, n in outcomes:
            done.add_metric([method, "true" if success else "false"], n)
        yield done
        ls = GaugeMetricFamily("irmkg_learning_sessions", "Learning sessions (uploads) by status.", labels=["status"])
        for status in ("queued", "running", "succeeded", "failed"):
            ls.add_metric([status], sessions.get(status, 0))
        yield ls
        yield self._durations(finished)
        model = GaugeMetricFamily("irmkg_active_model_version", "The active model version (0: none yet).")
        model.add_metric([], active or 0)
        yield model
        deliveries = GaugeMetricFamily("irmkg_webhook_deliveries", "Webhook deliveries by state.", labels=["state"])
        for state, n in webhooks.counts(db).items():
            deliveries.add_metric([state], n)
        yield deliveries
        size, free = db.storage()
        stored = GaugeMetricFamily("irmkg_database_size_bytes", "What the database takes (SQLite: the file and its "
                                   "-wal; PostgreSQL: pg_database_size).")
        stored.add_metric([], size)
        yield stored
        if free is not None:
            disk = GaugeMetricFamily("irmkg_database_disk_free_bytes", "Free space on the disk that holds the SQLite "
                                     "file: at 0 every write is refused (503 storage_full).")
            disk.add_metric([], free)
            yield disk

    @staticmethod
    def _durations(rows) -> HistogramMetricFamily:
        family = HistogramMetricFamily("irmkg_learning_session_duration_seconds",
                                       "Wall time of finished learning sessions, start to finish (s).", labels=["status"])
        by_status: dict[str, list[float]] = {}
        for status, started, finished in rows:
            by_status.setdefault(status, []).append(max(0.0, (as_utc(finished) - as_utc(started)).total_seconds()))
        for status, values in sorted(by_status.items()):
            buckets = [(str(b), sum(v <= b for v in values)) for b in SESSION_BUCKETS] + [("+Inf", len(values))]
            family.add_metric([status], buckets, sum(values))
        return family


class Metrics:
    """This API process's registry: its own counters plus the database families."""

    def __init__(self, app) -> None:
        self.registry = CollectorRegistry()
        self.latency = Histogram("irmkg_http_request_duration_seconds", "HTTP request latency by route template and status (s).",
                                 ["method", "route", "status"], buckets=LATENCY_BUCKETS, registry=self.registry)
        self.predictions = Counter("irmkg_predictions", "Answered predictions by kind: a known task instance, one folded "
                                   "in at query time, or an item of a batch.", ["kind"], registry=self.registry)
        for kind in PREDICTION_KINDS:
            self.predictions.labels(kind)
        ProcessCollector(registry=self.registry)
        state = app.state
        self.registry.register(DatabaseCollector(
            lambda: getattr(state, "db", None),
            lambda: (loaded.version if (models := getattr(state, "models", None)) and (loaded := models.current()) else None)))

    def render(self) -> bytes:
        return generate_latest(self.registry)


def count_prediction(request, kind: str, n: int = 1) -> None:
    request.app.state.metrics.predictions.labels(kind).inc(n)


class RequestMetrics:
    """ASGI middleware: observes each request's latency under its route template (`/v1/jobs/{job_id}`, never
    the raw path, so ids do not explode the label set); unmatched paths share one label."""

    def __init__(self, app) -> None:
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        start = time.perf_counter()
        status = [500]

        async def send_status(message):
            if message["type"] == "http.response.start":
                status[0] = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, send_status)
        finally:
            route = getattr(scope.get("route"), "path", None) or "unmatched"
            scope["app"].state.metrics.latency.labels(scope["method"], route, str(status[0])).observe(
                time.perf_counter() - start)
