"""Failed authentications limited per client address, so guessing a token costs time.

``GRAINLAB_AUTH_FAILURES_PER_MIN`` failures (401 answers to requests that carried an
``Authorization`` header) in any minute per address. Once an address has used them, every request of
it that carries credentials gets 429 with ``Retry-After`` before any token is compared, the right one
included: a guess past the limit learns nothing. Requests without credentials pass (they cannot
guess). The count is shared by every API process through Redis, and kept per process while Redis
does not answer (api/ratelimit.py).
"""

from __future__ import annotations

from starlette.datastructures import Headers
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .middleware import send_json
from .ratelimit import SharedLimits, per_minute


class AuthFailureLimit:
    def __init__(self, app: ASGIApp, per_min: float, limits: SharedLimits):
        self.app = app
        self.per_min = per_min
        self.item = per_minute(per_min)
        self.limits = limits

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or self.item is None or "authorization" not in Headers(scope=scope):
            await self.app(scope, receive, send)
            return
        address = (scope.get("client") or ("unknown",))[0]
        key = "auth:" + address
        wait = await self.limits.wait(self.item, key)
        if wait > 0:
            await send_json(send, 429, f"too many failed authentications from {address}: at most "
                                        f"{self.per_min:g} a minute; retry in {wait} s",
                             headers={"Retry-After": str(wait)})
            return

        async def counting_send(message: Message) -> None:
            if message["type"] == "http.response.start" and message["status"] == 401:
                await self.limits.hit(self.item, key)
            await send(message)

        await self.app(scope, receive, counting_send)
