"""/healthz is liveness (the process answers), /readyz readiness: 503, never a 500, unless the database
answers and a model is loaded."""

from __future__ import annotations

import threading
from contextlib import contextmanager


def test_ready_needs_the_database(api, monkeypatch):
    assert api.get("/readyz").json() == {"status": "ready", "database": True, "model_version": 1}

    @contextmanager
    def broken():
        raise OSError("disk I/O error")
        yield

    monkeypatch.setattr(api.app.state.db, "read", broken)
    ready = api.get("/readyz")
    assert ready.status_code == 503 and ready.json() == {"status": "not ready", "database": False, "model_version": None}
    assert api.get("/healthz").status_code == 200  # alive all the same: a restart would not help


def test_an_active_version_that_cannot_be_loaded_is_not_ready_rather_than_an_error(api, monkeypatch):
    def fails():
        raise RuntimeError("artifact does not unpickle")

    monkeypatch.setattr(api.app.state.models, "current", fails)
    ready = api.get("/readyz")
    assert ready.status_code == 503 and ready.json() == {"status": "not ready", "database": True, "model_version": None}


def test_readiness_answers_while_slow_requests_hold_every_request_thread(api, monkeypatch):
    # A probe queued behind them answered only once they were done: a busy API process looked dead.
    import anyio.to_thread

    from app.api.routers import kg

    threads = api.portal.call(lambda: anyio.to_thread.current_default_thread_limiter().total_tokens)
    entered, release = threading.Semaphore(0), threading.Event()

    def slow_schema(**fields):  # GET /v1/schema (a sync route) held in its request thread until released
        entered.release()
        release.wait()
        return real_schema(**fields)

    real_schema = kg.SchemaOut
    monkeypatch.setattr(kg, "SchemaOut", slow_schema)
    slow = [threading.Thread(target=api.get, args=("/v1/schema",), kwargs={"headers": api.key("client")})
            for _ in range(threads + 8)]  # every request thread, and more queued for one
    probe: list = []
    prober = threading.Thread(target=lambda: probe.append(api.get("/readyz")))
    try:
        for t in slow:
            t.start()
        for _ in range(threads):
            assert entered.acquire(timeout=60), "the slow requests did not all start"
        prober.start()
        prober.join(timeout=60)  # only a bound for the failure: the answer comes at once
        assert probe and probe[0].status_code == 200 and probe[0].json()["status"] == "ready"
        assert not release.is_set() and all(t.is_alive() for t in slow)  # answered while they were held
    finally:
        release.set()
        for t in (*slow, prober):
            if t.ident is not None:
                t.join(timeout=60)
