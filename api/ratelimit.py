"""Submissions (and previews) rate-limited per caller: an in-process token bucket per caller.

``GRAINLAB_RATE_LIMIT_PER_MIN`` submissions a minute, with bursts of as many;
over it the API answers 429 with ``Retry-After``. The bucket is kept per API
process (keyed by a hash of the token, never the token itself): with several
API processes each enforces the limit on its own, which bounds the total at
N times the rate -- enough to stop a runaway script from flooding the queue.
"""

from __future__ import annotations

import hashlib
import math
import threading
import time
from typing import Annotated

from fastapi import Depends, HTTPException, Request

from .deps import Credentials, SettingsDep, _matches, _token, require_write


class TokenBucket:
    def __init__(self, rate_per_s: float, burst: float, clock=time.monotonic):
        self.rate, self.burst, self.clock = rate_per_s, burst, clock
        self._buckets: dict[str, tuple[float, float]] = {}
        self._lock = threading.Lock()
        self.per_min = rate_per_s * 60.0

    def _refilled(self, key: str, now: float) -> float:
        """``key``'s tokens at ``now`` (under the lock)."""
        tokens, last = self._buckets.get(key, (self.burst, now))
        return min(self.burst, tokens + (now - last) * self.rate)

    def _wait(self, tokens: float) -> float:
        return 0.0 if tokens >= 1.0 else (1.0 - tokens) / self.rate

    def wait(self, key: str) -> float:
        """Seconds until ``key`` may take a token (0.0 when it may now), taking nothing."""
        now = self.clock()
        with self._lock:
            return self._wait(self._refilled(key, now))

    def take(self, key: str) -> float:
        """Take one token for ``key``: 0.0 when allowed, else the seconds until one is available."""
        now = self.clock()
        with self._lock:
            tokens = self._refilled(key, now)
            if tokens >= 1.0:
                self._buckets[key] = (tokens - 1.0, now)
                if len(self._buckets) > 10_000:  # forget idle callers
                    self._buckets = {k: v for k, v in self._buckets.items() if now - v[1] < 3600}
                return 0.0
            self._buckets[key] = (tokens, now)
            return self._wait(tokens)


def _bucket(request: Request, per_min: float) -> TokenBucket:
    """One bucket set per application (and rate), kept on ``app.state``."""
    with _lock:
        bucket = getattr(request.app.state, "submit_bucket", None)
        if bucket is None or bucket.per_min != per_min:
            bucket = TokenBucket(per_min / 60.0, max(1.0, per_min))
            bucket.per_min = per_min
            request.app.state.submit_bucket = bucket
        return bucket


_lock = threading.Lock()


def limit_submissions(request: Request, token: Annotated[str, Depends(require_write)],
                      settings: SettingsDep) -> None:
    _take(request, settings, hashlib.sha256(token.encode()).hexdigest(), "submissions", "token")


def limit_previews(request: Request, credentials: Credentials, settings: SettingsDep) -> None:
    """Previews need no token but cost as much as a submission to validate: the same rate, per
    write token when one is given, else per client address (a made-up token does not reset it)."""
    token = _token(credentials)
    if _matches(token, settings.api_token):
        key, per = hashlib.sha256(token.encode()).hexdigest(), "token"
    else:
        key, per = "address:" + (request.client.host if request.client else ""), "client address"
    _take(request, settings, "preview:" + key, "previews", per)


def _take(request: Request, settings, key: str, what: str, per: str) -> None:
    if settings.rate_limit_per_min <= 0:
        return
    wait = _bucket(request, settings.rate_limit_per_min).take(key)
    if wait > 0:
        raise HTTPException(429, f"too many {what}: at most {settings.rate_limit_per_min:g} a minute per "
                                 f"{per}; retry in {math.ceil(wait)} s",
                            headers={"Retry-After": str(math.ceil(wait))})


SubmitLimit = Depends(limit_submissions)
