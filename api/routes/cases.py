"""Cases: inspect one, download its result, read its log, retry it."""

from __future__ import annotations

from fastapi import APIRouter, Depends, HTTPException
from fastapi.responses import FileResponse, PlainTextResponse

from core import redact
from core.config import get_settings
from storage import cases as case_store
from storage import files, results
from storage.studies import NotFound
from workers import dispatch

from ..deps import CaseId, LogReader, SessionDep, WriteToken, require_read
from ..schemas import CancelResult, CasePublic, ErrorBody
from ..views import case_public

router = APIRouter(prefix="/api/cases", tags=["cases"], dependencies=[Depends(require_read)])
NOT_FOUND = {404: {"model": ErrorBody}}


def _case(session, case_id: int, with_attempts: bool = False):
    try:
        return case_store.get_case(session=session, case_id=case_id, with_attempts=with_attempts)
    except NotFound as exc:
        raise HTTPException(404, str(exc)) from None


@router.get("/{case_id}", response_model=CasePublic, responses=NOT_FOUND)
def case(case_id: CaseId, session: SessionDep):
    """One case, with its attempts."""
    return case_public(_case(session, case_id, with_attempts=True))


@router.get("/{case_id}/result.nc", response_class=FileResponse,
            responses={200: {"content": {"application/x-netcdf": {}}}, **NOT_FOUND, 409: {"model": ErrorBody}})
def case_result(case_id: CaseId, session: SessionDep):
    """The case's netCDF file."""
    row = _case(session, case_id)
    if row.state != "done" or not row.result_path:
        raise HTTPException(409, f"case {case_id} is {row.state}; it has no result yet")
    return FileResponse(files.resolve(row.result_path), media_type="application/x-netcdf",
                        filename=f"case-{case_id}.nc")


@router.get("/{case_id}/curves", responses={**NOT_FOUND, 409: {"model": ErrorBody}})
def case_curves(case_id: CaseId, session: SessionDep, names: str = "", max_points: int = 500) -> dict:
    """The case's recorded variables as JSON lists (for plotting), with units and the file's attributes."""
    row = _case(session, case_id)
    if row.state != "done" or not row.result_path:
        raise HTTPException(409, f"case {case_id} is {row.state}; it has no result yet")
    wanted = [n for n in names.split(",") if n] or None
    return results.curves(row.result_path, wanted, max(10, min(max_points, 5000)), checksum=row.checksum)


@router.get("/{case_id}/log", response_class=PlainTextResponse, responses=NOT_FOUND, dependencies=[LogReader])
def case_log(case_id: CaseId, session: SessionDep, lines: int = 200):
    """The tail of the YADE log of the case's last attempt, for readers only (the read token when one is
    set, else the write token); paths relative to the data directory, tokens and YADE's cookie removed."""
    row = _case(session, case_id, with_attempts=True)
    if not row.attempts:
        return PlainTextResponse("")
    relative = files.case_result_path(case_id, row.attempts[-1].number).replace(".nc", ".log")
    path = files.resolve(relative)
    if not path.exists():
        return PlainTextResponse("")
    text = path.read_text(errors="replace").splitlines()[-max(1, min(lines, 5000)):]
    return PlainTextResponse(redact.log_text("\n".join(text), settings=get_settings()))


@router.post("/{case_id}/retry", response_model=CasePublic,
             responses={**NOT_FOUND, 401: {"model": ErrorBody}, 409: {"model": ErrorBody}})
def retry_case(case_id: CaseId, session: SessionDep, _token: WriteToken):
    """Run a failed or cancelled case again, as a new attempt."""
    _case(session, case_id)
    try:
        row = case_store.retry(session=session, case_id=case_id)
    except ValueError as exc:
        raise HTTPException(409, str(exc)) from None
    session.commit()
    dispatch.dispatch_or_defer({case_id})
    return case_public(_case(session, case_id, with_attempts=True))


@router.post("/{case_id}/cancel", response_model=CancelResult,
             responses={**NOT_FOUND, 401: {"model": ErrorBody}})
def cancel_case(case_id: CaseId, session: SessionDep, _token: WriteToken):
    """Cancel one case if it has not finished."""
    _case(session, case_id)
    return CancelResult(cancelled=case_store.cancel(session=session, case_id=case_id))
