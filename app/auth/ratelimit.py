"""Per-key rate limits: a token bucket per API key in each API process (`rate` requests per second with a
burst of `burst`); an empty bucket answers 429 with Retry-After. Off when the rate is 0.

Failed dashboard logins are counted per client address (`FailureLimiter`): the socket's peer as the server
sees it — uvicorn takes X-Forwarded-For only from the proxies IRMKG_FORWARDED_ALLOW_IPS trusts (by default
127.0.0.1 and ::1), so a header a remote client makes up changes nothing."""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable


class RateLimiter:
    def __init__(self, rate_per_s: float, burst: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.rate, self.burst, self.clock = rate_per_s, max(burst, 1.0), clock
        self._buckets: dict[int, tuple[float, float]] = {}  # key id → (tokens, last refill, monotonic s)
        self._lock = threading.Lock()

    def take(self, key_id: int, now: float | None = None) -> float:
        """0 if the request may go ahead, else the seconds until a token is available."""
        if self.rate <= 0:
            return 0.0
        now = self.clock() if now is None else now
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


class FailureLimiter:
    """At most `max_failures` failures per address in any `window_s` seconds; then `wait` says how long
    until the oldest one leaves the window. Off when `max_failures` is 0."""

    MAX_ADDRESSES = 10_000  # beyond it the oldest addresses are forgotten (bounded memory)

    def __init__(self, max_failures: int, window_s: float) -> None:
        self.max_failures, self.window_s = max_failures, window_s
        self._failures: dict[str, deque[float]] = {}
        self._lock = threading.Lock()

    def _recent(self, address: str, now: float) -> deque[float]:
        times = self._failures.get(address, deque())
        while times and now - times[0] >= self.window_s:
            times.popleft()
        return times

    def wait(self, address: str, now: float | None = None) -> float:
        """0 if `address` may try again, else the seconds until it may."""
        if self.max_failures <= 0:
            return 0.0
        now = time.monotonic() if now is None else now
        with self._lock:
            times = self._recent(address, now)
            if len(times) < self.max_failures:
                return 0.0
            return self.window_s - (now - times[0])

    def failed(self, address: str, now: float | None = None) -> None:
        if self.max_failures <= 0:
            return
        now = time.monotonic() if now is None else now
        with self._lock:
            times = self._recent(address, now)
            times.append(now)
            while len(times) > self.max_failures:
                times.popleft()
            self._failures.pop(address, None)
            self._failures[address] = times  # most recently failed last
            while len(self._failures) > self.MAX_ADDRESSES:
                self._failures.pop(next(iter(self._failures)))
