"""Versioned response bodies: serve a study as it was serialized, until its version changes.

`GET /api/studies/{id}` is what every dashboard tab and scripted client polls. Its body comes
from a grouped count over the study's cases and a pydantic serialization of the spec; both are
skipped while `storage.studies.study_version` (one index lookup) is unchanged. A stale body is
never served: the version is checked on every request, in every API process.

The same version is the response's ``ETag``: a client that sends it back in ``If-None-Match``
gets 304 with no body, and nothing is built or serialized. It is read from the database, so
every API process gives the same tag for the same state of a study.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable

from starlette.requests import Request
from starlette.responses import Response

from core import __version__

# revalidate on every use (the state moves while a study runs); private: a read token may guard it
CACHE_CONTROL = "private, no-cache"


def etag(*parts: Hashable) -> str:
    """A strong entity tag for ``parts`` (a resource's name and its version); the release is part of
    it, so a body serialized by other code never matches an old tag."""
    digest = hashlib.sha256(repr((__version__, *parts)).encode()).hexdigest()[:32]
    return f'"{digest}"'


def not_modified(request: Request, tag: str) -> bool:
    """Whether ``If-None-Match`` names ``tag`` (or ``*``); weak tags match too, as RFC 9110 says for GET."""
    header = request.headers.get("if-none-match")
    if not header:
        return False
    given = {t.strip().removeprefix("W/") for t in header.split(",")}
    return "*" in given or tag in given


def versioned_response(request: Request, tag: str, body: Callable[[], bytes]) -> Response:
    """304 when the caller holds ``tag``, else the JSON ``body()``; either way with the tag."""
    headers = {"ETag": tag, "Cache-Control": CACHE_CONTROL}
    if not_modified(request, tag):
        return Response(status_code=304, headers=headers)
    return Response(body(), media_type="application/json", headers=headers)


class VersionedCache:
    """A bounded LRU map key -> (version, body), safe across the thread pool's threads."""

    def __init__(self, size: int = 256) -> None:
        self.size = size
        self._items: OrderedDict[Hashable, tuple[Hashable, bytes]] = OrderedDict()
        self._lock = threading.Lock()  # sync routes run in a thread pool

    def get(self, key: Hashable, version: Hashable) -> bytes | None:
        with self._lock:
            hit = self._items.get(key)
            if hit is None or hit[0] != version:
                return None
            self._items.move_to_end(key)
            return hit[1]

    def put(self, key: Hashable, version: Hashable, body: bytes) -> None:
        with self._lock:
            self._items[key] = (version, body)
            self._items.move_to_end(key)
            while len(self._items) > self.size:
                self._items.popitem(last=False)

    def get_or_build(self, key: Hashable, version: Hashable, build: Callable[[], bytes]) -> bytes:
        """The body for this version; `build` runs (outside the lock) when there is none.
        Read the version before building: a body built from newer data than its version
        is only rebuilt once more, never served stale."""
        body = self.get(key, version)
        if body is None:
            body = build()
            self.put(key, version, body)
        return body

    def clear(self) -> None:
        with self._lock:
            self._items.clear()
