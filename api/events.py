"""A study's server-sent events: each changed case (event ``case``), the study (``study``), ``end`` once it finished.

Every event carries an ``id:``, the stream's cursor: a time (microseconds since the epoch, UTC) such that
every case updated up to it has been sent. A reconnecting ``EventSource`` sends the last one back as
``Last-Event-ID`` and the stream resumes after it: only the cases updated since are sent, and the study
only when something of it changed. The first message sets ``retry:``, the browser's delay before it
reconnects.

Each poll reads only the cases updated after the cursor (a range of one index) and the study's version.
The cursor stays ``SLACK`` behind the time of the read: an update stamped before a read but committed
after it (a worker's transaction waiting for the database) is still after the cursor, so it is sent
late, not lost. Within one connection a case is sent again only when its state or progress moved; a
client that reconnects within ``SLACK`` of a change may get that case again, and applies it as before.
While the cursor catches up with the last change and no event carries it, an ``id:`` alone moves the
client's last id on. The workers' clocks must agree within ``SLACK`` (NTP).
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator, Callable
from datetime import datetime, timedelta, timezone

from sqlalchemy.orm import Session
from sse_starlette import ServerSentEvent

from storage import cases as case_store
from storage.db import session_scope
from storage.studies import study_version

from .views import case_public

SLACK = timedelta(seconds=2)
RETRY_MS = 2000  # the browser's reconnection delay
POLL_S = 1.0
FINISHED = ("done", "failed", "cancelled")
EPOCH = datetime(1970, 1, 1, tzinfo=timezone.utc)
_MAX_ID_DIGITS = 18  # microseconds until the year 33658: anything longer was not sent by this stream
_TICK = timedelta(microseconds=1)


class BadEventId(ValueError):
    pass


def _utc(when: datetime) -> datetime:
    """The database gives aware UTC times (storage.models.UTCDateTime); a naive one is taken as UTC."""
    return when.replace(tzinfo=timezone.utc) if when.tzinfo is None else when


def _now() -> datetime:
    return datetime.now(timezone.utc)


def event_id(when: datetime) -> str:
    return str((_utc(when) - EPOCH) // _TICK)


def parse_event_id(value: str | None) -> datetime | None:
    """The cursor a ``Last-Event-ID`` header names; None without one. BadEventId when it is no id of ours.
    One ahead of what this stream could have sent is brought back to that (it would hide every change)."""
    if value is None or not value.strip():
        return None
    text = value.strip()
    if not text.isdigit() or len(text) > _MAX_ID_DIGITS:
        raise BadEventId(f"Last-Event-ID must be an id this stream sent (digits, microseconds since the epoch), "
                         f"not {text[:40]!r}")
    return min(EPOCH + int(text) * _TICK, _now() - SLACK)


class StudyStream:
    """What one connection has sent: the cursor, each case's state and progress, the study's last body."""

    def __init__(self, study_id: int, since: datetime | None, study_json: Callable[[Session], dict]) -> None:
        self.study_id, self.cursor, self.study_json = study_id, since, study_json
        self.resumed = since is not None
        self.version: object = object()  # no version equals it: the first poll builds the study
        self.marks: dict[int, tuple] = {}
        self.latest: datetime | None = None  # the newest update read
        self.last_study: dict | None = None
        self.sent_id: datetime | None = since

    def _advance(self, upto: datetime, read_at: datetime) -> None:
        """Move the cursor to ``upto``, at most SLACK behind the read, never back."""
        candidate = min(upto, read_at - SLACK)
        if self.cursor is None or candidate > self.cursor:
            self.cursor = candidate

    def _id(self) -> str | None:
        self.sent_id = self.cursor
        return event_id(self.cursor) if self.cursor is not None else None

    def poll(self) -> tuple[list[ServerSentEvent], bool]:
        """The events of what changed since the cursor, and whether the study has finished."""
        read_at = _now()  # before the reads: what is stamped SLACK before it is committed by then
        events = []
        with session_scope() as s:
            rows = case_store.cases_updated_after(session=s, study_id=self.study_id, after=self.cursor)
            version = study_version(session=s, study_id=self.study_id)
            for case in rows:
                updated = _utc(case.updated_at)
                self.latest = max(self.latest or updated, updated)
                mark = (case.state, round(case.progress, 3))
                if self.marks.get(case.id) == mark:
                    continue
                self.marks[case.id] = mark
                self._advance(updated - _TICK, read_at)  # the cases updated at the same time may follow
                events.append(ServerSentEvent(json.dumps(case_public(case).model_dump(mode="json")),
                                              event="case", id=self._id()))
            study = self.study_json(s) if events or version != self.version else self.last_study
        scored = version[2] if version else None  # a calibration's trial scored: its study moved
        # a resumed stream tells of the study only when something of it changed after its id
        quiet = self.resumed and self.last_study is None and not events and not (
            scored and self.cursor is not None and _utc(datetime.fromisoformat(scored)) > self.cursor)
        self.version = version
        if self.latest is not None:
            self._advance(self.latest, read_at)
        if study != self.last_study and not quiet:
            events.append(ServerSentEvent(json.dumps(study), event="study", id=self._id()))
        self.last_study = study
        if self.cursor != self.sent_id:  # the cursor caught up with the last change: tell the client
            events.append(ServerSentEvent(id=self._id()))
        return events, study["state"] in FINISHED

    async def events(self) -> AsyncIterator[ServerSentEvent]:
        yield ServerSentEvent(comment=f"study {self.study_id}", retry=RETRY_MS)
        while True:
            events, finished = await asyncio.to_thread(self.poll)
            for event in events:
                yield event
            if finished:
                yield ServerSentEvent("{}", event="end", id=self._id())
                return
            await asyncio.sleep(POLL_S)
