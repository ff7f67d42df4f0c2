"""Whom a request addresses (the Host header) and where it comes from (forwarded headers from proxies)."""

from __future__ import annotations

import ipaddress

from starlette.datastructures import Headers
from starlette.types import ASGIApp, Receive, Scope, Send

from .middleware import send_json

LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")
FORWARDED = (b"x-forwarded-for", b"x-forwarded-host", b"x-forwarded-proto")


def split_list(value: str) -> list[str]:
    """A comma-separated setting as its non-empty items, lowercased."""
    return [item.strip().lower() for item in value.split(",") if item.strip()]


def hostname(host: str) -> str:
    """The name in a Host header, without its port ('[::1]:8000' -> '::1')."""
    host = host.strip().lower()
    if host.startswith("["):
        return host[1:host.find("]")] if "]" in host else ""
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


class ForwardedHeaders:
    """Believe X-Forwarded-For/-Host/-Proto only from ``trusted`` proxies; drop them from anyone else.

    From a trusted proxy the client address, the Host header and the scheme become the forwarded
    ones (the last hop's, the one the proxy itself wrote); downstream sees no X-Forwarded-* at all.
    """

    def __init__(self, app: ASGIApp, trusted: str = ""):
        self.app = app
        self.networks = [ipaddress.ip_network(item, strict=False) for item in split_list(trusted)]

    def _trusted(self, address: str) -> bool:
        try:
            ip = ipaddress.ip_address(address)
        except ValueError:
            return False
        return any(ip in network for network in self.networks)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        scope = dict(scope)
        forwarded = {k: v.decode("latin-1") for k, v in scope["headers"] if k in FORWARDED}
        headers = [(k, v) for k, v in scope["headers"] if k not in FORWARDED]
        client = scope.get("client")
        if forwarded and client and self._trusted(client[0]):
            last = {k: v.split(",")[-1].strip() for k, v in forwarded.items()}
            if last.get(b"x-forwarded-for"):
                scope["client"] = (last[b"x-forwarded-for"], 0)
            if last.get(b"x-forwarded-host"):
                headers = [(k, v) for k, v in headers if k != b"host"]
                headers.append((b"host", last[b"x-forwarded-host"].encode("latin-1")))
            if last.get(b"x-forwarded-proto") in ("http", "https"):
                scope["scheme"] = last[b"x-forwarded-proto"]
        scope["headers"] = headers
        await self.app(scope, receive, send)


class TrustedHosts:
    """Answer only requests whose Host names this service: a DNS-rebinding page sends its own name.

    Allowed: the loopback names, the address the connection arrived at (an IP a client typed), and
    ``allowed`` (``*.domain`` for a domain, ``*`` for any).
    """

    def __init__(self, app: ASGIApp, allowed: str = ""):
        self.app = app
        names = set(LOOPBACK_NAMES) | set(split_list(allowed))
        self.any = "*" in names
        self.exact = {n for n in names if not n.startswith("*")}
        self.suffixes = tuple(n[1:] for n in names if n.startswith("*."))

    def _allowed(self, name: str, scope: Scope) -> bool:
        server = scope.get("server")
        return (self.any or name in self.exact or (bool(self.suffixes) and name.endswith(self.suffixes))
                or (server is not None and name == str(server[0]).lower()))

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http":
            host = Headers(scope=scope).get("host", "")
            if not self._allowed(hostname(host), scope):
                await send_json(send, 400, f"Host {host[:200]!r} is not a name this service answers to; "
                                            "the operator can add it to GRAINLAB_ALLOWED_HOSTS")
                return
        await self.app(scope, receive, send)
