"""Dashboard pages and static files (the bundles of Plotly and of the API docs come from installed packages)."""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI, HTTPException, Request
from fastapi.responses import FileResponse, HTMLResponse
from fastapi.staticfiles import StaticFiles
from fastapi.templating import Jinja2Templates

from core.config import get_settings

HERE = Path(__file__).resolve().parent
templates = Jinja2Templates(directory=HERE / "templates")


def vendor_bundles() -> dict[str, Path]:
    """Third-party bundles the pages load, by the name they are served under /static-vendor/."""
    import plotly

    from .docs import bundles

    return {"plotly.min.js": Path(plotly.__file__).resolve().parent / "package_data" / "plotly.min.js", **bundles()}


def mount_dashboard(app: FastAPI) -> None:
    from .api_extra import router as extra
    from .docs import mount_docs
    from .login import logged_in, router as login

    app.include_router(extra)
    app.include_router(login)
    app.mount("/static", StaticFiles(directory=HERE / "static"), name="static")
    mount_docs(app, templates)
    vendor = vendor_bundles()

    @app.get("/static-vendor/{name}", include_in_schema=False)
    def vendor_bundle(name: str) -> FileResponse:
        if name not in vendor:
            raise HTTPException(404, f"no bundle {name!r}")
        kind = "text/css" if name.endswith(".css") else "application/javascript"
        return FileResponse(vendor[name], media_type=kind, headers={"Cache-Control": "public, max-age=86400"})

    def page(request: Request, template: str, title: str, nav: str, **context):
        signed_in = logged_in(request, get_settings().read_token)
        return templates.TemplateResponse(request, template, {"title": title, "nav": nav, "logged_in": signed_in,
                                                              **context})

    @app.get("/login", response_class=HTMLResponse, include_in_schema=False)
    def login_page(request: Request):
        return page(request, "login.html", "Log in", "")

    @app.get("/", response_class=HTMLResponse, include_in_schema=False)
    def studies_page(request: Request):
        return page(request, "studies.html", "Studies", "studies")

    @app.get("/new", response_class=HTMLResponse, include_in_schema=False)
    def new_study_page(request: Request):
        return page(request, "new.html", "New study", "new")

    @app.get("/studies/{study_id}", response_class=HTMLResponse, include_in_schema=False)
    def study_page(request: Request, study_id: int):
        return page(request, "study.html", f"Study {study_id}", "studies", study_id=study_id)

    @app.get("/cases/{case_id}", response_class=HTMLResponse, include_in_schema=False)
    def case_page(request: Request, case_id: int):
        return page(request, "case.html", f"Case {case_id}", "studies", case_id=case_id)
