"""The FastAPI application: the REST API under /api and the dashboard at /."""

from __future__ import annotations

import logging

from fastapi import FastAPI
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DataError

from core import __version__
from core.config import get_settings
from core.redact import UrlTokens
from simulations.study import StudySpec
from storage.files import StorageError

from .authlimit import AuthFailureLimit
from .errors import request_validation_handler
from .hosts import ForwardedHeaders, TrustedHosts
from .middleware import BodyLimit, SameOriginWrites, SecurityHeaders
from .routes import cases, meta, specimens, studies


def create_app() -> FastAPI:
    settings = get_settings()
    _redact_access_log()
    app = FastAPI(title="grainlab", version=__version__,
                  description="Parameter studies of DEM granular tests (YADE, rolling resistance).")
    # Outermost last: every answer (a 403 or 413 included) carries the security headers.
    app.add_middleware(AuthFailureLimit, per_min=settings.auth_failures_per_min)
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(SameOriginWrites, allowed=tuple(settings.allowed_origins.split(",")))
    app.add_middleware(TrustedHosts, allowed=settings.allowed_hosts)
    app.add_middleware(ForwardedHeaders, trusted=settings.trusted_proxies)
    app.add_middleware(SecurityHeaders)
    app.add_exception_handler(RequestValidationError, request_validation_handler)
    app.add_exception_handler(OverflowError, _out_of_range)
    app.add_exception_handler(DataError, _out_of_range)
    app.add_exception_handler(StorageError, _refused_path)
    app.include_router(meta.router)
    app.include_router(studies.router)
    app.include_router(cases.router)
    app.include_router(specimens.router)

    from web.routes import mount_dashboard

    mount_dashboard(app)

    original = app.openapi

    def openapi():  # StudySpec is read from the raw body (JSON or YAML); publish its schema
        schema = original()
        components = schema.setdefault("components", {}).setdefault("schemas", {})
        spec_schema = StudySpec.model_json_schema(ref_template="#/components/schemas/{model}")
        components.update(spec_schema.pop("$defs", {}))
        components["StudySpec"] = spec_schema
        _document_errors(schema)
        return schema

    app.openapi = openapi
    return app


def _redact_access_log() -> None:
    """A token sent in a URL anyway never reaches the access log (it is refused with 400 too)."""
    access = logging.getLogger("uvicorn.access")
    if not any(isinstance(f, UrlTokens) for f in access.filters):
        access.addFilter(UrlTokens())


async def _out_of_range(_request, exc: Exception) -> JSONResponse:
    """A number no column can hold (a safety net behind the routes' own bounds): the caller's error, not ours."""
    return JSONResponse({"detail": f"a number in the request is out of range ({type(exc).__name__})"},
                        status_code=422)


async def _refused_path(_request, exc: Exception) -> JSONResponse:
    """A stored path that resolves outside the data directory (a tampered database row) is never served."""
    logging.getLogger("grainlab.api").error("refused to serve a stored path: %s", exc)
    return JSONResponse({"detail": "this file is not available"}, status_code=404)


ERROR_CONTENT = {"application/json": {"schema": {"$ref": "#/components/schemas/ErrorBody"}}}
BINARY = {"schema": {"type": "string", "format": "binary"}}


def _document_errors(schema: dict) -> None:
    """Every 4xx is an ErrorBody (field-level for 422); reads may answer 401 when a read token is set."""
    for path, operations in schema["paths"].items():
        for operation in operations.values():
            responses = operation.setdefault("responses", {})
            if path.startswith(("/api/studies", "/api/cases")):
                responses.setdefault("401", {"description": "Missing or wrong bearer token"})
            for code, response in responses.items():
                if code.startswith("4"):
                    response["content"] = ERROR_CONTENT
                    response.setdefault("description", "Error")
                elif code == "200" and "application/x-netcdf" in response.get("content", {}):
                    response["content"] = {"application/x-netcdf": BINARY}
    for name in ("HTTPValidationError", "ValidationError"):
        schema["components"]["schemas"].pop(name, None)


app = create_app()
