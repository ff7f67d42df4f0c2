"""The FastAPI application: the REST API under /api and the dashboard at /."""

from __future__ import annotations

import logging
import re
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import Depends, FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DataError

from core import __version__
from core.config import get_settings
from core.redact import UrlTokens
from storage.db import UNREACHABLE, why_unreachable
from storage.files import StorageError

from .authlimit import AuthFailureLimit
from .deps import single_query_values
from .errors import request_validation_handler
from .hosts import ForwardedHeaders, TrustedHosts
from .middleware import BodyLimit, SameOriginWrites, SecurityHeaders
from .openapi import document
from .ratelimit import SharedLimits
from .routes import cases, meta, specimens, studies


def create_app() -> FastAPI:
    settings = get_settings()
    _redact_access_log()
    app = FastAPI(title="grainlab", version=__version__, dependencies=[Depends(single_query_values)],
                  docs_url=None, redoc_url=None, lifespan=_lifespan,  # web.docs serves the docs
                  description="Parameter studies of DEM granular tests (YADE, rolling resistance).")
    # Outermost last: every answer (a 403 or 413 included) carries the security headers.
    app.state.limits = SharedLimits(settings.redis_url, settings.queue)
    app.add_middleware(AuthFailureLimit, per_min=settings.auth_failures_per_min, limits=app.state.limits)
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(SameOriginWrites, allowed=tuple(settings.allowed_origins.split(",")))
    app.add_middleware(TrustedHosts, allowed=settings.allowed_hosts)
    app.add_middleware(ForwardedHeaders, trusted=settings.trusted_proxies)
    app.add_middleware(SecurityHeaders)
    app.add_exception_handler(RequestValidationError, request_validation_handler)
    app.add_exception_handler(OverflowError, _out_of_range)
    app.add_exception_handler(DataError, _out_of_range)
    app.add_exception_handler(StorageError, _refused_path)
    for unreachable in UNREACHABLE:
        app.add_exception_handler(unreachable, _database_unreachable)
    app.add_exception_handler(405, _method_not_allowed)
    app.include_router(meta.router)
    app.include_router(studies.router)
    app.include_router(cases.router)
    app.include_router(specimens.router)

    from web.routes import mount_dashboard

    mount_dashboard(app)

    document(app, settings)
    return app


@asynccontextmanager
async def _lifespan(_app: FastAPI) -> AsyncIterator[None]:
    _open_database()
    yield


def _open_database() -> None:
    """The API refuses to start on a database at another schema revision than the code's (the message
    names both, and `make migrate` when the database is behind); one that does not answer yet is left
    to /api/health to report."""
    from storage.db import get_engine
    from storage.migrate import SchemaMismatch

    log = logging.getLogger("grainlab.api")
    try:
        get_engine()
    except SchemaMismatch as exc:
        log.error("refusing to start: %s", exc)
        raise
    except Exception as exc:  # noqa: BLE001 - the API starts and reports the database down
        log.warning("the database is not available yet: %s", exc)


def _redact_access_log() -> None:
    """A token sent in a URL anyway never reaches the access log (it is refused with 400 too)."""
    access = logging.getLogger("uvicorn.access")
    if not any(isinstance(f, UrlTokens) for f in access.filters):
        access.addFilter(UrlTokens())


async def _out_of_range(_request, exc: Exception) -> JSONResponse:
    """A number no column can hold (a safety net behind the routes' own bounds): the caller's error, not ours."""
    return JSONResponse({"detail": f"a number in the request is out of range ({type(exc).__name__})"},
                        status_code=422)


async def _method_not_allowed(request: Request, exc: HTTPException) -> JSONResponse:
    """405 naming in ``Allow`` every method the documented path has (Starlette names only the first
    route's: ``OPTIONS /api/studies`` said POST, not GET and POST)."""
    allow = _documented_methods(request.app.openapi()["paths"], request.url.path)
    headers = {**(exc.headers or {}), **({"Allow": ", ".join(allow)} if allow else {})}
    return JSONResponse({"detail": exc.detail}, status_code=405, headers=headers)


def _documented_methods(paths: dict, path: str) -> list[str]:
    """The methods of the OpenAPI path ``path`` is (a literal path before a template's match)."""
    if path in paths:
        return sorted(m.upper() for m in paths[path])
    for template, operations in paths.items():
        if re.fullmatch(re.sub(r"\\\{[^}]+\\\}", "[^/]+", re.escape(template)), path):
            return sorted(m.upper() for m in operations)
    return []


async def _database_unreachable(_request, exc: Exception) -> JSONResponse:
    """The database cannot be reached (its host cut off, say): 503 with a time to try again, not a 500;
    nothing was written (the request's transaction rolled back)."""
    logging.getLogger("grainlab.api").warning("the database is unreachable: %s", why_unreachable(exc))
    return JSONResponse({"detail": "the database is unreachable; try again shortly"}, status_code=503,
                        headers={"Retry-After": "5"})


async def _refused_path(_request, exc: Exception) -> JSONResponse:
    """A stored path that resolves outside the data directory (a tampered database row) is never served."""
    logging.getLogger("grainlab.api").error("refused to serve a stored path: %s", exc)
    return JSONResponse({"detail": "this file is not available"}, status_code=404)


app = create_app()
