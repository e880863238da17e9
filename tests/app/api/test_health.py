"""/healthz is liveness (the process answers), /readyz readiness: 503, never a 500, unless the database
answers and a model is loaded."""

from __future__ import annotations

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
