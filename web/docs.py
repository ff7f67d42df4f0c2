"""The API's documentation page, Swagger UI at /docs, drawn from bundles the app serves itself (the
fastapi-offline package ships them): the CSP lets scripts come from this origin only, and no inline
script run. ReDoc is not offered: it builds its search worker from a blob: URL and loads its logo
from a CDN, which the same CSP refuses."""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.templating import Jinja2Templates

BUNDLES = ("swagger-ui-bundle.js", "swagger-ui.css")


def bundles() -> dict[str, Path]:
    """The docs' bundles by the name they are served under /static-vendor/."""
    import fastapi_offline

    folder = Path(fastapi_offline.__file__).resolve().parent / "static"
    return {name: folder / name for name in BUNDLES}


def mount_docs(app: FastAPI, templates: Jinja2Templates) -> None:
    """/docs for an app made with docs_url=None and redoc_url=None (FastAPI's own pages load their
    bundles from a CDN and start Swagger UI with an inline script)."""

    @app.get("/docs", include_in_schema=False)
    def swagger_ui(request: Request):
        return templates.TemplateResponse(request, "swagger.html", {"title": f"{app.title} API",
                                                                    "openapi_url": app.openapi_url})
