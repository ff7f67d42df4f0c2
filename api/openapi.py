"""What /openapi.json adds to FastAPI's own document: the typed StudySpec, error bodies, which reads
need a token, and the links from a created study to what can be done with it next."""

from __future__ import annotations

from fastapi import FastAPI

from core.config import Settings
from simulations.spec_schema import study_spec_schemas

ERROR_CONTENT = {"application/json": {"schema": {"$ref": "#/components/schemas/ErrorBody"}}}
BINARY = {"schema": {"type": "string", "format": "binary"}}
STUDY, CASE = "/api/studies/{study_id}", "/api/cases/{case_id}"
# (operation, response) -> link name -> (path and method it leads to, parameter, where its value is)
LINKS = {
    ("post /api/studies", "201"): {
        "GetStudy": (f"get {STUDY}", "study_id", "$response.body#/id"),
        "GetStudyCases": (f"get {STUDY}/cases", "study_id", "$response.body#/id"),
        "GetStudyDataset": (f"get {STUDY}/dataset.nc", "study_id", "$response.body#/id"),
        "CancelStudy": (f"post {STUDY}/cancel", "study_id", "$response.body#/id"),
        "GetFirstCase": (f"get {CASE}", "case_id", "$response.body#/cases/0/id"),
        "RetryFirstCase": (f"post {CASE}/retry", "case_id", "$response.body#/cases/0/id"),
    },
    (f"post {STUDY}/cancel", "200"): {
        "RetryCancelledCase": (f"post {CASE}/retry", "case_id", "$response.body#/cancelled/0"),
        "GetCancelledCase": (f"get {CASE}", "case_id", "$response.body#/cancelled/0"),
    },
    (f"get {STUDY}/cases", "200"): {
        "GetListedCase": (f"get {CASE}", "case_id", "$response.body#/items/0/id"),
        "RetryListedCase": (f"post {CASE}/retry", "case_id", "$response.body#/items/0/id"),
    },
    (f"get {CASE}", "200"): {
        "GetCaseStudy": (f"get {STUDY}", "study_id", "$response.body#/study_id"),
        "GetCaseResult": (f"get {CASE}/result.nc", "case_id", "$response.body#/id"),
    },
}
OPEN_WRITES = {"post /api/studies/preview"}  # validates and stores nothing: no token needed


def document(app: FastAPI, settings: Settings) -> None:
    """Replace ``app.openapi`` by FastAPI's document completed as this module says (built once)."""
    original = app.openapi

    def openapi() -> dict:
        if app.openapi_schema is None:
            schema = original()
            # StudySpec is read from the raw body (JSON or YAML): publish its schema, typed by kind
            schema.setdefault("components", {}).setdefault("schemas", {}).update(
                study_spec_schemas(settings.max_cases_per_study))
            _document_errors(schema)
            _document_security(schema, reads_need_token=bool(settings.read_token))
            _document_links(schema)
        return app.openapi_schema

    app.openapi = openapi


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


def _document_security(schema: dict, *, reads_need_token: bool) -> None:
    """Writes need the bearer token; reads (and the preview) only when a read token is set: the
    empty requirement ``{}`` says the token is optional."""
    for path, operations in schema["paths"].items():
        for method, operation in operations.items():
            security = operation.get("security")
            is_read = method == "get" or f"{method} {path}" in OPEN_WRITES
            if security and is_read and not reads_need_token:
                operation["security"] = [{}, *security]


def _document_links(schema: dict) -> None:
    """OpenAPI links: a client (or a stateful fuzzer) follows a created study to its cases and back."""
    ids = {f"{method} {path}": op["operationId"] for path, ops in schema["paths"].items()
           for method, op in ops.items()}
    for (source, status), links in LINKS.items():
        method, path = source.split(" ", 1)
        response = schema["paths"][path][method]["responses"][status]
        response["links"] = {name: {"operationId": ids[target], "parameters": {param: value}}
                             for name, (target, param, value) in links.items()}
