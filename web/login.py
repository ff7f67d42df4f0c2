"""The dashboard's login: the token given once in a form (sent as a bearer header, never in a URL)
buys an HttpOnly session cookie that authorises reads only (api/session.py)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Request, Response, status

from api import session
from api.deps import SettingsDep, offers_reader_token

router = APIRouter(include_in_schema=False)


@router.post("/login", status_code=204)
async def login(request: Request, reader: Annotated[bool, Depends(offers_reader_token)],
                config: SettingsDep) -> Response:
    """Check the read or write token of the ``Authorization`` header and set the session cookie.
    A refusal is a 401 to a request with credentials, so api/authlimit.py counts it."""
    if not config.read_token:
        raise HTTPException(status.HTTP_409_CONFLICT, "reads are open (no GRAINLAB_READ_TOKEN): no login is needed")
    if not reader:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "this token is refused",
                            headers={"WWW-Authenticate": "Bearer"})
    response = Response(status_code=204)
    response.set_cookie(session.COOKIE, session.issue(config.read_token), max_age=session.SESSION_S, path="/",
                        httponly=True, samesite="strict", secure=request.url.scheme == "https")
    return response


@router.post("/logout", status_code=204)
async def logout(request: Request) -> Response:
    """Clear the session cookie (SameOriginWrites refuses this from another site)."""
    response = Response(status_code=204)
    response.delete_cookie(session.COOKIE, path="/", httponly=True, samesite="strict",
                           secure=request.url.scheme == "https")
    return response


def logged_in(request: Request, read_token: str) -> bool:
    """Whether the request carries a valid session cookie (the pages then offer to log out)."""
    return session.valid(request.cookies.get(session.COOKIE, ""), read_token)
