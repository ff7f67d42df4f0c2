"""What routes are handed: settings, a database session, and the caller's rights."""

from __future__ import annotations

import hmac
from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, HTTPException, Path, Query, Request, Security, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from core.config import Settings, get_settings
from storage.db import session_scope

from . import session as dashboard_session


def get_session() -> Iterator[Session]:
    with session_scope() as session:
        yield session


async def settings() -> Settings:
    """The settings, without a thread-pool hop (FastAPI runs sync dependencies in a thread;
    these checks never block, and every request passes through them)."""
    return get_settings()


SettingsDep = Annotated[Settings, Depends(settings)]


bearer = HTTPBearer(auto_error=False, description="GRAINLAB_API_TOKEN (writes) or GRAINLAB_READ_TOKEN (reads)")
Credentials = Annotated[HTTPAuthorizationCredentials | None, Security(bearer)]


def _token(credentials: HTTPAuthorizationCredentials | None) -> str:
    return credentials.credentials.strip() if credentials else ""


def _matches(given: str, expected: str) -> bool:
    return bool(expected) and hmac.compare_digest(given.encode(), expected.encode())


def _no_token_in_url(request: Request) -> None:
    if any(name.lower().endswith("token") for name in request.query_params):
        raise HTTPException(status.HTTP_400_BAD_REQUEST, "a token goes in the 'Authorization: Bearer <token>' "
                                                         "header, never in the URL (URLs are logged)")


def reader_token(token: str, config: Settings) -> bool:
    """Whether ``token`` may read: the read token or the write token, compared in constant time."""
    return _matches(token, config.read_token) or _matches(token, config.api_token)


async def offers_reader_token(request: Request, credentials: Credentials, config: SettingsDep) -> bool:
    """Whether the ``Authorization`` header carries a token that may read (the dashboard's login)."""
    _no_token_in_url(request)
    return reader_token(_token(credentials), config)


async def require_write(request: Request, credentials: Credentials, config: SettingsDep) -> str:
    _no_token_in_url(request)
    token = _token(credentials)
    if not _matches(token, config.api_token):
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "a valid 'Authorization: Bearer <token>' is required",
                            headers={"WWW-Authenticate": "Bearer"})
    return token


async def require_read(request: Request, credentials: Credentials, config: SettingsDep) -> None:
    """With a read token set: the read or the write token, or the dashboard's session cookie."""
    _no_token_in_url(request)
    if not config.read_token:
        return
    if not (reader_token(_token(credentials), config)
            or dashboard_session.valid(request.cookies.get(dashboard_session.COOKIE, ""), config.read_token)):
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "a read token (or a dashboard login, /login) is required",
                            headers={"WWW-Authenticate": "Bearer"})


async def single_query_values(request: Request) -> None:
    """Refuse a query parameter given twice: every one here takes one value (``?lines=1&lines=x``
    was read as its last value, not refused)."""
    seen: set[str] = set()
    for key, _ in request.query_params.multi_items():
        if key in seen:
            raise HTTPException(422, [{"loc": ["query", key], "type": "repeated_parameter",
                                       "msg": f"{key!r} is given more than once; give it once"}])
        seen.add(key)


async def require_log_reader(request: Request, credentials: Credentials, config: SettingsDep) -> None:
    """Logs are for readers only: the read token when one is set; without one reads are open to
    anybody, so a log needs the write token."""
    if config.read_token:
        await require_read(request, credentials, config)
    else:
        await require_write(request, credentials, config)


MAX_ID = 2**31 - 1  # ids and offsets fit the database's INTEGER on every backend (else a 500, not a 404)
StudyId = Annotated[int, Path(ge=1, le=MAX_ID, description="A study's id")]
CaseId = Annotated[int, Path(ge=1, le=MAX_ID, description="A case's id")]
Offset = Annotated[int, Query(ge=0, le=MAX_ID)]

SessionDep = Annotated[Session, Depends(get_session)]
WriteToken = Annotated[str, Depends(require_write)]
LogReader = Depends(require_log_reader)
