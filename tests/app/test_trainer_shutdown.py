"""A trainer told to stop (SIGTERM) while a session trains stops promptly and puts the session back in the
queue, its attempt not counted (a real trainer process on a real SQLite file)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from app.api.app import prepare
from app.config import get_settings
from app.kg.triples_io import parse_triples
from app.sessions import service as sessions
from app.trainer import ensure_initial_model
from tests import pg

pytestmark = pytest.mark.skipif(bool(pg.SERVER), reason="one SQLite run covers the trainer's process handling")
UPLOAD = "head\trelation\ttail\n" + "".join(f"{h}\t{r}\t{t}\n" for h, r, t in [
    ("Plier", "Instantiate_Object", "Plier_88"), ("Plier_Handle", "Is_Component_Of", "Plier_88"),
    ("Grasp_Plier", "Instantiate_Task", "Grasp_Plier_88"), ("Grasp_Plier_88", "Include", "Plier_88"),
    ("Grasp_Plier_88", "Which_Gripper", "Parallel_Jaw_Gripper"), ("Grasp_Plier_88", "Which_Force", "Medium"),
    ("Grasp_Plier_88", "Which_Component", "Plier_Handle")])


def test_sigterm_during_a_session_stops_the_trainer_and_requeues_the_session(tmp_path, monkeypatch):
    small = {"IRMKG_DATA_DIR": str(tmp_path / "data"), "IRMKG_DIM": "16", "IRMKG_INITIAL_STEPS": "200",
             "IRMKG_SESSION_STEPS": "50000", "IRMKG_TRAINER_POLL_S": "0.2"}
    for k, v in small.items():
        monkeypatch.setenv(k, v)
    monkeypatch.delenv("IRMKG_DATABASE_URL", raising=False)
    get_settings.cache_clear()
    settings = get_settings()
    db, schema = prepare(settings)
    ensure_initial_model(db, schema, settings)
    sid = sessions.submit_upload(db, schema, parse_triples(UPLOAD, source="upload")).id
    env = {**{k: v for k, v in os.environ.items() if not k.startswith("IRMKG_")}, **small, "OMP_NUM_THREADS": "1"}
    trainer = subprocess.Popen([sys.executable, "-m", "app.cli", "trainer"], env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and trainer.poll() is None:
            row = sessions.get_session(db, sid)
            if row.status == "running" and row.loss_curve:  # training, past its first progress report
                break
            time.sleep(0.2)
        else:
            raise AssertionError("the session never started training")
        trainer.send_signal(signal.SIGTERM)
        started = time.monotonic()
        output, _ = trainer.communicate(timeout=60)
    finally:
        if trainer.poll() is None:
            trainer.kill()
            trainer.communicate(timeout=10)
    assert trainer.returncode == 0 and time.monotonic() - started < 30, output[-2000:]
    row = sessions.get_session(db, sid)
    assert (row.status, row.attempts, row.error) == ("queued", 0, "trainer stopped; requeued")
    assert "back in the queue" in output
    db.dispose()
    get_settings.cache_clear()
