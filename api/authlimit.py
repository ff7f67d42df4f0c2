"""Failed authentications limited per client address, so guessing a token costs time.

``GRAINLAB_AUTH_FAILURES_PER_MIN`` failures (401 answers to requests that carried an
``Authorization`` header) a minute per address, with bursts of as many. Once an address has used
them, every request of it that carries credentials gets 429 with ``Retry-After`` before any token
is compared, the right one included: a guess past the limit learns nothing. Requests without
credentials pass (they cannot guess). The count is kept per API process, like the submission
limit (api/ratelimit.py): with N processes an address gets N times as many guesses.
"""

from __future__ import annotations

import math

from starlette.datastructures import Headers
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .middleware import send_json
from .ratelimit import TokenBucket


class AuthFailureLimit:
    def __init__(self, app: ASGIApp, per_min: float):
        self.app = app
        self.per_min = per_min
        self.bucket = TokenBucket(per_min / 60.0, max(1.0, per_min)) if per_min > 0 else None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or self.bucket is None or "authorization" not in Headers(scope=scope):
            await self.app(scope, receive, send)
            return
        address = (scope.get("client") or ("unknown",))[0]
        wait = self.bucket.wait(address)
        if wait > 0:
            seconds = str(math.ceil(wait))
            await send_json(send, 429, f"too many failed authentications from {address}: at most "
                                        f"{self.per_min:g} a minute; retry in {seconds} s",
                             headers={"Retry-After": seconds})
            return

        async def counting_send(message: Message) -> None:
            if message["type"] == "http.response.start" and message["status"] == 401:
                self.bucket.take(address)
            await send(message)

        await self.app(scope, receive, counting_send)
