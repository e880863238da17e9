"""Swapping the active model inside a running API process: requests that arrive while a new version loads
are answered by the version in hand, without waiting for the load."""

from __future__ import annotations

import threading

from app.models import registry, serving


def test_requests_during_a_slow_load_are_answered_by_the_version_in_hand(api, monkeypatch):
    db, schema = api.app.state.db, api.app.state.schema
    registry.save_version(db, registry.load(db, 1, schema), parent=1, session_id=None)  # version 2
    registry.activate(db, 2)  # by another process: this one notices on its next poll (every request here)
    loading, release = threading.Event(), threading.Event()
    real_load = registry.load

    def slow_load(*args, **kwargs):
        loading.set()
        assert release.wait(30)
        return real_load(*args, **kwargs)

    monkeypatch.setattr(serving.registry, "load", slow_load)
    ask = lambda: api.post("/v1/predictions", json={"task_instance": "Grasp_Cross_Saw"}, headers=api.key("client"))  # noqa: E731
    loader = threading.Thread(target=ask)
    loader.start()
    try:
        assert loading.wait(30)
        during = ask()  # would block on the loader's lock until `release` if it waited
        assert during.status_code == 200 and during.json()["model_version"] == 1
    finally:
        release.set()
        loader.join(30)
    after = ask()
    assert after.status_code == 200 and after.json()["model_version"] == 2
