"""The dispatcher: a background thread in each API process that sends due webhook deliveries, signed,
one attempt per claim, and logs every attempt. Several processes may run one each: claims are atomic.
At its start and then hourly it forgets the delivery log past IRMKG_WEBHOOK_RETENTION_DAYS.

`stop()` lets the attempt in flight finish (bounded by IRMKG_WEBHOOK_TIMEOUT_S); what is still due
stays in the database for the next start or another process."""

from __future__ import annotations

import ipaddress
import logging
import threading
import time

import httpx

from app.auth.keys import load_secret
from app.config import Settings
from app.db.engine import Database
from app.db.models import utcnow
from app.webhooks import service, signing, vault

log = logging.getLogger("irmkg.webhooks")
USER_AGENT = "irmkg-webhooks/1"
ANSWER_BYTES = 200  # what the delivery log keeps of a receiver's answer; no more is read
PRUNE_EVERY_S = 3600.0


class Dispatcher:
    def __init__(self, db: Database, settings: Settings) -> None:
        self.db, self.settings = db, settings
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        # Redirects are never followed (a receiver could point them anywhere, e.g. at the metadata address).
        self._http = httpx.Client(timeout=settings.webhook_timeout_s, follow_redirects=False,
                                  headers={"user-agent": USER_AGENT})
        service.networks_of(settings.webhook_allow_networks)  # a bad IRMKG_WEBHOOK_ALLOW_NETWORKS fails the start
        self.server_secret = load_secret(settings.secret_key, settings.data_dir)  # unseals the signing secrets
        # Claim no more than can be sent before the lease runs out, even if every receiver times out.
        self.batch = max(1, min(10, int(settings.webhook_lease_s // (settings.webhook_timeout_s + 1))))
        self._pruned_at: float | None = None  # time.monotonic() of the last pruning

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
                self.prune_if_due()
                sent = self.run_once()
            except Exception:  # noqa: BLE001 - e.g. a locked or unreachable database: try again next poll
                log.exception("webhook dispatch failed")
                sent = 0
            if not sent:
                self._stop.wait(self.settings.webhook_poll_s)

    def prune_if_due(self) -> service.Pruned | None:
        """Forget the delivery log past its retention, if an hour has gone by since the last time (or this is
        the first); None when it was not due or the retention is 0 (for ever)."""
        days = self.settings.webhook_retention_days
        if not days or (self._pruned_at is not None and time.monotonic() - self._pruned_at < PRUNE_EVERY_S):
            return None
        self._pruned_at = time.monotonic()
        pruned = service.prune(self.db, retention_days=days)
        if pruned.deliveries:
            log.info("webhook delivery log: forgot %d deliveries, %d attempts and %d events that ended over %g days ago",
                     pruned.deliveries, pruned.attempts, pruned.events, days)
        return pruned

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
        try:
            secret = vault.unseal(self.server_secret, c.secret)
            headers = {"content-type": "application/json",
                       **signing.sign_headers(secret, c.msg_id, int(time.time()), c.body)}
            status, error = self.send_within(c.url, c.body, headers)
        except Exception as exc:  # noqa: BLE001 - a secret that does not unseal or decode, for one
            status, error = None, f"{type(exc).__name__}: {exc}"[:500]
        service.record_attempt(self.db, c, status_code=status, error=error, started_at=started, finished_at=utcnow(),
                               schedule=self.settings.webhook_retry_schedule_s, max_attempts=self.settings.webhook_max_attempts)
        log.info("webhook %s %s attempt %s → %s", c.event_type, c.msg_id, c.attempt, status or error)

    def send_within(self, url: str, body: bytes, headers: dict[str, str]) -> tuple[int | None, str | None]:
        """`send`, given up after IRMKG_WEBHOOK_TIMEOUT_S in all. httpx's timeout bounds each read, not the
        attempt: a receiver dripping its answer a byte at a time would hold the dispatcher (and every other
        receiver's deliveries) for hours. A send given up on finishes on its own daemon thread; its result is
        dropped."""
        result: list[tuple[int | None, str | None]] = []
        worker = threading.Thread(target=lambda: result.append(self.send(url, body, headers)),
                                  name="webhook-send", daemon=True)
        worker.start()
        worker.join(self.settings.webhook_timeout_s)
        if not result:
            return None, f"Timeout: no complete answer within {self.settings.webhook_timeout_s:g} s (IRMKG_WEBHOOK_TIMEOUT_S)"
        return result[0]

    def send(self, url: str, body: bytes, headers: dict[str, str]) -> tuple[int | None, str | None]:
        """POST once to a receiver whose addresses are allowed, connecting to the address that was checked
        (no second lookup a DNS answer could change in between); reads at most ANSWER_BYTES of its answer.
        Returns the status (None if it could not be reached) and the error (None on a 2xx)."""
        try:
            target = httpx.URL(url)
            host, port = target.host, target.port or (443 if target.scheme == "https" else 80)
            address = service.checked_addresses(host, port, self.settings.webhook_allow_networks)[0]
            extensions = {}
            if target.scheme == "https" and not _is_ip(host):
                extensions["sni_hostname"] = host  # TLS still checks the certificate against the host name
            pinned = target.copy_with(host=address.split("%", 1)[0])
            headers = {**headers, "host": target.netloc.decode("ascii")}
            with self._http.stream("POST", pinned, content=body, headers=headers, extensions=extensions) as r:
                if 200 <= r.status_code < 300:
                    return r.status_code, None
                answer = b""
                for chunk in r.iter_bytes():
                    answer += chunk
                    if len(answer) >= ANSWER_BYTES:
                        break
                text = answer[:ANSWER_BYTES].decode(r.encoding or "utf-8", "replace")
                return r.status_code, f"the receiver answered {r.status_code}: {text}".strip()
        except Exception as exc:  # noqa: BLE001 - httpx.InvalidURL, for one, is no httpx.HTTPError
            return None, f"{type(exc).__name__}: {exc}"[:500]


def _is_ip(host: str) -> bool:
    try:
        ipaddress.ip_address(host)
        return True
    except ValueError:
        return False
