"""`irmkg bench load` in a shortened form: a real server on loopback, idle then busy (a learning session
training, two sim workers); no request may fail."""

from __future__ import annotations

from app.bench.load import run_load
from tests.e2e.conftest import SMALL


def test_mixed_load_idle_and_while_training_and_simulating_has_no_errors(tmp_path):
    result = run_load(clients=12, seconds=4.0, env={**SMALL, "IRMKG_DATA_DIR": str(tmp_path)}, progress=lambda m: None)
    for phase in ("idle", "busy"):
        p = result[phase]
        assert p["errors"] == 0, p["error_samples"]
        assert p["requests"] > 20 and set(p["kinds"]) >= {"predict_known", "read", "submit_job"}
        assert p["p99_ms"] >= p["p50_ms"] > 0
    assert result["session_status_after"] in ("running", "succeeded")
