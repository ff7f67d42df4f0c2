"""Rate limits shared by every API process, kept in the deployment's Redis by the `limits` library.

``GRAINLAB_RATE_LIMIT_PER_MIN`` submissions (and, apart, previews) in any minute per caller, and
``GRAINLAB_AUTH_FAILURES_PER_MIN`` failed authentications per client address (api/authlimit.py):
moving windows, so bursts of as many are allowed and a burst is followed by waiting, not by a trickle.
Over a limit the API answers 429 with ``Retry-After``, the seconds until the oldest request counted
leaves the window. Callers are keyed by a hash of their token (never the token) or by their address.

Every API process that has the same ``GRAINLAB_QUEUE`` on the same ``GRAINLAB_REDIS_URL`` counts in
the same windows, so ``GRAINLAB_API_WORKERS=N`` or N hosts do not multiply the limits.

When Redis does not answer (within ``TIMEOUT_S``), each process falls back to windows in its own
memory, the same limits counted per process, and tries Redis again after ``RETRY_REDIS_S``: it fails
neither open (a token guesser still meets a limit) nor closed (submissions go on; they are stored and
queued once the broker is back). A warning in the log says so.
"""

from __future__ import annotations

import asyncio
import hashlib
import logging
import math
import time
from typing import Annotated

from fastapi import Depends, HTTPException, Request
from limits import RateLimitItem, RateLimitItemPerSecond
from limits.aio.storage import MemoryStorage, RedisStorage
from limits.aio.strategies import MovingWindowRateLimiter

from .deps import Credentials, SettingsDep, _matches, _token, require_write

log = logging.getLogger("grainlab.api")
TIMEOUT_S = 0.5  # a Redis that does not answer within this holds no request up longer
RETRY_REDIS_S = 10.0


def per_minute(per_min: float) -> RateLimitItem | None:
    """``per_min`` requests a minute as one moving window: its whole part (at least 1) in the seconds
    that take at that rate (60 s for a whole number). None when 0, the limit off."""
    if per_min <= 0:
        return None
    amount = max(1, int(per_min))
    return RateLimitItemPerSecond(amount, max(1, round(60 * amount / per_min)))


class SharedLimits:
    """Moving windows in Redis under the queue's name, in this process's memory while Redis is down."""

    def __init__(self, redis_url: str, namespace: str) -> None:
        self.redis_url, self.namespace = redis_url, namespace
        self.local = MovingWindowRateLimiter(MemoryStorage())
        self._shared: tuple[asyncio.AbstractEventLoop, MovingWindowRateLimiter] | None = None
        self._redis_down_until = 0.0

    def _shared_limiter(self) -> MovingWindowRateLimiter:
        """The Redis limiter of the running event loop (an asyncio connection belongs to one loop)."""
        loop = asyncio.get_running_loop()
        if self._shared is None or self._shared[0] is not loop:
            storage = RedisStorage(f"async+{self.redis_url}", implementation="redispy", wrap_exceptions=True,
                                   key_prefix=f"grainlab:{self.namespace}:limits", socket_timeout=TIMEOUT_S,
                                   socket_connect_timeout=TIMEOUT_S)
            self._shared = (loop, MovingWindowRateLimiter(storage))
        return self._shared[1]

    async def _ask(self, method: str, item: RateLimitItem, key: str):
        if time.monotonic() >= self._redis_down_until:
            try:
                return await getattr(self._shared_limiter(), method)(item, key)
            except Exception as exc:  # noqa: BLE001 - a limiter's failure never fails the request
                log.warning("rate limits: Redis does not answer (%s); counting in this process for %g s",
                            exc, RETRY_REDIS_S)
                self._redis_down_until = time.monotonic() + RETRY_REDIS_S
        return await getattr(self.local, method)(item, key)

    async def wait(self, item: RateLimitItem, key: str) -> int:
        """Seconds until ``key`` may make a request (0 when it may now), counting nothing."""
        stats = await self._ask("get_window_stats", item, key)
        return 0 if stats.remaining > 0 else max(1, math.ceil(stats.reset_time - time.time()))

    async def hit(self, item: RateLimitItem, key: str) -> int:
        """Count a request of ``key``: 0 when within the limit, else the seconds until one would be."""
        if await self._ask("hit", item, key):
            return 0
        return max(1, await self.wait(item, key))


async def limit_submissions(request: Request, token: Annotated[str, Depends(require_write)],
                            settings: SettingsDep) -> None:
    await _take(request, settings, hashlib.sha256(token.encode()).hexdigest(), "submissions", "token")


async def limit_previews(request: Request, credentials: Credentials, settings: SettingsDep) -> None:
    """Previews need no token but cost as much as a submission to validate: the same rate, per
    write token when one is given, else per client address (a made-up token does not reset it)."""
    token = _token(credentials)
    if _matches(token, settings.api_token):
        key, per = hashlib.sha256(token.encode()).hexdigest(), "token"
    else:
        key, per = "address:" + (request.client.host if request.client else ""), "client address"
    await _take(request, settings, "preview:" + key, "previews", per)


async def _take(request: Request, settings, key: str, what: str, per: str) -> None:
    item = per_minute(settings.rate_limit_per_min)
    if item is None:
        return
    wait = await request.app.state.limits.hit(item, "submit:" + key)
    if wait > 0:
        raise HTTPException(429, f"too many {what}: at most {settings.rate_limit_per_min:g} a minute per "
                                 f"{per}; retry in {wait} s", headers={"Retry-After": str(wait)})
