"""The dispatcher: a background thread in each API process that sends due webhook deliveries, signed,
one attempt per claim, and logs every attempt. Several processes may run one each: claims are atomic.

`stop()` lets the attempt in flight finish (bounded by IRMKG_WEBHOOK_TIMEOUT_S); what is still due
stays in the database for the next start or another process."""

from __future__ import annotations

import logging
import threading
import time

import httpx

from app.config import Settings
from app.db.engine import Database
from app.db.models import utcnow
from app.webhooks import service, signing

log = logging.getLogger("irmkg.webhooks")
USER_AGENT = "irmkg-webhooks/1"


class Dispatcher:
    def __init__(self, db: Database, settings: Settings) -> None:
        self.db, self.settings = db, settings
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._http = httpx.Client(timeout=settings.webhook_timeout_s, follow_redirects=False,
                                  headers={"user-agent": USER_AGENT})
        # Claim no more than can be sent before the lease runs out, even if every receiver times out.
        self.batch = max(1, min(10, int(settings.webhook_lease_s // (settings.webhook_timeout_s + 1))))

    def start(self) -> None:
        self._thread = threading.Thread(target=self._loop, name="webhook-dispatcher", daemon=True)
        self._thread.start()

    def stop(self, timeout: float | None = None) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout if timeout is not None else self.settings.webhook_timeout_s + 5)
        self._http.close()
        log.info("webhook dispatcher stopped")

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                sent = self.run_once()
            except Exception:  # noqa: BLE001 - e.g. a locked or unreachable database: try again next poll
                log.exception("webhook dispatch failed")
                sent = 0
            if not sent:
                self._stop.wait(self.settings.webhook_poll_s)

    def run_once(self) -> int:
        """Claim due deliveries and make one attempt at each; returns how many were attempted."""
        s = self.settings
        if not service.any_due(self.db, max_attempts=s.webhook_max_attempts):
            return 0
        claimed = service.claim_due(self.db, limit=self.batch, lease_s=s.webhook_lease_s, max_attempts=s.webhook_max_attempts)
        for c in claimed:
            try:
                self.attempt(c)
            except Exception:  # noqa: BLE001 - e.g. the log could not be written: its lease expires, it is retried
                log.exception("webhook %s %s attempt %s could not be recorded", c.event_type, c.msg_id, c.attempt)
        return len(claimed)

    def attempt(self, c: service.Claimed) -> None:
        """Send once and log the attempt. Whatever goes wrong with this one delivery (a URL the sender cannot
        parse, a refused connection, a secret that does not decode) is its failed attempt, never the batch's."""
        started = utcnow()
        status, error = None, None
        try:
            headers = {"content-type": "application/json",
                       **signing.sign_headers(c.secret, c.msg_id, int(time.time()), c.body)}
            r = self._http.post(c.url, content=c.body, headers=headers)
            status = r.status_code
            if not 200 <= status < 300:
                error = f"the receiver answered {status}: {r.text[:200]}".strip()
        except Exception as exc:  # noqa: BLE001 - httpx.InvalidURL, for one, is no httpx.HTTPError
            error = f"{type(exc).__name__}: {exc}"[:500]
        service.record_attempt(self.db, c, status_code=status, error=error, started_at=started, finished_at=utcnow(),
                               schedule=self.settings.webhook_retry_schedule_s, max_attempts=self.settings.webhook_max_attempts)
        log.info("webhook %s %s attempt %s → %s", c.event_type, c.msg_id, c.attempt, status or error)
