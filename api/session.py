"""The dashboard's session cookie: a reader's proof of having given a token once, never the token.

The value is ``v1.<expiry>.<HMAC-SHA256>``, signed with a key derived from the read token (a
server secret the operator already keeps). Stateless on purpose: any API process checks it
without Redis or the database, so reads keep working while the broker is down, and changing the
read token revokes every session at once. The price: logout clears the browser's copy, while a
copy taken elsewhere stays valid until its expiry (``SESSION_S``). The cookie authorises reads
only; writes keep needing the write token in the ``Authorization`` header.
"""

from __future__ import annotations

import hashlib
import hmac
import time

COOKIE = "grainlab_session"
SESSION_S = 12 * 3600  # a working day; the login page asks again after it
_VERSION = "v1"


def _key(read_token: str) -> bytes:
    # A separate key, so a cookie never reveals anything usable as a bearer token
    return hmac.new(read_token.encode(), b"grainlab dashboard session", hashlib.sha256).digest()


def _signature(read_token: str, payload: str) -> str:
    return hmac.new(_key(read_token), payload.encode(), hashlib.sha256).hexdigest()


def issue(read_token: str, now: float | None = None) -> str:
    """A session value valid for SESSION_S seconds from ``now`` (s since the epoch)."""
    payload = f"{_VERSION}.{int((time.time() if now is None else now) + SESSION_S)}"
    return f"{payload}.{_signature(read_token, payload)}"


def valid(value: str, read_token: str, now: float | None = None) -> bool:
    """True when ``value`` was issued with this read token and has not expired."""
    if not read_token or not value:
        return False
    version, _, rest = value.partition(".")
    expiry, _, signature = rest.partition(".")
    if version != _VERSION or not expiry.isdigit():
        return False
    expected = _signature(read_token, f"{version}.{expiry}")
    if not hmac.compare_digest(signature.encode(), expected.encode()):
        return False
    return int(expiry) > (time.time() if now is None else now)
