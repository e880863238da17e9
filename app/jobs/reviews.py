"""The review clock: a thread in each API process that cancels the held jobs nobody released by their
`review_by` (`service.expire_reviews`), so their `job.cancelled` webhooks go out within a poll of the deadline,
and sends the `job.review_due` reminders of those whose deadline is near (`service.remind_reviews`).
A release or a cancel of such a job checks the deadline itself first; a worker's claim does not (it never
takes a held job, and it is the hottest write there is). Several API
processes may sweep at once: the cancel is a conditional UPDATE, so each job is cancelled once."""

from __future__ import annotations

import logging
import threading

from app.db.engine import Database
from app.jobs import service

log = logging.getLogger("irmkg.jobs")


class ReviewClock:
    def __init__(self, db: Database, poll_s: float) -> None:
        self.db, self.poll_s = db, poll_s
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._loop, name="review-clock", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(10)

    def _loop(self) -> None:
        failing = False  # one warning per streak of failed sweeps, not one every poll
        while not self._stop.wait(self.poll_s):
            try:
                service.expire_reviews(self.db)  # each cancel and each reminder is logged
                service.remind_reviews(self.db)
            except Exception as exc:  # noqa: BLE001 - e.g. a locked or unreachable database: try again next time
                if not failing:
                    log.warning("held jobs' review deadlines could not be kept (%s); trying again every %g s",
                                exc, self.poll_s)
                failing = True
            else:
                if failing:
                    log.info("held jobs' review deadlines are kept again")
                failing = False
