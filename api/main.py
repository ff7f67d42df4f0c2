"""The FastAPI application: the REST API under /api and the dashboard at /."""

from __future__ import annotations

from fastapi import FastAPI
from fastapi.exceptions import RequestValidationError

from core import __version__
from core.config import get_settings
from simulations.study import StudySpec

from .errors import request_validation_handler
from .middleware import BodyLimit, SecurityHeaders
from .routes import cases, meta, studies


def create_app() -> FastAPI:
    settings = get_settings()
    app = FastAPI(title="grainlab", version=__version__,
                  description="Parameter studies of DEM granular tests (YADE, rolling resistance).")
    app.add_middleware(SecurityHeaders)
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes)
    app.add_exception_handler(RequestValidationError, request_validation_handler)
    app.include_router(meta.router)
    app.include_router(studies.router)
    app.include_router(cases.router)

    from web.routes import mount_dashboard

    mount_dashboard(app)

    original = app.openapi

    def openapi():  # StudySpec is read from the raw body (JSON or YAML); publish its schema
        schema = original()
        components = schema.setdefault("components", {}).setdefault("schemas", {})
        spec_schema = StudySpec.model_json_schema(ref_template="#/components/schemas/{model}")
        components.update(spec_schema.pop("$defs", {}))
        components["StudySpec"] = spec_schema
        return schema

    app.openapi = openapi
    return app


app = create_app()
