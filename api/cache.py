"""Versioned response bodies: serve a study as it was serialized, until its version changes.

`GET /api/studies/{id}` is what every dashboard tab and scripted client polls. Its body comes
from a grouped count over the study's cases and a pydantic serialization of the spec; both are
skipped while `storage.studies.study_version` (one index lookup) is unchanged. A stale body is
never served: the version is checked on every request, in every API process.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable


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
