"""Studies: submit, list, inspect, cancel, follow, download."""

from __future__ import annotations

import asyncio
import logging
from typing import Annotated

from fastapi import APIRouter, Depends, Header, HTTPException, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, Response
from pydantic import ValidationError
from sse_starlette import EventSourceResponse

from simulations.study import count_cases
from storage import cases as case_store
from storage import datasets, files, results
from storage import trials as trial_store
from storage.db import session_scope
from storage.studies import case_counts, get_study, list_studies, study_version
from workers import calibration, dispatch

from .. import events
from ..cache import VersionedCache, etag, not_modified, versioned_response
from ..deps import Offset, SessionDep, SettingsDep, StudyId, WriteToken, require_read
from ..errors import field_errors, unprocessable
from ..ratelimit import limit_previews, limit_submissions
from ..schemas import CancelResult, CasePage, ErrorBody, Preview, StudyCreated, StudyPage, StudyPublic
from ..submission import BadSpec, parse_body, store_study, validate_spec
from ..views import case_public, study_public

log = logging.getLogger("grainlab.api")
router = APIRouter(prefix="/api/studies", tags=["studies"], dependencies=[Depends(require_read)])

SPEC_BODY = {"requestBody": {"required": True, "content": {
    "application/json": {"schema": {"$ref": "#/components/schemas/StudySpec"}},
    "application/yaml": {"schema": {"$ref": "#/components/schemas/StudySpec"}}}}}
ERRORS = {401: {"model": ErrorBody}, 413: {"model": ErrorBody}, 422: {"model": ErrorBody}}
SUBMIT_ERRORS = {**ERRORS, 429: {"model": ErrorBody, "description": "Too many requests from this caller",
                                 "headers": {"Retry-After": {"schema": {"type": "integer"},
                                                             "description": "seconds to wait"}}}}


async def _read_spec(request: Request, max_bytes: int, max_cases: int):
    raw = await request.body()
    if len(raw) > max_bytes:
        raise HTTPException(413, f"the body is {len(raw)} bytes; at most {max_bytes} allowed")
    # parsing and validating a large body takes CPU time: in a thread, so other requests go on
    return await run_in_threadpool(_parse_spec, raw, request.headers.get("content-type", "application/json"),
                                   max_cases)


def _parse_spec(raw: bytes, content_type: str, max_cases: int):
    data = parse_body(raw, content_type)
    try:
        return validate_spec(data, max_cases=max_cases)
    except ValidationError as exc:
        raise BadSpec(field_errors(exc, data.get("kind") if isinstance(data.get("kind"), str) else None)) from None


@router.post("", status_code=201, response_model=StudyCreated, openapi_extra=SPEC_BODY, responses=SUBMIT_ERRORS,
             dependencies=[Depends(limit_submissions)])
async def submit_study(request: Request, session: SessionDep, settings: SettingsDep, _token: WriteToken):
    """Submit a StudySpec (JSON or YAML): validate, expand the sweep, store, queue."""
    try:
        spec, cases = await _read_spec(request, settings.max_body_bytes, settings.max_cases_per_study)
    except BadSpec as exc:
        return unprocessable(exc.errors)
    # storing up to the case limit, queueing and serializing block: in a thread, as the parsing
    return await run_in_threadpool(_store_and_queue, session, spec, cases)


def _store_and_queue(session, spec, cases) -> StudyCreated:
    study = store_study(session=session, spec=spec, cases=cases)
    session.commit()  # the database is the record: queue only what is committed
    if study.calibration_state is not None:  # its first trials are proposed (and queued) now
        try:
            calibration.advance(study.id)
        except Exception:  # noqa: BLE001 - the study is stored: the workers' sweeper proposes them later
            log.exception("calibration %s: no first trials at submission", study.id)
        session.expire_all()
    else:
        dispatch.dispatch_or_defer({c.id for c in study.cases})
    rows = [case_public(c) for c in study.cases]
    return StudyCreated(**public_study(session, study).model_dump(), cases=rows)


def public_study(session, study):
    """The study's public shape, a calibration's trials with it."""
    counts = case_counts(session=session, study_ids=[study.id])
    if study.calibration_state is None:
        return study_public(study, counts)
    return study_public(study, counts, trial_store.list_trials(session=session, study_id=study.id),
                        trial_store.trial_case_ids(session=session, study_id=study.id))


@router.post("/preview", response_model=Preview, openapi_extra=SPEC_BODY, responses=SUBMIT_ERRORS,
             dependencies=[Depends(limit_previews)])
async def preview_study(request: Request, settings: SettingsDep):
    """Validate a StudySpec and list its cases without storing anything."""
    try:
        spec, cases = await _read_spec(request, settings.max_body_bytes, settings.max_cases_per_study)
    except BadSpec as exc:
        return unprocessable(exc.errors)
    swept = spec.swept()
    points = [{name: c.model_dump(mode="json")[name] for name in swept} for c in cases]
    # a calibration's cases are proposed as it runs: counted at its trial budget, none listed
    return Preview(n_cases=count_cases(spec), swept=swept, cases=points[:1000])


@router.get("", response_model=StudyPage)
def studies(session: SessionDep, offset: Offset = 0,
            limit: Annotated[int, Query(ge=1, le=500)] = 50, kind: str | None = None,
            state: str | None = None, name: Annotated[str | None, Query(max_length=200)] = None):
    """Studies, newest first, paginated and filtered by kind, state and name."""
    rows, total = list_studies(session=session, offset=offset, limit=limit, kind=kind, state=state, name=name)
    counts = case_counts(session=session, study_ids=[s.id for s in rows])
    return StudyPage(total=total, offset=offset, limit=limit, items=[study_public(s, counts) for s in rows])


def _study(session, study_id: int):
    from storage.studies import NotFound

    try:
        return get_study(session=session, study_id=study_id)
    except NotFound as exc:
        raise HTTPException(404, str(exc)) from None


_study_bodies = VersionedCache()
NOT_MODIFIED = {304: {"description": "Unchanged since the `ETag` given in `If-None-Match`; no body"}}


@router.get("/{study_id:int}", response_model=StudyPublic,  # not /preview
            responses={404: {"model": ErrorBody}, **NOT_MODIFIED})
async def study(study_id: StudyId, request: Request) -> Response:
    """A study's state, counts of cases by state and progress 0..1; its `ETag` is the study's version."""
    # What every dashboard and client polls. It runs on the event loop, not in the thread
    # pool: its queries are two primary-key/index lookups (well under a millisecond), and
    # the thread-pool round trips of a sync route and session dependency cost more than
    # the work itself (bench/README.md, "The API under load").
    with session_scope() as session:
        version = study_version(session=session, study_id=study_id)
        if version is None:
            _study(session, study_id)  # 404

        def build() -> bytes:
            return public_study(session, _study(session, study_id)).model_dump_json().encode()

        return versioned_response(request, etag("study", study_id, version),
                                  lambda: _study_bodies.get_or_build(study_id, version, build))


_case_pages = VersionedCache(size=32)  # pages of up to 1000 cases, about 1 MB each


@router.get("/{study_id}/cases", response_model=CasePage, responses={404: {"model": ErrorBody}, **NOT_MODIFIED})
async def study_cases(study_id: StudyId, request: Request, offset: Offset = 0,
                      limit: Annotated[int, Query(ge=1, le=1000)] = 1000) -> Response:
    """A study's cases: parameters, state, progress and summary scalars; its `ETag` is the study's version."""
    # Serializing 1000 cases takes ~0.1 s: done once per change of the study, in a thread.
    def build() -> bytes:
        with session_scope() as session:
            _study(session, study_id)
            rows, total = case_store.list_cases(session=session, study_id=study_id, offset=offset, limit=limit)
            return CasePage(total=total, offset=offset, limit=limit,
                            items=[case_public(c) for c in rows]).model_dump_json().encode()

    with session_scope() as session:
        version = study_version(session=session, study_id=study_id)
        if version is None:
            _study(session, study_id)  # 404
    key = (study_id, offset, limit)
    tag = etag("cases", *key, version)
    if not_modified(request, tag):
        return versioned_response(request, tag, bytes)
    body = _case_pages.get(key, version)
    if body is None:
        body = await asyncio.to_thread(build)
        _case_pages.put(key, version, body)
    return versioned_response(request, tag, lambda: body)


@router.get("/{study_id}/dataset.nc", response_class=FileResponse,
            responses={200: {"content": {"application/x-netcdf": {}}}, 404: {"model": ErrorBody},
                       409: {"model": ErrorBody}, 503: {"model": ErrorBody}})
def study_dataset(study_id: StudyId, session: SessionDep):
    """The study's combined netCDF file: cases stacked along the swept parameters."""
    row = _study(session, study_id)
    try:
        relative = datasets.study_dataset(session=session, study=row)
    except datasets.DatasetUnavailable as exc:
        raise HTTPException(409, str(exc)) from None
    except files.WriteRefused as exc:  # a full or read-only data directory: say so, not a 500
        raise HTTPException(503, f"the study dataset could not be written: {exc}") from None
    return FileResponse(files.resolve(relative), media_type="application/x-netcdf",
                        filename=f"study-{study_id}.nc")


@router.get("/{study_id}/curves", responses={404: {"model": ErrorBody}})
def study_curves(study_id: StudyId, session: SessionDep, names: str = "", max_points: int = 400) -> dict:
    """Every finished case's curves (for the comparison plots), keyed by case id, with its point."""
    _study(session, study_id)
    rows, _ = case_store.list_cases(session=session, study_id=study_id)
    wanted = [n for n in names.split(",") if n] or None
    out = {}
    for row in rows:
        if row.state == "done" and row.result_path:
            entry = results.curves(row.result_path, wanted, max(10, min(max_points, 2000)), checksum=row.checksum)
            out[str(row.id)] = {"point": row.point, "variables": entry["variables"]}
    return {"cases": out}


@router.post("/{study_id}/cancel", response_model=CancelResult, responses={401: {"model": ErrorBody},
                                                                          404: {"model": ErrorBody}})
def cancel_study(study_id: StudyId, session: SessionDep, _token: WriteToken):
    """Cancel every case of the study that has not finished (running children are killed)."""
    _study(session, study_id)
    return CancelResult(cancelled=case_store.cancel(session=session, study_id=study_id))


@router.get("/{study_id}/events", response_class=EventSourceResponse,
            responses={200: {"content": {"text/event-stream": {}}}, 400: {"model": ErrorBody},
                       404: {"model": ErrorBody}})
def study_events(study_id: StudyId, session: SessionDep,
                 last_event_id: Annotated[str | None, Header(description=(
                     "The id of the last event received: the stream resumes after it (api/events.py)"))] = None):
    """Server-sent events: the study (event 'study') and each changed case (event 'case'), then 'end'."""
    try:
        since = events.parse_event_id(last_event_id)
    except events.BadEventId as exc:
        raise HTTPException(400, str(exc)) from None
    _study(session, study_id)
    session.close()

    def study_json(s) -> dict:
        return public_study(s, get_study(session=s, study_id=study_id)).model_dump(mode="json")

    stream = events.StudyStream(study_id, since, study_json)
    return EventSourceResponse(stream.events(), sep="\n")
