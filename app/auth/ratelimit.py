"""Per-key rate limits: a token bucket per API key in each API process (`rate` requests per second with a
burst of `burst`); an empty bucket answers 429 with Retry-After. Off when the rate is 0."""

from __future__ import annotations

import math
import threading
import time


class RateLimiter:
    def __init__(self, rate_per_s: float, burst: float) -> None:
        self.rate, self.burst = rate_per_s, max(burst, 1.0)
        self._buckets: dict[int, tuple[float, float]] = {}  # key id → (tokens, last refill, monotonic s)
        self._lock = threading.Lock()

    def take(self, key_id: int, now: float | None = None) -> float:
        """0 if the request may go ahead, else the seconds until a token is available."""
        if self.rate <= 0:
            return 0.0
        now = time.monotonic() if now is None else now
        with self._lock:
            tokens, last = self._buckets.get(key_id, (self.burst, now))
            tokens = min(self.burst, tokens + (now - last) * self.rate)
            if tokens >= 1.0:
                self._buckets[key_id] = (tokens - 1.0, now)
                return 0.0
            self._buckets[key_id] = (tokens, now)
            return (1.0 - tokens) / self.rate


def retry_after_header(wait_s: float) -> str:
    return str(max(1, math.ceil(wait_s)))
