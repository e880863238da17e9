"""`irmkg bench load` and `irmkg bench http` in a shortened form, against a real server on loopback: load idle
and busy (a learning session training, two sim workers), http closed loop and paced; no request may fail."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import pytest

from app.bench.http import run_http
from app.bench.load import run_load
from tests import pg
from tests.e2e.conftest import SMALL


@pytest.fixture
def env(tmp_path):
    """A fresh data directory, and a fresh PostgreSQL database in the PostgreSQL run (tests/postgres.sh)."""
    url = pg.create_database() if pg.SERVER else None
    yield {**SMALL, "IRMKG_DATA_DIR": str(tmp_path), **({"IRMKG_DATABASE_URL": url} if url else {})}
    if url:
        pg.drop_database(url)


def on_a_thread_of_its_own(run, **kwargs) -> dict:
    """The bench as its command runs it: `asyncio.run` on a thread with no event loop. A browser test that ran
    before in the same pytest worker leaves Playwright's loop running on the main thread, and `asyncio.run`
    refuses to start under it."""
    with ThreadPoolExecutor(1) as pool:
        return pool.submit(run, **kwargs).result()


def test_mixed_load_idle_and_while_training_and_simulating_has_no_errors(env):
    result = on_a_thread_of_its_own(run_load, clients=12, seconds=4.0, env=env, progress=lambda m: None)
    for phase in ("idle", "busy"):
        p = result[phase]
        assert p["errors"] == 0, p["error_samples"]
        assert p["requests"] > 20 and set(p["kinds"]) >= {"predict_known", "read", "submit_job"}
        assert p["p99_ms"] >= p["p50_ms"] > 0
    assert result["session_status_after"] in ("running", "succeeded")


def test_http_bench_measures_saturation_and_paced_latency_without_errors(env):
    result = on_a_thread_of_its_own(run_http, concurrency=4, seconds=1.5, rate=20, foldin_rate=2, env=env)
    assert result["errors"] == 0
    assert result["predict_rps"] > 0 and result["baseline_rps"] > 0
    assert result["ratio"] == result["predict_rps"] / result["baseline_rps"]
    for kind in ("predict_known", "predict_foldin"):
        paced = result["paced"][kind]
        assert paced["requests"] > 0 and paced["p99_ms"] >= paced["p50_ms"] > 0
    # paced callers keep to their schedule: about rate × seconds requests, not as many as they can
    assert result["paced"]["predict_known"]["requests"] <= 20 * 1.5 + 4
